"""src/plan.py carries out a plan: pending runs in seed-major order, one folder per run, a finished run archived
and its seed recorded (also in a plan whose arm comes ``from`` it), an interrupted run resumed or set aside,
a failed run neither archived nor recorded. Training is stood in for by a fake interpreter that writes the
files a finished run has."""

from __future__ import annotations

import json
import stat
import sys
from pathlib import Path

import pytest
import yaml

from minklocpp.reporting.plans import load_plan, record_done
from minklocpp.tasks.run_plan import Runner, jobs, slug, train_command

PLAN = """\
# a comment the runner must keep
table: mod
dataset: synthetic
budget: converged (preset=converged)
preset: converged
epochs: null
seeds: [1, 2]
arms:
  - row: RGB + 3D
    overrides: experiment=minklocpp preset=converged '+ablation.table=mod'
    done: []
  - row: 3D
    overrides: experiment=minkloc3d_gem preset=converged +ablation.table=mod
    done: []   # trailing comment
  - row: wide
    overrides: experiment=minklocpp
    seeds: [1]
    descriptive: true
    done: []
claims:
  - text: RGB + 3D beats 3D only
"""

SHARING = """\
table: lw
dataset: synthetic
budget: converged (preset=converged)
preset: converged
epochs: null
seeds: [1, 2]
arms:
  - row: a0
    overrides: experiment=minklocpp loss.alpha=0.0
    done: []
  - row: a05
    overrides: experiment=minklocpp preset=converged
    from: {table: mod, row: RGB + 3D}
    done: []
claims:
  - text: x
"""

# the composed config of a committed run (seed 1), so that the archived fakes read like real runs
REAL_CONFIG = Path(__file__).resolve().parents[2] / "docs/results/recipes_converged/conv_pp_s1_0/.hydra/config.yaml"

# a stand-in for the interpreter: writes a finished run into hydra.run.dir= (exit 3 when seed=2 and FAIL is set)
FAKE = """\
#!{python}
import json, os, sys
from pathlib import Path
args = dict(a.split("=", 1) for a in sys.argv[2:] if "=" in a)
with open(os.environ["CALLS"], "a") as f:
    f.write(json.dumps(sys.argv[2:]) + "\\n")
if os.environ.get("FAIL") and args.get("seed") == "2":
    sys.exit(3)
run = Path(args.get("hydra.run.dir") or args["ckpt_path"])
(run / ".hydra").mkdir(parents=True, exist_ok=True)
seed = int(args.get("seed", 1))
config = Path(os.environ["REAL_CONFIG"]).read_text().replace("seed: 1\\n", f"seed: {{seed}}\\n")
(run / ".hydra" / "config.yaml").write_text(config)
(run / "results.json").write_text(json.dumps({{"dataset": "synthetic", "primary": "fused"}}))
(run / "finished.json").write_text("{{}}")
"""


@pytest.fixture
def tree(tmp_path, monkeypatch):
    results = tmp_path / "docs" / "results"
    (results / "mod").mkdir(parents=True)
    (results / "lw").mkdir()
    (results / "mod" / "plan.yaml").write_text(PLAN)
    (results / "lw" / "plan.yaml").write_text(SHARING)
    fake = tmp_path / "fake_python"
    fake.write_text(FAKE.format(python=sys.executable))
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("CALLS", str(tmp_path / "calls.jsonl"))
    monkeypatch.setenv("REAL_CONFIG", str(REAL_CONFIG))
    return tmp_path, results, str(fake)


def _calls(root: Path) -> list[list[str]]:
    path = root / "calls.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def test_pending_runs_are_seed_major_with_descriptive_arms_last_and_shared_arms_skipped(tree):
    root, results, _ = tree
    mod = load_plan(results / "mod" / "plan.yaml")
    assert [(p.arm.row, p.seed) for p in mod.pending()] == [
        ("RGB + 3D", 1),
        ("3D", 1),
        ("RGB + 3D", 2),
        ("3D", 2),
        ("wide", 1),
    ]
    lw = load_plan(results / "lw" / "plan.yaml")
    assert [(p.arm.row, p.seed) for p in lw.pending()] == [("a0", 1), ("a0", 2)]
    assert lw.arm("a05").source == ("mod", "RGB + 3D")
    job = jobs(mod, root / "runs")[0]
    assert job.run_dir == root / "runs" / "mod" / "rgb_3d_s1"
    assert train_command(job, 1, "py")[2:] == [
        "experiment=minklocpp",
        "preset=converged",
        "+ablation.table=mod",
        "seed=1",
        "threads=1",
        f"hydra.run.dir={job.run_dir}",
    ]
    assert slug("α = 0.5, β = 0") == "alpha_0.5_beta_0"


def test_record_done_edits_only_the_arms_done_line(tree):
    _, results, _ = tree
    path = results / "mod" / "plan.yaml"
    assert record_done(path, "3D", 2) is True
    assert record_done(path, "3D", 1) is True
    assert record_done(path, "3D", 1) is False  # already listed
    text = path.read_text()
    assert text.replace("    done: [1, 2]\n", "    done: []   # trailing comment\n") == PLAN
    assert load_plan(path).arm("3D").done == (1, 2)
    with pytest.raises(ValueError, match="seed 7 is not planned for arm '3D'"):
        record_done(path, "3D", 7)
    with pytest.raises(ValueError, match="no arm with row 'RGB'"):
        record_done(path, "RGB", 1)


def test_the_runner_trains_archives_and_records_each_run_and_the_sharing_plan(tree):
    root, results, fake = tree
    mod = load_plan(results / "mod" / "plan.yaml")
    failed = Runner(threads=1, jobs_at_once=2, python=fake).run(jobs(mod, root / "runs"))
    assert failed == []
    assert len(_calls(root)) == 5
    after = load_plan(results / "mod" / "plan.yaml")
    assert [a.done for a in after.arms] == [(1, 2), (1, 2), (1,)] and after.complete
    assert load_plan(results / "lw" / "plan.yaml").arm("a05").done == (1, 2)  # recorded through 'from'
    for name in ("rgb_3d_s1", "3d_s2", "wide_s1"):
        assert (results / "mod" / name / "results.json").is_file()
        assert (results / "mod" / name / ".hydra" / "config.yaml").is_file()
    assert (results / "mod" / "plan.yaml").read_text().startswith("# a comment the runner must keep\n")
    # a second call finds nothing to do
    assert jobs(load_plan(results / "mod" / "plan.yaml"), root / "runs") == []


def test_a_failed_run_is_neither_archived_nor_recorded_and_the_others_go_on(tree, monkeypatch):
    root, results, fake = tree
    monkeypatch.setenv("FAIL", "1")
    mod = load_plan(results / "mod" / "plan.yaml")
    failed = Runner(threads=1, python=fake).run(jobs(mod, root / "runs"))
    assert failed == ["mod: RGB + 3D, seed 2", "mod: 3D, seed 2"]
    after = load_plan(results / "mod" / "plan.yaml")
    assert [a.done for a in after.arms] == [(1,), (1,), (1,)]
    assert not (results / "mod" / "rgb_3d_s2").exists()


def test_an_interrupted_run_resumes_and_one_without_checkpoint_is_set_aside(tree):
    root, results, fake = tree
    mod = load_plan(results / "mod" / "plan.yaml")
    todo = jobs(mod, root / "runs")
    with_ckpt, without = todo[0].run_dir, todo[1].run_dir
    (with_ckpt / "checkpoints").mkdir(parents=True)
    (with_ckpt / "checkpoints" / "last.ckpt").write_bytes(b"x")
    without.mkdir(parents=True)
    (without / "train.log").write_text("killed in epoch 0")
    assert Runner(python=fake).run(todo[:2]) == []
    calls = _calls(root)
    assert calls[0] == [f"ckpt_path={with_ckpt}", "threads=1"]
    assert calls[1][-1] == f"hydra.run.dir={without}"
    aside = without.with_name(without.name + ".interrupted-1")
    assert (aside / "train.log").read_text() == "killed in epoch 0"  # moved, never deleted


def test_the_plan_command_lists_without_training(tree, monkeypatch, capsys):
    root, results, _ = tree
    monkeypatch.chdir(root)
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))
    try:
        import plan as plan_cli
    finally:
        sys.path.pop(0)
    monkeypatch.setattr(sys, "argv", ["plan.py", str(results / "mod" / "plan.yaml"), "--list", "--max-runs", "2"])
    assert plan_cli.main() == 0
    out = capsys.readouterr().out
    assert "0 of 5 planned runs done, 5 to train here" in out
    assert "mod: RGB + 3D, seed 1:" in out and "mod: 3D, seed 1:" in out and "seed 2" not in out
    assert _calls(root) == []
    assert yaml.safe_load((results / "mod" / "plan.yaml").read_text())["arms"][0]["done"] == []


def _git(cwd: Path, *argv: str) -> str:
    import subprocess

    return subprocess.run(["git", *argv], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


def test_freeze_runs_from_a_checkout_of_head_and_refuses_uncommitted_code(tree):
    """--freeze checks HEAD out under <runs>/.code/<commit> and runs the command from there; with src/ changed
    and not committed it refuses, naming the file."""
    import shutil
    import subprocess

    root, results, _ = tree
    repo = root / "repo"
    src = Path(__file__).resolve().parents[2]
    shutil.copytree(src / "src", repo / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    shutil.copytree(src / "conf", repo / "conf")
    shutil.copytree(results, repo / "docs" / "results")
    _git(repo, "init", "-q")
    _git(repo, "add", "-A")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "init")
    head = _git(repo, "rev-parse", "HEAD")
    cmd = [sys.executable, "src/plan.py", "docs/results/mod/plan.yaml", "--freeze", "--list", "--runs", "runs"]
    out = subprocess.run(cmd, cwd=repo, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    code = repo / "runs" / ".code" / head[:12]
    assert f"code of {head[:12]}" in out.stderr
    assert f"{code}/src/train.py" in out.stdout and "mod: RGB + 3D, seed 1:" in out.stdout
    assert _git(code, "rev-parse", "HEAD") == head
    (repo / "src" / "plan.py").write_text((repo / "src" / "plan.py").read_text() + "\n# edited\n")
    out = subprocess.run(cmd, cwd=repo, capture_output=True, text=True)
    assert out.returncode == 1 and "uncommitted changes" in out.stderr and "src/plan.py" in out.stderr


def test_commit_files_each_run_with_its_plan_and_the_regenerated_tables(tree):
    """--commit: one commit per archived run, holding the run's summaries, the plan's done line and what
    `make tables` regenerated; nothing else that is staged or changed goes in."""
    root, results, fake = tree
    (root / "Makefile").write_text(
        "tables:\n\techo regenerated > docs/results/tables.md\n"
        "\techo claims > docs/results/claims.md\n\techo page > docs/results.md\n"
    )
    (root / "unrelated.txt").write_text("not the runner's")
    _git(root, "init", "-q")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "--allow-empty", "-m", "init")
    _git(root, "config", "user.name", "t")
    _git(root, "config", "user.email", "t@t")
    mod = load_plan(results / "mod" / "plan.yaml")
    assert Runner(commit=True, repo=root, python=fake).run(jobs(mod, root / "runs")[:1]) == []
    assert _git(root, "log", "-1", "--format=%s") == "results: mod RGB + 3D, seed 1"
    files = set(_git(root, "show", "--name-only", "--format=", "HEAD").splitlines())
    assert {
        "docs/results/tables.md",
        "docs/results/claims.md",
        "docs/results.md",
        "docs/results/mod/plan.yaml",
        "docs/results/mod/rgb_3d_s1/results.json",
        "docs/results/lw/plan.yaml",
    } <= files  # lw: its 'from' arm
    assert "unrelated.txt" not in files


# a stand-in that trains "epochs": validation AR@1 rises 10 points an epoch up to 60, then stays; a resume with
# trainer.max_epochs= continues the history it finds
FAKE_HISTORY = """\
#!{python}
import json, os, sys
from pathlib import Path
args = dict(a.split("=", 1) for a in sys.argv[2:] if "=" in a)
with open(os.environ["CALLS"], "a") as f:
    f.write(json.dumps(sys.argv[2:]) + "\\n")
run = Path(args.get("hydra.run.dir") or args["ckpt_path"])
(run / ".hydra").mkdir(parents=True, exist_ok=True)
(run / "checkpoints").mkdir(exist_ok=True)
(run / "checkpoints" / "last.ckpt").write_bytes(b"x")
config = run / ".hydra" / "config.yaml"
text = config.read_text() if config.exists() else Path(os.environ["REAL_CONFIG"]).read_text()
epochs = int(args.get("trainer.max_epochs", 5))
text = "\\n".join(f"  max_epochs: {{epochs}}" if l.startswith("  max_epochs:") else l for l in text.splitlines())
config.write_text(text + "\\n")
if "trainer.max_epochs" in args:
    (run / "resume_overrides.yaml").write_text("- changes: {{}}\\n")
hist = [{{"epoch": e, "val": {{"ar1": float(min(e, 6) * 10)}}}} for e in range(epochs)]
(run / "history.json").write_text(json.dumps({{"epochs": hist}}))
(run / "results.json").write_text(json.dumps({{"dataset": "synthetic", "primary": "fused", "epochs": epochs}}))
(run / "finished.json").write_text("{{}}")
"""


PLATEAU_PLAN = """\
table: modality_converged
dataset: synthetic
budget: converged (preset=converged)
preset: converged
epochs: null
seeds: [1, 2]
plateau: {points: 1.0, step: 3, max_epochs: 12}
arms:
  - row: RGB + 3D
    overrides: experiment=minklocpp preset=converged +ablation.table=modality_converged
    done: []
claims:
  - text: x
"""


def test_the_plateau_rule_continues_a_run_until_it_meets_it_and_replaces_its_archive(tree):
    """plateau: {points: 1, step: 3, max_epochs: 12}: a run still gaining after 5 epochs is reopened (its
    summaries kept in budget_5/) and resumed to 8, then 11 epochs, where the last 20 % gain nothing; it is filed
    once, with 11 epochs. A done run archived at 5 epochs is a job of its own (first) and its archive replaced."""
    from minklocpp.reporting.plans import Plateau
    from minklocpp.tasks.run_plan import continue_command

    root, results, _ = tree
    fake = root / "fake_history"
    fake.write_text(FAKE_HISTORY.format(python=sys.executable))
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    (results / "modality_converged").mkdir()
    path = results / "modality_converged" / "plan.yaml"
    path.write_text(PLATEAU_PLAN)
    plan = load_plan(path)
    assert plan.plateau == Plateau(1.0, 3, 12) and plan.to_extend == ()
    todo = jobs(plan, root / "runs")[:1]
    assert Runner(python=str(fake)).run(todo) == []
    calls = _calls(root)
    run = root / "runs" / "modality_converged" / "rgb_3d_s1"
    assert [c[1:2] for c in calls[1:]] == [["trainer.max_epochs=8"], ["trainer.max_epochs=11"]]
    assert calls[1] == continue_command(todo[0], 8, 1, "py")[2:]
    assert json.loads((run / "budget_5" / "results.json").read_text())["epochs"] == 5  # kept, not deleted
    assert json.loads((run / "budget_8" / "results.json").read_text())["epochs"] == 8
    archived = results / "modality_converged" / "rgb_3d_s1"
    assert json.loads((archived / "results.json").read_text())["epochs"] == 11
    assert load_plan(path).arm("RGB + 3D").done == (1,) and load_plan(path).to_extend == ()

    # a done run archived under the first budget (before the rule reached it) is continued first, as its own job
    def back_to_5(folder: Path) -> None:
        hist = json.loads((folder / "history.json").read_text())["epochs"][:5]
        (folder / "history.json").write_text(json.dumps({"epochs": hist}))
        config = folder / ".hydra" / "config.yaml"
        config.write_text(config.read_text().replace("max_epochs: 11", "max_epochs: 5"))
        (folder / "results.json").write_text(json.dumps({"dataset": "synthetic", "primary": "fused", "epochs": 5}))

    back_to_5(archived)
    back_to_5(run)
    again = load_plan(path)
    assert again.to_extend == (("RGB + 3D", 1, 8),) and not again.complete
    assert again.progress == "1 of 2 planned runs done, 1 to train longer (plateau missed)"
    first = jobs(again, root / "runs")[0]
    assert (first.planned.arm.row, first.planned.seed) == ("RGB + 3D", 1)
    assert Runner(python=str(fake)).run([first]) == []
    assert json.loads((archived / "results.json").read_text())["epochs"] == 11
    assert not archived.with_name("rgb_3d_s1.replaced").exists()
    assert (run / "budget_5.1").is_dir()  # the first budget_5 stays


def test_a_plateau_rule_needs_a_free_budget(tree):
    _, results, _ = tree
    path = results / "mod" / "plan.yaml"
    path.write_text(PLAN.replace("epochs: null\n", "epochs: 60\nplateau: {points: 1.0, step: 12, max_epochs: 120}\n"))
    with pytest.raises(ValueError, match="'epochs' must be null"):
        load_plan(path)
    path.write_text(
        PLAN.replace("epochs: null\n", "epochs: null\nplateau: {points: 1.0, step: 0.5, max_epochs: 120}\n")
    )
    with pytest.raises(ValueError, match="'plateau' must be a mapping"):
        load_plan(path)

"""Nothing the suite writes replaces what it did not write: every output folder (place index, evaluation and
other run directories, export, report figures, prepared data) is new, empty, or the suite's own artefact of
the same kind (minklocpp_artefact.json); anything else is refused, exit 1, naming the folder, every byte
left as it was. Before: ``index.py out=<folder>`` deleted the folder (a user's files, or the training run
itself), and ``eval.py hydra.run.dir=<training run> eval_set=val`` replaced the run's test results."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import minklocpp.io as mio
from minklocpp.io import ARTEFACT_MARKER, OutputFolderError, check_output_folder, read_marker, write_artefact_folder
from minklocpp.localization import PlaceIndex
from run_helpers import copy_run, failed, ok, refused_here, run, tree_digest
from tinyrun import run_main, tiny_overrides


def _user_folder(root: Path) -> Path:
    folder = root / "thesis"
    (folder / "sub").mkdir(parents=True)
    (folder / "thesis.txt").write_text("four years of work\n")
    (folder / "sub" / "important.csv").write_text("a,b\n1,2\n")
    return folder


def _index(n: int = 12) -> PlaceIndex:
    r = np.random.default_rng(0)
    vectors = {"cloud": r.normal(size=(n, 4)).astype(np.float32)}
    return PlaceIndex.build(vectors, r.normal(size=(n, 2)), ["run"] * n, [f"{i}.bin" for i in range(n)])


def _index_py(info: dict, work: Path, tmp_path: Path, ckpt: Path, out: Path):
    """index.py refused at start, in this process (tests/test_localization.py runs index.py as a command)."""
    return refused_here(
        "index.py",
        tiny_overrides(info, work, tmp_path / "ix_run", data_only=True)
        + ["threads=1", f"ckpt_path={ckpt}", f"out={out}"],
    )


# ----------------------------------------------------------------------------- case 1: index.py out=<folder>


def test_index_into_a_user_folder_is_refused_and_the_folder_kept(tiny_pnv, work, trained, tmp_path):
    folder = _user_folder(tmp_path)
    before = tree_digest(folder)
    proc = _index_py(tiny_pnv, work, tmp_path, trained, folder)
    out = failed(proc)
    assert proc.returncode == 1
    assert f"out={folder}: holds files and folders the suite did not write (sub/, thesis.txt)" in out
    assert tree_digest(folder) == before


def test_index_into_the_training_run_is_refused_and_the_run_kept(tiny_pnv, work, trained, tmp_path):
    before = tree_digest(trained)
    proc = _index_py(tiny_pnv, work, tmp_path, trained, trained)
    out = failed(proc)
    assert proc.returncode == 1
    assert f"out={trained}: holds a minklocpp training run" in out and "over the suite's own place index" in out
    assert tree_digest(trained) == before


def test_place_index_replaces_only_its_own_index(tmp_path):
    """In the library: a user folder and an index with a file added are refused; an index the suite wrote is
    replaced whole, with nothing left beside it."""
    folder = _user_folder(tmp_path)
    before = tree_digest(folder)
    with pytest.raises(OutputFolderError, match="did not write"):
        _index().save(folder)
    assert tree_digest(folder) == before
    out = _index().save(tmp_path / "ix")
    marker = read_marker(out)
    assert marker["kind"] == "place index" and marker["files"] == ["cloud.faiss", "elements.npz", "meta.json"]
    _index(20).save(out)
    assert len(PlaceIndex.load(out)) == 20 and sorted(p.name for p in tmp_path.iterdir()) == ["ix", "thesis"]
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputFolderError, match=r"not part of its place index \(notes.txt\)"):
        _index().save(out)
    assert (out / "notes.txt").read_text() == "mine" and len(PlaceIndex.load(out)) == 20


# ----------------------------------------------------------------------------- case 2: eval.py into a training run


def test_eval_into_a_training_run_is_refused_and_its_results_kept(tiny_pnv, work, trained, tmp_path):
    """The issue's command on a run written before runs were marked (no minklocpp_artefact.json)."""
    legacy = copy_run(trained, tmp_path / "legacy")
    (legacy / ARTEFACT_MARKER).unlink()
    before = tree_digest(legacy)
    proc = refused_here("eval.py", tiny_overrides(tiny_pnv, work, legacy) + [f"ckpt_path={legacy}", "eval_set=val"])
    out = failed(proc)
    assert proc.returncode == 1
    assert f"hydra.run.dir={legacy}: holds a training run (checkpoints/, results.json" in out
    assert "over the suite's own evaluation run" in out
    assert tree_digest(legacy) == before


def test_eval_writes_its_own_run_directory_by_default(tiny_pnv, work, trained, tmp_path):
    before = tree_digest(trained)
    logs = tmp_path / "logs"
    ov = [o for o in tiny_overrides(tiny_pnv, work) if not o.startswith("paths.log_dir")] + [f"paths.log_dir={logs}"]
    ok(run("eval.py", ov + [f"ckpt_path={trained}", "eval_set=val"]))
    (run_dir,) = (logs / "eval" / "runs").iterdir()
    assert json.loads((run_dir / "results.json").read_text())["fused"]["num_queries"] > 0
    assert read_marker(run_dir)["kind"] == "evaluation run" and (run_dir / ".hydra" / "config.yaml").is_file()
    assert tree_digest(trained) == before


# ----------------------------------------------------------------------------- the other writers


def test_export_into_a_user_folder_is_refused_before_the_network_is_read(tmp_path):
    from minklocpp.tasks.export import export_network

    folder = _user_folder(tmp_path)
    before = tree_digest(folder)
    with pytest.raises(OutputFolderError, match=f"out={folder}: holds files and folders the suite did not write"):
        export_network(None, {"quantization_step": 0.01}, folder, "onnx")  # refused before the network is touched
    assert tree_digest(folder) == before


def test_prepared_data_is_never_written_into_a_run_or_another_artefact(trained, tmp_path):
    from omegaconf import OmegaConf

    from minklocpp.tasks.prepare import check_data_folders

    before = tree_digest(trained)
    with pytest.raises(OutputFolderError, match=f"data.prepared_dir={trained}: holds a minklocpp training run"):
        check_data_folders(OmegaConf.create({"data": {"root": str(tmp_path), "prepared_dir": str(trained)}}))
    index = _index().save(tmp_path / "ix")
    with pytest.raises(OutputFolderError, match=f"data.root={index}: holds a minklocpp place index"):
        check_data_folders(OmegaConf.create({"data": {"root": str(index)}}))
    fresh = {"data": {"root": str(tmp_path / "data"), "prepared_dir": str(tmp_path / "new")}}
    check_data_folders(OmegaConf.create(fresh))  # new folders: accepted
    assert tree_digest(trained) == before


def _report(*args: str | Path) -> subprocess.CompletedProcess:
    return run_main("report.py", [*map(str, args), "--baselines"])  # in-process (exit code, messages, files)


def test_report_never_writes_into_a_run_and_replaces_only_its_own_figures(trained, tmp_path):
    """--out / --plots into a training run, --out naming a folder: refused. --plots adds figures to a folder
    (figures of different runs accumulate there) and replaces only those its marker lists as its own."""
    before = tree_digest(trained)
    for flag, target in (("--plots", trained), ("--out", trained / "report.md"), ("--out", tmp_path)):
        proc = _report(trained, flag, target)
        assert (
            proc.returncode == 1
            and f"{flag}={target if flag == '--plots' or target == tmp_path else trained}" in proc.stderr
        )
    assert tree_digest(trained) == before
    figs = tmp_path / "figs"
    for _ in range(2):  # the second run replaces the figures the first wrote
        proc = _report(trained, "--out", figs / "report.md", "--plots", figs)
        assert proc.returncode == 0, proc.stderr
    drawn = read_marker(figs)["files"]
    assert read_marker(figs)["kind"] == "report figures" and drawn and all(f.endswith(".png") for f in drawn)
    assert sorted(p.name for p in figs.iterdir()) == sorted(drawn + [ARTEFACT_MARKER, "report.md"])
    folder = _user_folder(tmp_path)
    (folder / drawn[0]).write_bytes(b"my own figure")  # same name, not the suite's
    mine = tree_digest(folder)
    proc = _report(trained, "--plots", folder)
    assert (
        proc.returncode == 1
        and f"--plots={folder}: {drawn[0]} exists and was not written there by the suite" in proc.stderr
    )
    assert tree_digest(folder) == mine and sorted(p.name for p in tmp_path.iterdir()) == ["figs", "thesis"]


# ----------------------------------------------------------------------------- the guard itself


def _fill(files: dict[str, str]):
    def fill(folder: Path) -> None:
        for rel, text in files.items():
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            (folder / rel).write_text(text)

    return fill


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_a_replaced_artefact_is_swapped_whole_and_only_its_files_removed(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(mio, "_exchange", lambda a, b: False)
    out = write_artefact_folder(tmp_path / "a", "thing", 1, _fill({"x.txt": "1", "d/y.txt": "2"}))
    assert read_marker(out)["files"] == ["d/y.txt", "x.txt"]
    seen = []

    def fill_and_meddle(folder: Path) -> None:
        _fill({"z.txt": "3"})(folder)
        seen.append(sorted(p.name for p in (tmp_path / "a").iterdir()))  # the old artefact is intact meanwhile

    write_artefact_folder(out, "thing", 2, fill_and_meddle)
    assert seen == [["d", "minklocpp_artefact.json", "x.txt"]]
    assert sorted(p.name for p in out.iterdir()) == [ARTEFACT_MARKER, "z.txt"] and read_marker(out)["format"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]  # no staging or old folder left
    with pytest.raises(OutputFolderError, match="over the suite's own other"):
        write_artefact_folder(out, "other", 1, _fill({"w": ""}))


def test_the_old_artefact_keeps_a_file_that_appeared_during_the_write(tmp_path, monkeypatch):
    out = write_artefact_folder(tmp_path / "a", "thing", 1, _fill({"x.txt": "1"}))
    real_check = mio.check_output_folder

    def late_file(folder: Path) -> None:
        _fill({"y.txt": "2"})(folder)

        # a file lands in the old artefact after the last check (a race): it must survive the replacement
        def check_then_race(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            held = real_check(*args, **kwargs)
            (out / "late.txt").write_text("keep")
            return held

        monkeypatch.setattr(mio, "check_output_folder", check_then_race)

    write_artefact_folder(out, "thing", 1, late_file)
    assert sorted(p.name for p in out.iterdir()) == [ARTEFACT_MARKER, "y.txt"]
    (kept,) = [p for p in tmp_path.iterdir() if p.name != "a"]
    assert sorted(p.name for p in kept.iterdir()) == ["late.txt"] and (kept / "late.txt").read_text() == "keep"


def test_a_failed_write_leaves_the_old_artefact_and_no_staging(tmp_path):
    out = write_artefact_folder(tmp_path / "a", "thing", 1, _fill({"x.txt": "1"}))
    before = tree_digest(out)

    def boom(folder: Path) -> None:
        _fill({"half.txt": "..."})(folder)
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        write_artefact_folder(out, "thing", 1, boom)
    assert tree_digest(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["a"]


def test_check_output_folder_accepts_new_and_empty_and_refuses_a_file(tmp_path):
    assert check_output_folder(tmp_path / "new", "thing") is False
    (tmp_path / "empty").mkdir()
    assert check_output_folder(tmp_path / "empty", "thing") is False
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputFolderError, match=f"out={tmp_path / 'f'}: is a file"):
        check_output_folder(tmp_path / "f", "thing")

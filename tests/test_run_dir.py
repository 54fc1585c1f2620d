"""The run directory's owner: docs/run_directory.md is RunDir's specification (its table names every file of
``RunDir.FILES`` and nothing else), and RunDir writes each file in the format runs have always had (the oracles
below are the writes as the modules spelled them before RunDir), so older run directories read and resume."""

from __future__ import annotations

import datetime as dt
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from minklocpp.io import ARTEFACT_MARKER
from minklocpp.reporting.runs import find_runs
from minklocpp.run_dir import RunDir, RunDirError, write_selection

REPO = Path(__file__).resolve().parents[1]
SPEC = REPO / "docs" / "run_directory.md"
HEADER = ["file", "`RunDir`"]


def spec_rows(doc: Path) -> list[tuple[str, str | None]]:
    """(file, RunDir attribute or None for '—') per row of the document's table of files."""
    rows, inside = [], False
    for line in doc.read_text().splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))] if line.startswith("|") else []
        if cells[:2] == HEADER:
            inside = True
        elif inside and not cells:
            break
        elif inside and not set(cells[0]) <= set("-: "):
            files = re.findall(r"`([^`]+)`", cells[0])
            names = re.findall(r"`([A-Z_]+)`", cells[1])
            why = f"{doc.name}: row {line[:60]!r}: a file and a RunDir name or —"
            assert files and (names or cells[1] == "—"), why
            rows += [(f.rstrip("/"), names[0] if names else None) for f in files]
    if not rows:
        raise AssertionError(f"{doc}: no table with the header | file | `RunDir` | ...")
    return rows


def test_the_document_specifies_every_file_of_run_dir_and_nothing_else():
    rows = spec_rows(SPEC)
    named = {name: f for f, name in rows if name is not None}
    assert sorted(named) == sorted(RunDir.FILES), "rows whose RunDir name is not RunDir's, or RunDir files with no row"
    wrong = {n: (f, RunDir.FILES[n]) for n, f in named.items() if RunDir.FILES[n] != f}
    assert not wrong, f"the file of a row is not RunDir's path for its name: {wrong}"
    unowned = [f for f, name in rows if name is None and f in RunDir.FILES.values()]
    assert not unowned, f"rows marked — for files RunDir names: {unowned}"
    assert RunDir.MARKER == ARTEFACT_MARKER


def test_results_are_written_and_patched_in_their_old_bytes(tmp_path):
    run = RunDir(tmp_path / "run")
    doc = {
        "dataset": "synthetic",
        "checkpoint": "checkpoints/epoch001.ckpt",
        "primary": "fused",
        "val_ar1_best": None,
        "fused": {"ar1": 50.0, "ar1p": 75.5},
    }
    run.write_results(doc)
    assert (run / RunDir.RESULTS).read_bytes() == json.dumps(doc, indent=2).encode()
    robustness, sets = [{"corruption": "jitter", "fused": {"ar1": 40.0}}], {"val": {"fused": {"ar1": 1.0}}}
    run.patch_results({"robustness": robustness, "sets": sets, "primary": "cloud"})
    # what eval.py wrote before: robustness into the document, then the protocols' keys merged over it
    old = json.loads(json.dumps(doc))
    old["robustness"] = robustness
    old = {**old, **{"sets": sets, "primary": "cloud"}}
    assert (run / RunDir.RESULTS).read_bytes() == json.dumps(old, indent=2).encode()
    assert list(run.read_results()) == [
        "dataset",
        "checkpoint",
        "primary",
        "val_ar1_best",
        "fused",
        "robustness",
        "sets",
    ]


def test_the_other_files_keep_their_formats(tmp_path):
    run = RunDir(tmp_path / "run")
    rows = [{"epoch": 0, "lr": 0.001, "val": {"ar1": 1.5}}]
    run.write_history(rows)
    assert (run / RunDir.HISTORY).read_text() == json.dumps({"epochs": rows}, indent=1)
    for write, name in ((run.write_diagnostics, RunDir.DIAGNOSTICS), (run.write_sparse_backend, RunDir.SPARSE_BACKEND)):
        write({"b": 1, "a": [2]})
        assert (run / name).read_text() == json.dumps({"b": 1, "a": [2]}, indent=2)
    run.mark_finished("test", "checkpoints/epoch001.ckpt")
    finished = json.loads((run / RunDir.FINISHED).read_text())
    assert list(finished) == ["stage", "checkpoint", "time"] and finished["stage"] == "test"
    dt.datetime.fromisoformat(finished["time"])
    write_selection(run / RunDir.CHECKPOINTS, {"selected": "epoch001.ckpt", "score": 1.5})
    assert (run / RunDir.SELECTION).read_text() == json.dumps(
        {"selected": "epoch001.ckpt", "score": 1.5, "last": "last.ckpt"}, indent=2
    )
    arrays = {"run": np.arange(3, dtype=np.int64), "fused": np.ones((3, 2), np.float32)}
    run.write_descriptors(arrays)
    with np.load(run / RunDir.DESCRIPTORS) as d:
        assert sorted(d.files) == ["fused", "run"] and d["fused"].dtype == np.float32
    with pytest.raises(ValueError, match="not files of a run directory"):
        run.write_files({"config.yaml": "a: 1\n"})


def test_a_resume_record_appends_to_one_written_before_and_keeps_the_first_config(tmp_path):
    run = RunDir(tmp_path / "run")
    run.write_files({RunDir.CONFIG: "seed: 1\n", RunDir.OVERRIDES: "- seed=1\n"})
    first = {"time": "2026-01-01T00:00:00", "overrides": ["x=1"], "changes": {"x": {"old": None, "new": 1}}}
    (run / RunDir.RESUME_RECORD).write_text(yaml.safe_dump([first], sort_keys=False))  # as older runs have it
    second = {"time": "2026-01-02T00:00:00", "overrides": ["y=2"], "changes": {"y": {"old": 1, "new": 2}}}
    third = {"time": "2026-01-03T00:00:00", "overrides": ["z=3"], "changes": {}}
    run.record_resume(second, "seed: 2\n", "- seed=2\n")
    run.record_resume(third, "seed: 3\n", "- seed=3\n")
    assert (run / RunDir.RESUME_RECORD).read_text() == yaml.safe_dump([first, second, third], sort_keys=False)
    assert (run / RunDir.CONFIG_INITIAL).read_text() == "seed: 1\n"
    assert (run / RunDir.CONFIG).read_text() == "seed: 3\n" and (run / RunDir.OVERRIDES).read_text() == "- seed=3\n"


def test_a_run_is_finished_by_its_results_or_finished_json_and_a_held_directory_is_refused(tmp_path):
    run = RunDir(tmp_path / "run")
    assert run.finished_by() is None
    run.refuse_existing()  # empty: a new run may write it
    (run / RunDir.CHECKPOINTS).mkdir(parents=True)
    (run / RunDir.LAST).write_bytes(b"")
    with pytest.raises(RunDirError, match=r"x=.*already holds a run \(last.ckpt\)"):
        run.refuse_existing("x")
    run.mark_finished("fit", None)
    assert run.finished_by() == RunDir.FINISHED
    run.write_results({})
    assert run.finished_by() == RunDir.RESULTS and run.is_finished()


def test_archived_runs_of_older_versions_still_read():
    runs = find_runs([REPO / "docs" / "results" / "baselines"])
    assert runs and all(RunDir(r.path).is_finished() and r.results for r in runs)

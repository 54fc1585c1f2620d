"""Archiving run summaries into the repository and regenerating the tables from the archive."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from minklocpp.reporting.archive import archive_runs
from minklocpp.reporting.runs import find_runs

REPO = Path(__file__).resolve().parents[2]


def _job(root: Path, job: str, seed: int, ar1: float) -> Path:
    run = root / job
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(
        f"seed: {seed}\nablation: {{table: modality}}\nmodality: {{name: cloud}}\npaths: "
        f"{{root_dir: ., output_dir: x}}\n"
    )
    head = {"ar1": ar1, "ar1p": ar1, "num_queries": 4, "pair_top1": [[None, "1100"], ["1010", None]]}
    (run / "results.json").write_text(json.dumps({"dataset": "synthetic", "primary": "cloud", "cloud": head}))
    (run / "diagnostics.json").write_text("{}")
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "last.ckpt").write_bytes(b"weights")
    return run


def test_archive_copies_summaries_not_checkpoints_and_never_overwrites(tmp_path):
    multirun = tmp_path / "logs" / "2026-12-16_06-00-00"
    for job, seed in (("0", 1), ("1", 2)):
        _job(multirun, job, seed, 50.0 + seed)
    (multirun / "multirun.yaml").write_text("hydra: {}\n")
    dest = tmp_path / "docs" / "results" / "modality"
    written = archive_runs(find_runs([multirun]), dest)
    assert sorted(p.name for p in written) == ["2026-12-16_06-00-00_0", "2026-12-16_06-00-00_1"]
    assert (dest / "multirun.yaml").is_file()
    assert not list(dest.glob("**/*.ckpt"))
    archived = find_runs([dest])
    assert sorted(r.results["cloud"]["ar1"] for r in archived) == [51.0, 52.0]
    assert archived[0].results["cloud"]["pair_top1"] == [[None, "1100"], ["1010", None]]
    before = (dest / "2026-12-16_06-00-00_0" / "results.json").read_text()
    with pytest.raises(FileExistsError, match="already archived"):
        archive_runs(find_runs([multirun]), dest)
    assert (dest / "2026-12-16_06-00-00_0" / "results.json").read_text() == before


def test_report_script_archives_and_regenerates_from_the_archive(tmp_path):
    _job(tmp_path / "runs", "a", 1, 40.0)
    dest = tmp_path / "archive"
    cmd = [
        sys.executable,
        str(REPO / "src" / "report.py"),
        str(tmp_path / "runs"),
        "--baselines",
        "--archive",
        str(dest),
    ]
    first = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    again = subprocess.run(
        [sys.executable, str(REPO / "src" / "report.py"), str(dest), "--baselines"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert again.returncode == 0 and again.stdout == first.stdout
    twice = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert twice.returncode == 2 and "already archived" in twice.stderr

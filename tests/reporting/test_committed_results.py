"""Figures regenerate: docs/results/tables.md and claims.md are what report.py writes from the run summaries
committed under docs/results/ (the folders `make tables` reads, from the Makefile), and every row of the
results page's tables (docs/results.md) is one of theirs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from minklocpp.reporting.claims import claims_report
from minklocpp.reporting.conditions import tables_with_conditions
from minklocpp.reporting.report import report
from minklocpp.reporting.runs import find_runs

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


def _results_folders() -> list[Path]:
    """The RESULTS folders of `make tables` (the Makefile is their one definition)."""
    m = re.search(r"^RESULTS \?= (.+)$", (ROOT / "Makefile").read_text(), re.M)
    assert m, "the Makefile defines RESULTS ?= <folders>"
    return [ROOT / p for p in m.group(1).split()]


@pytest.fixture(scope="module")
def runs():
    folders = _results_folders()
    missing = [str(p) for p in folders if not p.is_dir()]
    assert not missing, f"the Makefile's RESULTS names folders that are not committed: {missing}"
    given = find_runs(folders)
    known = {r.path.resolve() for r in given}
    return list(given) + [
        r for r in find_runs([RESULTS / "baselines"]) if r.path.resolve() not in known and r.results.get("baseline")
    ]


def test_committed_tables_and_claims_are_what_the_committed_runs_give(runs):
    tables = tables_with_conditions(runs, report)  # src/report.py's tables: Tab. VII after the others
    assert (RESULTS / "tables.md").read_text() == tables, "docs/results/tables.md is stale: run `make tables`"
    assert (RESULTS / "claims.md").read_text() == claims_report(runs), (
        "docs/results/claims.md is stale: run `make tables`"
    )


def _tables(text: str) -> list[list[str]]:
    """The Markdown tables of ``text``: runs of consecutive lines that start with '| ', separator rows left out."""
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("| "):
            current.append(line)
        elif line.startswith("|---"):
            continue
        elif current:
            tables.append(current)
            current = []
    return tables


def test_every_results_table_of_the_results_page_is_regenerated():
    page = (ROOT / "docs" / "results.md").read_text()
    section = page.split("## The paper's claims, decided with statistics", 1)[1].split("\n## ", 1)[0]
    generated = (RESULTS / "tables.md").read_text() + (RESULTS / "claims.md").read_text()
    # a table is one of report.py's when its header row is; the section's other tables (which sweep made which
    # folder, in how long) are written by hand
    theirs = [t for t in _tables(section) if t[0] in generated]
    assert len(theirs) >= 5, "docs/results.md's claims section holds the regenerated tables"
    stale = [row for t in theirs for row in t[1:] if row not in generated]
    assert not stale, "docs/results.md rows not in docs/results (copy them from `make tables`):\n" + "\n".join(
        stale[:5]
    )


def test_the_readme_copies_no_results_table():
    """The README is a front door: its claims are a short summary, the tables live in docs/ (one copy each)."""
    readme = (ROOT / "README.md").read_text()
    generated = (RESULTS / "tables.md").read_text() + (RESULTS / "claims.md").read_text()
    copied = [t[0] for t in _tables(readme) if t[0] in generated]
    assert not copied, f"the README copies generated tables (link docs/results.md instead): {copied}"

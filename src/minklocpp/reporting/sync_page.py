"""Keep a hand-written page's copies of generated table rows current (``make tables``).

A table of the page is a copy when a generated table has its header row and at least one identical row; each
of its rows that the generated table (the one with the most rows in common) no longer holds is replaced by
that table's only row with the same first cell (the claim, the row label). Other rows, and everything else on
the page, stay as written.

    python -m minklocpp.reporting.sync_page docs/results.md docs/results/tables.md docs/results/claims.md
"""

from __future__ import annotations

import sys
from pathlib import Path

from minklocpp.io import atomic_write_text


def _tables(text: str) -> list[list[str]]:
    """The Markdown tables of ``text``: each a list of its lines (header, rule, rows)."""
    out: list[list[str]] = []
    current: list[str] = []
    for line in text.splitlines():
        if line.startswith("|"):
            current.append(line)
        elif current:
            out.append(current)
            current = []
    if current:
        out.append(current)
    return [t for t in out if len(t) >= 2]


def _key(row: str) -> str:
    return row.split("|")[1].strip() if row.count("|") >= 2 else row


def sync(page: str, generated: str) -> tuple[str, int]:
    """(the page with its copied rows replaced by the generated ones, how many rows changed).

    Several generated tables can share a header (the 12-epoch and the converged modality tables): a copied
    table is matched to the generated table with its header that has the most rows identical to the copy's,
    and only that table's rows replace its rows."""
    gen = _tables(generated)
    lines, changed = page.splitlines(keepends=True), 0
    starts = [
        i for i, line in enumerate(lines) if line.startswith("|") and (i == 0 or not lines[i - 1].startswith("|"))
    ]
    for start in starts:
        end = start
        while end < len(lines) and lines[end].startswith("|"):
            end += 1
        copy = [line.rstrip("\n") for line in lines[start:end]]
        same_header = [t for t in gen if t[0] == copy[0]]
        if len(copy) < 3 or not same_header:
            continue
        best = max(same_header, key=lambda t: len(set(t[2:]) & set(copy[2:])))
        if not set(best[2:]) & set(copy[2:]):
            continue  # no row in common: not a copy of any generated table
        rows: dict[str, list[str]] = {}
        for r in best[2:]:
            rows.setdefault(_key(r), []).append(r)
        current = set(best[2:])
        for i in range(start + 2, end):
            text = lines[i].rstrip("\n")
            candidates = rows.get(_key(text), [])
            if text not in current and len(candidates) == 1:  # a stale copy with one row to take its place
                new = candidates[0]
                lines[i] = new + ("\n" if lines[i].endswith("\n") else "")
                changed += 1
    return "".join(lines), changed


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2:
        print("usage: python -m minklocpp.reporting.sync_page PAGE GENERATED.md [GENERATED.md ...]", file=sys.stderr)
        return 2
    page = Path(argv[0])
    generated = "\n".join(Path(p).read_text() for p in argv[1:])
    text, changed = sync(page.read_text(), generated)
    if changed:
        atomic_write_text(page, text)
    print(f"sync_page: {page}: {changed} copied rows updated", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

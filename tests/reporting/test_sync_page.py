"""sync_page: a page's copies of generated rows follow the generated tables; tables that share a header are
told apart by the rows they have in common; hand-written rows and rows with an ambiguous key stay."""

from __future__ import annotations

from minklocpp.reporting.sync_page import main, sync

HEADER = "| row | AR@1 |\n|---|---|\n"
GENERATED = (
    "### 12 epochs\n\n" + HEADER + "| RGB | 50.0 |\n| 3D | 40.0 |\n\n"
    "### converged\n\n" + HEADER + "| RGB | 75.8 |\n| 3D | 67.8 |\n| RGB + 3D | pending (3 of 15) |\n\n"
    "### trials\n\n| a | b |\n|---|---|\n| 0.6 | 1 |\n| 0.6 | 2 |\n| 0.1 | 3 |\n"
)


def test_copied_rows_follow_the_table_they_came_from():
    page = (
        "intro\n\n"
        + HEADER
        + "| RGB | 50.0 |\n| 3D | 40.0 |\n\n"  # the 12-epoch copy, current
        + "text\n\n"
        + HEADER
        + "| RGB | 75.8 |\n| RGB + 3D | pending (2 of 15) |\n| by hand | 1 |\n"
    )
    new, changed = sync(page, GENERATED)
    assert changed == 1
    assert "| RGB + 3D | pending (3 of 15) |" in new and "pending (2 of 15)" not in new
    assert new.count("| RGB | 50.0 |") == 1 and "| by hand | 1 |" in new  # the 12-epoch copy kept its rows
    assert new.startswith("intro\n\n") and "\ntext\n" in new


def test_an_ambiguous_or_unknown_row_is_left_as_written():
    page = "| a | b |\n|---|---|\n| 0.1 | 3 |\n| 0.6 | 9 |\n"
    assert sync(page, GENERATED) == (page, 0)  # 0.6 names two generated rows
    other = "| x | y |\n|---|---|\n| 1 | 2 |\n"
    assert sync(other, GENERATED) == (other, 0)  # no generated table has this header


def test_the_command_rewrites_the_page_in_place(tmp_path):
    page, gen = tmp_path / "page.md", tmp_path / "gen.md"
    page.write_text(HEADER + "| RGB | 75.8 |\n| 3D | 60.0 |\n")
    gen.write_text(GENERATED)
    assert main([str(page), str(gen)]) == 0
    assert page.read_text() == HEADER + "| RGB | 75.8 |\n| 3D | 67.8 |\n"
    assert main([str(page)]) == 2

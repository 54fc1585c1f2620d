"""Tables in the paper's shape from run / multirun directories (mean ± std over seeds).

    python src/report.py logs/train/multiruns/<date> [more dirs ...] [--out report.md] [--plots DIR]

Training-free baselines (``src/baseline.py`` runs) appear below every table of their dataset; they are
read from ``--baselines`` (default: ``logs/baseline`` when it exists) and from the given directories.

``--claims`` prints, instead of the tables, the paper's claims (Sec. IV) with a verdict each: holds /
does not hold / not resolved, from paired bootstraps over seeds and queries of the ablation runs.

``--archive DIR`` copies the runs' summaries (results, diagnostics, history, composed config; no
checkpoints) to DIR (e.g. ``docs/results/<table>``), from where the same command regenerates the tables.

``--plots DIR`` also draws, for each loss-weight table, the active triplets of each modality per
epoch (train and validation) as ``DIR/active_triplets_<dataset>.png``.

``--gallery`` draws each given run's retrieval gallery: one PNG per query (``--n``, default 8, chosen by the
element's identity; ``--only-wrong``: among those whose top-1 of the primary descriptor is false) with the
query's camera frame and submap and its top-5 per head framed green (true) or red (false); it reads the
run's dataset for the pictures. ``--map`` draws its failure map: every query on the map, coloured by top-1
success per head, each false top-1 a line to where it was taken. Both come from ``descriptors.npz`` (no
model) into the ``--plots`` folder (default ``report_figures``): ``<run>/gallery/qNN_....png``, ``<run>/map.png``.
"""

import argparse
import sys
from pathlib import Path

from minklocpp.io import OutputFolderError, atomic_write_text, refuse_other_artefact, write_into_shared_folder
from minklocpp.reporting.archive import archive_runs
from minklocpp.reporting.claims import claims_report
from minklocpp.reporting.conditions import tables_with_conditions
from minklocpp.reporting.plots import write_plots
from minklocpp.reporting.report import report
from minklocpp.reporting.run_views import RunDataset, write_run_views
from minklocpp.reporting.runs import Run, find_runs
from minklocpp.reporting.thumbnails import ElementThumbnails
from minklocpp.run_dir import RunDir


# the artefact kind of a --plots folder (figures from different runs accumulate there; its marker lists them)
PLOTS_KIND = "report figures"
# where --gallery / --map write without --plots
VIEWS_DIR = "report_figures"


def main(argv: list[str] | None = None) -> int:
    """The command line (``argv``: the arguments after the script's name; default ``sys.argv[1:]``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", help="run or multirun directories (searched recursively for results.json)")
    ap.add_argument("--out", help="also write the Markdown here")
    ap.add_argument(
        "--baselines",
        nargs="*",
        default=None,
        help="directories of training-free baseline runs (default: logs/baseline if it exists; none: --baselines)",
    )
    ap.add_argument("--claims", action="store_true", help="the claims table instead of the ablation tables")
    ap.add_argument(
        "--archive", help="copy the runs' summaries (no checkpoints) into this folder, e.g. docs/results/<table>"
    )
    ap.add_argument("--plots", help="also write the figures of the loss-weight tables into this folder")
    ap.add_argument(
        "--gallery",
        action="store_true",
        help="retrieval gallery of each run: a PNG per query, its top-5 per head green (true) / red "
        f"(false), into --plots (default {VIEWS_DIR})",
    )
    ap.add_argument(
        "--only-wrong",
        action="store_true",
        help="with --gallery: only queries whose top-1 (primary descriptor) is false",
    )
    ap.add_argument("--n", type=int, default=None, help="with --gallery: queries per run (default 8)")
    ap.add_argument(
        "--map",
        action="store_true",
        help="failure map of each run: every query on the map coloured by top-1 success per head, false "
        f"matches drawn as lines, into --plots (default {VIEWS_DIR})",
    )
    args = ap.parse_args(argv)
    try:  # before anything is read: never into a run directory or another artefact of the suite
        if args.out and Path(args.out).is_dir():
            raise OutputFolderError(f"--out={args.out}: is a folder; give the report a file name, nothing was changed")
        if args.out:
            refuse_other_artefact(Path(args.out).absolute().parent, PLOTS_KIND, "--out")
        if args.plots:
            refuse_other_artefact(args.plots, PLOTS_KIND, "--plots")
        if args.gallery or args.map:
            refuse_other_artefact(args.plots or VIEWS_DIR, PLOTS_KIND, "--plots")
        if (args.only_wrong or args.n is not None) and not args.gallery:
            raise ValueError("--only-wrong and --n go with --gallery")
        if args.n is not None and args.n < 1:
            raise ValueError(f"--n={args.n}: give at least 1 query per gallery")
    except (OutputFolderError, ValueError) as e:
        print(f"report: {e}", file=sys.stderr)
        return 1
    try:
        given = find_runs(args.dirs)
        runs = list(given)
        if runs:
            extra = (
                args.baselines
                if args.baselines is not None
                else (["logs/baseline"] if Path("logs/baseline").is_dir() else [])
            )
            known = {r.path.resolve() for r in runs}
            runs += [r for r in find_runs(extra) if r.path.resolve() not in known and r.results.get("baseline")]
    except FileNotFoundError as e:
        print(f"report: {e}", file=sys.stderr)
        return 2
    if not runs:
        print(f"report: no finished runs (results.json) under {', '.join(args.dirs)}", file=sys.stderr)
        return 1
    if args.archive:
        try:
            for path in archive_runs(given, args.archive):
                print(f"report: archived {path}", file=sys.stderr)
        except (FileExistsError, ValueError) as e:
            print(f"report: {e}", file=sys.stderr)
            return 2
    text = claims_report(runs) if args.claims else tables_with_conditions(runs, report)
    print(text)
    if args.out:
        atomic_write_text(args.out, text)
    if args.plots:
        try:
            written = write_into_shared_folder(args.plots, PLOTS_KIND, 1, lambda d: write_plots(runs, d), "--plots")
        except OutputFolderError as e:
            print(f"report: {e}", file=sys.stderr)
            return 1
        for path in written:
            print(f"report: wrote {path}", file=sys.stderr)
    if args.gallery or args.map:
        return write_views(given, args)
    return 0


def write_views(runs: list[Run], args: argparse.Namespace) -> int:
    """``--gallery`` / ``--map`` of every given run with descriptors.npz (a run without one is named and skipped)."""
    todo, datasets = [], {}
    for run in runs:
        if not (run.path / RunDir.DESCRIPTORS).is_file():
            print(f"report: {run.path}: no descriptors.npz (never tested), no gallery or map", file=sys.stderr)
            continue
        todo.append(run)
        if args.gallery:
            try:
                datasets[run.path] = run_dataset(run)
            except (OSError, ValueError) as e:
                print(
                    f"report: --gallery of {run.path}: its dataset cannot be read, so nothing was drawn: {e}",
                    file=sys.stderr,
                )
                return 1
    if not todo:
        return 1

    def fill(folder: Path) -> None:
        for run in todo:
            write_run_views(
                run,
                folder,
                gallery=args.gallery,
                failure_map=args.map,
                n=args.n or 8,
                only_wrong=args.only_wrong,
                dataset=datasets.get(run.path),
            )

    try:
        written = write_into_shared_folder(args.plots or VIEWS_DIR, PLOTS_KIND, 1, fill, "--plots")
    except (OutputFolderError, ValueError) as e:
        print(f"report: {e}", file=sys.stderr)
        return 1
    for path in written:
        print(f"report: wrote {path}", file=sys.stderr)
    return 0


def run_dataset(run: Run) -> RunDataset:
    """The element pictures and evaluation sets of a run's dataset (its data module, as the run configured it)."""
    from minklocpp.tasks.common import run_datamodule

    dm = run_datamodule(run)
    return RunDataset(ElementThumbnails.from_files(dm.files, dm.num_points), dm.layouts)


if __name__ == "__main__":
    sys.exit(main())

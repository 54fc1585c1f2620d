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
"""

import argparse
import sys
from pathlib import Path

from minklocpp.io import OutputFolderError, atomic_write_text, refuse_other_artefact, write_into_shared_folder
from minklocpp.reporting.archive import archive_runs
from minklocpp.reporting.claims import claims_report
from minklocpp.reporting.plots import write_plots
from minklocpp.reporting.report import report
from minklocpp.reporting.runs import find_runs


# the artefact kind of a --plots folder (figures from different runs accumulate there; its marker lists them)
PLOTS_KIND = "report figures"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", help="run or multirun directories (searched recursively for results.json)")
    ap.add_argument("--out", help="also write the Markdown here")
    ap.add_argument("--baselines", nargs="*", default=None,
                    help="directories of training-free baseline runs (default: logs/baseline if it exists; none: --baselines)")
    ap.add_argument("--claims", action="store_true", help="the claims table instead of the ablation tables")
    ap.add_argument("--archive", help="copy the runs' summaries (no checkpoints) into this folder, e.g. docs/results/<table>")
    ap.add_argument("--plots", help="also write the figures of the loss-weight tables into this folder")
    args = ap.parse_args()
    try:  # before anything is read: never into a run directory or another artefact of the suite
        if args.out and Path(args.out).is_dir():
            raise OutputFolderError(f"--out={args.out}: is a folder; give the report a file name, nothing was changed")
        if args.out:
            refuse_other_artefact(Path(args.out).absolute().parent, PLOTS_KIND, "--out")
        if args.plots:
            refuse_other_artefact(args.plots, PLOTS_KIND, "--plots")
    except OutputFolderError as e:
        print(f"report: {e}", file=sys.stderr)
        return 1
    try:
        given = find_runs(args.dirs)
        runs = list(given)
        if runs:
            extra = args.baselines if args.baselines is not None else (["logs/baseline"] if Path("logs/baseline").is_dir() else [])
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
    text = claims_report(runs) if args.claims else report(runs)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())

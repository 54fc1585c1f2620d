"""Scan a benchmark and report every problem found (``src/validate.py``), without stopping at the first.

Checks: raw submaps (file size, NaN/inf, range, empty or degenerate clouds), location CSVs,
images (missing, unreadable, not RGB, inconsistent size), the lidar->image index, and the
tuples / evaluation sets training reads (missing keys, keys out of order, neighbour indices out of
range, references to missing files, elements without positives). When the prepared files are not
there or out of date, what ``prepare.py`` would build is computed in memory and checked instead:
the files it would write are ``info`` lines, not errors. Each problem is reported once.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from minklocpp.data.benchmark import PNVBenchmark, PreparedFiles
from minklocpp.data.benchmark.pnv import list_runs
from minklocpp.data.formats import DataFormatError, read_lidar2image_index, read_locations_csv
from minklocpp.data.tuples import (
    TrainingTuple,
    check_evaluation_sets,
    check_training_tuples,
    load_evaluation_sets,
    load_training_tuples,
)
from minklocpp.data.layout import EvalLayout


@dataclass(frozen=True)
class Problem:
    severity: str  # "error" | "warning" | "info"
    where: str  # a file, or a file and a key
    message: str

    def __str__(self) -> str:
        return f"{self.severity.upper():7s} {self.where}: {self.message}"


@dataclass
class Report:
    """Problems found, each reported once, and counts of what was checked. Only errors fail
    ``validate.py``; ``info`` lines say what was not checked and what ``prepare.py`` will build."""

    problems: list[Problem] = field(default_factory=list)
    checked: Counter = field(default_factory=Counter)
    seen: set = field(default_factory=set, repr=False)
    missing_clouds: set = field(default_factory=set, repr=False)

    def _add(self, severity: str, where: object, message: str) -> None:
        p = Problem(severity, str(where), message)
        if p not in self.seen:
            self.seen.add(p)
            self.problems.append(p)

    def error(self, where: object, message: str) -> None:
        self._add("error", where, message)

    def warning(self, where: object, message: str) -> None:
        self._add("warning", where, message)

    def info(self, where: object, message: str) -> None:
        self._add("info", where, message)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    def summary(self) -> str:
        counts = ", ".join(f"{v} {k}" for k, v in sorted(self.checked.items()))
        n_err = len(self.errors)
        n_warn = sum(p.severity == "warning" for p in self.problems)
        n_info = sum(p.severity == "info" for p in self.problems)
        return f"checked {counts}: {n_err} errors, {n_warn} warnings, {n_info} notes"


def check_cloud(path: Path, num_points: int | None, report: Report) -> None:
    """A PointNetVLAD .bin: size, finiteness, range [-1, 1], not empty or degenerate (each file once)."""
    key = ("cloud", str(path))
    if key in report.seen:
        return
    report.seen.add(key)
    report.checked["clouds"] += 1
    if not path.is_file():
        report.error(path, "cloud file missing (listed in its location CSV)")
        return
    size = path.stat().st_size
    if size == 0:
        report.error(path, "empty file (0 points)")
        return
    expected = num_points * 3 * 8 if num_points else None
    if expected is not None and size != expected:
        report.error(path, f"{size} bytes, expected {expected} ({num_points} x 3 float64)")
        return
    if size % 24:
        report.error(path, f"{size} bytes is not a whole number of float64 xyz points")
        return
    pts = np.fromfile(path, dtype="<f8").reshape(-1, 3)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        report.error(path, f"{int(bad.sum())} points with NaN or inf coordinates")
        pts = pts[~bad]
    if pts.size and np.abs(pts).max() > 1.0 + 1e-6:
        report.error(
            path,
            f"{int((np.abs(pts) > 1.0 + 1e-6).any(axis=1).sum())} points outside [-1, 1] (max |x| = "
            f"{np.abs(pts).max():.3g})",
        )
    if pts.shape[0] and np.ptp(pts, axis=0).max() == 0:
        report.error(path, "all points coincide (an empty cloud)")


def check_image(path: Path, report: Report, sizes: Counter) -> None:
    """Readable, 3-channel RGB; its size is counted in ``sizes`` (each file once)."""
    key = ("image", str(path))
    if key in report.seen:
        return
    report.seen.add(key)
    report.checked["images"] += 1
    if not path.is_file():
        report.error(path, "image file missing")
        return
    try:
        with Image.open(path) as im:
            im.load()
            mode, size = im.mode, im.size
    except (OSError, SyntaxError, ValueError) as e:
        report.error(path, f"unreadable image ({e})")
        return
    if mode != "RGB":
        kind = {
            "L": "grayscale",
            "LA": "grayscale with alpha",
            "RGBA": "RGBA",
            "P": "palette",
            "I;16": "16-bit grayscale",
        }.get(mode, mode)
        report.error(path, f"image is {kind} (mode {mode}), expected 3-channel RGB")
    sizes[(path, size)] += 1


def check_pnv_raw(bench: PNVBenchmark, report: Report, progress: bool, num_points: int | None = 4096) -> None:
    """Every run's location CSVs and the .bin files they list."""
    loc_dir = Path(bench.root) / bench.location
    try:
        runs = list_runs(loc_dir)
    except DataFormatError as e:
        report.error(loc_dir, str(e))
        return
    if not runs:
        report.error(loc_dir, "no run folders")
    todo = []
    for run in runs:
        for folder, csv in ((bench.train_folder, bench.train_csv), (bench.eval_folder, bench.eval_csv)):
            csv_path = loc_dir / run / csv
            if not csv_path.is_file():
                report.error(csv_path, "location CSV missing")
                continue
            try:
                loc = read_locations_csv(csv_path)
            except DataFormatError as e:
                report.error(csv_path, str(e).split(": ", 1)[-1])
                continue
            report.checked["csv files"] += 1
            if not (np.isfinite(loc.northing).all() and np.isfinite(loc.easting).all()):
                report.error(csv_path, "non-finite northing/easting values")
            todo += [loc_dir / run / folder / f"{int(t)}.bin" for t in loc.timestamps]
            listed = {f"{int(t)}.bin" for t in loc.timestamps}
            folder_path = loc_dir / run / folder
            if folder_path.is_dir():
                extra = [p.name for p in folder_path.glob("*.bin") if p.name not in listed]
                if extra:
                    report.warning(folder_path, f"{len(extra)} .bin files not listed in {csv} (e.g. {extra[0]})")
    for path in tqdm(todo, desc="clouds", disable=not progress, leave=False):
        check_cloud(path, num_points, report)
    report.missing_clouds = {str(p) for p in todo if not p.is_file()}


@dataclass
class Contents:
    """The prepared sets to check, from disk or computed by ``prepare`` in memory. Each ``where`` is
    the file (or the file prepare will write) that problems are reported against."""

    tuples: list[tuple[str, str, dict[int, TrainingTuple]]] = field(default_factory=list)  # (name, where, tuples)
    eval_sets: list[tuple[str, str, list[dict], list[dict]]] = field(default_factory=list)  # (where db, where q, db, q)
    index_where: str | None = None
    index: dict[int, list[int]] | None = None


def load_contents(files: PreparedFiles, report: Report) -> Contents:
    """Read the prepared files, reporting each unreadable or malformed one (naming it)."""
    out = Contents()
    for name, path in (("training tuples", files.train_tuples), ("validation tuples", files.val_tuples)):
        if path is None:
            continue
        try:
            out.tuples.append((name, path, load_training_tuples(path, files.cloud_root)))
        except DataFormatError as e:
            report.error(path, str(e).split(": ", 1)[-1])
    for ev in files.eval_sets.values():
        try:
            db, q = load_evaluation_sets(ev.database, ev.query)
        except DataFormatError as e:
            where, _, msg = str(e).partition(": ")
            report.error(where, msg)
            continue
        out.eval_sets.append((ev.database, ev.query, db, q))
    if files.image_root is not None and files.lidar2image is not None:
        out.index_where = files.lidar2image
        if not Path(files.lidar2image).is_file():
            report.error(files.lidar2image, "lidar->image index missing")
        else:
            try:
                out.index = read_lidar2image_index(files.lidar2image)
            except DataFormatError as e:
                report.error(files.lidar2image, str(e).split(": ", 1)[-1])
    return out


def check_contents(
    contents: Contents, files: PreparedFiles, report: Report, num_points: int | None, progress: bool
) -> None:
    """Tuples, evaluation sets (as the protocol reads them), the clouds they reference and the images
    the lidar->image index gives for them."""
    root = Path(files.cloud_root)
    referenced: dict[str, int] = {}
    for name, where, tuples in contents.tuples:
        report.checked["tuple files"] += 1
        try:
            check_training_tuples(tuples, where)
        except DataFormatError as e:
            report.error(where, str(e).split(": ", 1)[-1])
        no_pos = [k for k, t in tuples.items() if t.positives.size == 0]
        if no_pos:
            report.warning(
                where, f"{len(no_pos)} of {len(tuples)} {name} have no positives (never sampled), e.g. id {no_pos[0]}"
            )
        for t in tuples.values():
            referenced[t.rel_scan_filepath] = t.timestamp
    for db_where, q_where, db, q in contents.eval_sets:
        try:
            check_evaluation_sets(db, q, db_where, q_where)
            EvalLayout.from_pnv(db, q)
        except DataFormatError as e:
            where, _, msg = str(e).partition(": ")
            report.error(where, msg)
            continue
        except ValueError as e:
            report.error(q_where, f"the evaluation protocol rejects this set ({e})")
            continue
        report.checked["evaluation sets"] += 1
        for n, qs in enumerate(q):
            for k, e in qs.items():
                if not any(e.get(m) for m in range(len(q)) if m != n):
                    report.error(
                        f"{q_where} [run {n}, query {k}]", f"query {e['query']} has no true neighbour in any other run"
                    )
        for sets in (db, q):
            for s in sets:
                for e in s.values():
                    referenced[e["query"]] = int(Path(e["query"]).stem)
    missing_clouds = {rel for rel in referenced if not (root / rel).is_file()}
    for rel in sorted(missing_clouds):
        if str(root / rel) not in report.missing_clouds:  # else already reported by the raw scan
            report.error(root / rel, "referenced by the tuples / evaluation sets but missing")
    for rel in tqdm(
        [r for r in referenced if r not in missing_clouds], desc="clouds", disable=not progress, leave=False
    ):
        check_cloud(root / rel, num_points, report)

    if files.image_root is None:
        report.info("data.image_root", "not set: images and the lidar->image index are not checked (LiDAR only)")
        return
    index = contents.index
    if index is None:
        return
    sizes: Counter = Counter()
    images = []
    no_images = [(rel, ts) for rel, ts in referenced.items() if not index.get(ts)]
    for rel, ts in no_images[:20]:
        report.error(contents.index_where, f"no images for lidar timestamp {ts} ({rel})")
    if len(no_images) > 20:
        report.error(contents.index_where, f"... and {len(no_images) - 20} more lidar timestamps without images")
    for rel, ts in referenced.items():
        if index.get(ts):
            run = Path(rel).parent.parent.name
            images += [Path(files.image_root) / files.image_pattern.format(run=run, timestamp=t) for t in index[ts]]
    for path in tqdm(sorted(set(images)), desc="images", disable=not progress, leave=False):
        check_image(path, report, sizes)
    by_size = Counter(size for (_, size) in sizes)
    if len(by_size) > 1:
        common = by_size.most_common(1)[0][0]
        for (path, size), _ in sizes.items():
            if size != common:
                report.error(path, f"image is {size[1]}x{size[0]} (HxW), the others are {common[1]}x{common[0]}")


def check_prepared(files: PreparedFiles, report: Report, num_points: int | None, progress: bool) -> None:
    """Tuples, evaluation sets, the lidar->image index and the images they need, as on disk."""
    check_contents(load_contents(files, report), files, report, num_points, progress)


def _check_unprepared(bench: PNVBenchmark, report: Report, num_points: int | None, progress: bool) -> None:
    """What ``prepare.py`` would build, computed in memory and checked as if it were on disk; each
    file it would write is an ``info`` line, not an error."""
    files = bench.files()
    try:
        build = bench.build()
    except (DataFormatError, ValueError, OSError) as e:
        where, sep, msg = str(e).partition(": ")
        report.error(where if sep else "data.benchmark", msg if sep else str(e))
        return
    for path in build.outputs:
        report.info(path, "will be built by prepare.py")
    contents = Contents(
        tuples=[
            (label, str(p), build.tuples[key])
            for key, label, p in (
                ("train", "training tuples", files.train_tuples),
                ("val", "validation tuples", files.val_tuples),
            )
            if key in build.tuples
        ],
        eval_sets=[
            (files.eval_sets[n].database, files.eval_sets[n].query, *build.eval_sets[n]) for n in build.eval_sets
        ],
        index_where=files.lidar2image,
        index=build.lidar2image,
    )
    check_contents(contents, files, report, num_points, progress)


def validate_benchmark(benchmark: object, num_points: int | None = 4096, progress: bool = True) -> Report:
    """Run every check that applies to ``benchmark``: the raw files, then what training reads (the
    prepared files if they are up to date, else what ``prepare.py`` would build, computed in memory)."""
    from minklocpp.data.benchmark import ExistingPickles, SyntheticBenchmark

    report = Report()
    raw = getattr(benchmark, "benchmark", benchmark)  # SyntheticBenchmark wraps a PNVBenchmark
    if isinstance(benchmark, SyntheticBenchmark) and not benchmark._generated():
        report.info(
            raw.root,
            "the synthetic benchmark is not generated yet: prepare.py (or the first training run) generates it",
        )
        return report
    if isinstance(raw, PNVBenchmark):
        check_pnv_raw(raw, report, progress, num_points)
    check_raw = getattr(raw, "validate_raw", None)
    if callable(check_raw):
        check_raw(report)
    files = benchmark.files()
    if isinstance(raw, PNVBenchmark) and not raw.is_prepared():
        _check_unprepared(raw, report, num_points, progress)
        return report
    prepared = [files.train_tuples, files.val_tuples] + [
        p for ev in files.eval_sets.values() for p in (ev.database, ev.query)
    ]
    missing = [p for p in prepared if p and not Path(p).is_file()]
    if missing and not isinstance(benchmark, ExistingPickles):  # existing pickles: each missing one is an error below
        for p in missing:
            report.info(p, "will be built by prepare.py")
        return report
    check_prepared(files, report, num_points, progress)
    return report

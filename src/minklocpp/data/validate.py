"""Scan a benchmark and report every problem found (``src/validate.py``), without stopping at the first.

Checks: raw submaps (file size, NaN/inf, range, empty or degenerate clouds), location CSVs,
images (missing, unreadable, not RGB, inconsistent size), the lidar->image index, and the
prepared tuples / evaluation sets (missing keys, references to missing files, elements without
positives).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from minklocpp.data.benchmark import PNVBenchmark, PreparedFiles, list_runs
from minklocpp.data.formats import DataFormatError, read_lidar2image_index, read_locations_csv
from minklocpp.data.tuples import load_evaluation_sets, load_training_tuples


@dataclass
class Problem:
    severity: str  # "error" | "warning"
    where: str  # a file, or a file and a key
    message: str

    def __str__(self) -> str:
        return f"{self.severity.upper():7s} {self.where}: {self.message}"


@dataclass
class Report:
    problems: list[Problem] = field(default_factory=list)
    checked: Counter = field(default_factory=Counter)

    def error(self, where: object, message: str) -> None:
        self.problems.append(Problem("error", str(where), message))

    def warning(self, where: object, message: str) -> None:
        self.problems.append(Problem("warning", str(where), message))

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    def summary(self) -> str:
        counts = ", ".join(f"{v} {k}" for k, v in sorted(self.checked.items()))
        n_err, n_warn = len(self.errors), len(self.problems) - len(self.errors)
        return f"checked {counts}: {n_err} errors, {n_warn} warnings"


def check_cloud(path: Path, num_points: int | None, report: Report) -> None:
    """A PointNetVLAD .bin: size, finiteness, range [-1, 1], not empty or degenerate."""
    report.checked["clouds"] += 1
    if not path.is_file():
        report.error(path, "cloud file missing")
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
        report.error(path, f"{int((np.abs(pts) > 1.0 + 1e-6).any(axis=1).sum())} points outside [-1, 1] (max |x| = {np.abs(pts).max():.3g})")
    if pts.shape[0] and np.ptp(pts, axis=0).max() == 0:
        report.error(path, "all points coincide (an empty cloud)")


def check_image(path: Path, report: Report, sizes: Counter) -> None:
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
        kind = {"L": "grayscale", "LA": "grayscale with alpha", "RGBA": "RGBA", "P": "palette", "I;16": "16-bit grayscale"}.get(mode, mode)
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


def check_prepared(files: PreparedFiles, report: Report, num_points: int | None, progress: bool) -> None:
    """Tuples, evaluation sets, the lidar->image index and the images they need."""
    root = Path(files.cloud_root)
    referenced: dict[str, int] = {}
    for name, path in (("training tuples", files.train_tuples), ("validation tuples", files.val_tuples)):
        if path is None:
            continue
        try:
            tuples = load_training_tuples(path, root)
        except DataFormatError as e:
            report.error(path, str(e).split(": ", 1)[-1])
            continue
        report.checked["tuple files"] += 1
        no_pos = [k for k, t in tuples.items() if t.positives.size == 0]
        if no_pos:
            report.warning(path, f"{len(no_pos)} of {len(tuples)} {name} have no positives (never sampled), e.g. id {no_pos[0]}")
        for t in tuples.values():
            referenced[t.rel_scan_filepath] = t.timestamp
    for name, ev in files.eval_sets.items():
        try:
            db, q = load_evaluation_sets(ev.database, ev.query)
        except DataFormatError as e:
            where, _, msg = str(e).partition(": ")
            report.error(where, msg)
            continue
        report.checked["evaluation sets"] += 1
        for n, qs in enumerate(q):
            for k, e in qs.items():
                if not any(e.get(m) for m in range(len(q)) if m != n):
                    report.error(f"{ev.query} [run {n}, query {k}]", f"query {e['query']} has no true neighbour in any other run")
        for sets in (db, q):
            for s in sets:
                for e in s.values():
                    referenced[e["query"]] = int(Path(e["query"]).stem)
    missing_clouds = [rel for rel in referenced if not (root / rel).is_file()]
    for rel in missing_clouds:
        report.error(root / rel, "referenced by the tuples / evaluation sets but missing")
    for rel in tqdm([r for r in referenced if r not in set(missing_clouds)], desc="clouds", disable=not progress, leave=False):
        check_cloud(root / rel, num_points, report)

    if files.image_root is None:
        return
    if files.lidar2image is None or not Path(files.lidar2image).is_file():
        report.error(files.lidar2image or files.image_root, "lidar->image index missing")
        return
    try:
        index = read_lidar2image_index(files.lidar2image)
    except DataFormatError as e:
        report.error(files.lidar2image, str(e).split(": ", 1)[-1])
        return
    sizes: Counter = Counter()
    images = []
    for rel, ts in referenced.items():
        if ts not in index or not index[ts]:
            report.error(files.lidar2image, f"no images for lidar timestamp {ts} ({rel})")
            continue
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


def validate_benchmark(benchmark: object, num_points: int | None = 4096, progress: bool = True) -> Report:
    """Run every check that applies to ``benchmark``."""
    report = Report()
    raw = getattr(benchmark, "benchmark", benchmark)  # SyntheticBenchmark wraps a PNVBenchmark
    if isinstance(raw, PNVBenchmark):
        check_pnv_raw(raw, report, progress, num_points)
    check_raw = getattr(raw, "validate_raw", None)
    if callable(check_raw):
        check_raw(report)
    files = benchmark.files()
    prepared = [files.train_tuples, files.val_tuples] + [p for ev in files.eval_sets.values() for p in (ev.database, ev.query)]
    if any(p and Path(p).is_file() for p in prepared):
        check_prepared(files, report, num_points, progress)
    else:
        report.warning(getattr(raw, "root", "benchmark"), "not prepared yet (run src/prepare.py); tuples and evaluation sets not checked")
    return report

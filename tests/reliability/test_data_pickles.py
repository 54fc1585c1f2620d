"""No code from data: every pickle the suite reads goes through one restricted unpickler; tuple
pickles stored out of key order are read in id order."""

from __future__ import annotations

import os
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

from data_layout import oxford_pickles_overrides, plant_authors_layout
from minklocpp.data.datasets import Collate
from minklocpp.data.formats import UnsafePickleError, read_lidar2image_index
from minklocpp.data.tuples import TrainingTuple, load_evaluation_sets, load_training_tuples
from minklocpp.io import ForbiddenPickleError, load_restricted_pickle
from tinyrun import run_hydra_main


class _CreateFile:
    """A payload: unpickling it with plain pickle.load creates ``path``."""

    def __init__(self, path: Path, via: str) -> None:
        self.path, self.via = str(path), via

    def __reduce__(self):  # noqa: ANN204
        if self.via == "os.system":
            return os.system, (f"touch {self.path}",)
        return exec, (f"open({self.path!r}, 'w').write('ran')",)


def _plant(path: Path, sentinel: Path, via: str, wrap) -> Path:  # noqa: ANN001
    path.write_bytes(pickle.dumps(wrap(_CreateFile(sentinel, via))))
    return path


READERS = {
    "lidar2image": (read_lidar2image_index, lambda p: {1: p}),
    "tuples": (load_training_tuples, lambda p: {0: p}),
    "evaluation database": (lambda path: load_evaluation_sets(path, path), lambda p: [{0: p}]),
}


def test_the_payload_really_runs_with_plain_pickle(tmp_path):
    """The crafted file is live: the standard unpickler creates the sentinel (so the refusals below mean something)."""
    sentinel = tmp_path / "ran"
    path = _plant(tmp_path / "x.pickle", sentinel, "os.system", lambda p: {1: p})
    pickle.loads(path.read_bytes())
    assert sentinel.exists()


@pytest.mark.parametrize("via", ["os.system", "builtins.exec"])
@pytest.mark.parametrize("kind", sorted(READERS))
def test_a_pickle_that_would_run_code_is_refused_naming_the_file(tmp_path, kind, via):
    """Before: lidar2image_ndx.pickle was read with plain pickle.load and the payload ran.
    After: UnsafePickleError naming the file and the refused global; the sentinel is never created."""
    reader, wrap = READERS[kind]
    sentinel = tmp_path / "ran"
    path = _plant(tmp_path / "lidar2image_ndx.pickle", sentinel, via, wrap)
    with pytest.raises(UnsafePickleError, match=rf"{path}: refusing to load (posix\.system|builtins\.exec)"):
        reader(path)
    assert not sentinel.exists()


def test_the_data_module_and_validate_refuse_a_crafted_index(tmp_path):
    """Through the scripts: validate.py on the authors' layout with a crafted lidar2image_ndx.pickle
    exits 1 naming it, and the payload does not run."""
    info = plant_authors_layout(tmp_path)
    sentinel = tmp_path / "ran"
    index = info["image_root"] / "lidar2image_ndx.pickle"
    _plant(index, sentinel, "os.system", lambda p: {1: p})
    proc = run_hydra_main("validate.py", oxford_pickles_overrides(info, tmp_path))
    assert proc.returncode == 1
    assert f"ERROR   {index}: refusing to load posix.system" in proc.stdout
    assert not sentinel.exists()


def test_plain_data_of_every_protocol_and_the_authors_classes_still_load(tmp_path):
    data = {
        0: TrainingTuple(
            0, 5, "oxford/r/pointcloud_20m_10overlap/5.bin", np.array([], np.int64), np.array([0]), np.array([1.0, 2.0])
        ),
        "extra": [np.float64(1.5), np.int64(3), {1, 2}, frozenset([3]), (1, "a"), b"raw", np.zeros((2, 2), np.float32)],
    }
    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        path = tmp_path / f"p{protocol}.pickle"
        path.write_bytes(pickle.dumps(data, protocol=protocol))
        back = load_restricted_pickle(path, {("minklocpp.data.tuples", "TrainingTuple"): TrainingTuple})
        assert back[0].rel_scan_filepath == data[0].rel_scan_filepath and back["extra"][6].dtype == np.float32
    with pytest.raises(ForbiddenPickleError, match="minklocpp.data.tuples.TrainingTuple"):
        load_restricted_pickle(tmp_path / "p4.pickle")


def test_tuple_pickle_out_of_key_order_is_read_in_id_order(tmp_path):
    """Before: a dict stored in order 2, 0, 1 loaded, and element i's file and its masks belonged to
    different tuples. After: the tuples come back in id order, so element i is tuple i."""

    def t(i: int, positives: list[int]) -> TrainingTuple:
        return TrainingTuple(
            i,
            100 + i,
            f"oxford/r/pointcloud_20m_10overlap/{100 + i}.bin",
            np.array(positives, np.int64),
            np.array(sorted({i, *positives}), np.int64),
            np.array([float(i), 0.0]),
        )

    stored = {2: t(2, [1]), 0: t(0, []), 1: t(1, [2])}
    path = tmp_path / "training_queries_baseline.pickle"
    path.write_bytes(pickle.dumps(stored))
    tuples = load_training_tuples(path)
    assert list(tuples) == [0, 1, 2]
    assert [v.rel_scan_filepath for v in tuples.values()] == [
        f"oxford/r/pointcloud_20m_10overlap/{100 + i}.bin" for i in range(3)
    ]
    # element i of the data module is values()[i]; its mask row must be tuple i's positives
    elements = [v.rel_scan_filepath for v in tuples.values()]
    pos, _ = Collate(0.1, tuples).masks(np.arange(3))
    assert pos.tolist() == [[False, False, False], [False, False, True], [False, True, False]]
    assert elements[1].endswith("101.bin") and elements[2].endswith("102.bin")


def test_tuple_pickle_with_a_key_that_is_not_an_id_names_the_file(tmp_path):
    path = tmp_path / "bad_keys.pickle"
    path.write_bytes(pickle.dumps({0: {"query": "a/b/c/1.bin", "positives": [], "negatives": []}, "x": {}}))
    from minklocpp.data.formats import DataFormatError

    with pytest.raises(DataFormatError, match=rf"{path}: tuple keys must be integer ids.*'x'"):
        load_training_tuples(path, tmp_path)


if sys.platform == "win32":  # os.system pickles as nt.system there
    pytestmark = pytest.mark.skip("payload paths assume POSIX")

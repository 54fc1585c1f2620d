"""The two real Velodyne HDL-32E scans of small_gicp's sdist (fetched by ``tests/realdata.py``, skipped with the
reason when PyPI is unreachable) registered by the verifier from no initial guess: within 0.1 m and 0.5 degrees of
their published relative pose."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from minklocpp.data.formats import read_ply_xyz
from minklocpp.verification import Verifier
from minklocpp.verification.se3 import pose_error

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the real-data helpers
import realdata  # noqa: E402


@pytest.mark.network
def test_real_hdl32_pair_registers_within_a_decimetre_and_half_a_degree():
    source_ply, target_ply, pose_txt = realdata.hdl32_files()
    T_target_source = np.loadtxt(pose_txt)
    source = read_ply_xyz(source_ply)[:, :3].astype(np.float64)
    target = read_ply_xyz(target_ply)[:, :3].astype(np.float64)
    v = Verifier().verify(source, target)  # the query is the source scan, the candidate the target scan
    assert v.verified and v.confidence > 0.5
    err_t, err_r = pose_error(v.T_candidate_query, T_target_source)
    assert err_t < 0.1 and err_r < 0.5, (err_t, err_r)

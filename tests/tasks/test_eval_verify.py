"""eval.py with ``eval/verify=default`` on the trained tiny run: results.json gets ``verify`` and the table is
printed (nominal scale: the hand-written tiny dataset has no metric frame); without the option nothing changes."""

from __future__ import annotations

import json

from tinyrun import run_script, tiny_overrides


def test_eval_verify_writes_its_key_and_table(trained_run, tiny_pnv):
    tmp, run, _ = trained_run
    res = json.loads((run / "results.json").read_text())
    assert "verify" not in res  # training's evaluation: verification is off by default
    out = tmp / "verify_eval"
    verify = ["eval/verify=default", "eval/verify/metric=nominal", "eval.verify.ks=[1,2]", "eval.verify.max_pairs=4"]
    proc = run_script("eval.py", tiny_overrides(tiny_pnv, tmp, out) + [f"ckpt_path={run / res['checkpoint']}", *verify])
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads((out / "results.json").read_text())["verify"]
    assert doc["pairs"] == 4 and doc["ks"] == [1, 2] and doc["nominal_scale"] is True
    for head, per in doc["heads"].items():
        assert set(per) == {"1", "2"} and per["2"]["queries"] == 4
        assert per["1"]["recall_at_1_before"] == per["2"]["recall_at_1_before"]
    assert "R@1 before" in proc.stdout and "NOMINAL scale" in proc.stdout

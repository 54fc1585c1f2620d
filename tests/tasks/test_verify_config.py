"""``eval/verify``: off by default (the committed results keep their keys), and each metric source composes into a
working protocol; a bad setting stops eval.py naming the key."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

from minklocpp.data.metric import MetricFiles, NominalMetric
from minklocpp.data.synthetic.metric import GeneratedMetric
from minklocpp.evaluation.verification import VerificationProtocol
from minklocpp.tasks.verify import build_verification
from minklocpp.verification import SmallGicp
from tinydata import CONF


def eval_cfg(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="eval", overrides=["ckpt_path=x", *overrides])


def test_off_by_default():
    cfg = eval_cfg()
    assert cfg.eval.get("verify") is None and build_verification(cfg) is None


SOURCES = [("generated", GeneratedMetric), ("files", MetricFiles), ("nominal", NominalMetric)]


@pytest.mark.parametrize("metric,cls", SOURCES)
def test_each_metric_source_composes(metric, cls):
    proto = build_verification(eval_cfg("eval/verify=default", f"eval/verify/metric={metric}"))
    assert isinstance(proto, VerificationProtocol) and isinstance(proto.metric, cls)
    assert proto.ks == [1, 5, 25] and isinstance(proto.verifier.fine, SmallGicp)
    stages = proto.verifier.fine.stages  # wide, a 2-iteration probe, tight (conf/eval/verify/default.yaml)
    assert [s.max_iterations for s in stages] == [8, 2, 15] and stages[1].min_inlier_share == 0.6
    assert proto.verifier.min_inlier_ratio == 0.6
    assert proto.max_distance_ratio == 1.3 and proto.verifier.max_rival == 0.95


def test_bad_settings_name_the_key():
    with pytest.raises(ValueError, match="eval.verify"):
        build_verification(eval_cfg("eval/verify=default", "eval.verify.ks=[0]"))
    with pytest.raises(ValueError, match="verify.fine.registration_type"):
        build_verification(eval_cfg("eval/verify=default", "eval.verify.verifier.fine.registration_type=NDT"))

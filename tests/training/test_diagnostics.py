"""The dominating-modality verdict against hand-made statistics (incl. the paper's Table III)."""

from __future__ import annotations

import pytest

from minklocpp.training.callbacks import next_batch_size
from minklocpp.training.diagnostics import diagnose


def test_paper_table_iii_first_row_names_rgb():
    # alpha = beta = 0: active triplets train PC 87 / RGB 35, val PC 95 / RGB 119 (of ~160 per batch)
    v = diagnose(
        {"fused": 0.3, "cloud": 87 / 160, "image": 35 / 160}, {"fused": 0.6, "cloud": 95 / 160, "image": 119 / 160}
    )
    assert v.dominating == "image" and v.raise_weight == "loss.alpha"
    assert v.gap["image"] == pytest.approx((119 - 35) / 160) and v.gap["cloud"] == pytest.approx((95 - 87) / 160)
    assert "image dominates" in v.message and "loss.alpha" in v.message


def test_the_rule_is_symmetric_in_the_modalities():
    v = diagnose({"cloud": 0.1, "image": 0.5}, {"cloud": 0.7, "image": 0.55})
    assert v.dominating == "cloud" and v.raise_weight == "loss.beta"


def test_balanced_gaps_give_no_verdict():
    v = diagnose({"cloud": 0.2, "image": 0.4}, {"cloud": 0.5, "image": 0.72}, tolerance=0.05)
    assert v.dominating is None and v.raise_weight is None and "no dominating" in v.message


def test_single_modality_has_no_diagnosis():
    v = diagnose({"cloud": 0.3}, {"cloud": 0.6})
    assert v.dominating is None and v.gap == {"cloud": pytest.approx(0.3)}


@pytest.mark.parametrize(
    "bs,frac,expect", [(8, 0.5, 11), (8, 0.7, 8), (152, 0.1, 160), (160, 0.1, 160), (11, 0.69, 15)]
)
def test_dynamic_batch_size_rule(bs, frac, expect):
    assert next_batch_size(bs, frac, 0.7, 1.4, 160) == expect


def test_batch_size_sequence_of_the_authors():
    seq, bs = [8], 8
    while bs < 160:
        bs = next_batch_size(bs, 0.0, 0.7, 1.4, 160)
        seq.append(bs)
    assert seq == [8, 11, 15, 21, 29, 40, 56, 78, 109, 152, 160]

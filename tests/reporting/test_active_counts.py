"""Tab. III's active triplets as the paper counts them (active triplets per batch, the last epoch's mean, of the mined
ones) beside the fractions, for every head, train and validation, on hand-made diagnostics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from minklocpp.reporting.report import active_counts, table_active_counts, table_loss_weights
from minklocpp.reporting.runs import Run
from test_claims import _head


def _run(seed: int, alpha: float, train: dict[str, tuple[float, float]], val: dict[str, tuple[float, float]]) -> Run:
    """``train`` / ``val``: head -> (active per batch, mined per batch) of the last epoch."""

    def split(counts):
        return ({h: a for h, (a, _) in counts.items()}, {h: a / m for h, (a, m) in counts.items()})

    (tc, tf), (vc, vf) = split(train), split(val)
    diag = {
        "final": {
            "train": {h: tf[h] for h in ("cloud", "image")},
            "val": {h: vf[h] for h in ("cloud", "image")},
            "train_active_triplets": tc,
            "val_active_triplets": vc,
        },
        "epochs": [
            {"epoch": 0, "train_active_fraction": {h: 1.0 for h in tf}, "val_active_fraction": {h: 1.0 for h in vf}},
            {"epoch": 1, "train_active_fraction": tf, "val_active_fraction": vf},
        ],
    }
    cfg = OmegaConf.create({"seed": seed, "modality": {"name": "multimodal"}, "loss": {"alpha": alpha, "beta": 0.0}})
    return Run(
        Path(f"r{alpha}_{seed}"), cfg, {"dataset": "synthetic", "primary": "fused", "fused": _head(0.5, seed)}, diag
    )


def test_counts_are_the_last_epochs_active_triplets_per_batch_of_the_mined_ones():
    runs = [
        _run(
            1,
            0.0,
            {"fused": (20, 80), "cloud": (40, 80), "image": (30, 80)},
            {"fused": (50, 100), "cloud": (60, 100), "image": (90, 100)},
        ),
        _run(
            2,
            0.0,
            {"fused": (30, 120), "cloud": (60, 120), "image": (36, 120)},
            {"fused": (70, 100), "cloud": (80, 100), "image": (92, 100)},
        ),
    ]
    assert active_counts(runs[0], "train") == {"fused": (20.0, 80.0), "cloud": (40.0, 80.0), "image": (30.0, 80.0)}
    text = table_active_counts(runs)
    row = next(line for line in text.splitlines() if line.startswith("| 0 | 0 |"))
    cells = row.strip("| ").split(" | ")
    sd = lambda *v: float(np.std(v, ddof=1))  # noqa: E731
    # train D_F: 20 and 30 active of 80 and 120 mined: 25 ± 7.1 of 100, 25 % (the mean of 25 % and 25 %)
    assert cells[2] == f"25.0 ± {sd(20, 30):.1f} of 100.0 (25 %)"
    assert cells[3] == f"50.0 ± {sd(40, 60):.1f} of 100.0 (50 %)"
    assert cells[4] == f"33.0 ± {sd(30, 36):.1f} of 100.0 (34 %)"  # 30/80 = 37.5 %, 36/120 = 30 %
    assert cells[5] == f"-17.0 ± {sd(-10, -24):.1f}"  # RGB - PC counts: 30 - 40, 36 - 60
    assert (
        cells[7] == f"70.0 ± {sd(60, 80):.1f} of 100.0 (70 %)"
        and cells[8] == f"91.0 ± {sd(90, 92):.1f} of 100.0 (91 %)"
    )
    assert cells[9] == f"21.0 ± {sd(30, 12):.1f}" and cells[10] == "2"


def test_the_loss_weight_table_shows_both_fractions_and_counts_and_old_runs_without_counts():
    run = _run(
        1,
        0.5,
        {"fused": (20, 80), "cloud": (40, 80), "image": (30, 80)},
        {"fused": (50, 100), "cloud": (60, 100), "image": (90, 100)},
    )
    text = table_loss_weights([run])
    assert "| 0.5 | 0 | 50.0 | 37.5 | -12.5 |" in text  # the fractions, % of mined
    assert "| 0.5 | 0 | 20.0 of 80.0 (25 %) | 40.0 of 80.0 (50 %) | 30.0 of 80.0 (38 %) | -10.0 |" in text
    del run.diagnostics["final"]["train_active_triplets"]
    assert "| 0.5 | 0 | — | — | — | — | 50.0 of 100.0 (50 %)" in table_active_counts([run])

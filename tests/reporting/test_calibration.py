"""Calibration of the verdict rule: on simulated runs with no true difference it declares one in at most 5 % of
cases (within Monte-Carlo error) at 3, 5 and 8 seeds, and the old rule (a two-level query bootstrap) does not;
S - 1 degrees of freedom for the place part too (the rule's first version) is valid but needlessly strict.

The simulation has the test set's real query/place structure (the 808 query evaluations of the synthetic test
set and their 43 places, `reporting.places`) and variance components measured on the committed runs
(docs/statistics.md): per seed and arm, a query's hit is Bernoulli with logit
``mu + u_p + v_kp + a_ks + w_ksp``: place difficulty ``u_p`` (shared), the arm's own place effect ``v_kp`` (shared by
the arm's seeds: the part of a difference every seed shows at a place), the seed effect ``a_ks`` and the seed x
place interaction ``w_ksp``. With TAU_V = 0.5 the simulated differences have a seed SD of ~6 points, a place
effect SD of ~12 and a residual of ~16 (measured on the committed comparisons: 3-10, 0-22 and 15-19), and the
arms an AR@1 of ~57 with a seed SD of ~4 (measured 3-5).

``python tests/reporting/test_calibration.py`` prints the table of docs/statistics.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from minklocpp.reporting.places import synthetic_places
from minklocpp.reporting.statistics import (
    Hits,
    combined_t,
    crossed_variance,
    minimal_detectable_effect,
    paired_t,
    t_test,
)

GENERATOR = {
    "seed": 2014,
    "conditions": ["day", "overcast", "night", "rain", "snow"],
    "num_points": 4096,
    "image_shortcut": False,
    "shortcut_margin_m": 15.0,
    "camera": {"image_size": [96, 128]},
    "test_regions": None,
    "val_regions": None,
}  # data.generator of the committed synthetic runs
MU, TAU_U, TAU_A, TAU_W, TAU_V = 0.4, 1.5, 0.25, 0.3, 0.5
ALPHA = 0.05
REPLICATES = 1000
OLD_REPLICATES, OLD_BOOT = 300, 300


class Structure:
    """The test set's pairs, their queries' places and the AR@1 weight of each query."""

    def __init__(self) -> None:
        self.places = synthetic_places(GENERATOR)
        self.keys = sorted(self.places)
        labels = np.concatenate([self.places[k] for k in self.keys])
        uniq = np.unique(labels)
        self.place = np.searchsorted(uniq, labels)  # (Q,) place index of every query evaluation
        self.n_places, self.n_queries = len(uniq), len(labels)
        sizes = [len(self.places[k]) for k in self.keys]
        self.pair = np.repeat(np.arange(len(self.keys)), sizes)  # (Q,) pair index
        self.weight = np.repeat([100.0 / (len(self.keys) * q) for q in sizes], sizes)  # AR@1 = sum(weight * hit)
        self.onehot = np.zeros((self.n_queries, self.n_places))
        self.onehot[np.arange(self.n_queries), self.place] = 1.0


@pytest.fixture(scope="module")
def structure() -> Structure:
    return Structure()


def simulate(
    st: Structure, rng: np.random.Generator, replicates: int, seeds: int, tau_v: float = TAU_V, delta: float = 0.0
) -> np.ndarray:
    """(R, 2, S, Q) bool hits of arms A and B; ``delta`` shifts A's logit (0: no true difference)."""
    p = st.n_places
    logit = (
        MU
        + rng.normal(0, TAU_U, (replicates, 1, 1, p))
        + rng.normal(0, tau_v, (replicates, 2, 1, p))
        + rng.normal(0, TAU_A, (replicates, 2, seeds, 1))
        + rng.normal(0, TAU_W, (replicates, 2, seeds, p))
    )
    logit[:, 0] += delta
    prob = 1.0 / (1.0 + np.exp(-logit))
    return rng.random((replicates, 2, seeds, st.n_queries)) < prob[..., st.place]


def new_rule(st: Structure, hits: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p-values of the suite's rule, of a t over seeds alone, of a t with S - 1 df for the whole variance) for
    (R, 2, S, Q) hits; the rule is the suite's code (`crossed_variance`, `combined_t`)."""
    d = (hits[:, 0].astype(np.float64) - hits[:, 1]) * st.weight  # (R, S, Q) contributions to AR@1(A) - AR@1(B)
    x = (d @ st.onehot) * st.n_places  # (R, S, P) the seed x place table of seed_place_table
    var = crossed_variance(x)
    df = hits.shape[2] - 1
    rule = combined_t(var.mean, var.seed_var, var.place_var, df, st.n_places - 1)[2]
    return rule, t_test(var.mean, np.sqrt(var.seed_var), df)[2], t_test(var.mean, var.se, df)[2]


def old_rule(st: Structure, hits: np.ndarray, rng: np.random.Generator, n_boot: int = OLD_BOOT) -> np.ndarray:
    """The rule the suite used before (kept here only to show it fails the calibration): a two-level paired
    bootstrap, queries drawn with replacement within every seed and pair, seeds drawn with replacement, a
    percentile interval, a difference when the interval excludes 0 with >= 2 seeds. Returns (R,) bool. A pair's
    bootstrap mean of differences in {-1, 0, 1} is drawn exactly as multinomial counts of the three values."""
    r, _, s, _ = hits.shape
    d = hits[:, 0].astype(np.int8) - hits[:, 1]  # (R, S, Q)
    n_pairs = len(st.keys)
    per_seed = np.zeros((r, s, n_boot))
    for j in range(n_pairs):
        q = d[..., st.pair == j]
        counts = np.stack([(q == v).sum(-1) for v in (-1, 0, 1)], axis=-1).astype(np.float64)  # (R, S, 3)
        draws = rng.multinomial(q.shape[-1], counts[:, :, None, :] / q.shape[-1], size=(r, s, n_boot))
        per_seed += (draws[..., 2] - draws[..., 0]) / q.shape[-1]
    per_seed *= 100.0 / n_pairs
    pick = rng.integers(0, s, size=(r, n_boot, s))
    boot = np.take_along_axis(per_seed.transpose(0, 2, 1), pick, axis=2).mean(axis=2)  # (R, B)
    low, high = np.quantile(boot, [0.025, 0.975], axis=1)
    return (s >= 2) & ((low > 0) | (high < 0))


def bound(rate: float = ALPHA, n: int = REPLICATES) -> float:
    """The target plus two Monte-Carlo standard errors of a rate estimated from ``n`` replicates."""
    return rate + 2 * math.sqrt(rate * (1 - rate) / n)


def test_the_vectorised_rule_is_the_suites_paired_t(structure):
    """The calibration runs the suite's code: its table and p-value equal `paired_t` on the same simulated runs."""
    hits = simulate(structure, np.random.default_rng(5), 1, 3)[0]  # (2, S, Q)

    def as_hits(arm: int) -> dict[int, Hits]:
        return {
            s + 1: Hits({k: hits[arm, s, structure.pair == j] for j, k in enumerate(structure.keys)}) for s in range(3)
        }

    c = paired_t(as_hits(0), as_hits(1), places=structure.places)
    p, _, _ = new_rule(structure, hits[None])
    assert c.p_value == pytest.approx(float(p[0]), rel=1e-9)
    assert c.n_places == structure.n_places == 43 and structure.n_queries == 808


@pytest.mark.parametrize("seeds", [3, 5, 8])
@pytest.mark.parametrize("tau_v", [0.0, TAU_V])
def test_false_positive_rate_of_the_rule_is_at_most_five_percent(structure, seeds, tau_v):
    p, _, whole = new_rule(structure, simulate(structure, np.random.default_rng(seeds), REPLICATES, seeds, tau_v=tau_v))
    rate = float((p < ALPHA).mean())
    assert rate <= bound(), f"false-positive rate {rate:.3f} at {seeds} seeds (tau_v {tau_v})"
    # never stricter than S - 1 df for the whole variance: the place part's quantile is t(P - 1) <= t(S - 1)
    assert np.all(p <= whole + 1e-12)


def test_the_rule_is_not_needlessly_strict_where_places_matter(structure):
    """S - 1 df for the seed and the place part together (the rule's first version) declares a difference that
    is not there in well under 5 % of cases when the place part is large, and so misses true ones; the rule's
    own quantile per part stays valid and comes closer to 5 % (docs/statistics.md)."""
    p, _, whole = new_rule(structure, simulate(structure, np.random.default_rng(23), REPLICATES, 3, tau_v=TAU_V))
    rate, strict = float((p < ALPHA).mean()), float((whole < ALPHA).mean())
    assert strict < 0.015 and rate > strict + 2 * math.sqrt(ALPHA * (1 - ALPHA) / REPLICATES), (rate, strict)


def test_a_t_test_over_seeds_alone_is_too_lenient_when_places_favour_one_arm(structure):
    """Why the place part is in the rule: when every seed is tested on the same places and an arm has places of
    its own, the per-seed t-test over seeds declares differences that are not there."""
    _, seed_only, _ = new_rule(structure, simulate(structure, np.random.default_rng(11), REPLICATES, 8, tau_v=TAU_V))
    assert float((seed_only < ALPHA).mean()) > bound()


def test_the_old_two_level_bootstrap_fails_the_calibration(structure):
    rng = np.random.default_rng(3)
    rate = float(old_rule(structure, simulate(structure, rng, OLD_REPLICATES, 3), rng).mean())
    assert rate > bound(n=OLD_REPLICATES), f"the old rule's false-positive rate {rate:.3f} at 3 seeds"


def test_power_at_the_planned_seeds_for_a_five_point_effect(structure):
    """The power to find a 5-point AR@1 gain at the planned 5 seeds, against the minimal detectable effect the
    rule prints: it grows with the seeds, and a 5-point effect is below what 5 seeds resolve 80 % of the time."""
    delta = shift_for(structure, 5.0)
    power = {}
    for s in (3, 5, 8):
        p, _, _ = new_rule(
            structure, simulate(structure, np.random.default_rng(100 + s), REPLICATES // 2, s, delta=delta)
        )
        power[s] = float((p < ALPHA).mean())
    assert power[3] < power[5] < power[8]
    assert 0.1 < power[5] < 0.8, f"power at 5 seeds for 5 points: {power[5]:.2f}"


def test_the_printed_minimal_detectable_effect_is_found_with_80_percent_power(structure):
    """The MDE (normal approximation with t quantiles) from the simulated components at 5 seeds: a true effect of
    that size is resolved in about 80 % of simulated comparisons (1000; MC SE 0.013)."""
    hits = simulate(structure, np.random.default_rng(55), REPLICATES, 5)
    d = (hits[:, 0].astype(np.float64) - hits[:, 1]) * structure.weight
    var = crossed_variance((d @ structure.onehot) * structure.n_places)
    mde = minimal_detectable_effect(
        float(np.sqrt(np.mean(var.seed_sd**2))), float(np.mean(var.place_var)), 5, structure.n_places
    )
    p, _, _ = new_rule(
        structure, simulate(structure, np.random.default_rng(75), REPLICATES, 5, delta=shift_for(structure, mde))
    )
    assert 0.74 < float((p < ALPHA).mean()) < 0.86, (mde, float((p < ALPHA).mean()))


def shift_for(st: Structure, points: float) -> float:
    """The logit shift of arm A that raises its expected AR@1 by ``points`` (bisection on simulated means)."""
    rng = np.random.default_rng(0)
    logit = (
        MU
        + rng.normal(0, TAU_U, (4000, st.n_places))
        + rng.normal(0, TAU_V, (4000, st.n_places))
        + rng.normal(0, TAU_A, (4000, 1))
        + rng.normal(0, TAU_W, (4000, st.n_places))
    )

    def gain(shift: float) -> float:
        return 100.0 * float((1 / (1 + np.exp(-(logit + shift)))).mean() - (1 / (1 + np.exp(-logit))).mean())

    lo, hi = 0.0, 2.0
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if gain(mid) < points else (lo, mid)
    return (lo + hi) / 2


def main() -> None:
    """The calibration table of docs/statistics.md."""
    st = Structure()
    rows = []
    for s in (2, 3, 5, 8):
        for tau_v in (0.0, TAU_V):
            rng = np.random.default_rng(1000 * s + int(10 * tau_v))
            hits = simulate(st, rng, REPLICATES, s, tau_v=tau_v)
            p, seed_only, whole = new_rule(st, hits)
            old = old_rule(st, hits[:OLD_REPLICATES], rng).mean()
            rows.append((s, tau_v, (p < ALPHA).mean(), (whole < ALPHA).mean(), (seed_only < ALPHA).mean(), old))
    print(
        "| seeds | place effect of the arms (tau_v) | the rule | S - 1 df for both parts | t over seeds alone "
        "| old rule |"
    )
    print("|---|---|---|---|---|---|")
    for s, tau_v, new, whole, seed_only, old in rows:
        print(f"| {s} | {tau_v:g} | {new:.3f} | {whole:.3f} | {seed_only:.3f} | {old:.3f} |")
    delta = shift_for(st, 5.0)
    for s in (3, 5, 8):
        p, _, whole = new_rule(st, simulate(st, np.random.default_rng(100 + s), REPLICATES, s, delta=delta))
        print(
            f"power for +5 points at {s} seeds: {(p < ALPHA).mean():.3f} (S - 1 df for both: "
            f"{(whole < ALPHA).mean():.3f})"
        )


if __name__ == "__main__":
    main()

"""Statistics of ablation tables on hand-made results whose answers are known: closed-form t-intervals, the
seeds x places ANOVA by hand, a brute-force place bootstrap, TOST, Holm, the minimal detectable effect."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from minklocpp.reporting.statistics import (
    BETTER,
    NOT_RESOLVED,
    WORSE,
    Hits,
    combined_t,
    crossed_variance,
    equivalence_p,
    format_p,
    holm,
    minimal_detectable_effect,
    one_sample_t,
    paired_t,
    place_bootstrap_se,
    seed_place_table,
    smallest_equivalence_margin,
    summarize,
)


def _hits(rows: list[list[str | None]]) -> Hits:
    return Hits.from_result({"pair_top1": rows})


def test_hits_from_result_reads_bits_and_gives_the_protocols_ar1():
    h = _hits([[None, "1100", "1"], ["0000", None, None], [None, None, None]])
    assert set(h.pairs) == {(0, 1), (0, 2), (1, 0)}
    np.testing.assert_array_equal(h.pairs[(0, 1)], [True, True, False, False])
    assert h.ar1 == pytest.approx(100 * (0.5 + 1.0 + 0.0) / 3)


@pytest.mark.parametrize(
    "result, message",
    [
        ({}, "no per-query hits"),
        ({"pair_top1": [[None, "10x"]]}, r"pair_top1\[0\]\[1\]"),
        ({"pair_top1": [[None, None]]}, "no evaluated pair"),
    ],
)
def test_hits_from_result_rejects_bad_input(result, message):
    with pytest.raises(ValueError, match=message):
        Hits.from_result(result, where="run/results.json fused")


def test_summarize_matches_the_t_interval_by_hand():
    s = summarize([1.0, 2.0, 3.0, None, math.nan])
    assert (s.mean, s.std, s.n) == (2.0, 1.0, 3)
    half = 4.302652729911275 / math.sqrt(3)  # t(0.975, 2 degrees of freedom)
    assert (s.low, s.high) == (pytest.approx(2 - half), pytest.approx(2 + half))
    assert str(summarize([5.0])) == "5.0" and summarize([5.0]).n == 1
    assert str(summarize([])) == "—"


def _seeded(bits_by_seed: dict[int, list[str]]) -> dict[int, Hits]:
    """seed -> Hits of one pair per string ((0, 1), (1, 0), (0, 2), ...)."""
    keys = [(0, 1), (1, 0), (0, 2), (2, 0)]
    return {
        s: Hits({keys[i]: np.array([c == "1" for c in b]) for i, b in enumerate(bits)})
        for s, bits in bits_by_seed.items()
    }


def test_without_places_the_rule_is_the_t_interval_over_seeds_of_the_per_seed_differences_plus_the_query_part():
    """Each query its own place: the ANOVA of the seeds x queries table by hand, the t-interval with S - 1 df."""
    a = _seeded({1: ["1101", "1110"], 2: ["1111", "0110"], 3: ["1001", "1111"]})
    b = _seeded({1: ["0101", "1100"], 2: ["1011", "0100"], 3: ["0001", "1101"]})
    c = paired_t(a, b)
    # per-seed differences: mean over the two pairs of the hit-rate differences, in points
    d = np.array([100 * (0.25 + 0.25) / 2, 100 * (0.25 + 0.25) / 2, 100 * (0.25 + 0.25) / 2])
    assert c.per_seed == pytest.approx(tuple(d)) and c.diff == pytest.approx(25.0)
    # x[s, q] = P * weight * (a - b) with P = 8 queries, weight 100 / (2 pairs * 4 queries)
    diff = np.array([[1, 0, 0, 0, 0, 0, 1, 0], [0, 1, 0, 0, 0, 0, 1, 0], [1, 0, 0, 0, 0, 0, 1, 0]], float)
    x = diff * 8 * 100 / 8
    S, P = x.shape
    ms_s = P * x.mean(1).var(ddof=1)
    ms_p = S * x.mean(0).var(ddof=1)
    resid = x - x.mean(1, keepdims=True) - x.mean(0) + x.mean()
    ms_e = (resid**2).sum() / ((S - 1) * (P - 1))
    assert ms_s == pytest.approx(0.0) and ms_p > ms_e
    place_se = math.sqrt((ms_p - ms_e) / (S * P))
    assert c.seed_se == pytest.approx(0.0) and c.place_se == pytest.approx(place_se)
    # no seed spread: the whole variance is the place part, with its own P - 1 = 7 degrees of freedom
    half = stats.t.ppf(0.975, 7) * place_se
    assert (c.low, c.high) == (pytest.approx(25 - half), pytest.approx(25 + half))
    assert c.p_value == pytest.approx(2 * stats.t.sf(25 / place_se, 7))
    assert (c.df, c.df_place) == (2, 7) and c.same_sign == 3 and not c.places_known


def test_seed_spread_alone_gives_the_textbook_paired_t():
    """One place: the interval is exactly scipy's paired t over the per-seed differences."""
    rng = np.random.default_rng(1)
    a = {s: Hits({(0, 1): rng.random(40) < 0.6 + 0.05 * s}) for s in range(1, 6)}
    b = {s: Hits({(0, 1): rng.random(40) < 0.5}) for s in range(1, 6)}
    c = paired_t(a, b, places={(0, 1): np.zeros(40, int)})
    d = np.array([a[s].ar1 - b[s].ar1 for s in range(1, 6)])
    res = stats.ttest_1samp(d, 0.0)
    ci = res.confidence_interval(0.95)
    assert c.diff == pytest.approx(d.mean()) and c.p_value == pytest.approx(res.pvalue)
    assert (c.low, c.high) == (pytest.approx(ci.low), pytest.approx(ci.high))
    assert c.place_se == 0.0 and c.n_places == 1 and c.places_known


def test_a_place_every_seed_favours_widens_the_interval_beyond_the_seed_spread():
    """Two places; A wins place 0 and loses place 1 in every seed by a little more in one: the seed spread is small,
    the part every seed shares (the test places) is not, and it enters the variance."""
    places = {(0, 1): np.array([0, 0, 0, 0, 1, 1, 1, 1])}
    a = {s: Hits({(0, 1): np.array([1, 1, 1, 1, 0, 0, 0, s == 1], bool)}) for s in (1, 2, 3)}
    b = {s: Hits({(0, 1): np.array([0, 0, 0, 0, 1, 1, 1, 1], bool)}) for s in (1, 2, 3)}
    c = paired_t(a, b, places=places)
    x = seed_place_table(a, b, places).x
    np.testing.assert_allclose(x, [[100, -75], [100, -100], [100, -100]])
    v = crossed_variance(x)
    assert c.place_se == pytest.approx(float(np.sqrt(v.place_var))) and c.place_se > 5 * c.seed_se


def test_crossed_variance_is_vectorised_over_leading_axes():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(4, 3, 5, 7))
    v = crossed_variance(x)
    one = crossed_variance(x[2, 1])
    assert v.mean.shape == (4, 3)
    assert (v.mean[2, 1], v.seed_var[2, 1], v.place_var[2, 1]) == pytest.approx((one.mean, one.seed_var, one.place_var))


def _brute_place_bootstrap(a: dict[int, Hits], b: dict[int, Hits], places: dict, draws: np.ndarray) -> np.ndarray:
    """(S, B) AR@1 differences of explicitly resampled test sets: for each draw, every pair keeps the queries of the
    drawn places, as often as each place is drawn, and AR@1 is the mean over the pairs that kept a query."""
    uniq = np.unique(np.concatenate(list(places.values())))
    out = np.zeros((len(a), len(draws)))
    for j, drawn in enumerate(draws):
        for i, s in enumerate(sorted(a)):
            rates = []
            for key in sorted(places):
                idx = np.concatenate([np.flatnonzero(places[key] == uniq[p]) for p in drawn])
                if len(idx):
                    rates.append(a[s].pairs[key][idx].mean() - b[s].pairs[key][idx].mean())
            out[i, j] = 100 * np.mean(rates)
    return out


def test_place_bootstrap_matches_a_brute_force_resampling_of_places():
    rng = np.random.default_rng(4)
    places = {
        (0, 1): np.array([0, 0, 1, 1, 2, 3]),
        (1, 0): np.array([0, 1, 1, 2, 3, 3, 3]),
        (0, 2): np.array([2, 2, 4]),
    }
    a = {s: Hits({k: rng.random(len(v)) < 0.7 for k, v in places.items()}) for s in (1, 2)}
    b = {s: Hits({k: rng.random(len(v)) < 0.4 for k, v in places.items()}) for s in (1, 2)}
    table = seed_place_table(a, b, places)
    n_boot = 300
    se = place_bootstrap_se(table, n_boot=n_boot, rng_seed=9)
    draws = np.random.default_rng(9).integers(0, 5, size=(n_boot, 5))  # the same draws as the function's
    brute = _brute_place_bootstrap(a, b, places, draws)
    np.testing.assert_allclose(se, brute.std(axis=1, ddof=1), rtol=1e-12)


def test_place_bootstrap_is_wider_than_a_query_bootstrap_when_a_place_decides_its_queries():
    """Queries of a place hit or miss together: clustering by place gives a larger standard error than treating
    the 40 queries as independent (each its own place)."""
    rng = np.random.default_rng(6)
    place = np.repeat(np.arange(8), 5)
    wins = rng.random(8) < 0.5
    a = {s: Hits({(0, 1): wins[place]}) for s in (1, 2)}
    b = {s: Hits({(0, 1): ~wins[place]}) for s in (1, 2)}
    clustered = place_bootstrap_se(seed_place_table(a, b, {(0, 1): place}), 2000)
    independent = place_bootstrap_se(seed_place_table(a, b, None), 2000)
    assert np.all(clustered > 1.8 * independent)


def test_a_configuration_that_always_wins_is_better_and_the_reverse_worse():
    all_hit = {s: Hits({(0, 1): np.ones(30, bool), (1, 0): np.ones(30, bool)}) for s in (1, 2, 3)}
    all_miss = {s: Hits({(0, 1): np.zeros(30, bool), (1, 0): np.zeros(30, bool)}) for s in (1, 2, 3)}
    c = paired_t(all_hit, all_miss)
    assert (c.diff, c.low, c.high, c.verdict, c.n_seeds, c.p_value) == (100.0, 100.0, 100.0, BETTER, 3, 0.0)
    assert paired_t(all_miss, all_hit).verdict == WORSE


def test_identical_results_are_not_resolved_with_p_one():
    rng = np.random.default_rng(0)
    a = {s: Hits({(0, 1): rng.random(40) < 0.6}) for s in (1, 2, 3)}
    c = paired_t(a, a)
    assert (c.diff, c.low, c.high, c.p_value, c.verdict, c.same_sign) == (0.0, 0.0, 0.0, 1.0, NOT_RESOLVED, 0)


def test_one_seed_is_never_resolved_and_a_baseline_pairs_with_every_seed():
    ones, zeros = np.ones(50, bool), np.zeros(50, bool)
    one = paired_t({7: Hits({(0, 1): ones})}, {7: Hits({(0, 1): zeros})})
    assert one.verdict == NOT_RESOLVED and math.isnan(one.p_value) and math.isnan(one.mde())
    half = np.arange(50) < 30
    c = paired_t({1: Hits({(0, 1): ones}), 2: Hits({(0, 1): half})}, Hits({(0, 1): zeros}))
    assert c.n_seeds == 2 and c.per_seed == (100.0, 60.0)


def test_pairing_uses_common_seeds_and_rejects_different_queries_or_places():
    h = Hits({(0, 1): np.ones(10, bool)})
    assert paired_t({1: h, 2: h, 9: h}, {1: h, 2: h, 5: h}).n_seeds == 2
    with pytest.raises(ValueError, match="no common seed"):
        paired_t({1: h}, {2: h})
    with pytest.raises(ValueError, match="pair"):
        paired_t({1: h}, {1: Hits({(1, 0): np.ones(10, bool)})})
    with pytest.raises(ValueError, match="10 queries, B has 9"):
        paired_t({1: h}, {1: Hits({(0, 1): np.ones(9, bool)})})
    with pytest.raises(ValueError, match="no place labels for pair"):
        paired_t({1: h, 2: h}, {1: h, 2: h}, places={(1, 0): np.zeros(10, int)})
    with pytest.raises(ValueError, match="3 place labels for 10 queries"):
        paired_t({1: h, 2: h}, {1: h, 2: h}, places={(0, 1): np.zeros(3, int)})
    with pytest.raises(ValueError, match="margin must be > 0"):
        paired_t({1: h, 2: h}, {1: h, 2: h}, margin=0.0)


def test_combined_t_is_the_paired_t_without_a_place_part_and_banerjees_interval_with_one():
    mean, sv, pv, df_s, df_p = 2.3, 1.7, 0.9, 3, 42
    low, high, p = combined_t(mean, sv, 0.0, df_s, df_p)
    assert p == pytest.approx(2 * stats.t.sf(mean / math.sqrt(sv), df_s), rel=1e-9)
    assert low == pytest.approx(mean - stats.t.ppf(0.975, df_s) * math.sqrt(sv))
    _, _, p = combined_t(mean, 0.0, pv, df_s, df_p)
    assert p == pytest.approx(2 * stats.t.sf(mean / math.sqrt(pv), df_p), rel=1e-9)
    low, high, p = combined_t(mean, sv, pv, df_s, df_p)
    half = math.sqrt(stats.t.ppf(0.975, df_s) ** 2 * sv + stats.t.ppf(0.975, df_p) ** 2 * pv)
    assert (low, high) == (pytest.approx(mean - half), pytest.approx(mean + half))
    # the p-value is the level at which the interval touches 0, by the closed-form half-width
    q = 1 - p / 2
    assert math.sqrt(stats.t.ppf(q, df_s) ** 2 * sv + stats.t.ppf(q, df_p) ** 2 * pv) == pytest.approx(mean, rel=1e-9)
    # between the t with S - 1 df for the whole variance (stricter) and with P - 1 df (laxer)
    se = math.sqrt(sv + pv)
    assert 2 * stats.t.sf(mean / se, df_p) < p < 2 * stats.t.sf(mean / se, df_s)
    assert combined_t(-mean, sv, pv, df_s, df_p)[2] == pytest.approx(p)
    with pytest.raises(ValueError, match="positive degrees of freedom"):
        combined_t(mean, sv, pv, 0, df_p)


def test_tost_against_the_two_one_sided_t_tests_by_hand():
    mean, se, df, m = 0.8, 1.1, 4, 3.0
    eq, beyond = equivalence_p(mean, se**2, 0.0, df, 42, m)
    assert eq == pytest.approx(max(stats.t.sf((mean + m) / se, df), stats.t.cdf((mean - m) / se, df)), rel=1e-9)
    # beyond the margin: the one-sided test on the estimate's side, at alpha / 2 (its p doubled)
    assert beyond == pytest.approx(min(1.0, 2 * stats.t.sf((abs(mean) - m) / se, df)), rel=1e-9)
    # TOST at 0.05 rejects exactly when the 90 % interval lies inside the margin
    half90 = stats.t.ppf(0.95, df) * se
    assert (eq < 0.05) == (mean - half90 > -m and mean + half90 < m)
    far_eq, far_beyond = equivalence_p(-9.0, 1.0, 0.0, 4, 42, 3.0)
    assert far_eq > 0.99 and far_beyond == pytest.approx(2 * stats.t.sf(6.0, 4), rel=1e-9)
    # with a place part: TOST at 0.05 is the 90 % combined interval inside the margin, beyond is the 95 % outside
    for mean in (0.5, 1.9, 2.6, 4.0, 7.5, 9.9):
        eq, beyond = equivalence_p(mean, 0.6, 0.4, 2, 42, m)
        low90, high90, _ = combined_t(mean, 0.6, 0.4, 2, 42, level=0.90)
        low95, _, _ = combined_t(mean, 0.6, 0.4, 2, 42, level=0.95)
        assert (eq < 0.05) == (low90 > -m and high90 < m) and (beyond < 0.05) == (low95 > m)


def test_equivalence_of_two_alike_configurations_within_a_margin():
    rng = np.random.default_rng(8)
    base = rng.random((6, 400)) < 0.6
    a = {s: Hits({(0, 1): base[s]}) for s in range(6)}
    nudged = base.copy()
    nudged[:, :4] = ~nudged[:, :4]  # 4 of 400 queries flip: at most 1 point apart in every seed
    b = {s: Hits({(0, 1): nudged[s]}) for s in range(6)}
    c = paired_t(a, b, margin=3.0)
    assert c.equivalence < 0.05 and c.nonequivalence > 0.5 and abs(c.diff) <= 1.0
    wide = paired_t(a, b, margin=0.01)
    assert wide.equivalence > 0.05


def test_holm_against_the_step_down_by_hand():
    p = [0.01, 0.04, 0.03, 0.005, math.nan]
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 -> 0.02, 0.03, 0.06, 0.04 -> running max 0.02, 0.03, 0.06, 0.06
    assert holm(p)[:4] == pytest.approx([0.03, 0.06, 0.06, 0.02]) and math.isnan(holm(p)[4])
    assert holm([0.2, 0.9]) == pytest.approx([0.4, 0.9])
    assert holm([]) == []


def test_minimal_detectable_effect_is_the_power_formula_and_has_a_floor_from_the_places():
    sd, s = 6.0, 5
    expected = (stats.t.ppf(0.975, 4) + stats.t.ppf(0.8, 4)) * sd / math.sqrt(s)
    assert minimal_detectable_effect(sd, 0.0, s, 43) == pytest.approx(expected)
    both = math.sqrt(expected**2 + (stats.t.ppf(0.975, 42) + stats.t.ppf(0.8, 42)) ** 2 * 4.0)
    assert minimal_detectable_effect(sd, 4.0, s, 43) == pytest.approx(both)
    with_places = [minimal_detectable_effect(sd, 4.0, n, 43) for n in (5, 50, 5000)]
    assert with_places[0] > with_places[1] > with_places[2] > (stats.t.ppf(0.975, 42) + stats.t.ppf(0.8, 42)) * 2.0
    assert with_places[2] == pytest.approx((stats.t.ppf(0.975, 42) + stats.t.ppf(0.8, 42)) * 2.0, rel=0.01)
    assert math.isnan(minimal_detectable_effect(sd, 0.0, 1, 43))


def test_smallest_equivalence_margin_is_the_tost_power_formula():
    """At delta = 0 TOST rejects when |mean| < m - t(0.95) SE on both sides: 80 % power needs m = (t(0.95) +
    t(0.9)) SE with one part; with a place part each part takes its own quantiles."""
    sd, s = 6.0, 5
    one = (stats.t.ppf(0.95, 4) + stats.t.ppf(0.9, 4)) * sd / math.sqrt(s)
    assert smallest_equivalence_margin(sd, 0.0, s, 43) == pytest.approx(one)
    both = math.sqrt(one**2 + (stats.t.ppf(0.95, 42) + stats.t.ppf(0.9, 42)) ** 2 * 4.0)
    assert smallest_equivalence_margin(sd, 4.0, s, 43) == pytest.approx(both)
    assert math.isnan(smallest_equivalence_margin(sd, 0.0, 1, 43))
    # the normal-approximation power of TOST at that margin, with known SE, is 80 %
    se, m = 2.0, smallest_equivalence_margin(2.0 * math.sqrt(10**6), 0.0, 10**6, 43)
    z = stats.norm.ppf(0.95)
    assert stats.norm.cdf(m / se - z) - stats.norm.cdf(-m / se + z) == pytest.approx(0.8, abs=1e-4)


def test_p_values_print_at_the_resolution_the_t_distribution_gives():
    assert format_p(0.0123) == "p = 0.012" and format_p(0.0004) == "p < 0.001" and format_p(0.001) == "p = 0.001"
    assert format_p(math.nan) == "p —"
    gap = one_sample_t([10.0, 11.0, 12.0])
    assert gap.p_value == pytest.approx(stats.ttest_1samp([10, 11, 12], 0).pvalue) and gap.verdict == BETTER
    assert "p = 0.0" in str(gap) and "3/3 seeds" in str(gap)

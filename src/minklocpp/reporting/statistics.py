"""Statistics for ablation tables: the seed is the unit of replication, the places of the test set its second factor.

A learned configuration is measured by several runs (seeds); each run's test result holds, for every
(database run m, query run n) pair of the protocol, one top-1 hit (0/1) per evaluated query
(``pair_top1`` in ``results.json``, see `minklocpp.evaluation.protocol.RecallResult`). AR@1 is the mean
over pairs of the pair's hit rate in %. The queries are not independent: each is one visit of a *place*
(about 42 places give the 808 query evaluations of the synthetic test set, `minklocpp.reporting.places`).

**The rule** (`paired_t`). Configurations A and B are compared on their common seeds and the same queries.
For each seed s the paired difference splits over places: ``D_s = sum_p c_sp`` with ``c_sp`` the
contribution of place p's queries to AR@1(A) - AR@1(B) (each query weighs ``1 / (pairs * Q_mn)``, as in
AR@1). With ``x_sp = P c_sp`` (so ``D_s = mean_p x_sp``) the S x P table is a crossed design, seeds x
places, as subjects x items in psycholinguistics (Clark 1973, "the language-as-fixed-effect fallacy"):

    x_sp = delta + a_s + b_p + e_sp,   Var(mean x) = s_a^2 / S + s_b^2 / P + s_e^2 / (S P)

``a_s`` is the seed (training) effect, ``b_p`` the part of the difference a place shows in every seed (a place
RGB finds easy and 3D hard), ``e_sp`` the rest (seed x place interaction and the query draws). The spread of
the per-seed differences ``D_s`` over seeds, ``MS_S / P``, estimates ``s_a^2 + s_e^2 / P`` and so already
holds the within-seed query noise; it misses ``s_b^2 / P``, which every seed shares because every seed is
tested on the same 42 places. The variance of the mean difference is therefore the ANOVA estimate

    V = (MS_S + max(MS_P - MS_E, 0)) / (S P) = var(D_s) / S + max(MS_P - MS_E, 0) / (S P)

(the seed part and the shared place part). The two parts are estimated with different degrees of freedom:
the seed part from ``MS_S`` (``S - 1``), the place part mostly from ``MS_P`` (``P - 1``; ``MS_E`` has
``(S - 1)(P - 1)``). The interval gives each part its own Student-t quantile (Banerjee 1961, the two-means
problem with separate variance estimates):

    mean D_s +- sqrt(t(0.975, S - 1)^2 var(D_s) / S + t(0.975, P - 1)^2 max(MS_P - MS_E, 0) / (S P))

which is the t-interval over seeds with ``S - 1`` df when places share nothing (``MS_P <= MS_E``), and
covers at least its level for every ratio of the two parts when they are independent chi-square estimates
(Banerjee's inequality); Satterthwaite's pooled df is too lenient at 2-3 seeds and ``S - 1`` df for the sum
far too strict when the place part is large (docs/statistics.md, the calibration). The two-sided p-value is
the smallest alpha whose interval excludes 0 (`combined_t`), printed as it is (``p < 0.001`` only when it is
below, never ``0.000``). Without place labels each query is its own place. One seed gives no interval (not
resolved). A training-free baseline is one deterministic result, paired with every seed.

The rule generalises over seeds *and places*: "A beats B on places like these", the test set's 43 places a
sample of the town's. For "A beats B on this test set" the places are fixed and the t over seeds alone
(``seed_var``, ``S - 1`` df) is the exact test; it is the rule's special case without a shared place part.

Beside the rule: the per-seed differences and how many share the mean's sign (``k of S``); per seed the
place-clustered bootstrap standard error of ``D_s`` (`place_bootstrap_se`: places drawn with replacement,
AR@1 recomputed as the protocol defines it), a diagnostic of the within-seed noise; the minimal detectable
effect at a planned number of seeds (`minimal_detectable_effect`: 80 % power, alpha 0.05, from the observed
seed spread and place part); the equivalence test (`Comparison.equivalence`, two one-sided t-tests, TOST, with
a stated margin); and Holm's step-down correction over a family of tests (`holm`).

`docs/statistics.md` has the calibration: false-positive rates of this rule and of the old one (a two-level
query bootstrap) on simulated runs with no true difference, from variance components of the committed runs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

BETTER, WORSE, NOT_RESOLVED = "better", "worse", "not resolved"
EQUIVALENT, DIFFERENT = "equivalent", "different"
ALPHA = 0.05
POWER = 0.8

PairKey = tuple[int, int]
Places = Mapping[PairKey, np.ndarray]
"""(database run m, query run n) -> (Q_mn,) int place label of each evaluated query of the pair."""


@dataclass(frozen=True)
class Hits:
    """Top-1 hits of one descriptor of one run on the test set.

    Attributes:
        pairs: (database run m, query run n) -> (Q_mn,) bool, one entry per evaluated query of the pair.
    """

    pairs: Mapping[PairKey, np.ndarray]

    @classmethod
    def from_result(cls, head_result: Mapping, where: str = "result") -> "Hits":
        """From one head of ``results.json`` (``results["fused"]`` etc.), which must hold ``pair_top1``."""
        table = head_result.get("pair_top1")
        if not table:
            raise ValueError(f"{where}: no per-query hits (pair_top1); evaluate the run again with src/eval.py")
        pairs: dict[PairKey, np.ndarray] = {}
        for m, row in enumerate(table):
            for n, bits in enumerate(row):
                if bits is None:
                    continue
                if not isinstance(bits, str) or set(bits) - {"0", "1"}:
                    raise ValueError(f"{where}: pair_top1[{m}][{n}] must be a string of 0/1")
                pairs[(m, n)] = np.frombuffer(bits.encode(), dtype=np.uint8) == ord("1")
        if not pairs:
            raise ValueError(f"{where}: pair_top1 holds no evaluated pair")
        return cls(pairs)

    @property
    def ar1(self) -> float:
        """AR@1 in %: mean over pairs of the pair's top-1 hit rate."""
        return 100.0 * float(np.mean([h.mean() for h in self.pairs.values()]))


@dataclass(frozen=True)
class Summary:
    """Mean, sample standard deviation and Student-t confidence interval of values over seeds."""

    mean: float
    std: float
    n: int
    low: float
    high: float

    def __str__(self) -> str:
        if self.n == 0:
            return "—"
        if self.n == 1:
            return f"{self.mean:.1f}"
        return f"{self.mean:.1f} ± {self.std:.1f} [{self.low:.1f}, {self.high:.1f}]"


def summarize(values: Iterable[float | None], level: float = 0.95) -> Summary:
    """`Summary` of the values that exist (None / NaN skipped); NaN spread and interval below 2 values."""
    vals = np.array([float(v) for v in values if v is not None and not math.isnan(float(v))])
    n = len(vals)
    if n == 0:
        return Summary(math.nan, math.nan, 0, math.nan, math.nan)
    mean = float(vals.mean())
    if n == 1:
        return Summary(mean, math.nan, 1, math.nan, math.nan)
    std = float(vals.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * std / math.sqrt(n)
    return Summary(mean, std, n, mean - half, mean + half)


def format_p(p: float) -> str:
    """'p = 0.012', 'p < 0.001' (only when p is below 0.001), 'p = 1.000'; '—' for NaN."""
    if p is None or math.isnan(p):
        return "p —"
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


# --------------------------------------------------------------------------- the seed x place table


@dataclass(frozen=True)
class SeedPlaceTable:
    """Per-seed, per-place contributions to a paired AR@1 difference (points, A minus B).

    Attributes:
        seeds: (S,) the paired seeds.
        x: (S, P) ``P * c_sp``: the per-seed difference is ``x.mean(axis=1)``.
        hits: (pair key -> (S, Q) float difference of hits A - B): the per-query data, for the place bootstrap.
        place_index: pair key -> (Q,) int index in ``[0, P)`` of each query's place.
        places_known: whether places came from the test set's positions (else each query is its own place).
    """

    seeds: tuple[int, ...]
    x: np.ndarray
    hits: Mapping[PairKey, np.ndarray] = field(repr=False)
    place_index: Mapping[PairKey, np.ndarray] = field(repr=False)
    places_known: bool = True


def seed_place_table(
    a: Mapping[int, Hits], b: Mapping[int, Hits] | Hits, places: Places | None = None
) -> SeedPlaceTable:
    """The S x P table of `paired_t` for A against B on their common seeds.

    Args:
        a: seed -> `Hits` of A's run with that seed.
        b: seed -> `Hits` of B, or one `Hits` (a deterministic baseline) paired with every seed of A.
        places: place labels of the evaluated queries of every pair; None: each query is its own place.

    Raises:
        ValueError: no common seed, the runs hold different pairs or query counts, or ``places`` does not
            cover the pairs with one label per query.
    """
    b_by_seed = {s: b for s in a} if isinstance(b, Hits) else dict(b)
    seeds = tuple(sorted(set(a) & set(b_by_seed)))
    if not seeds:
        raise ValueError(f"no common seed to pair (A: {sorted(a)}, B: {sorted(b_by_seed)})")
    keys = sorted(a[seeds[0]].pairs)
    sizes = {k: len(a[seeds[0]].pairs[k]) for k in keys}
    for s in seeds:
        ha, hb = a[s], b_by_seed[s]
        if set(ha.pairs) != set(hb.pairs) or set(ha.pairs) != set(keys):
            raise ValueError(f"seed {s}: A and B were evaluated on different run pairs")
        for key in keys:
            x, y = ha.pairs[key], hb.pairs[key]
            if len(x) != len(y) or len(x) != sizes[key]:
                raise ValueError(
                    f"seed {s}, pair {key}: A has {len(x)} queries, B has {len(y)} (seed {seeds[0]}: {sizes[key]})"
                )
    diffs: dict[PairKey, np.ndarray] = {}
    for key in keys:
        diffs[key] = np.stack(
            [a[s].pairs[key].astype(np.float64) - b_by_seed[s].pairs[key].astype(np.float64) for s in seeds]
        )
    if places is None:
        labels, offset = {}, 0
        for key in keys:
            labels[key] = offset + np.arange(diffs[key].shape[1])
            offset += diffs[key].shape[1]
    else:
        missing = [k for k in keys if k not in places]
        if missing:
            raise ValueError(f"no place labels for pair {missing[0]}")
        labels = {k: np.asarray(places[k], dtype=np.int64) for k in keys}
        bad = [k for k in keys if labels[k].shape != (diffs[k].shape[1],)]
        if bad:
            raise ValueError(f"pair {bad[0]}: {labels[bad[0]].size} place labels for {diffs[bad[0]].shape[1]} queries")
    uniq = np.unique(np.concatenate([labels[k] for k in keys]))
    index = {k: np.searchsorted(uniq, labels[k]) for k in keys}
    x = np.zeros((len(seeds), len(uniq)))
    for key in keys:
        w = 100.0 * len(uniq) / (len(keys) * diffs[key].shape[1])
        for i in range(len(seeds)):
            np.add.at(x[i], index[key], w * diffs[key][i])
    return SeedPlaceTable(seeds, x, diffs, index, places is not None)


@dataclass(frozen=True)
class Variance:
    """The ANOVA of seed x place tables (leading axes: independent tables, e.g. simulated replicates).

    Attributes:
        mean: (...,) the mean difference (points).
        seed_var: (...,) ``var(D_s) / S``, the seed part of the variance of the mean (NaN for one seed).
        place_var: (...,) ``max(MS_P - MS_E, 0) / (S P)``, the part every seed shares (0 for one seed).
        seed_sd: (...,) SD over seeds of the per-seed differences ``D_s``.
        n_seeds, n_places: S and P.
    """

    mean: np.ndarray
    seed_var: np.ndarray
    place_var: np.ndarray
    seed_sd: np.ndarray
    n_seeds: int
    n_places: int

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(self.seed_var + self.place_var)


def crossed_variance(x: np.ndarray) -> Variance:
    """`Variance` of (..., S, P) tables ``x`` (see the module docstring); vectorised over the leading axes."""
    x = np.asarray(x, dtype=np.float64)
    s, p = x.shape[-2], x.shape[-1]
    grand = x.mean(axis=(-2, -1))
    d = x.mean(axis=-1)  # (..., S) per-seed differences
    if s < 2:
        nan = np.full(grand.shape, np.nan)
        return Variance(grand, nan, np.zeros(grand.shape), nan, s, p)
    seed_sd = d.std(axis=-1, ddof=1)
    if p < 2:
        return Variance(grand, seed_sd**2 / s, np.zeros(grand.shape), seed_sd, s, p)
    col = x.mean(axis=-2)  # (..., P) per-place differences averaged over seeds
    ms_p = s * ((col - grand[..., None]) ** 2).sum(axis=-1) / (p - 1)
    resid = x - d[..., :, None] - col[..., None, :] + grand[..., None, None]
    ms_e = (resid**2).sum(axis=(-2, -1)) / ((s - 1) * (p - 1))
    shared = ms_p > ms_e
    return Variance(grand, seed_sd**2 / s, np.where(shared, ms_p - ms_e, 0.0) / (s * p), seed_sd, s, p)


def t_test(
    mean: np.ndarray, se: np.ndarray, df: float | np.ndarray, level: float = 0.95
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(low, high, two-sided p) of a Student-t interval of ``mean`` with standard error ``se`` and ``df`` degrees
    of freedom; vectorised. A zero standard error gives a zero-width interval and p = 0 (1 when the mean is 0)."""
    mean, se = np.asarray(mean, dtype=np.float64), np.asarray(se, dtype=np.float64)
    df = np.asarray(df, dtype=np.float64)
    if np.any(df <= 0):
        raise ValueError(f"a t-test needs positive degrees of freedom, got {df.min()}")
    half = stats.t.ppf(0.5 + level / 2, df) * se
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, np.abs(mean) / np.where(se > 0, se, 1.0), np.where(mean == 0, 0.0, np.inf))
    return mean - half, mean + half, 2.0 * stats.t.sf(t, df)


def _upper_tail(
    stat: np.ndarray, seed_var: np.ndarray, place_var: np.ndarray, df_seed: float, df_place: float
) -> np.ndarray:
    """One-sided p-value of ``stat`` (> 0 for the upper tail) under Banerjee's combined t: the alpha at which
    ``sqrt(t(1 - alpha, df_seed)^2 seed_var + t(1 - alpha, df_place)^2 place_var)`` equals ``stat``; ``1 - p(-stat)``
    for ``stat <= 0``. Bisection on log alpha (the bound is decreasing in alpha); vectorised."""
    arrays = (np.asarray(v, dtype=np.float64) for v in (stat, seed_var, place_var))
    stat, seed_var, place_var = np.broadcast_arrays(*arrays)
    x = np.abs(stat)
    lo, hi = np.full(x.shape, -745.0), np.full(x.shape, math.log(0.5))  # log alpha; alpha in [5e-324, 0.5]
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(64):
            mid = (lo + hi) / 2
            a = np.exp(mid)
            bound = np.sqrt(stats.t.isf(a, df_seed) ** 2 * seed_var + stats.t.isf(a, df_place) ** 2 * place_var)
            inside = bound < x  # alpha's bound is exceeded: the p-value is below alpha
            hi, lo = np.where(inside, mid, hi), np.where(inside, lo, mid)
    p = np.exp((lo + hi) / 2)
    p = np.where(x == 0, 0.5, p)
    return np.where(stat > 0, p, 1.0 - p)


def combined_t(
    mean: np.ndarray, seed_var: np.ndarray, place_var: np.ndarray, df_seed: float, df_place: float, level: float = 0.95
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(low, high, two-sided p) of the rule's interval for ``mean`` (the module docstring): half-width
    ``sqrt(t(q, df_seed)^2 seed_var + t(q, df_place)^2 place_var)``, ``q = (1 + level) / 2`` (Banerjee 1961);
    the p-value is the smallest ``1 - level`` whose interval excludes 0. With ``place_var = 0`` it is `t_test`'s
    t-interval with ``df_seed``. A zero variance gives a zero-width interval and p = 0 (1 when the mean is 0)."""
    mean, seed_var, place_var = (np.asarray(v, dtype=np.float64) for v in (mean, seed_var, place_var))
    if df_seed <= 0 or df_place <= 0:
        raise ValueError(f"a t-test needs positive degrees of freedom, got {df_seed} and {df_place}")
    q = 0.5 + level / 2
    half = np.sqrt(stats.t.ppf(q, df_seed) ** 2 * seed_var + stats.t.ppf(q, df_place) ** 2 * place_var)
    zero = (seed_var + place_var) <= 0
    p = np.minimum(1.0, 2.0 * _upper_tail(np.abs(mean), np.where(zero, 1.0, seed_var), place_var, df_seed, df_place))
    p = np.where(zero, np.where(mean == 0, 1.0, 0.0), p)
    return mean - half, mean + half, p


def minimal_detectable_effect(
    seed_sd: float, place_var: float, n_seeds: int, n_places: int = 0, alpha: float = ALPHA, power: float = POWER
) -> float:
    """The smallest true difference the rule (two-sided, ``alpha``) finds with probability ``power`` at
    ``n_seeds`` seeds, by the normal approximation with each part's t quantiles:
    ``sqrt((t(1 - alpha/2, S - 1) + t(power, S - 1))^2 seed_sd^2 / S + (t(1 - alpha/2, P - 1) + t(power, P - 1))^2
    place_var)``; ``n_places`` 0 or 1: the place part with ``S - 1`` df too. The place part does not shrink with
    more seeds (the same test places): a floor only more places lower."""
    if n_seeds < 2 or math.isnan(seed_sd):
        return math.nan
    df = n_seeds - 1
    df_p = n_places - 1 if n_places >= 2 else df
    f_seed = float(stats.t.ppf(1 - alpha / 2, df) + stats.t.ppf(power, df))
    f_place = float(stats.t.ppf(1 - alpha / 2, df_p) + stats.t.ppf(power, df_p))
    return math.sqrt(f_seed**2 * seed_sd**2 / n_seeds + f_place**2 * place_var)


def smallest_equivalence_margin(
    seed_sd: float, place_var: float, n_seeds: int, n_places: int = 0, alpha: float = ALPHA, power: float = POWER
) -> float:
    """The equivalence analogue of `minimal_detectable_effect`: the smallest margin ``m`` within which TOST (each
    one-sided test at ``alpha``) shows two configurations with no true difference equivalent with probability
    ``power`` at ``n_seeds`` seeds, by the normal approximation with each part's t quantiles:
    ``sqrt((t(1 - alpha, S - 1) + t((1 + power)/2, S - 1))^2 seed_sd^2 / S + (same with P - 1)^2 place_var)``."""
    if n_seeds < 2 or math.isnan(seed_sd):
        return math.nan
    df = n_seeds - 1
    df_p = n_places - 1 if n_places >= 2 else df
    q = (1 + power) / 2
    f_seed = float(stats.t.ppf(1 - alpha, df) + stats.t.ppf(q, df))
    f_place = float(stats.t.ppf(1 - alpha, df_p) + stats.t.ppf(q, df_p))
    return math.sqrt(f_seed**2 * seed_sd**2 / n_seeds + f_place**2 * place_var)


def place_bootstrap_se(table: SeedPlaceTable, n_boot: int = 2000, rng_seed: int = 0) -> np.ndarray:
    """(S,) per seed, the standard error of ``D_s`` when the test places are drawn with replacement.

    Each replicate draws P places with replacement (the same draw for every seed and pair) and recomputes the
    AR@1 difference as the protocol does: per pair, the hit-rate difference over the drawn places' queries (a
    place drawn k times counts k times), then the mean over the pairs that kept a query."""
    keys = sorted(table.hits)
    n_places = table.x.shape[1]
    rng = np.random.default_rng(rng_seed)
    mult = np.zeros((n_boot, n_places))
    np.add.at(mult, (np.arange(n_boot)[:, None], rng.integers(0, n_places, size=(n_boot, n_places))), 1.0)
    num = np.zeros((len(keys), len(table.seeds), n_boot))
    den = np.zeros((len(keys), n_boot))
    for j, key in enumerate(keys):
        onehot = np.zeros((table.hits[key].shape[1], n_places))
        onehot[np.arange(table.hits[key].shape[1]), table.place_index[key]] = 1.0
        per_place = table.hits[key] @ onehot  # (S, P) summed differences of each place's queries
        num[j] = per_place @ mult.T
        den[j] = onehot.sum(axis=0) @ mult.T
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(den[:, None, :] > 0, num / np.where(den > 0, den, 1.0)[:, None, :], np.nan)
    d = 100.0 * np.nanmean(rate, axis=0)  # (S, B)
    return d.std(axis=1, ddof=1)


# --------------------------------------------------------------------------- the comparison


@dataclass(frozen=True)
class Comparison:
    """Paired comparison of A against B (AR@1 points, A minus B), `paired_t`'s rule.

    ``verdict`` is the test's at ``alpha`` on its own; a family of tests corrects ``p_value`` (`holm`).
    ``equivalence`` is the TOST p-value for the margin, ``nonequivalence`` the beyond-the-margin one (NaN without
    a margin). ``df``: the seed part's degrees of freedom (S - 1), ``df_place`` the place part's (P - 1).
    """

    diff: float
    low: float
    high: float
    p_value: float
    n_seeds: int
    verdict: str
    per_seed: tuple[float, ...] = ()
    seed_sd: float = math.nan
    seed_se: float = math.nan
    place_se: float = math.nan
    df: int = 0
    n_places: int = 0
    places_known: bool = False
    bootstrap_se: tuple[float, ...] = ()
    margin: float | None = None
    equivalence: float = math.nan
    nonequivalence: float = math.nan
    df_place: int = 0

    @property
    def same_sign(self) -> int:
        """How many seeds' differences have the mean's sign (0 when the mean is 0)."""
        sign = np.sign(self.diff)
        return int(sum(1 for d in self.per_seed if np.sign(d) == sign and sign != 0))

    def mde(self, n_seeds: int | None = None) -> float:
        """Minimal detectable effect at ``n_seeds`` (default: the paired seeds), from this comparison's spreads."""
        return minimal_detectable_effect(self.seed_sd, self.place_se**2, n_seeds or self.n_seeds, self.n_places)

    def equivalence_margin(self, n_seeds: int | None = None) -> float:
        """`smallest_equivalence_margin` at ``n_seeds`` (default: the paired seeds), from this comparison's spreads."""
        return smallest_equivalence_margin(self.seed_sd, self.place_se**2, n_seeds or self.n_seeds, self.n_places)

    def __str__(self) -> str:
        return (
            f"{self.diff:+.1f} [{self.low:+.1f}, {self.high:+.1f}], {format_p(self.p_value)}, "
            f"{self.same_sign}/{self.n_seeds} seeds, {self.verdict}"
        )


def paired_t(
    a: Mapping[int, Hits],
    b: Mapping[int, Hits] | Hits,
    places: Places | None = None,
    margin: float | None = None,
    level: float = 0.95,
    n_boot: int = 0,
    rng_seed: int = 0,
) -> Comparison:
    """Compare configuration A with B over their common seeds and the same queries (the module's rule).

    Args:
        a: seed -> `Hits` of A's run with that seed.
        b: seed -> `Hits` of B, or one `Hits` (a deterministic baseline) paired with every seed of A.
        places: place labels of the queries (`minklocpp.reporting.places`); None: each query its own place.
        margin: equivalence margin in AR@1 points (TOST, `equivalence_p`); None: no equivalence test.
        level: confidence level of the interval.
        n_boot: replicates of the per-seed place bootstrap (diagnostic; 0: not computed).
        rng_seed: seed of that bootstrap.

    Returns:
        The `Comparison`; ValueError when no seed is common or the runs do not hold the same queries.
    """
    table = seed_place_table(a, b, places)
    boot = place_bootstrap_se(table, n_boot, rng_seed) if n_boot and len(table.seeds) >= 2 else ()
    return table_t(table.x, table.places_known, margin, level, tuple(float(v) for v in boot))


def table_t(
    x: np.ndarray,
    places_known: bool = True,
    margin: float | None = None,
    level: float = 0.95,
    bootstrap_se: tuple[float, ...] = (),
) -> Comparison:
    """The module's rule on a seeds x places table ``x`` (S, P) of A − B in AR@1 points: the mean, its t-interval
    with seeds and places as crossed factors (`crossed_variance`, `combined_t`), the verdict, and with ``margin``
    the equivalence test (`equivalence_p`). ``bootstrap_se``: the per-seed place bootstrap, passed through."""
    var = crossed_variance(x)
    s = x.shape[0]
    per_seed = tuple(float(v) for v in x.mean(axis=1))
    mean = float(var.mean)
    if s < 2:
        return Comparison(
            mean,
            math.nan,
            math.nan,
            math.nan,
            s,
            NOT_RESOLVED,
            per_seed,
            n_places=var.n_places,
            places_known=places_known,
            margin=margin,
        )
    df_place = var.n_places - 1 if var.n_places >= 2 else s - 1
    seed_var, place_var = float(var.seed_var), float(var.place_var)
    low, high, p = (float(v) for v in combined_t(mean, seed_var, place_var, s - 1, df_place, level))
    verdict = NOT_RESOLVED if not (low > 0 or high < 0) else BETTER if low > 0 else WORSE
    eq, neq = math.nan, math.nan
    if margin is not None:
        if not margin > 0:
            raise ValueError(f"the equivalence margin must be > 0 AR@1 points, got {margin}")
        eq, neq = equivalence_p(mean, seed_var, place_var, s - 1, df_place, margin)
    return Comparison(
        mean,
        low,
        high,
        p,
        s,
        verdict,
        per_seed,
        float(var.seed_sd),
        math.sqrt(seed_var),
        math.sqrt(place_var),
        s - 1,
        var.n_places,
        places_known,
        bootstrap_se,
        margin,
        eq,
        neq,
        df_place,
    )


def equivalence_p(
    mean: float, seed_var: float, place_var: float, df_seed: float, df_place: float, margin: float
) -> tuple[float, float]:
    """(TOST p, beyond-the-margin p) for a margin ``m``, with the rule's combined t (`combined_t`).

    TOST rejects ``|delta| >= m``: the larger of the one-sided p-values of ``delta <= -m`` and ``delta >= m``
    (each at alpha: equivalent at alpha = 0.05 when the 90 % interval lies inside +-m). The other rejects
    ``|delta| <= m``: two one-sided tests at alpha / 2 each (the side is the estimate's, so the one-sided p is
    doubled): resolved beyond the margin at alpha = 0.05 when the 95 % interval lies outside +-m."""
    if seed_var + place_var <= 0:
        return (0.0 if abs(mean) < margin else 1.0), (0.0 if abs(mean) > margin else 1.0)
    lower = float(_upper_tail(np.asarray(mean + margin), seed_var, place_var, df_seed, df_place))  # H0: delta <= -m
    upper = float(_upper_tail(np.asarray(margin - mean), seed_var, place_var, df_seed, df_place))  # H0: delta >= m
    beyond = min(1.0, 2.0 * float(_upper_tail(np.asarray(abs(mean) - margin), seed_var, place_var, df_seed, df_place)))
    return max(lower, upper), beyond


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (same order as given; NaN stays NaN and is not counted in the family).

    The i-th smallest of m p-values becomes ``max_{j <= i} min(1, (m - j + 1) p_(j))``."""
    p = np.asarray(p_values, dtype=np.float64)
    ok = np.flatnonzero(~np.isnan(p))
    out = np.full(p.shape, np.nan)
    if ok.size:
        order = ok[np.argsort(p[ok], kind="stable")]
        m = len(order)
        adj = np.minimum(1.0, (m - np.arange(m)) * p[order])
        out[order] = np.maximum.accumulate(adj)
    return [float(v) for v in out]


def one_sample_t(values: Iterable[float | None], level: float = 0.95) -> Comparison:
    """The seed rule for one value per seed (e.g. an active-triplet gap): mean, Student-t interval and two-sided
    p-value of "the mean is 0" with ``S - 1`` degrees of freedom (None / NaN values skipped)."""
    vals = [float(v) for v in values if v is not None and not math.isnan(float(v))]
    s = len(vals)
    if s < 2:
        return Comparison(vals[0] if vals else math.nan, math.nan, math.nan, math.nan, s, NOT_RESOLVED, tuple(vals))
    arr = np.asarray(vals)
    mean, sd = float(arr.mean()), float(arr.std(ddof=1))
    low, high, p = (float(v) for v in t_test(np.asarray(mean), np.asarray(sd / math.sqrt(s)), s - 1, level))
    verdict = NOT_RESOLVED if not (low > 0 or high < 0) else BETTER if low > 0 else WORSE
    return Comparison(mean, low, high, p, s, verdict, tuple(vals), sd, sd / math.sqrt(s), 0.0, s - 1)

"""Scoring learning curves, shared by every job: episodes-to-band, regret, optimal-policy times, paired comparisons, the curves table.

Pure functions of arrays, plus :func:`write_curves_csv` (an atomic file write). A metric
of one trial is a row of :data:`TRIAL_METRICS`: ``causalnav sweep`` writes one column per
row and plots each, so a new per-trial metric needs only its row here.

Definitions (``V*`` is ``V*(s0)``; episodes ``k = 1..E``; every episode starts at s0):

- greedy-policy regret: ``sum_k (V* - V^{pi_k}(s0))``, ``pi_k`` the greedy policy after
  episode ``k``, evaluated exactly in the model;
- online regret: ``sum_k (V* - G_k)``, ``G_k`` the discounted return the learner collected
  in episode ``k`` (a noisy, unbiased-up-to-truncation sample of its behaviour policy's value);
- the greedy policy is *optimal* after episode ``k`` when
  ``V^{pi_k}(s0) >= V* - OPTIMAL_RTOL * |V*| - OPTIMAL_ATOL`` (optimal from the start state,
  which is all a learner's return depends on); ``episodes_to_optimal_policy`` is the 1-based
  first episode after which it is optimal at every later episode end (None: not optimal at the end).
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.atomicio import atomic_write_text
from causalnav.experiments import seeds
from causalnav.experiments.config import LearningConfig

#: Relative tolerance of "the greedy policy is optimal" (see the module docstring).
OPTIMAL_RTOL = 1e-6
#: Absolute tolerance added to it, so that ``V* = 0`` still has a tolerance above round-off.
OPTIMAL_ATOL = 1e-9
#: Bootstrap resamples of a paired comparison.
BOOTSTRAP_RESAMPLES = 4000
#: The metrics a comparison can be made on: name -> (per-trial total, summary key).
REGRET_METRICS = ("greedy_regret", "online_regret")


def episodes_to_band(values: np.ndarray, v_star: float, band: float) -> int | None:
    """1-based first episode after which ``|values - v_star| <= band`` holds to the end; None if the last fails.

    Args:
        values: ``V_hat(s0)`` after each episode, shape (E,).
    """
    bad = np.flatnonzero(np.abs(np.asarray(values) - v_star) > band)
    if bad.size == 0:
        return 1
    last = int(bad[-1])
    return None if last == len(values) - 1 else last + 2


def quantile_or_none(xs: Iterable[int | None], q: float) -> float | None:
    """Linear-interpolated quantile where None means 'never' (larger than everything); None if it involves a never."""
    vals = sorted((np.inf if x is None else float(x)) for x in xs)
    if not vals:
        return None
    pos = q * (len(vals) - 1)
    lo, hi = int(np.floor(pos)), int(np.ceil(pos))
    if np.isinf(vals[lo]) or np.isinf(vals[hi]):
        return None
    return float(vals[lo] + (vals[hi] - vals[lo]) * (pos - lo))


def cumulative_regret(achieved: np.ndarray, v_star: float) -> np.ndarray:
    """``sum_{j <= k} (v_star - achieved_j)`` for every ``k``, along the last axis.

    Args:
        achieved: per-episode values, shape (..., E): the greedy policy's true value at s0
            (greedy-policy regret) or the discounted return collected (online regret).

    Returns:
        The cumulative regret, same shape as ``achieved``.
    """
    return np.cumsum(v_star - np.asarray(achieved, dtype=float), axis=-1)


def policy_is_optimal(policy_values: np.ndarray, v_star: float) -> np.ndarray:
    """Whether each greedy policy is optimal at s0 (within ``OPTIMAL_RTOL`` of ``V*``; see the module docstring).

    Args:
        policy_values: true values ``V^{pi_k}(s0)``, any shape.

    Returns:
        A boolean array of the same shape.
    """
    return np.asarray(policy_values, dtype=float) >= v_star - OPTIMAL_RTOL * abs(v_star) - OPTIMAL_ATOL


def episodes_to_optimal_policy(policy_values: np.ndarray, v_star: float) -> int | None:
    """1-based first episode after which the greedy policy is optimal to the end; None if the last one is not.

    Args:
        policy_values: ``V^{pi_k}(s0)`` after each episode, shape (E,).
    """
    bad = np.flatnonzero(~policy_is_optimal(policy_values, v_star))
    if bad.size == 0:
        return 1
    last = int(bad[-1])
    return None if last == len(policy_values) - 1 else last + 2


def quartiles(xs: Iterable[float | int | None]) -> dict[str, float | None]:
    """``{median, q25, q75, mean}`` over trials; None counts as 'never' (larger than everything; the mean is then None)."""
    xs = list(xs)
    never = any(x is None for x in xs) or not xs
    return {"median": quantile_or_none(xs, 0.5), "q25": quantile_or_none(xs, 0.25), "q75": quantile_or_none(xs, 0.75),
            "mean": None if never else float(np.mean([float(x) for x in xs]))}


def trial_totals(curves: dict[str, np.ndarray], v_star: float) -> dict[str, np.ndarray]:
    """Per trial, the total greedy-policy regret and (if ``returns`` were recorded) the total online regret, shape (trials,)."""
    out = {"greedy_regret": np.sum(v_star - np.asarray(curves["policy_values"], dtype=float), axis=-1)}
    if curves.get("returns") is not None:
        out["online_regret"] = np.sum(v_star - np.asarray(curves["returns"], dtype=float), axis=-1)
    return out


def regret_anatomy(policy_values: np.ndarray, v_star: float, *, early: int = 10) -> dict[str, Any]:
    """Where the greedy-policy regret of a set of trials accrues: early, before the policy is first optimal, after.

    The parts answer different questions: the first ``early`` episodes are what a learner
    pays while its greedy policy is read from a table it has barely started to update (an
    optimistic one then points at untried pairs); "before first optimal" is the search; "after first optimal" is regret from a greedy
    policy that had been optimal and turned suboptimal again (noise in the estimates, or
    optimism elsewhere that is not yet spent).

    Args:
        policy_values: ``V^{pi_k}(s0)`` after each episode, shape (trials, E).
        v_star: ``V*(s0)``.
        early: how many first episodes make up the "early" part (clipped to E).

    Returns:
        Means over trials: ``total``, ``early`` (episodes ``1..early``), ``before_first_optimal``
        and ``after_first_optimal`` (these two sum to ``total``); ``first_optimal``
        (:func:`quartiles` of the 1-based first episode whose greedy policy is optimal, None
        if never); ``trials_after_first_optimal`` (how many trials have a suboptimal greedy
        policy again after it).
    """
    pv = np.asarray(policy_values, dtype=float)
    if pv.ndim != 2 or pv.shape[1] == 0:
        raise ValueError(f"policy_values must have shape (trials, episodes), got {pv.shape}")
    regret = v_star - pv
    optimal = policy_is_optimal(pv, v_star)
    E = pv.shape[1]
    first = np.where(optimal.any(axis=1), optimal.argmax(axis=1), E)  # 0-based; E: never
    before = np.array([r[:f].sum() for r, f in zip(regret, first)])
    after = regret.sum(axis=1) - before
    return {"total": float(regret.sum(axis=1).mean()), "early": float(regret[:, :min(early, E)].sum(axis=1).mean()),
            "before_first_optimal": float(before.mean()), "after_first_optimal": float(after.mean()),
            "first_optimal": quartiles([None if f == E else int(f) + 1 for f in first]),
            "trials_after_first_optimal": int(sum(bool((~o[f:]).any()) for o, f in zip(optimal, first)))}


def share_interval(successes: int, trials: int, confidence: float = 0.95) -> list[float]:
    """The exact (Clopper-Pearson) interval of a binomial share ``successes / trials``, as ``[lo, hi]``.

    Exact rather than Wilson's or the normal one: its coverage is at least ``confidence`` for
    every true share, which matters near 100 %, where the shares of optimal final policies sit.

    Raises:
        ValueError: ``trials < 1`` or ``successes`` outside ``0..trials``.
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"a share needs 0 <= successes <= trials and trials >= 1, got {successes} of {trials}")
    from scipy.stats import binomtest

    ci = binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="exact")
    return [float(ci.low), float(ci.high)]


def score_method(values: np.ndarray, policy_values: np.ndarray, v_star: float, band: float, *,
                 returns: np.ndarray | None = None) -> dict[str, Any]:
    """One method's scores over trials.

    ``episodes_to_band`` quantiles, ``final_abs_error``, ``final_policy_value``,
    ``mean_curve_episodes_to_band``; ``regret`` (``greedy`` and, given ``returns``,
    ``online``: :func:`quartiles` of the per-trial totals), ``episodes_to_optimal_policy``
    (:func:`quartiles`), ``final_policy_optimal`` (the fraction of trials whose last
    greedy policy is optimal) with ``final_policy_optimal_ci95`` (:func:`share_interval`) and
    ``greedy_regret_anatomy`` (:func:`regret_anatomy`).

    Args:
        values, policy_values: shape (trials, E).
        returns: the discounted returns collected, shape (trials, E), or None.
    """
    etb = [episodes_to_band(v, v_star, band) for v in values]
    final_optimal = policy_is_optimal(policy_values[:, -1], v_star)
    totals = trial_totals({"policy_values": policy_values, "returns": returns}, v_star)
    regret = {"greedy": quartiles(totals["greedy_regret"].tolist())}
    if "online_regret" in totals:
        regret["online"] = quartiles(totals["online_regret"].tolist())
    return {
        "episodes_to_band": {"median": quantile_or_none(etb, 0.5), "q25": quantile_or_none(etb, 0.25), "q75": quantile_or_none(etb, 0.75)},
        "final_abs_error": float(np.mean(np.abs(values[:, -1] - v_star))),
        "final_policy_value": float(np.mean(policy_values[:, -1])),
        # What the paper's figures show: the curve averaged over trials, whose noise
        # shrinks with the number of trials, unlike a single trial's.
        "mean_curve_episodes_to_band": episodes_to_band(values.mean(axis=0), v_star, band),
        "regret": regret,
        "episodes_to_optimal_policy": quartiles(episodes_to_optimal_policy(p, v_star) for p in policy_values),
        "final_policy_optimal": float(np.mean(final_optimal)),
        # 50 trials cannot tell a 92 % share from a 95 % target: the interval says whether a share is resolved.
        "final_policy_optimal_ci95": share_interval(int(final_optimal.sum()), final_optimal.size),
        # Where the greedy-policy regret accrues (first episodes, search, relapses): what limits a ratio target.
        "greedy_regret_anatomy": regret_anatomy(policy_values, v_star),
    }



TrialMetric = Callable[[np.ndarray, np.ndarray, float, float], float | None]
"""A per-trial metric ``f(values, policy_values, v_star, band)`` of one trial's curves (each shape (E,)); None = never."""

#: The per-trial metrics, by column name; :func:`score_method` summarises some of them over trials (means, quantiles).
#: Lower is better unless the name is in :data:`HIGHER_IS_BETTER`.
TRIAL_METRICS: dict[str, TrialMetric] = {
    "episodes_to_band": lambda v, p, v_star, band: episodes_to_band(v, v_star, band),
    # 1 if the trial ends inside the band for good (episodes_to_band is not 'never'); its mean is the share of trials that do.
    "reached_band": lambda v, p, v_star, band: float(episodes_to_band(v, v_star, band) is not None),
    "final_abs_error": lambda v, p, v_star, band: float(abs(v[-1] - v_star)),
    "final_policy_value": lambda v, p, v_star, band: float(p[-1]),
    # sum_k (V* - V^{pi_k}(s0)) over the trial's episodes (see the module docstring).
    "greedy_regret": lambda v, p, v_star, band: float(np.sum(v_star - np.asarray(p, dtype=float))),
}

#: Per-trial metrics for which a larger value is better (a paired advantage is then causal minus baseline).
HIGHER_IS_BETTER = frozenset({"final_policy_value", "reached_band"})


def trial_metrics(result: Mapping[str, np.ndarray], *, v_star: float, band: float) -> dict[str, float | None]:
    """Every :data:`TRIAL_METRICS` row of one trial.

    Args:
        result: a trial's arrays (``values`` and ``policy_values``, shape (E,) each).
        v_star: ``V*(s0)``. band: the episodes-to-band half-width.
    """
    v, p = np.asarray(result["values"]), np.asarray(result["policy_values"])
    return {name: f(v, p, v_star, band) for name, f in TRIAL_METRICS.items()}

# ---------------------------------------------------------------------------- paired comparisons


def paired_bootstrap_ratio(numerator: np.ndarray, denominator: np.ndarray, *, rng: np.random.Generator,
                           statistic: str = "mean", resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float | None, tuple[float, float] | None]:
    """The ratio ``stat(numerator) / stat(denominator)`` and its paired percentile-bootstrap 95 % interval.

    Trial ``i`` of both samples shares its environment seed, so the trials are resampled
    together (the same indices for both): the interval reflects the paired design, not
    two independent samples.

    Args:
        numerator, denominator: one number per trial, shape (trials,), paired by index.
        rng: the generator of the resampling (explicitly seeded by the caller).
        statistic: ``"mean"`` or ``"median"``.
        resamples: bootstrap resamples.

    Returns:
        ``(ratio, (lo, hi))``; the ratio is None when the denominator's statistic is not
        positive, the interval is None with fewer than 2 trials or when more than 2.5 % of
        the resamples have a non-positive denominator.

    Raises:
        ValueError: samples of different lengths or an unknown statistic.
    """
    num, den = np.asarray(numerator, dtype=float), np.asarray(denominator, dtype=float)
    if num.shape != den.shape or num.ndim != 1:
        raise ValueError(f"paired samples must be two 1-d arrays of one length, got shapes {num.shape} and {den.shape}")
    if statistic not in ("mean", "median"):
        raise ValueError(f"statistic must be 'mean' or 'median', got {statistic!r}")
    stat = np.mean if statistic == "mean" else np.median
    d = float(stat(den))
    ratio = float(stat(num)) / d if d > 0 else None
    n = num.size
    if ratio is None or n < 2:
        return ratio, None
    idx = rng.integers(0, n, size=(resamples, n))
    dn = stat(den[idx], axis=1)
    ok = dn > 0
    if ok.mean() < 0.975:
        return ratio, None
    r = stat(num[idx], axis=1)[ok] / dn[ok]
    lo, hi = np.quantile(r, [0.025, 0.975])
    return ratio, (float(lo), float(hi))


#: Regrets are sums of floats over episodes, so two learners that acted alike get ratios a rounding away from 1
#: (0.9999999999999993 when measured on mujoco-maze-20): an interval that close to 1 says "the same", not "lower".
RATIO_TOLERANCE = 1e-9


#: Fewer trials than this give an interval but no verdict. With few trials the percentile bootstrap's interval is
#: about the range of the per-trial ratios, and it excludes 1 for learners that do not differ far more often than 5 %
#: of the time. ``python benchmarks/bootstrap_coverage.py`` (ratio of means, null pairs): 0.22-0.26 at 3 trials,
#: 0.16-0.18 at 5, 0.08-0.13 at 10 (the default ``reproduce``: a verdict there is that much less sure than 95 %),
#: 0.07-0.10 at 20, 0.05-0.08 at 50.
MIN_TRIALS_FOR_READING = 10


def reading(ci95: tuple[float, float] | None, trials: int | None = None) -> str:
    """What a ratio's interval says: the causal learner lower, higher, the same, or not resolved (the interval contains 1,
    or ``trials`` is below :data:`MIN_TRIALS_FOR_READING`)."""
    if ci95 is None:
        return "not resolved (no interval: fewer than 2 trials or a baseline without regret)"
    lo, hi = ci95
    if lo >= 1.0 - RATIO_TOLERANCE and hi <= 1.0 + RATIO_TOLERANCE:
        return "the same (ci95 within rounding of 1: every trial's regret equal to its baseline's)"
    if trials is not None and trials < MIN_TRIALS_FOR_READING:
        return (f"not resolved ({trials} trials: below {MIN_TRIALS_FOR_READING}, a bootstrap interval excludes 1 for learners "
                "that do not differ far more often than 5 % of the time; run more trials)")
    if hi < 1.0 - RATIO_TOLERANCE:
        return "lower (ci95 below 1)"
    if lo > 1.0 + RATIO_TOLERANCE:
        return "higher (ci95 above 1)"
    return "not resolved (ci95 contains 1: the trial-to-trial noise exceeds the effect)"


def comparison_rng(seed: int, key: str, method: str, baseline: str, metric: str) -> np.random.Generator:
    """The bootstrap generator of one comparison: its own stream, whatever other comparisons are made."""
    words = [zlib.crc32(x.encode()) for x in (key, method, baseline, metric)]
    return np.random.default_rng(np.random.SeedSequence([int(seed), seeds.BOOTSTRAP, *words]))


def compare(method: str, baseline: str, metric: str, totals: dict[str, dict[str, np.ndarray]], *, seed: int, key: str,
            kind: str = "causal_vs_baseline", ratio_of: str = "mean") -> dict[str, Any]:
    """One row of a scenario's ``comparisons``: ``method``'s metric over ``baseline``'s, paired over trials.

    Args:
        totals: per method, :func:`trial_totals`.
        seed, key: root seed and scenario key, seeding the bootstrap (:func:`comparison_rng`).
        kind: ``"causal_vs_baseline"`` or ``"best_causal_vs_best_blind"``.
        ratio_of: ``"mean"`` or ``"median"`` over trials.
    """
    ratio, ci = paired_bootstrap_ratio(totals[method][metric], totals[baseline][metric], statistic=ratio_of,
                                       rng=comparison_rng(seed, key, method, baseline, metric))
    return {"kind": kind, "method": method, "baseline": baseline, "metric": metric, "ratio": ratio, "ratio_of": ratio_of,
            "ci95": None if ci is None else list(ci), "reading": reading(ci, len(totals[method][metric]))}


def comparisons_table(curves: dict[str, dict[str, np.ndarray]], v_star: float, *, pairs: list[tuple[str, str]],
                      causal: Iterable[str], blind: Iterable[str], seed: int, key: str) -> list[dict[str, Any]]:
    """A scenario's ``comparisons``: every (baseline, causal) pair on greedy-policy and online regret, then the best
    causal learner against the best context-blind one on greedy-policy regret (best: the smallest mean over trials).
    Ratios are of means; greedy-policy regret also gets a row with the ratio of medians (a rare trial
    whose greedy policy stalls for thousands of episodes can dominate a mean of 50).

    The best of each group is picked on the same trials the interval is computed from (the
    bootstrap does not redo the pick), so that row's interval is somewhat optimistic.

    Args:
        curves: per method, ``policy_values`` and ``returns`` of shape (trials, E).
        pairs: ``(baseline, causal)`` pairs (the registry's :func:`causalnav.agents.comparisons`).
        causal, blind: the learners that use the causal bounds and those that do not.
    """
    totals = {m: trial_totals(c, v_star) for m, c in curves.items()}
    rows = []
    for base, m in pairs:
        if base not in totals or m not in totals:
            continue
        for metric in REGRET_METRICS:
            if metric in totals[m] and metric in totals[base]:
                rows.append(compare(m, base, metric, totals, seed=seed, key=key))
                if metric == "greedy_regret":
                    # Beside the mean, which one stalled trial can dominate, the median's ratio.
                    rows.append(compare(m, base, metric, totals, seed=seed, key=key, ratio_of="median"))
    mean_greedy = {m: float(t["greedy_regret"].mean()) for m, t in totals.items()}
    best_c = min((m for m in causal if m in totals), key=mean_greedy.__getitem__, default=None)
    best_b = min((m for m in blind if m in totals), key=mean_greedy.__getitem__, default=None)
    if best_c is not None and best_b is not None:
        for ratio_of in ("mean", "median"):
            rows.append(compare(best_c, best_b, "greedy_regret", totals, seed=seed, key=key, kind="best_causal_vs_best_blind",
                                ratio_of=ratio_of))
    return rows


#: The two hyperparameter settings of a scenario's summary, in the order a reader compares them.
SETTINGS = ("each tuned", "baseline's values")


def baseline_block(S: dict[str, Any]) -> dict[str, Any] | None:
    """A scenario summary's "baseline's values" block, or None when it has none or every causal learner already had those values.

    ``same_values_as_each_tuned`` lists the causal learners whose own tuned values are their
    baseline's (they were not rerun); the block is still worth showing when any other was.
    """
    B = S.get("with_baseline_hyper")
    if not B or set(B.get("same_values_as_each_tuned", [])) >= set(B.get("methods", {})):
        return None
    return B


def ratio_rows(S: dict[str, Any], *, metric: str = "greedy_regret", ratio_of: str = "mean") -> list[dict[str, Any]]:
    """The rows of a scenario's ratio plot, read from its summary (nothing is recomputed).

    One row per causal learner and its baseline, then one for the best causal learner
    against the best context-blind one; each row holds, per setting of :data:`SETTINGS`
    (each learner with its own tuned values; each causal learner with its baseline's,
    the summary's ``with_baseline_hyper`` block, when there is one), the comparison row
    of ``S["comparisons"]`` for ``metric`` and ``ratio_of`` (see :func:`compare`), or None.

    Args:
        S: a scenario's summary block (``comparisons``, optionally ``with_baseline_hyper``).
        metric: ``"greedy_regret"`` or ``"online_regret"``.
        ratio_of: ``"mean"`` or ``"median"``.

    Returns:
        ``[{"kind", "method", "baseline", "settings": {setting: comparison row or None}}]``;
        the best-against-best row names the learners of the first setting that has it
        (the other setting's winners may differ: its comparison rows say which).
    """
    blocks = {SETTINGS[0]: S.get("comparisons", [])}
    B = baseline_block(S)
    if B is not None:
        blocks[SETTINGS[1]] = B.get("comparisons", [])
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for setting, comps in blocks.items():
        for c in comps:
            if c["metric"] != metric or c.get("ratio_of", "mean") != ratio_of:
                continue
            best = c["kind"] == "best_causal_vs_best_blind"
            ident = (c["kind"], "", "") if best else (c["kind"], c["method"], c["baseline"])
            row = rows.setdefault(ident, {"kind": c["kind"], "method": c["method"], "baseline": c["baseline"],
                                          "settings": dict.fromkeys(blocks)})
            row["settings"][setting] = c
    pairs = [r for r in rows.values() if r["kind"] != "best_causal_vs_best_blind"]
    return pairs + [r for r in rows.values() if r["kind"] == "best_causal_vs_best_blind"]


def mean_band(arr: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over trials and its ``level`` confidence band (Student t, trials independent), along axis 0.

    Args:
        arr: shape (trials, E).

    Returns:
        ``(mean, lo, hi)``, each shape (E,); with one trial the band is the mean itself.
    """
    arr = np.asarray(arr, dtype=float)
    mean = arr.mean(0)
    n = arr.shape[0]
    if n < 2:
        return mean, mean.copy(), mean.copy()
    from scipy.stats import t

    half = float(t.ppf(0.5 + level / 2, n - 1)) * arr.std(0, ddof=1) / np.sqrt(n)
    return mean, mean - half, mean + half


#: The columns of ``curves.csv``; the regret columns come last, so older readers see the same leading columns.
CURVE_COLUMNS = ("scenario", "method", "episode", "v_hat_mean", "v_hat_std", "v_hat_q25", "v_hat_q75", "abs_error_mean",
                 "policy_value_mean", "policy_value_std", "policy_value_q25", "policy_value_q75",
                 "greedy_regret_cum_mean", "greedy_regret_cum_lo95", "greedy_regret_cum_hi95",
                 "online_regret_cum_mean", "online_regret_cum_lo95", "online_regret_cum_hi95",
                 "return_mean", "policy_optimal_fraction")


def write_curves_csv(path: Path, all_curves: dict[str, dict[str, dict[str, np.ndarray]]], v_star: dict[str, float]) -> None:
    """Per scenario, method and episode (:data:`CURVE_COLUMNS`): mean, std, quartiles of ``V_hat(s0)``, the mean
    ``|V_hat(s0) - V*(s0)|``; mean, std, quartiles of the greedy policy's true value at s0; the cumulative
    greedy-policy and online regret (mean over trials and its 95 % t band, :func:`mean_band`); the mean
    discounted return collected; and the fraction of trials whose greedy policy is optimal."""
    lines = [",".join(CURVE_COLUMNS)]
    for key, by_method in all_curves.items():
        vs = v_star[key]
        for method, c in by_method.items():
            stats = []
            err = np.abs(c["values"] - vs).mean(0)
            for arr in (c["values"], c["policy_values"]):
                q25, q75 = np.quantile(arr, [0.25, 0.75], axis=0)
                stats += [arr.mean(0), arr.std(0), q25, q75]
            stats.insert(4, err)
            stats += list(mean_band(cumulative_regret(c["policy_values"], vs)))
            returns = c.get("returns")
            nan = np.full(c["values"].shape[1], np.nan)
            stats += list(mean_band(cumulative_regret(returns, vs))) if returns is not None else [nan, nan, nan]
            stats.append(returns.mean(0) if returns is not None else nan)
            stats.append(policy_is_optimal(c["policy_values"], vs).mean(0))
            table = np.column_stack(stats)
            for e, row in enumerate(table, start=1):
                lines.append(f"{key},{method},{e}," + ",".join(f"{x:.6g}" for x in row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def scenario_comparisons(curves: dict[str, dict[str, np.ndarray]], v_star: float, *, seed: int, key: str) -> list[dict[str, Any]]:
    """:func:`comparisons_table` for the learners of the registry among ``curves``: each causal learner with its
    registry baseline, and the best causal (uses the bounds) against the best context-blind learner."""
    from causalnav.agents import comparisons, learner

    methods = list(curves)
    causal = [m for m in methods if learner(m).needs_bounds]
    blind = [m for m in methods if not learner(m).needs_bounds]
    return comparisons_table(curves, v_star, pairs=comparisons(methods), causal=causal, blind=blind, seed=seed, key=key)


def baseline_values_block(curves: dict[str, dict[str, np.ndarray]], rerun: dict[str, dict[str, np.ndarray]], v_star: float,
                          band: float, *, causal: Iterable[str], hyper: dict[str, dict[str, Any]], seed: int, key: str) -> dict[str, Any]:
    """The summary block ``with_baseline_hyper``: every causal learner with its registry baseline's values.

    Args:
        curves: the main block's curves (each learner with its own values).
        rerun: the curves of the causal learners rerun with their baseline's values; a causal
            learner absent here has the same values in both settings, and its main curves are used.
        causal: the causal learners (with a registry baseline) among ``curves``.
        hyper: per causal learner, the values of this block.

    Returns:
        ``{"hyper", "methods" (the causal learners' scores), "same_values_as_each_tuned", "comparisons"}``, the
        comparisons on the main block's curves with every causal learner's replaced.
    """
    swapped = {m: (rerun.get(m, c) if m in set(causal) else c) for m, c in curves.items()}
    causal = [m for m in curves if m in set(causal)]
    return {
        "hyper": {m: hyper[m] for m in causal},
        "methods": {m: score_method(swapped[m]["values"], swapped[m]["policy_values"], v_star, band, returns=swapped[m].get("returns"))
                    for m in causal},
        "same_values_as_each_tuned": [m for m in causal if m not in rerun],
        "comparisons": scenario_comparisons(swapped, v_star, seed=seed, key=key),
    }


def hyper_blocks(L: LearningConfig, curves: dict[str, dict[str, np.ndarray]], rerun: dict[str, dict[str, np.ndarray]] | None,
                 v_star: float, *, seed: int, key: str) -> dict[str, Any]:
    """``hyper_setting``, ``hyper`` (every learner's values in the main block) and, under ``hyper = "both"``,
    ``with_baseline_hyper`` (shared with ``causalnav run``)."""
    from causalnav.agents import learner

    main = L.primary_setting
    out: dict[str, Any] = {"hyper_setting": main, "hyper": {m: asdict(L.hyper_in(m, main)) for m in curves}}
    if L.hyper == "both":
        causal = [m for m in curves if learner(m).baseline is not None]
        out["with_baseline_hyper"] = baseline_values_block(
            curves, rerun or {}, v_star, L.band, causal=causal,
            hyper={m: asdict(L.baseline_hyper_for(m)) for m in causal}, seed=seed, key=key)
    return out


def format_hyper_blocks(S: dict[str, Any]) -> list[str]:
    """The per-method tables and comparisons of a scenario's summary, with the ``with_baseline_hyper`` block if present."""
    lines = [f"  [{S.get('hyper_setting', 'each_tuned')}: "
             + ("every learner with its own tuned values]" if S.get("hyper_setting", "each_tuned") == "each_tuned"
                else "every causal learner with its baseline's values]")]
    lines += format_methods(S["methods"])
    lines += format_comparisons(S.get("comparisons", []))
    B = S.get("with_baseline_hyper")
    if B:
        same = B["same_values_as_each_tuned"]
        lines.append("  [baseline values: every causal learner with its baseline's values"
                     + (f"; {', '.join(same)} already had them" if same else "") + "]")
        if set(same) >= set(B["methods"]):
            lines[-1] = lines[-1][:-1] + ": the block above]"
        else:
            lines += format_methods(B["methods"])
            lines += format_comparisons(B["comparisons"])
    return lines


def format_fixed(x: float, digits: int, *, thousands: bool = False) -> str:
    """``x`` to ``digits`` decimals (``thousands``: with separators); a round-off value such as -1e-14 (an optimal
    policy's regret) prints as 0, not -0: rounded first, then ``+ 0.0``, which turns -0.0 into 0.0."""
    return f"{round(float(x), digits) + 0.0:{',' if thousands else ''}.{digits}f}"


def format_methods(methods: dict[str, dict[str, Any]]) -> list[str]:
    """The per-method rows of a summary, with their headers (shared with ``causalnav run``): today's metrics, then regret."""
    f = lambda x: "never" if x is None else format_fixed(x, 0)  # noqa: E731
    lines = [f"  {'method':<12} {'to band (q25 / median / q75)':>30} {'mean curve to band':>19} {'final |err|':>12} {'final policy value':>19}"]
    for m, M in methods.items():
        e = M["episodes_to_band"]
        lines.append(f"  {m:<12} {f(e['q25']) + ' / ' + f(e['median']) + ' / ' + f(e['q75']):>30} {f(M.get('mean_curve_episodes_to_band')):>19} "
                     f"{M['final_abs_error']:>12.4f} {M['final_policy_value']:>19.4f}")
    if not all("regret" in M for M in methods.values()):
        return lines
    q = lambda Q: f"{f(Q['median'])} [{f(Q['q25'])}, {f(Q['q75'])}] {f(Q['mean'])}"  # noqa: E731
    lines.append(f"  {'method':<12} {'greedy regret med [q25, q75] mean':>36} {'online regret med [q25, q75] mean':>36} "
                 f"{'to optimal policy med [q25, q75] mean':>40} {'final optimal [95 % interval]':>30}")
    for m, M in methods.items():
        R = M["regret"]
        online = q(R["online"]) if "online" in R else "-"
        share = f"{M['final_policy_optimal']:.0%}"
        if M.get("final_policy_optimal_ci95") is not None:
            lo, hi = M["final_policy_optimal_ci95"]
            share += f" [{lo:.0%}, {hi:.0%}]"
        lines.append(f"  {m:<12} {q(R['greedy']):>36} {online:>36} {q(M['episodes_to_optimal_policy']):>40} {share:>30}")
    return lines


def format_comparisons(rows: list[dict[str, Any]]) -> list[str]:
    """A scenario's ``comparisons``, one line each: ratio of means (or medians) with its paired bootstrap 95 % interval."""
    out = []
    for c in rows:
        ci = "no interval" if c["ci95"] is None else f"ci95 [{format_fixed(c['ci95'][0], 3)}, {format_fixed(c['ci95'][1], 3)}]"
        ratio = "undefined" if c["ratio"] is None else format_fixed(c["ratio"], 3)
        tag = "best causal / best blind" if c["kind"] == "best_causal_vs_best_blind" else "causal / baseline"
        out.append(f"  {tag}: {c['method']} / {c['baseline']} {c['metric']} (ratio of {c['ratio_of']}s) = {ratio}, {ci}: {c['reading']}")
    return out

"""Scoring learning curves, shared by every job: episodes-to-band, final errors, quantiles over trials, the curves table.

Pure functions of arrays, plus :func:`write_curves_csv` (an atomic file write). A metric
of one trial is a row of :data:`TRIAL_METRICS`: ``causalnav sweep`` writes one column per
row and plots each, so a new per-trial metric needs only its row here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.atomicio import atomic_write_text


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


def score_method(values: np.ndarray, policy_values: np.ndarray, v_star: float, band: float) -> dict[str, Any]:
    """``episodes_to_band`` quantiles, ``final_abs_error`` and ``final_policy_value`` over trials.

    Args:
        values, policy_values: shape (trials, E).
    """
    etb = [episodes_to_band(v, v_star, band) for v in values]
    return {
        "episodes_to_band": {"median": quantile_or_none(etb, 0.5), "q25": quantile_or_none(etb, 0.25), "q75": quantile_or_none(etb, 0.75)},
        "final_abs_error": float(np.mean(np.abs(values[:, -1] - v_star))),
        "final_policy_value": float(np.mean(policy_values[:, -1])),
        # What the paper's figures show: the curve averaged over trials, whose noise
        # shrinks with the number of trials, unlike a single trial's.
        "mean_curve_episodes_to_band": episodes_to_band(values.mean(axis=0), v_star, band),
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


def write_curves_csv(path: Path, all_curves: dict[str, dict[str, dict[str, np.ndarray]]], v_star: dict[str, float]) -> None:
    """Per scenario, method and episode: mean, std, quartiles of ``V_hat(s0)``, the mean ``|V_hat(s0) - V*(s0)|``,
    and mean, std, quartiles of the greedy policy's true value at s0."""
    cols = ["scenario", "method", "episode", "v_hat_mean", "v_hat_std", "v_hat_q25", "v_hat_q75", "abs_error_mean",
            "policy_value_mean", "policy_value_std", "policy_value_q25", "policy_value_q75"]
    lines = [",".join(cols)]
    for key, by_method in all_curves.items():
        for method, c in by_method.items():
            stats = []
            err = np.abs(c["values"] - v_star[key]).mean(0)
            for arr in (c["values"], c["policy_values"]):
                q25, q75 = np.quantile(arr, [0.25, 0.75], axis=0)
                stats += [arr.mean(0), arr.std(0), q25, q75]
            stats.insert(4, err)
            table = np.column_stack(stats)
            for e, row in enumerate(table, start=1):
                lines.append(f"{key},{method},{e}," + ",".join(f"{x:.6g}" for x in row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def format_methods(methods: dict[str, dict[str, Any]]) -> list[str]:
    """The per-method rows of a summary, with their header (shared with ``causalnav run``)."""
    f = lambda x: "never" if x is None else f"{x:.0f}"  # noqa: E731
    lines = [f"  {'method':<9} {'to band (q25 / median / q75)':>30} {'mean curve to band':>19} {'final |err|':>12} {'final policy value':>19}"]
    for m, M in methods.items():
        e = M["episodes_to_band"]
        lines.append(f"  {m:<9} {f(e['q25']) + ' / ' + f(e['median']) + ' / ' + f(e['q75']):>30} {f(M.get('mean_curve_episodes_to_band')):>19} "
                     f"{M['final_abs_error']:>12.4f} {M['final_policy_value']:>19.4f}")
    return lines

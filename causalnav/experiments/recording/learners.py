"""The learners' panels on the ``episode`` timeline: the majority greedy policies as arrows, the value curves in readable y-ranges."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from causalnav.experiments.recording.style import METHOD_COLOURS, METHOD_NAMES, _map_xy

#: Pairs of learners drawn in one curve panel: (baseline, causal variant).
PAIRS = (("q", "cbc_q"), ("ucb_q", "cb_ucb_q"))
_GREY = (160, 160, 160)
_REF_COLOURS = {"V_star": (0, 0, 0), "V_lo": (120, 120, 120), "V_hi": (120, 120, 120)}


def _majority(policies: np.ndarray, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """Per snapshot and state, the most common action over trials and the share of trials choosing it.

    Args:
        policies: shape (trials, K, S).

    Returns:
        actions (K, S) and shares (K, S).
    """
    counts = np.stack([(policies == a).sum(axis=0) for a in range(n_actions)], axis=-1)  # (K, S, A)
    return counts.argmax(-1), counts.max(-1) / policies.shape[0]


def _log_policies(rec, arena, method: str, policies: np.ndarray | None, episodes: np.ndarray | None, q_star: np.ndarray,
                  skip: np.ndarray) -> None:
    """The majority greedy action per cell as arrows at each kept episode (``episode`` timeline)."""
    import rerun as rr

    from causalnav.tabular.arena import ACTION_DELTAS

    if policies is None or episodes is None:
        mid = np.array([[arena.width / 2 + 1.0, arena.height / 2 + 1.0]])
        rec.log(f"policy/{method}/missing", rr.Points2D(mid, radii=0.01, labels=["no greedy policies stored (trials from an older run)"]), static=True)
        return
    policies = np.asarray(policies)
    if policies.ndim == 2:
        policies = policies[None]
    A = q_star.shape[1]
    acts, share = _majority(policies, A)
    optimal = q_star >= q_star.max(axis=1, keepdims=True) - 1e-6
    cells = _map_xy(arena, np.array(arena.cells, dtype=float))
    dirs = np.array([(ACTION_DELTAS[a + 1][0], -ACTION_DELTAS[a + 1][1]) for a in range(A)], dtype=float)
    keep = np.flatnonzero(~skip)
    colour = np.array(METHOD_COLOURS.get(method, (90, 90, 90)), dtype=np.uint8)
    for k, ep in enumerate(episodes):
        a = acts[k, keep]
        length = 0.25 + 0.35 * share[k, keep]
        vec = dirs[a] * length[:, None]
        cols = np.where(optimal[keep, a][:, None], colour, np.array(_GREY, dtype=np.uint8))
        rec.set_time("episode", sequence=int(ep))
        rec.log(f"policy/{method}", rr.Arrows2D(origins=cells[keep] - vec / 2, vectors=vec, colors=cols, radii=0.06))
    rec.reset_time()


def readable_range(curves: dict[str, np.ndarray], refs: Sequence[float], *, pad: float = 0.12,
                   reach: float = 0.5) -> tuple[float, float, dict[str, tuple[float, float]]]:
    """A y-range in which the reference lines and the curves' settled parts can be read.

    The range holds ``refs``, and the second half of each curve where it lies within
    ``reach`` times the refs' span of them; a curve still far off (an optimistic start that
    has not come down) is clipped rather than flattening the others.

    Args:
        curves: name -> a curve, shape (E,).
        refs: values to keep in range (``V*``, the bounds at ``s0``).

    Returns:
        ``(lo, hi, clipped)``, with ``clipped`` the curves leaving the range: name -> (min, max).
    """
    r = np.asarray(refs, dtype=float)
    r = r[np.isfinite(r)]
    tails = [np.asarray(c, dtype=float)[len(c) // 2:] for c in curves.values()]
    tails = [t[np.isfinite(t)] for t in tails]
    if r.size:
        span = max(float(r.max() - r.min()), 0.25)
        near = [t[(t >= r.min() - reach * span) & (t <= r.max() + reach * span)] for t in tails]
        vals = np.concatenate([r, *near])
    else:
        vals = np.concatenate(tails)
    lo, hi = float(vals.min()), float(vals.max())
    span = max(hi - lo, 0.25)
    lo, hi = lo - pad * span, hi + pad * span
    clipped = {n: (float(np.min(c)), float(np.max(c))) for n, c in curves.items() if np.min(c) < lo or np.max(c) > hi}
    return lo, hi, clipped


def _clipped_name(name: str, lo: float, hi: float, clipped: dict[str, tuple[float, float]]) -> str:
    """A legend entry that says where its curve leaves the panel's range."""
    label = METHOD_NAMES.get(name, name)
    if name not in clipped:
        return label
    mn, mx = clipped[name]
    bits = ([f"up to {mx:.3g}"] if mx > hi else []) + ([f"down to {mn:.3g}"] if mn < lo else [])
    return f"{label} (clipped: {', '.join(bits)})"


def _send_series(rec, entity: str, values: np.ndarray, episodes: np.ndarray, name: str, colour, width: float = 2.0) -> None:
    import rerun as rr

    rec.log(entity, rr.SeriesLines(colors=colour, names=name, widths=width), static=True)
    rec.send_columns(entity, indexes=[rr.TimeColumn("episode", sequence=episodes)], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


@dataclass(frozen=True)
class _CurvePanel:
    key: str
    title: str
    lo: float
    hi: float
    clipped: dict[str, tuple[float, float]]
    means: dict[str, np.ndarray]


def _plan_curves(curves: dict[str, dict[str, np.ndarray]], v_star: float, v_lo: float, v_hi: float) -> list[_CurvePanel]:
    """The curve panels: one per pair of learners present (``V_hat(s0)``), then the greedy policies' true values."""
    out = []
    trials = np.atleast_2d(next(iter(curves.values()))["values"]).shape[0] if curves else 0
    for base, causal in PAIRS:
        ms = [m for m in (base, causal) if m in curves]
        if not ms:
            continue
        mean = {m: np.atleast_2d(np.asarray(curves[m]["values"], dtype=float)).mean(0) for m in ms}
        lo, hi, clipped = readable_range(mean, [v_star, v_lo, v_hi])
        title = f"V_hat(s0): {' vs '.join(METHOD_NAMES.get(m, m) for m in ms)}, mean of {trials}" + (" (y clipped)" if clipped else "")
        out.append(_CurvePanel(f"{base}_vs_{causal}", title, lo, hi, clipped, mean))
    pv = {m: np.atleast_2d(np.asarray(c["policy_values"], dtype=float)).mean(0) for m, c in curves.items() if c.get("policy_values") is not None}
    # No policy is worth more than V*; V_lo(s0) frames the low side (the value the bounds guarantee is reachable).
    lo, hi, clipped = readable_range(pv, [v_lo, v_star]) if pv else (v_lo, v_hi, {})
    title = f"True value of the greedy policies at s0, mean of {trials}" + (" (y clipped)" if clipped else "")
    out.append(_CurvePanel("policy_value", title, lo, hi, clipped, pv))
    return out


def _log_curves(rec, plan: list[_CurvePanel], v_star: float, v_lo: float, v_hi: float) -> None:
    for cp in plan:
        if not cp.means:
            continue
        E = len(next(iter(cp.means.values())))
        root = "policy_value" if cp.key == "policy_value" else f"curves/{cp.key}"
        for m, mean in cp.means.items():
            _send_series(rec, f"{root}/{m}", mean, np.arange(1, E + 1), _clipped_name(m, cp.lo, cp.hi, cp.clipped), METHOD_COLOURS.get(m, (90, 90, 90)))
        refs = [("V_star", v_star, "V*(s0)")] + ([] if cp.key == "policy_value" else [("V_lo", v_lo, "V_lo(s0)"), ("V_hi", v_hi, "V_hi(s0)")])
        for ref, val, label in refs:
            _send_series(rec, f"{root}/{ref}", np.full(2, val), np.array([1, E]), label, _REF_COLOURS[ref], width=1.0)


def _curves_from(values, policy_values, curves) -> dict[str, dict[str, np.ndarray]]:
    if curves is not None:
        return curves
    out: dict[str, dict[str, np.ndarray]] = {}
    for m, v in (values or {}).items():
        out[m] = {"values": np.atleast_2d(np.asarray(v, dtype=float))}
        if policy_values is not None and m in policy_values:
            out[m]["policy_values"] = np.atleast_2d(np.asarray(policy_values[m], dtype=float))
    return out


def _log_learners(rec, arena, bounds, curves, plan: list[_CurvePanel], v_star: float, s0: int, skip: np.ndarray) -> None:
    _log_curves(rec, plan, v_star, float(bounds.values.V_lo[s0]), float(bounds.values.V_hi[s0]))
    q_star = np.asarray(bounds.optimum.Q, dtype=float)
    for m, c in curves.items():
        _log_policies(rec, arena, m, c.get("policies"), c.get("policy_episodes"), q_star, skip)

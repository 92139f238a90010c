"""Causal intervals for every ``(s, a)`` of a tabular problem, from its observational data."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from causalnav.bounds.causal import reward_bounds, transition_bounds
from causalnav.tabular.observational import ObservationalData

Method = Literal["closed_form", "lp"]
SupportName = Literal["observed", "global"]


@dataclass(frozen=True)
class ModelIntervals:
    """Interval model: every MDP with ``r`` and ``P`` inside these is consistent with the data.

    Attributes:
        r_lo, r_hi: shape (S, A). p_lo, p_hi: shape (S, A, S); for a sparse joint both are the
            same :class:`~causalnav.bounds.value.SuccessorIntervals`.
    """

    r_lo: np.ndarray
    r_hi: np.ndarray
    p_lo: np.ndarray
    p_hi: np.ndarray


def model_intervals(
    data: ObservationalData,
    *,
    method: Method = "closed_form",
    support: SupportName = "observed",
    delta: float | None = None,
) -> ModelIntervals:
    """Reward and transition bounds at every state.

    Args:
        data: exact or estimated joints.
        method: ``"closed_form"`` or the paper's response-function ``"lp"``.
        support: ``"observed"`` (outcomes seen at (s, a)) or ``"global"`` (every reward
            value, every state).
        delta: with estimated joints, all bounds at all states hold together with
            probability at least ``1 - delta``: every state gets ``delta / (2 S)`` for its
            reward and for its transition bounds (a union bound over all states, fixed
            before the data are seen). Ignored for exact joints.
    """
    S, A, _ = data.reward_joint.shape
    if method == "lp" and not isinstance(data.transition_joint, np.ndarray):
        raise ValueError("the paper's LP needs a dense transition joint; use method = 'closed_form' on a large arena")
    if method == "closed_form" and not isinstance(data.transition_joint, np.ndarray):
        # A sparse (large-arena) joint: intervals on successor lists, one object for p_lo and p_hi.
        from causalnav.bounds.batched import successor_intervals

        r_lo, r_hi, kernel = successor_intervals(data, support=support, delta=delta)
        return ModelIntervals(r_lo, r_hi, kernel, kernel)
    sup = None if support == "global" else "observed"
    finite = delta is not None and data.counts is not None
    visited = data.counts > 0 if data.counts is not None else np.ones(S, dtype=bool)
    per_state_delta = delta / (2 * S) if finite else None
    r_lo = np.empty((S, A))
    r_hi = np.empty((S, A))
    p_lo = np.empty((S, A, S))
    p_hi = np.empty((S, A, S))
    values = data.reward_values
    if method == "closed_form":
        # All visited states at once (causalnav.bounds.batched: the same numbers as the per-state functions).
        from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all

        v = np.flatnonzero(visited)
        n = data.counts[v].astype(int) if data.counts is not None else None
        r_lo[v], r_hi[v] = reward_bounds_all(data.reward_joint[v], values, support=sup, n=n, delta=per_state_delta)
        p_lo[v], p_hi[v] = transition_bounds_all(data.transition_joint[v], support=sup, n=n, delta=per_state_delta)
        u = np.flatnonzero(~visited)
        r_lo[u], r_hi[u] = values.min(), values.max()
        p_lo[u], p_hi[u] = 0.0, 1.0
        return ModelIntervals(r_lo, r_hi, p_lo, p_hi)
    for s in range(S):
        if not visited[s]:
            r_lo[s], r_hi[s] = values.min(), values.max()
            p_lo[s], p_hi[s] = 0.0, 1.0
            continue
        n = int(data.counts[s]) if data.counts is not None else None
        rj, tj = data.reward_joint[s], data.transition_joint[s]
        if method == "lp":
            from causalnav.bounds.lp import lp_reward_bounds, lp_transition_bounds

            if finite:
                raise ValueError("the paper's LP gives plug-in bounds only; use method = 'closed_form' with delta")
            r_lo[s], r_hi[s] = lp_reward_bounds(rj, values, support=sup, state=s)
            p_lo[s], p_hi[s] = lp_transition_bounds(tj, support=sup, state=s)
        elif method == "closed_form":
            r_lo[s], r_hi[s] = reward_bounds(rj, values, support=sup, n=n, delta=per_state_delta)
            p_lo[s], p_hi[s] = transition_bounds(tj, support=sup, n=n, delta=per_state_delta)
        else:
            raise ValueError(f"bounds method must be 'closed_form' or 'lp', got {method!r}")
    return ModelIntervals(r_lo, r_hi, p_lo, p_hi)

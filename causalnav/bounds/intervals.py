"""Causal intervals for every ``(s, a)`` of a tabular problem, from its observational data: the one bounds mechanism.

Every path (exact joints, a sampled demonstrator, a user's dataset, the simulator) goes
through :func:`model_intervals`; what differs between them is data and prior knowledge,
passed as arguments:

- ``support``: the outcomes allowed under ``do(a)`` (see :mod:`causalnav.bounds.causal`);
- ``transition_support``: a per-pair mask of allowed next states from prior knowledge
  (for example the cells a macro-step can reach), built by :func:`transition_support_mask`,
  or the declaration it is built from, :class:`ReachableSupport`, which also serves
  large arenas (successor-list joints, where no (S, A, S) mask is made);
- ``terminal``: absorbing states with value 0 (a goal ends the episode whatever the
  context). The data hold no record from them, so without this their intervals would be
  vacuous (``V_hi = r_max / (1 - gamma)``) and leak into every bound upstream;
- ``delta``: the finite-sample level, split over states by a union bound fixed before the
  data are seen.

A pair never observed (a state without records, or an action the demonstrator never
took there) gets its natural interval: rewards over the whole reward support, next states
over the allowed ones (``p_lo = 0`` unless only one is allowed, ``p_hi = 1``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from causalnav.bounds.causal import Concentration, check_concentration, per_state_level, reward_bounds, transition_bounds
from causalnav.bounds.floor import InfeasibleFloorError
from causalnav.tabular.observational import ObservationalData

Method = Literal["closed_form", "lp"]
SupportName = Literal["observed", "global"]
SUPPORT_NAMES = ("observed", "global")


def check_support_name(support: object) -> None:
    """Refuse a support that is not ``"observed"`` or ``"global"``, naming both.

    The functions here used to read anything but ``"global"`` as ``"observed"``, so ``None`` (which
    means the global support to :func:`~causalnav.bounds.causal.reward_bounds`) silently gave the
    narrower bounds of the observed support.
    """
    if not isinstance(support, str) or support not in SUPPORT_NAMES:
        raise ValueError(f"support must be 'observed' (the outcomes seen at each pair) or 'global' (every outcome), got {support!r}")


@dataclass(frozen=True)
class ModelIntervals:
    """Interval model: every MDP with ``r`` and ``P`` inside these is consistent with the data.

    Attributes:
        r_lo, r_hi: shape (S, A). p_lo, p_hi: shape (S, A, S).
    """

    r_lo: np.ndarray
    r_hi: np.ndarray
    p_lo: np.ndarray
    p_hi: np.ndarray


@dataclass(frozen=True)
class ReachableSupport:
    """Where a move can end, declared before the data: :func:`transition_support_mask`'s inputs, for any arena size.

    Attributes:
        reachable: shape (S, S) bool, a dense array or a scipy sparse matrix
            (:func:`causalnav.tabular.support.support_mask`): ``reachable[s, s2]``, a move from
            ``s`` can end in ``s2``.
        widen_at: shape (S,) bool, states whose outcomes depend on the hidden context: every
            reachable state is allowed there for every action. None: nowhere.
    """

    reachable: object
    widen_at: np.ndarray | None = None

    def mask(self, data: ObservationalData, support: SupportName) -> np.ndarray:
        """The (S, A, S) mask of a dense joint (:func:`transition_support_mask`)."""
        r = self.reachable
        dense = np.asarray(r.toarray() if hasattr(r, "toarray") else r, dtype=bool)
        return transition_support_mask(data, support=support, reachable=dense, widen_at=self.widen_at)


def transition_support_mask(
    data: ObservationalData,
    *,
    support: SupportName,
    reachable: np.ndarray,
    widen_at: np.ndarray | None = None,
) -> np.ndarray:
    """Allowed next states per pair from prior knowledge of where a move can go, shape (S, A, S) bool.

    Args:
        data: the observational joints (their observed next states).
        support: ``"global"``: every reachable state; ``"observed"``: the next states seen
            at ``(s, a)``, and every reachable state for a pair never seen.
        reachable: shape (S, S) bool, ``reachable[s, s2]``: a move from ``s`` can end in
            ``s2`` (e.g. the free cells within a Manhattan radius).
        widen_at: shape (S,) bool, states whose outcomes are known to depend on the hidden
            context (wind cells): there every reachable state is allowed for every action,
            plus anything seen at the state, since the data may not have shown every
            outcome yet. None: nowhere.

    Returns:
        shape (S, A, S) bool, ``mask[s, a, s2]``: ``s2`` is allowed under ``do(a)`` at ``s``.

    Raises:
        ValueError: ``reachable`` is not (S, S), or an unknown support.
    """
    check_support_name(support)
    S, A, _ = data.transition_joint.shape
    reachable = np.asarray(reachable, dtype=bool)
    if reachable.shape != (S, S):
        raise ValueError(f"reachable must have shape ({S}, {S}), got {reachable.shape}")
    if support == "global":
        return np.broadcast_to(reachable[:, None, :], (S, A, S)).copy()
    observed = data.transition_joint > 1e-12  # (S, A, S)
    mask = observed.copy()
    unseen = ~mask.any(axis=2)  # (S, A)
    mask[unseen] = np.broadcast_to(reachable[:, None, :], (S, A, S))[unseen]
    if widen_at is not None:
        widen = np.asarray(widen_at, dtype=bool)
        wide = reachable[widen] | observed[widen].any(axis=1)  # (W, S)
        mask[widen] = wide[:, None, :]
    return mask


def model_intervals(
    data: ObservationalData,
    *,
    method: Method = "closed_form",
    support: SupportName = "observed",
    delta: float | None = None,
    terminal: np.ndarray | None = None,
    transition_support: np.ndarray | None = None,
    behaviour_floor: float = 0.0,
    concentration: Concentration = "chernoff",
) -> ModelIntervals:
    """Reward and transition bounds at every state.

    Args:
        data: exact or estimated joints.
        method: ``"closed_form"`` or the paper's response-function ``"lp"``.
        support: ``"observed"`` (outcomes seen at (s, a)) or ``"global"`` (every reward
            value, every state) for rewards, and for transitions unless
            ``transition_support`` is given.
        delta: with estimated joints, all bounds at all states hold together with
            probability at least ``1 - delta``: every state gets :func:`per_state_level`
            for its reward and for its transition bounds. Ignored for exact joints.
        terminal: shape (S,) bool, absorbing states: reward 0 and a self-loop under every
            action, whatever the data say.
        transition_support: shape (S, A, S) bool, the next states allowed under ``do(a)``
            at ``s`` (see :func:`transition_support_mask`), or a :class:`ReachableSupport`
            (the only form a sparse joint takes); needs ``method = "closed_form"``.
        behaviour_floor: known ``f <= pi(a | s, u)`` for every state, action and context
            (:mod:`causalnav.bounds.floor`); with ``method = "lp"`` the response-type LP.
        concentration: with ``delta`` and no floor, how each reward endpoint's mean is
            bounded: ``"chernoff"`` (never looser) or ``"hoeffding"``
            (:func:`causalnav.bounds.causal.reward_bounds`). Transitions always take Clopper-Pearson.

    Returns:
        :class:`ModelIntervals` with ``r_lo, r_hi`` of shape (S, A) and ``p_lo, p_hi`` of shape
        (S, A, S); for a sparse (large-arena) joint, ``p_lo`` and ``p_hi`` are one
        :class:`~causalnav.bounds.value.SuccessorIntervals` on successor lists.

    Raises:
        ValueError: an unknown method or support, ``delta`` outside (0, 1), the LP with ``delta`` or with a
            support mask, or masks of the wrong shape.
        causalnav.bounds.floor.InfeasibleFloorError: the data at some state contradict the
            floor; the message names the state index and the action.
    """
    if method not in ("closed_form", "lp"):
        raise ValueError(f"bounds method must be 'closed_form' or 'lp', got {method!r}")
    check_support_name(support)
    check_concentration(concentration)
    if delta is not None and not 0.0 < delta < 1.0:
        # Checked here, not only per state: each state gets delta / (2 S), which lies in (0, 1) for a delta of
        # up to 2 S, and the guarantee "all bounds with probability 1 - delta" would then say nothing.
        raise ValueError(f"delta must lie in (0, 1) (all bounds hold together with probability at least 1 - delta), got {delta}")
    S, A, _ = data.reward_joint.shape
    if not isinstance(data.transition_joint, np.ndarray):
        # A sparse (large-arena) joint: intervals on successor lists, one object for p_lo and p_hi
        # (causalnav.bounds.batched). Pairs without records need the declared support.
        if method == "lp":
            raise ValueError("the paper's LP (bounds.method = 'lp') is not available on successor lists; use method = 'closed_form'")
        if transition_support is not None and not isinstance(transition_support, ReachableSupport):
            raise ValueError("a sparse (large-arena) joint takes its transition support as a ReachableSupport, not an (S, A, S) mask")
        from causalnav.bounds.batched import successor_intervals

        prior = transition_support
        r_lo, r_hi, kernel = successor_intervals(data, support=support, delta=delta, terminal=terminal,
                                                 reachable=None if prior is None else prior.reachable,
                                                 widen_at=None if prior is None else prior.widen_at,
                                                 behaviour_floor=behaviour_floor, concentration=concentration)
        return ModelIntervals(r_lo, r_hi, kernel, kernel)
    if isinstance(transition_support, ReachableSupport):
        transition_support = transition_support.mask(data, support)
    finite = delta is not None and data.counts is not None
    if method == "lp" and finite:
        raise ValueError("the paper's LP gives plug-in bounds only; use method = 'closed_form' with delta")
    if transition_support is not None:
        transition_support = np.asarray(transition_support, dtype=bool)
        if transition_support.shape != (S, A, S):
            raise ValueError(f"transition_support must have shape ({S}, {A}, {S}), got {transition_support.shape}")
        if method != "closed_form":
            raise ValueError("a transition support mask needs bounds.method = 'closed_form'")
    terminal = np.zeros(S, dtype=bool) if terminal is None else np.asarray(terminal, dtype=bool)
    if terminal.shape != (S,):
        raise ValueError(f"terminal must have shape ({S},), got {terminal.shape}")

    sup = None if support == "global" else "observed"
    visited = data.counts > 0 if data.counts is not None else np.ones(S, dtype=bool)
    level = per_state_level(delta, S) if finite else None
    values = data.reward_values
    r_lo = np.empty((S, A))
    r_hi = np.empty((S, A))
    p_lo = np.empty((S, A, S))
    p_hi = np.empty((S, A, S))
    if method == "closed_form" and transition_support is None and not behaviour_floor:
        # All visited states at once (causalnav.bounds.batched: the same numbers as the per-state functions).
        from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all

        v = np.flatnonzero(visited & ~terminal)
        n = data.counts[v].astype(int) if data.counts is not None else None
        if v.size:
            r_lo[v], r_hi[v] = reward_bounds_all(data.reward_joint[v], values, support=sup, n=n, delta=level,
                                                 concentration=concentration)
            p_lo[v], p_hi[v] = transition_bounds_all(data.transition_joint[v], support=sup, n=n, delta=level)
        u = np.flatnonzero(~visited & ~terminal)
        r_lo[u], r_hi[u] = values.min(), values.max()
        p_lo[u], p_hi[u] = (0.0 if S > 1 else 1.0), 1.0
        for g in np.flatnonzero(terminal):
            r_lo[g] = r_hi[g] = 0.0
            p_lo[g] = p_hi[g] = 0.0
            p_lo[g, :, g] = p_hi[g, :, g] = 1.0
        return ModelIntervals(r_lo, r_hi, p_lo, p_hi)
    for s in range(S):
        if terminal[s]:
            r_lo[s] = r_hi[s] = 0.0
            p_lo[s] = p_hi[s] = 0.0
            p_lo[s, :, s] = p_hi[s, :, s] = 1.0
            continue
        t_sup = sup if transition_support is None else transition_support[s]
        if not visited[s]:
            # No record at s: the natural interval over the supports.
            r_lo[s], r_hi[s] = values.min(), values.max()
            allowed = np.ones((A, S), dtype=bool) if transition_support is None else transition_support[s]
            single = allowed.sum(axis=1, keepdims=True) == 1
            p_lo[s] = (allowed & single).astype(float)
            p_hi[s] = allowed.astype(float)
            continue
        n = int(data.counts[s]) if data.counts is not None else None
        rj, tj = data.reward_joint[s], data.transition_joint[s]
        f = behaviour_floor
        if method == "lp":
            from causalnav.bounds import floor as floor_lp
            from causalnav.bounds import lp as paper_lp

            if f:
                r_lo[s], r_hi[s] = floor_lp.type_lp_reward_bounds(rj, values, support=sup, behaviour_floor=f, state=s)
                p_lo[s], p_hi[s] = floor_lp.type_lp_transition_bounds(tj, support=sup, behaviour_floor=f, state=s)
            else:
                r_lo[s], r_hi[s] = paper_lp.lp_reward_bounds(rj, values, support=sup, state=s)
                p_lo[s], p_hi[s] = paper_lp.lp_transition_bounds(tj, support=sup, state=s)
        else:
            try:
                r_lo[s], r_hi[s] = reward_bounds(rj, values, support=sup, n=n, delta=level, behaviour_floor=f,
                                                 concentration=concentration)
                p_lo[s], p_hi[s] = transition_bounds(tj, support=t_sup, n=n, delta=level, behaviour_floor=f)
            except InfeasibleFloorError as exc:
                raise exc.at_state(s) from None
    return ModelIntervals(r_lo, r_hi, p_lo, p_hi)


def unobserved_pairs(data: ObservationalData, terminal: np.ndarray | None = None) -> np.ndarray:
    """The non-terminal pairs ``(s, a)`` with no record: their bounds are the natural intervals.

    Args:
        data: the observational joints (and, for sampled data, the per-state record counts).
        terminal: shape (S,) bool, absorbing states, never reported; None: none.

    Returns:
        shape (S, A) bool, true where ``(s, a)`` has no record and ``s`` is not terminal.
    """
    seen = data.action_probs() > 0
    if data.counts is not None:
        seen &= (data.counts > 0)[:, None]
    out = ~seen
    if terminal is not None:
        out[np.asarray(terminal, dtype=bool)] = False
    return out

"""The closed-form causal bounds of :mod:`causalnav.bounds.causal` for many states at once.

:func:`reward_bounds_all` and :func:`transition_bounds_all` return, row for row, what
:func:`~causalnav.bounds.causal.reward_bounds` and
:func:`~causalnav.bounds.causal.transition_bounds` return for each state (the tests check
this on random inputs), in a few array operations instead of a Python loop over states.

A state's outcomes may be listed on padded successor lists: ``joint[s, a, k]`` is the
mass of outcome ``k`` of state ``s`` and ``valid[s, k]`` says which of the ``K`` slots are
outcomes of that state (the rest is padding). A dense problem is the case ``K = S`` with
every slot valid.
"""

from __future__ import annotations

import numpy as np

from causalnav.bounds.causal import MASS_TOL, Concentration, check_concentration, check_finite_sample, check_reward_values, clopper_pearson, finite_sample_endpoints, per_state_level


def _fold(op, x: np.ndarray) -> np.ndarray:
    """``op.reduce(x, axis=-1)`` slice by slice: numpy reduces a short last axis slowly (several times here)."""
    if x.shape[-1] > 16:
        return op.reduce(x, axis=-1)
    out = x[..., 0].copy()
    for j in range(1, x.shape[-1]):
        op(out, x[..., j], out=out)
    return out


def _clip(x: np.ndarray, lo, hi) -> np.ndarray:
    return np.minimum(np.maximum(x, lo), hi)


def _check_joints(joint: np.ndarray, name: str, valid: np.ndarray | None) -> np.ndarray:
    joint = np.asarray(joint, dtype=float)
    if joint.ndim != 3:
        raise ValueError(f"{name} must have shape (S, A, Y), got {joint.shape}")
    if not np.isfinite(joint).all() or (joint < -MASS_TOL).any():
        s = int(np.argwhere(~np.isfinite(joint) | (joint < -MASS_TOL))[0, 0])
        raise ValueError(f"{name} at state {s} must be finite and non-negative")
    if valid is not None and (np.abs(joint) > MASS_TOL)[~np.broadcast_to(valid[:, None, :], joint.shape)].any():
        s = int(np.argwhere((np.abs(joint) > MASS_TOL) & ~valid[:, None, :])[0, 0])
        raise ValueError(f"{name} at state {s} puts mass on a padding slot (valid is false there)")
    total = _fold(np.add, _fold(np.add, joint))
    bad = np.abs(total - 1.0) > 1e-6
    if bad.any():
        s = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} at state {s} must sum to one over actions and outcomes (it sums to {total[s]:.6g})")
    return np.maximum(joint, 0.0)


def _resolve_supports(joint: np.ndarray, support, valid: np.ndarray | None) -> np.ndarray:
    """Boolean masks of allowed outcomes, shape (S, A, Y), as :func:`causal.resolve_support` state by state."""
    S, A, Y = joint.shape
    alphabet = np.ones((S, 1, Y), dtype=bool) if valid is None else valid[:, None, :]
    if support is None:
        return np.broadcast_to(alphabet, (S, A, Y)).copy()
    if isinstance(support, str):
        if support != "observed":
            raise ValueError(f"support must be None, 'observed' or a boolean mask, got {support!r}")
        mask = (joint > MASS_TOL) & alphabet
        unseen = ~_fold(np.logical_or, mask)
        mask = np.where(unseen[:, :, None], alphabet, mask)
        return mask
    mask = np.asarray(support, dtype=bool)
    if mask.ndim == 2 and S == A and mask.shape == (A, Y):
        # Per action or per state? Broadcasting would read it per action, whatever the caller meant.
        raise ValueError(f"a support mask of shape {mask.shape} is ambiguous with {S} states and {A} actions: per action (A, Y) or per "
                         f"state (S, Y); pass the (S, A, Y) mask, np.broadcast_to(mask[None], ...) per action or "
                         f"np.broadcast_to(mask[:, None], ...) per state, with shape ({S}, {A}, {Y})")
    if mask.shape in ((Y,), (A, Y), (S, A, Y)):
        mask = np.broadcast_to(mask, (S, A, Y)).copy()
    elif mask.shape == (S, Y):
        mask = np.broadcast_to(mask[:, None, :], (S, A, Y)).copy()
    else:
        raise ValueError(f"support mask must have shape ({Y},), ({A}, {Y}), ({S}, {Y}) or ({S}, {A}, {Y}), got {mask.shape}")
    empty = ~_fold(np.logical_or, mask)
    if empty.any():
        s, a = np.argwhere(empty)[0]
        raise ValueError(f"support mask allows no outcome at state {s} for action index {a}: every action needs at least one allowed outcome")
    return mask


def _check_outside(joint: np.ndarray, mask: np.ndarray, name: str) -> None:
    outside = (joint > 1e-9) & ~mask
    if outside.any():
        s, a, y = np.argwhere(outside)[0]
        raise ValueError(f"{name} at state {s}: outcome {y} has observed mass {joint[s, a, y]:.3g} under action index {a} but the support excludes it; "
                         "an outcome the data show is possible under do(a), so allow it in the mask (or use support='observed')")


def _per_state(n, S: int) -> np.ndarray | None:
    if n is None:
        return None
    n = np.broadcast_to(np.asarray(n), (S,)).astype(np.int64)
    return n


def reward_bounds_all(
    joint: np.ndarray,
    values: np.ndarray,
    *,
    support=None,
    n: np.ndarray | int | None = None,
    delta: float | None = None,
    concentration: Concentration = "chernoff",
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`causalnav.bounds.causal.reward_bounds` at every state.

    Args:
        joint: shape (S, A, R), ``joint[s] = P(A = a, r = values[j] | s)``.
        values: shape (R,), the reward alphabet (shared by every state).
        support: ``None``, ``"observed"`` or a boolean mask of shape (R,), (A, R), (S, R) or (S, A, R)
            (a two-dimensional mask when ``S = A`` is refused as ambiguous: give (S, A, R)).
        n: records per state, shape (S,) or one number; needed with ``delta``.
        delta: per-state failure probability (each state's bounds hold together with
            probability at least ``1 - delta``, as in ``reward_bounds``).
        concentration: as in ``reward_bounds``.

    Returns:
        ``(lo, hi)``, each shape (S, A).
    """
    joint = _check_joints(joint, "reward joint", None)
    check_concentration(concentration)
    S, A, R = joint.shape
    values = check_reward_values(values, R)
    mask = _resolve_supports(joint, support, None)
    _check_outside(joint, mask, "reward joint")
    v_min = _fold(np.minimum, np.where(mask, values, np.inf))
    v_max = _fold(np.maximum, np.where(mask, values, -np.inf))
    p_a = _fold(np.add, joint)
    mean = joint @ values
    lo = mean + (1.0 - p_a) * v_min
    hi = mean + (1.0 - p_a) * v_max
    if delta is not None:
        check_finite_sample(n, delta, joint)
        counts = _per_state(n, S)
        seen = counts > 0
        f_lo, f_hi = finite_sample_endpoints(joint, values, mask, v_min, v_max, np.maximum(counts, 1)[:, None], delta / (2 * A),
                                             concentration)
        lo = np.where(seen[:, None], f_lo, v_min)
        hi = np.where(seen[:, None], f_hi, v_max)
    lo = _clip(lo, v_min, v_max)
    hi = _clip(hi, v_min, v_max)
    return lo, np.maximum(hi, lo)


def transition_bounds_all(
    joint: np.ndarray,
    *,
    valid: np.ndarray | None = None,
    support=None,
    n: np.ndarray | int | None = None,
    delta: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`causalnav.bounds.causal.transition_bounds` at every state.

    Args:
        joint: shape (S, A, K), ``joint[s, a, k] = P(A = a, S' = outcome k of s | s)``.
        valid: shape (S, K), which slots are outcomes of each state (default: all); padding
            slots get ``lo = hi = 0`` and do not count as outcomes (for the ``None``
            support, the fallback of ``"observed"``, and the finite-sample union bound).
        support: ``None``, ``"observed"`` or a boolean mask of shape (K,), (A, K), (S, K) or (S, A, K)
            (a two-dimensional mask when ``S = A`` is refused as ambiguous: give (S, A, K)).
        n, delta: as in :func:`reward_bounds_all`.

    Returns:
        ``(lo, hi)``, each shape (S, A, K); outside the support (and on padding) both are 0.
    """
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
    joint = _check_joints(joint, "transition joint", valid)
    S, A, K = joint.shape
    if valid is not None and valid.shape != (S, K):
        raise ValueError(f"valid must have shape ({S}, {K}), got {valid.shape}")
    mask = _resolve_supports(joint, support, valid)
    if valid is not None:
        mask &= valid[:, None, :]
    _check_outside(joint, mask, "transition joint")
    single = (_fold(np.add, mask.astype(np.int8)) == 1)[:, :, None] & mask
    p_a = _fold(np.add, joint)[:, :, None]
    if delta is None:
        lo = joint + (1.0 - p_a) * single
        hi = joint + (1.0 - p_a) * mask
    else:
        check_finite_sample(n, delta, joint)
        counts = _per_state(n, S)
        seen = counts > 0
        n_endpoints = 2 * _fold(np.add, _fold(np.add, mask.astype(np.int64)))
        level = (delta / np.maximum(n_endpoints, 1))[:, None, None]
        nn = np.maximum(counts, 1)[:, None, None]
        count_ak = np.rint(joint * nn)
        count_other = np.rint((p_a - joint) * nn)
        lo_mass, _ = clopper_pearson(count_ak, nn, level)
        other_lo, _ = clopper_pearson(count_other, nn, level)
        lo = np.where(single, 1.0, lo_mass)
        hi = np.where(mask, 1.0 - other_lo, 0.0)
        lo = np.where(seen[:, None, None], lo, single.astype(float))
        hi = np.where(seen[:, None, None], hi, mask.astype(float))
    lo = np.where(mask, _clip(lo, 0.0, 1.0), 0.0)
    hi = np.where(mask, _clip(hi, 0.0, 1.0), 0.0)
    return lo, np.maximum(hi, lo)


__all__ = ["floor_bounds_all", "reward_bounds_all", "transition_bounds_all"]


def successor_intervals(data, *, support: str = "observed", delta: float | None = None, reachable=None,
                        widen_at: np.ndarray | None = None, terminal: np.ndarray | None = None,
                        behaviour_floor: float = 0.0, concentration: Concentration = "chernoff"):
    """All-pairs closed-form intervals of observational data whose transition joint is sparse (S * A, S).

    Each state's outcome alphabet is the set of next states seen at it (under any action),
    together with the states ``reachable`` from it when that prior is given, so the
    intervals come on successor lists and no (S, A, S) array is made. The numbers are those
    of :func:`causalnav.bounds.model_intervals` on the dense joint, with
    ``transition_support = transition_support_mask(data, support="observed", reachable=reachable, widen_at=widen_at)``
    when ``reachable`` is given (a pair without records: every reachable state; a state in
    ``widen_at``: every reachable or seen state for every action), and without a mask otherwise.

    Args:
        data: :class:`~causalnav.tabular.observational.ObservationalData` with a sparse
            ``transition_joint``.
        support: ``"observed"`` only: under ``"global"`` every state is an outcome everywhere.
        delta: as in ``model_intervals`` (each state gets ``delta / (2 S)``).
        reachable: sparse or dense (S, S) bool, where a move from each state can end
            (:func:`causalnav.tabular.support.support_mask`); needed when some pair has no record.
        widen_at: shape (S,) bool, states whose outcomes depend on the hidden context (see
            :func:`~causalnav.bounds.intervals.transition_support_mask`); needs ``reachable``.
        terminal: shape (S,) bool, absorbing states: reward 0 and a self-loop, whatever the data say.
        behaviour_floor: known ``f <= pi(a | s, u)`` (:mod:`causalnav.bounds.floor`), applied
            at every state with records on its own alphabet, as ``model_intervals`` does on
            the dense joint (a state without records keeps the natural interval).
        concentration: how finite-sample reward endpoints are bounded, as in ``reward_bounds``.

    Returns:
        ``(r_lo, r_hi, kernel)``: shape (S, A) each, and a
        :class:`~causalnav.bounds.value.SuccessorIntervals`.

    Raises:
        ValueError: ``support="global"``, or, without ``reachable``, a state without records
            or an action never seen at a state (their intervals would be vacuous over every
            state, which successor lists cannot hold).
        causalnav.bounds.floor.InfeasibleFloorError: the data at some state contradict the
            floor; the message names the state index and the action.
    """
    import scipy.sparse as sp

    from causalnav.bounds.value import SuccessorIntervals

    if support != "observed":
        raise ValueError("support = 'global' makes every state an outcome of every move; with a sparse (large-arena) "
                         "joint use support = 'observed'")
    S, A, _ = data.reward_joint.shape
    terminal = np.zeros(S, dtype=bool) if terminal is None else np.asarray(terminal, dtype=bool)
    if widen_at is not None and reachable is None:
        raise ValueError("widen_at needs reachable (the states a move can reach)")
    tj = sp.coo_matrix(data.transition_joint)
    finite = delta is not None and data.counts is not None
    live = ~terminal
    if reachable is None:
        if data.counts is not None and (data.counts[live] <= 0).any():
            s = int(np.flatnonzero((data.counts <= 0) & live)[0])
            raise ValueError(f"state {s} has no records, so without a declared support its transition bounds are vacuous "
                             f"over all {S} states; declare where a move can end (bounds.support_radius, or "
                             "causalnav.tabular.support.support_mask) or give every state data")
        unseen = (data.action_probs() <= 0) & live[:, None]
        if unseen.any():
            s, a = np.argwhere(unseen)[0]
            raise ValueError(f"action index {a} was never taken at state {s}, so without a declared support its transition "
                             f"bounds are vacuous over all {S} states; declare where a move can end (bounds.support_radius) "
                             "or give every (state, action) data")
    keep = tj.data > 0
    row, col, val = tj.row[keep].astype(np.int64), tj.col[keep].astype(np.int64), tj.data[keep]
    state, action = row // A, row % A
    # Each state's alphabet: its distinct next states (and reachable ones), sorted, padded with the state itself.
    pair = state * S + col
    if reachable is not None:
        near = sp.coo_matrix(reachable)
        near_pair = near.row.astype(np.int64) * S + near.col.astype(np.int64)
        pair = np.concatenate([pair, near_pair])
    pair = np.unique(pair)
    p_state, p_col = pair // S, pair % S
    size = np.bincount(p_state, minlength=S)
    K = max(int(size.max()) if S else 1, 1)
    first = np.concatenate([[0], np.cumsum(size)[:-1]])
    slot_of_pair = np.arange(len(pair)) - first[p_state]
    alphabet = np.repeat(np.arange(S)[:, None], K, axis=1)
    alphabet[p_state, slot_of_pair] = p_col
    valid = np.zeros((S, K), dtype=bool)
    valid[p_state, slot_of_pair] = True
    slot = slot_of_pair[np.searchsorted(pair, state * S + col)]
    joint = np.zeros((S, A, K))
    np.add.at(joint, (state, action, slot), val)
    mask = "observed"
    if reachable is not None:
        # transition_support_mask on successor lists: a pair's seen outcomes; a pair never seen, every
        # reachable state; a widened state, every reachable or seen state under every action.
        near_slot = np.zeros((S, K), dtype=bool)
        near_slot[near.row, slot_of_pair[np.searchsorted(pair, near_pair)]] = True
        seen_out = joint > 1e-12
        mask = np.where(seen_out.any(axis=2, keepdims=True), seen_out, near_slot[:, None, :])
        if widen_at is not None:
            wide = np.asarray(widen_at, dtype=bool)
            mask[wide] = (near_slot[wide] | seen_out[wide].any(axis=1))[:, None, :]
    per_state_delta = per_state_level(delta, S) if finite else None
    # States with records at once; a state without any gets the natural interval, as in model_intervals.
    v = np.flatnonzero(data.counts > 0) if data.counts is not None else np.arange(S)
    n = data.counts[v].astype(int) if data.counts is not None else None
    values = data.reward_values
    r_lo, r_hi = np.full((S, A), float(values.min())), np.full((S, A), float(values.max()))
    if isinstance(mask, str):
        lo, hi = np.zeros((S, A, K)), np.zeros((S, A, K))
        v_mask = mask
    else:
        allowed = mask & valid[:, None, :]
        lo = (allowed & (allowed.sum(axis=2, keepdims=True) == 1)).astype(float)
        hi = allowed.astype(float)
        v_mask = mask[v]
    if v.size and behaviour_floor:
        w = v[~terminal[v]]  # absorbing states are set below; the data there (a single action, say) say nothing
        # The observed support within each state's alphabet (its padding is never an outcome), or the declared one.
        t_mask = _resolve_supports(joint[w], "observed", valid[w]) if isinstance(mask, str) else mask[w] & valid[w, None, :]
        r_lo[w], r_hi[w], lo[w], hi[w] = floor_bounds_all(
            data.reward_joint[w], values, _resolve_supports(data.reward_joint[w], "observed", None), joint[w], t_mask,
            behaviour_floor, n=None if n is None else n[~terminal[v]], delta=per_state_delta, states=w)
    elif v.size:
        r_lo[v], r_hi[v] = reward_bounds_all(data.reward_joint[v], values, support="observed", n=n, delta=per_state_delta,
                                             concentration=concentration)
        lo[v], hi[v] = transition_bounds_all(joint[v], valid=valid[v], support=v_mask, n=n, delta=per_state_delta)
    succ = np.ascontiguousarray(np.broadcast_to(alphabet[:, None, :], (S, A, K)))
    if terminal.any():
        g = np.flatnonzero(terminal)
        r_lo[g] = r_hi[g] = 0.0
        lo[g] = hi[g] = 0.0
        succ[g] = g[:, None, None]
        lo[g, :, 0] = hi[g, :, 0] = 1.0
    return r_lo, r_hi, SuccessorIntervals(succ, lo, hi)


def floor_bounds_all(reward_joint: np.ndarray, values: np.ndarray, reward_mask: np.ndarray, transition_joint: np.ndarray,
                     transition_mask: np.ndarray, behaviour_floor: float, *, n: np.ndarray | None = None,
                     delta: float | None = None, states: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The behaviour floor's reward and transition bounds at many states at once.

    The numbers of :func:`causalnav.bounds.causal.reward_bounds` and
    :func:`~causalnav.bounds.causal.transition_bounds` with ``behaviour_floor`` at each state
    (:mod:`causalnav.bounds.floor`: the fractional knapsack over ``M_a`` for rewards, the
    coordinate extremes of ``M_a`` for transitions), with numpy over the states instead of
    a Python loop: on large arenas the loop cost more than all the other bounds together.

    Args:
        reward_joint: shape (V, A, R); values: shape (R,); reward_mask: shape (V, A, R), the resolved support.
        transition_joint: shape (V, A, K); transition_mask: shape (V, A, K), the resolved support.
        behaviour_floor: ``f`` in ``(0, 1 / A]``.
        n: records per state, shape (V,); with ``delta`` (each state's reward and transition
            bounds hold together with probability at least ``1 - delta`` each, as per state).
        states: labels of the V states for error messages (default 0..V-1).

    Returns:
        ``(r_lo, r_hi, p_lo, p_hi)``: shape (V, A) twice, then (V, A, K) twice.

    Raises:
        causalnav.bounds.floor.InfeasibleFloorError: the data at some state contradict the floor:
            the first such state, with the message the per-state functions give.
    """
    from causalnav.bounds.floor import check_behaviour_floor, coordinate_extremes, interventional_ends, joint_box, reward_ends

    rj = _check_joints(reward_joint, "reward joint", None)
    tj = _check_joints(transition_joint, "transition joint", None)
    _check_outside(rj, reward_mask, "reward joint")
    _check_outside(tj, transition_mask, "transition joint")
    V, A, _ = rj.shape
    f = check_behaviour_floor(behaviour_floor, A)
    values = check_reward_values(values, rj.shape[2])
    counts = _per_state(n, V)
    rL, rU = joint_box(rj, reward_mask, n=counts, delta=delta)
    tL, tU = joint_box(tj, transition_mask, n=counts, delta=delta)
    c = 1.0 - (A - 1) * f
    bad = np.zeros(V, dtype=bool)
    for L, U in ((rL, rU), (tL, tU)):
        bad |= ((U.sum(axis=2) < f - 1e-9) | (L.sum(axis=2) > c + 1e-9)).any(axis=1)
    if bad.any():
        # The first state the per-state loop would stop at, with its exact message.
        from causalnav.bounds.causal import reward_bounds, transition_bounds
        from causalnav.bounds.floor import InfeasibleFloorError

        j = int(np.flatnonzero(bad)[0])
        k = None if counts is None else int(counts[j])
        label = j if states is None else int(states[j])
        try:
            reward_bounds(rj[j], values, support=reward_mask[j], n=k, delta=delta, behaviour_floor=f)
            transition_bounds(tj[j], support=transition_mask[j], n=k, delta=delta, behaviour_floor=f)
        except InfeasibleFloorError as exc:
            raise exc.at_state(label) from None
        raise AssertionError(f"state {label}: the batched floor check and the per-state one disagree")  # pragma: no cover
    r_lo, r_hi = reward_ends(values, *interventional_ends(rL, rU, reward_mask, f), reward_mask)
    p_lo, p_hi = coordinate_extremes(*interventional_ends(tL, tU, transition_mask, f), transition_mask)
    return r_lo, r_hi, p_lo, p_hi

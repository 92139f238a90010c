"""Value bounds that couple the reward and the next state: the causal bounds on their joint law under ``do(a)``.

The rest of :mod:`causalnav.bounds` bounds ``E[r | s, do(a)]`` and ``P(s' | s, do(a))`` each
on its own, and interval value iteration then takes the worst case of each separately::

    Q_hi(s, a) = r_hi(s, a) + gamma * max_{p in P(s, a)} p . V_hi

The two worst cases need not be compatible: where the reward depends on the next state
(a payout for entering the goal, whose value is then 0), the law that gives the highest
reward and the one that leads to the most valuable next state may put the demonstrator's
unexplained mass on different outcomes. Bounding the outcome ``Y = (s', r)`` as one
variable removes that slack. At one state ``Y`` is just another outcome of the graph
``U -> A``, ``U -> Y``, ``A -> Y``, so :mod:`causalnav.bounds.floor` applies unchanged: the
laws ``mu_a`` of ``Y`` under ``do(a)`` that the data allow are the interval simplex

    M_a = { mu :  P(a, .) / c  <=  mu  <=  min(P(a, .) / f, 1),  sum mu = 1,  mu = 0 off the support }

(``f`` the behaviour floor, ``c = 1 - (A - 1) f``; ``f = 0`` gives Manski's natural bounds
``mu >= P(a, .)``), a product over actions, and with per-step contexts a product over
states too. Interval value iteration over these sets is exact (the set is
``(s, a)``-rectangular)::

    Q_hi(s, a) = max_{mu in M_a(s)} sum_{(s', r)} mu(s', r) (r + gamma V_hi(s'))

and the same with ``min`` and ``V_lo`` for ``Q_lo``: the sorted greedy step of the
transition bounds (:func:`causalnav.bounds.value.extreme_expectation`) over the outcome
values ``r + gamma V(s')``.
These bounds are never looser than the separate ones on the same exact data (the separate
sets are the margins of ``M_a``, and a max over a product of margins is at least the max
over the joint) and are attained by a model in the set (``tests/test_bounds_coupled.py``).

Finite samples: the box on the joint ``P(a, s', r | s)`` is Clopper-Pearson per cell,
as for each margin (:func:`causalnav.bounds.floor.joint_box`). Where the finite-sample
boxes of the margins are tighter (fewer cells share the level), the backup also takes the
separate bound, a valid bound on the same event, so the result is never looser than either.

Supports: with ``support = "observed"`` the outcomes allowed under ``do(a)`` are the
``(s', r)`` seen together at ``(s, a)``, the same assumption as for each margin (every
action has positive probability under every context), and where the transition support
allows a next state never seen at the pair (prior knowledge, or a pair without records),
that next state with every reward allowed at the pair. With ``"global"`` every allowed
next state goes with every reward value.

Large arenas: the joint is sparse (``S * A`` rows of ``S * R`` next-state and reward
cells), and the transition bounds are on successor lists; :func:`listed_outcomes` reads the
joint onto those lists (``S * A * K * R`` entries, ``K`` successors per pair), and the rest
is the same on the list's slots, with ``outcome_index`` saying which ``y = s' * R + j`` a
slot is.
"""

from __future__ import annotations

import numpy as np

from causalnav.bounds.floor import check_behaviour_floor, interventional_box, interventional_ends, joint_box
from causalnav.bounds.intervals import check_support_name
from causalnav.bounds.value import SuccessorIntervals, ValueBounds, as_successor_intervals, extreme_expectation, outer_bounds

#: The largest joint the coupled bounds take (S * A * S * R entries, or S * A * K * R on successor lists): 10^8 bytes of floats per array.
MAX_OUTCOME_CELLS = 12_500_000


def listed_outcomes(outcome_matrix, succ: np.ndarray, n_rewards: int, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A sparse joint of next state and reward read onto successor lists.

    Args:
        outcome_matrix: scipy.sparse, shape (S * A, S * R), row ``s * A + a``, column ``s' * R + j``
            (:attr:`causalnav.tabular.observational.ObservationalData.outcome_joint`).
        succ: shape (S, A, K), the successor lists of the transition bounds.
        n_rewards: R.
        allowed: shape (S, A, K) bool, the slots that hold a successor (``hi > 0``); padding slots
            (which may repeat a real successor's index) get no mass.

    Returns:
        ``(joint, outcome_index)``: shape (S, A, K, R), ``P(a, succ[s, a, k], values[j] | s)``, and
        shape (S, A, K * R), the flat outcome ``y = s' * R + j`` of each slot and reward value.

    Raises:
        ValueError: the joint has mass outside the lists (the lists must hold every observed successor).
    """
    S, A, K = succ.shape
    R = int(n_rewards)
    index = succ[..., None] * R + np.arange(R)  # (S, A, K, R)
    rows = np.broadcast_to(np.arange(S * A).reshape(S, A, 1, 1), index.shape)
    csr = outcome_matrix.tocsr()
    joint = np.where(allowed[..., None], np.asarray(csr[rows.ravel(), index.ravel()]).reshape(index.shape), 0.0)
    # Each pair's slots must carry all of its mass: a successor outside its list would be dropped silently.
    row_mass = np.asarray(csr.sum(axis=1)).reshape(S, A)
    lost = np.abs(row_mass - joint.sum(axis=(2, 3))) > 1e-9
    if lost.any():
        s, a = (int(x) for x in np.argwhere(lost)[0])
        raise ValueError(f"state {s}, action {a}: the joint of next state and reward has mass on a successor outside "
                         "the transition bounds' list")
    return joint, index.reshape(S, A, K * R)


def outcome_support(
    outcome_joint: np.ndarray,
    transition_allowed: np.ndarray,
    *,
    support: str,
) -> np.ndarray:
    """The joint outcomes ``(s', r)`` allowed under ``do(a)`` at every pair, shape (S, A, S, R) bool.

    Args:
        outcome_joint: shape (S, A, S, R), ``P(a, s', r | s)`` (exact or plug-in); or (S, A, K, R)
            on successor lists (:func:`listed_outcomes`), with the same shape of ``transition_allowed``.
        transition_allowed: shape (S, A, S) bool, the next states the transition bounds allow
            (``p_hi > 0``): the observed ones, or what prior knowledge or a pair without
            records widens them to.
        support: ``"observed"`` or ``"global"`` (see the module docstring).
    """
    check_support_name(support)
    seen = outcome_joint > 1e-12  # (S, A, S, R)
    if support == "global":
        rewards = np.ones(seen.shape[:2] + seen.shape[3:], dtype=bool)  # (S, A, R)
    else:
        rewards = seen.any(axis=2)
        rewards[~rewards.any(axis=-1)] = True  # a pair without records: any reward value
    product = transition_allowed[..., None] & rewards[:, :, None, :]
    if support == "global":
        return product
    # A next state seen at the pair keeps the rewards seen with it; one allowed but never seen there
    # (prior knowledge, or a pair without records) may come with any reward allowed at the pair.
    unseen_successor = transition_allowed & ~seen.any(axis=3)  # (S, A, S)
    return (seen & transition_allowed[..., None]) | (product & unseen_successor[..., None])


def outcome_box(
    outcome_joint: np.ndarray,
    mask: np.ndarray,
    *,
    behaviour_floor: float = 0.0,
    counts: np.ndarray | None = None,
    level: float | None = None,
    terminal: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ends of every ``M_a(s)`` on the joint outcome, flattened to ``Y = S * R`` outcomes ``y = s' * R + j``.

    Args:
        outcome_joint: shape (S, A, S, R), ``P(a, s', r | s)``; or (S, A, K, R) on successor lists
            (:func:`listed_outcomes`), flattened to ``Y = K * R`` slots in the same order.
        mask: the joint's shape, bool, from :func:`outcome_support`.
        behaviour_floor: ``f``.
        counts: records per state, shape (S,), for finite-sample boxes (with ``level``).
        level: each state's box holds with probability at least ``1 - level``.
        terminal: shape (S,) bool; their rows are left empty (their values are fixed at 0).

    Returns:
        ``(m_lo, m_hi)``, each shape (S, A, Y).

    Raises:
        InfeasibleFloorError: a state's box admits no demonstrator obeying the floor (the message names the state).
    """
    S, A, S2, R = outcome_joint.shape
    joint = outcome_joint.reshape(S, A, S2 * R)
    flat = mask.reshape(S, A, S2 * R)
    if terminal is not None:
        flat = flat & ~np.asarray(terminal, dtype=bool)[:, None, None]
    f = check_behaviour_floor(behaviour_floor, A)
    finite = level is not None and counts is not None
    L, U = joint_box(joint, flat, n=counts if finite else None, delta=level if finite else None)
    visited = np.ones(S, dtype=bool) if counts is None else np.asarray(counts) > 0
    if f > 0:
        c = 1.0 - (A - 1) * f
        live = visited & flat.any(axis=(1, 2))
        bad = live & ((U.sum(axis=2) < f - 1e-9) | (L.sum(axis=2) > c + 1e-9)).any(axis=1)
        if bad.any():  # the first such state, with the per-state message (interventional_box raises it)
            s = int(np.flatnonzero(bad)[0])
            interventional_box(L[s], U[s], flat[s], f, plug_in=joint[s], finite=finite, state=s)
            raise AssertionError(f"state {s}: the joint's floor check and the per-state one disagree")  # pragma: no cover
    m_lo, m_hi = interventional_ends(L, U, flat, f)
    # A state without records: any law on the support (the floor says nothing about unseen data).
    m_lo[~visited] = 0.0
    m_hi[~visited] = flat[~visited].astype(float)
    return m_lo, m_hi


def coupled_value_iteration(
    m_lo: np.ndarray,
    m_hi: np.ndarray,
    reward_values: np.ndarray,
    gamma: float,
    *,
    terminal: np.ndarray,
    separate: tuple[np.ndarray, np.ndarray, SuccessorIntervals] | None = None,
    outcome_index: np.ndarray | None = None,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> ValueBounds:
    """Bounds on ``V*`` and ``Q*`` over every model whose joint outcome laws lie in the boxes.

    Args:
        m_lo, m_hi: shape (S, A, Y) with ``Y = S * R``, from :func:`outcome_box`; on successor lists
            shape (S, A, K * R), with ``outcome_index``.
        reward_values: shape (R,).
        gamma: discount in (0, 1).
        terminal: shape (S,) bool, absorbing states (value 0).
        separate: ``(r_lo, r_hi, kernel)``, the separate bounds on the same event; each
            backup then also takes theirs (valid on the same event, so never looser than either).
        outcome_index: shape (S, A, K * R), the outcome ``y = s' * R + j`` of each slot
            (:func:`listed_outcomes`); None: the boxes are over all ``S * R`` outcomes.
        start: ``(V_lo, V_hi)`` to start from, each shape (S,): the separate bounds on the same
            event (:func:`causalnav.bounds.interval_value_iteration`). Any start converges (the
            backup is a contraction), this one fastest: the coupled backup lies below the separate
            one on the upper side, so the iterates fall from ``V_hi`` to the coupled fixed point
            (rise from ``V_lo``), and where coupling changes nothing they stop after one sweep.
            None: start at 0.
        tol: sup-norm accuracy of the values; the result lies on the outer side of the fixed
            point (:func:`causalnav.bounds.value.outer_bounds`), at most ``tol`` from it.
        max_iter: cap on sweeps; reaching it gives valid, wider bounds.

    Returns:
        :class:`ValueBounds`.
    """
    reward_values = np.asarray(reward_values, dtype=float)
    S, A, Y = m_lo.shape
    R = reward_values.size
    terminal = np.asarray(terminal, dtype=bool)
    if outcome_index is not None:  # already on lists: the slots are the outcomes
        outcome_index = np.asarray(outcome_index)
        if outcome_index.shape != m_lo.shape or outcome_index.max(initial=0) >= S * R:
            raise ValueError(f"outcome_index must have the boxes' shape {m_lo.shape} and index S * R = {S * R} outcomes")
        outcomes = SuccessorIntervals(outcome_index, m_lo, m_hi)
    elif Y != S * R:
        raise ValueError(f"boxes over {Y} outcomes, but {S} states x {R} reward values make {S * R}")
    else:
        # Each pair's few possible outcomes as padded lists (an outcome with m_hi = 0 can take no mass): the
        # backup is then the sorted greedy step of the transition bounds, over outcomes instead of next states.
        outcomes = as_successor_intervals(m_lo, m_hi)
    stop = tol * (1.0 - gamma) / max(gamma, 1e-12)
    sides = []
    for maximize in (True, False):
        V = np.zeros(S) if start is None else np.array(start[1] if maximize else start[0], dtype=float)
        V[terminal] = 0.0  # an absorbing state is worth 0 whatever the start says (outer_bounds relies on it)
        for sweep in range(1, max_iter + 1):
            outcome_value = (reward_values[None, :] + gamma * V[:, None]).ravel()  # y = s' * R + j
            Q = extreme_expectation(outcome_value, outcomes, maximize=maximize)
            if separate is not None:
                r_lo, r_hi, kernel = separate
                other = (r_hi if maximize else r_lo) + gamma * extreme_expectation(V, kernel, maximize=maximize)
                Q = np.minimum(Q, other) if maximize else np.maximum(Q, other)
            Q[terminal] = 0.0
            V_new = Q.max(axis=1)
            change = float(np.abs(V_new - V).max())
            V_last, V = V, V_new
            if change <= stop:
                break
        # Q is the backup of V_last: move it outward so that it bounds the fixed point, not only nears it.
        sides.append((outer_bounds(Q, V_last, gamma, maximize=maximize, live=~terminal), sweep))
    (Q_hi, n_hi), (Q_lo, n_lo) = sides
    return ValueBounds(V_lo=Q_lo.max(1), V_hi=Q_hi.max(1), Q_lo=Q_lo, Q_hi=Q_hi, iterations=max(n_hi, n_lo))

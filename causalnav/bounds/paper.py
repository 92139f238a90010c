"""The paper's own value bounds: its Theorem 1 and its Appendix B algorithm (corrected), for comparison.

Theorem 1 turns the solution ``V*`` of the paper's weighted QCQP (its upper / lower
value problems with state-relevance weights ``c``) into per-state bounds::

    V_up(s)  = V*(s) + (1 / c(s)) * sum_{t != s} c(t) * (V*(t) - R_min / (1 - gamma))
    V_low(s) = V*(s) - (1 / c(s)) * sum_{t != s} c(t) * (R_max / (1 - gamma) - V*(t))

Because the interval set is rectangular, the QCQP's solution is exactly the interval
value iteration bound (``V_hi`` for the upper problem, ``V_lo`` for the lower one), so
Theorem 1 is never tighter than :func:`causalnav.bounds.interval_value_iteration`,
and approaches it only as ``c(s)`` grows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.bounds.value import SuccessorIntervals, ValueBounds, as_successor_intervals, check_feasible, check_successors, extreme_expectation


@dataclass(frozen=True)
class PaperValueBounds:
    """Theorem 1 state bounds and the Appendix B action bounds built on them.

    Attributes:
        V_lo, V_hi: shape (S,). Q_lo, Q_hi: shape (S, A).
    """

    V_lo: np.ndarray
    V_hi: np.ndarray
    Q_lo: np.ndarray
    Q_hi: np.ndarray


def theorem1_bounds(
    exact: ValueBounds,
    *,
    reward_min: float,
    reward_max: float,
    gamma: float,
    target_weight: float = 100.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Theorem 1's bounds at every state, each with weight ``target_weight`` on that state and 1 elsewhere.

    Args:
        exact: the QCQP solutions (``V_hi`` solves the upper problem, ``V_lo`` the lower one).
        reward_min, reward_max: uniform reward bounds ``R_min``, ``R_max``; where a value lies outside
            ``[R_min, R_max] / (1 - gamma)`` (an absorbing state's 0 under rewards of one sign), the exact
            bounds' extremes take their place, so that the result always contains ``exact``.
        target_weight: ``c(s)`` for the state being bounded (the paper: "large enough").

    Returns:
        ``(V_low, V_up)``, shape (S,).
    """
    V_hi, V_lo = exact.V_hi, exact.V_lo
    S = V_hi.shape[0]
    others = S - 1  # weight 1 on every other state
    # The theorem's premise: every value lies in [R_min, R_max] / (1 - gamma), so each other state's slack is
    # >= 0. An absorbing state's value 0 breaks it when all rewards are positive (or all negative), and the
    # bound would then cut below the exact one; the exact bounds' own extremes restore the premise, and
    # leave the formula unchanged wherever it held.
    v_floor = min(reward_min / (1.0 - gamma), float(V_lo.min()))
    v_ceil = max(reward_max / (1.0 - gamma), float(V_hi.max()))
    sum_hi_others = V_hi.sum() - V_hi
    sum_lo_others = V_lo.sum() - V_lo
    upper = V_hi + (sum_hi_others - v_floor * others) / target_weight
    lower = V_lo - (v_ceil * others - sum_lo_others) / target_weight
    return lower, upper


def appendix_b_q_bounds(
    r_lo: np.ndarray,
    r_hi: np.ndarray,
    p_lo,
    p_hi,
    V_lo: np.ndarray,
    V_hi: np.ndarray,
    gamma: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Appendix B's ``[Q_lo, Q_hi]`` from state-value bounds, corrected.

    ``Q_hi(s, a) = r_hi + gamma * max_p p . V_hi`` and ``Q_lo = r_lo + gamma * min_p p . V_lo``
    over the interval simplex. Changes from the printed algorithm, each checked against
    an LP in ``tests/test_value_bounds.py``:

    1. The printed loop fills the upper vector ``p`` from the top of the sorted list and
       also writes its bottom-up fill into ``p`` (``p(i) <- P_hi(s'_{|S'|+1-i})``); the
       bottom-up fill belongs in ``q``.
    2. It accumulates ``M <- M + P(s'_i)`` and ``N <- N + P(...)`` with the unknown true
       probability; the running mass must add the upper bound ``P_hi`` that was assigned.
    3. One ``break`` ends both fills; each fill must stop on its own.
    4. It ignores the lower bounds ``P_lo``: a successor whose lower bound is positive
       must keep at least that mass. The greedy must start from ``P_lo`` and spend only
       the slack ``1 - sum P_lo``, each successor up to ``P_hi``.
    5. It sorts one vector ``V`` for both fills; the upper fill must use ``V_hi`` and the
       lower fill ``V_lo``, whose orders can differ.

    Args:
        r_lo, r_hi: shape (S, A). p_lo, p_hi: dense, sparse or successor intervals.
        V_lo, V_hi: shape (S,).

    Returns:
        ``(Q_lo, Q_hi)``, shape (S, A).
    """
    kernel: SuccessorIntervals = as_successor_intervals(p_lo, p_hi, n_actions=np.asarray(r_lo).shape[1])
    check_successors(kernel)
    check_feasible(kernel)
    Q_hi = r_hi + gamma * extreme_expectation(V_hi, kernel, maximize=True)
    Q_lo = r_lo + gamma * extreme_expectation(V_lo, kernel, maximize=False)
    return Q_lo, Q_hi


def paper_value_bounds(
    exact: ValueBounds,
    r_lo: np.ndarray,
    r_hi: np.ndarray,
    p_lo,
    p_hi,
    *,
    reward_min: float,
    reward_max: float,
    gamma: float,
    target_weight: float = 100.0,
) -> PaperValueBounds:
    """The paper's pipeline: Theorem 1 state bounds, then Appendix B action bounds.

    Args:
        exact: the exact value bounds (``V_lo``, ``V_hi`` of shape (S,)) that Theorem 1 loosens.
        r_lo, r_hi: reward bounds, shape (S, A).
        p_lo, p_hi: transition bounds, either dense arrays of shape (S, A, S), scipy sparse
            matrices of shape (S * A, S) (row ``s * A + a``), or one
            :class:`~causalnav.bounds.value.SuccessorIntervals` passed as both (a large arena).
        reward_min, reward_max: uniform reward bounds ``R_min``, ``R_max``.
        gamma: discount factor in (0, 1).
        target_weight: Theorem 1's ``c(s)`` for the state being bounded.

    Returns:
        ``V_lo, V_hi`` of shape (S,) and ``Q_lo, Q_hi`` of shape (S, A).
    """
    V_lo, V_hi = theorem1_bounds(exact, reward_min=reward_min, reward_max=reward_max, gamma=gamma, target_weight=target_weight)
    Q_lo, Q_hi = appendix_b_q_bounds(r_lo, r_hi, p_lo, p_hi, V_lo, V_hi, gamma)
    return PaperValueBounds(V_lo=V_lo, V_hi=V_hi, Q_lo=Q_lo, Q_hi=Q_hi)

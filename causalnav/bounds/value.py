"""Exact bounds on ``V*`` and ``Q*`` over every MDP that reward and transition intervals allow.

The paper's upper and lower value problems (QCQPs over ``r`` in ``[r_lo, r_hi]`` and
``P(. | s, a)`` in the interval simplex) are solved exactly by interval value iteration
(Givan, Leach & Dean 2000): because the set is (s, a)-rectangular, one model maximises
(minimises) ``V*`` at every state at once, and

    V_hi(s) = max_a [ r_hi(s, a) + gamma * max_{p in P(s, a)} p . V_hi ]
    V_lo(s) = max_a [ r_lo(s, a) + gamma * min_{p in P(s, a)} p . V_lo ]

are ``max_M V*_M`` and ``min_M V*_M``. The inner ``max / min p . V`` over
``{lo <= p <= hi, sum p = 1}`` is solved by the sorted greedy step: start at ``lo`` and
give the remaining mass to successors in order of decreasing (increasing) value, each
up to its ``hi``.

Kernels may be dense arrays (S, A, S), ``scipy.sparse`` matrices of shape (S * A, S)
(row ``s * A + a``), or :class:`SuccessorIntervals`; a 100x100 arena's dense kernel would
take 3.2 GB, its successor lists a few MB.

:func:`interval_value_iteration` solves these equations by policy iteration with sparse
linear solves, or by sweeps that re-sort only the few rows whose vertex can move
(:mod:`causalnav.bounds.solvers`); :func:`reference_value_iteration` is the plain sweeps,
against which the tests and ``benchmarks/bench_bounds.py`` check them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class SuccessorIntervals:
    """Transition intervals on padded successor lists.

    Attributes:
        succ: shape (S, A, K) int, successor state indices; padding entries point at
            any valid state and carry ``lo = hi = 0``.
        lo, hi: shape (S, A, K), interval endpoints of ``P(succ | s, a)``.
    """

    succ: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.succ.shape[0], self.succ.shape[1]


@dataclass(frozen=True)
class ValueBounds:
    """Bounds on optimal values.

    Attributes:
        V_lo, V_hi: shape (S,). Q_lo, Q_hi: shape (S, A). iterations: sweeps until convergence.
    """

    V_lo: np.ndarray
    V_hi: np.ndarray
    Q_lo: np.ndarray
    Q_hi: np.ndarray
    iterations: int = 0


def max_min_policy(Q_lo: np.ndarray) -> np.ndarray:
    """The bounds' max-min (robust) policy ``pi_lo(s) = argmax_a Q_lo(s, a)``, ties to the lowest index.

    Its true value is at least ``V_lo`` in every MDP whose rewards and transitions lie in
    the intervals (the robust-MDP guarantee, Iyengar 2005; Nilim & El Ghaoui 2005): with
    ``D = V^pi_M - V_lo``, ``V_lo(s) = r_lo(s, pi(s)) + gamma min_p p . V_lo`` gives
    ``D >= gamma P_M D``, hence ``D >= 0``. A learner started at ``Q_lo`` reports this
    policy before its first step; when the data come from a good demonstrator it is often
    optimal already (all four shipped scenarios), and when it is not, the guarantee says
    by how much at most: ``V*(s) - V_lo(s)``.

    Args:
        Q_lo: shape (S, A), the lower Q bounds of :func:`interval_value_iteration`.

    Returns:
        shape (S,) int64, action indices.
    """
    Q_lo = np.asarray(Q_lo, dtype=float)
    if Q_lo.ndim != 2:
        raise ValueError(f"Q_lo must have shape (S, A), got {Q_lo.shape}")
    return np.argmax(Q_lo, axis=1).astype(np.int64)


def as_successor_intervals(p_lo, p_hi, n_actions: int | None = None) -> SuccessorIntervals:
    """Convert dense (S, A, S), sparse (S * A, S) or :class:`SuccessorIntervals` kernels to successor lists.

    The successor set of ``(s, a)`` is where ``p_hi > 0``. A dense array's last axis may be any set of
    outcomes (:mod:`causalnav.bounds.coupled` passes (S, A, S * R)); the value iterations check that
    every successor is a state.
    """
    if isinstance(p_lo, SuccessorIntervals):
        return p_lo
    if sp.issparse(p_hi):
        if n_actions is None:
            raise ValueError("sparse kernels need n_actions to split rows s * A + a")
        hi = sp.csr_matrix(p_hi)
        lo = sp.csr_matrix(p_lo)
        SA, S = hi.shape
        if lo.shape != hi.shape or SA != S * n_actions:
            raise ValueError(f"sparse kernels must both have shape (S * A, S) = ({S * n_actions}, {S}) for {S} next states and "
                             f"{n_actions} actions, got {lo.shape} and {hi.shape}")
        nnz = np.diff(hi.indptr)
        K = max(int(nnz.max()), 1)
        succ = np.zeros((SA, K), dtype=np.int64)
        lo_pad = np.zeros((SA, K))
        hi_pad = np.zeros((SA, K))
        rows = np.repeat(np.arange(SA), nnz)
        cols_in_row = np.arange(hi.nnz) - np.repeat(hi.indptr[:-1], nnz)
        succ[rows, cols_in_row] = hi.indices
        hi_pad[rows, cols_in_row] = hi.data
        lo_pad[rows, cols_in_row] = np.asarray(lo[rows, hi.indices]).ravel()
        A = n_actions
        return SuccessorIntervals(succ.reshape(SA // A, A, K), lo_pad.reshape(SA // A, A, K), hi_pad.reshape(SA // A, A, K))
    p_lo = np.asarray(p_lo, dtype=float)
    p_hi = np.asarray(p_hi, dtype=float)
    if p_lo.shape != p_hi.shape or p_hi.ndim != 3:
        raise ValueError(f"dense kernels must both have shape (S, A, S), got {p_lo.shape} and {p_hi.shape}")
    S, A, _ = p_hi.shape
    support = p_hi > 0
    K = max(int(support.sum(-1).max()), 1)
    # Stable sort puts successors first, in index order; the tail is padding.
    order = np.argsort(~support, axis=-1, kind="stable")[..., :K]
    valid = np.take_along_axis(support, order, -1)
    lo = np.where(valid, np.take_along_axis(p_lo, order, -1), 0.0)
    hi = np.where(valid, np.take_along_axis(p_hi, order, -1), 0.0)
    return SuccessorIntervals(order, lo, hi)


def check_successors(kernel: SuccessorIntervals) -> None:
    """Raise ``ValueError`` naming the first successor that is not one of the kernel's ``S`` states.

    The solvers index values by successor: an index past ``S`` reads (or, in compiled code, writes)
    outside the value array. A dense kernel whose last axis is longer than ``S`` gives such indices.
    """
    S, A = kernel.shape
    bad = (kernel.succ < 0) | (kernel.succ >= S)
    if bad.any():
        s, a, k = np.argwhere(bad)[0]
        raise ValueError(f"successor {kernel.succ[s, a, k]} of state {s}, action index {a} is not one of the {S} states "
                         f"(a dense kernel has shape (S, A, S) = ({S}, {A}, {S}))")


def check_feasible(kernel: SuccessorIntervals, tol: float = 1e-9) -> None:
    """Raise ``ValueError`` naming the first ``(s, a)`` whose intervals are not probabilities or whose interval simplex is empty."""
    odd = ~np.isfinite(kernel.lo) | ~np.isfinite(kernel.hi) | (kernel.lo < -tol) | (kernel.hi > 1 + tol)
    if odd.any():
        s, a, k = np.argwhere(odd)[0]
        raise ValueError(
            f"transition intervals at state {s}, action index {a} must be probabilities, 0 <= lo <= hi <= 1; successor "
            f"{kernel.succ[s, a, k]} has [{kernel.lo[s, a, k]:.6g}, {kernel.hi[s, a, k]:.6g}]"
        )
    lo_sum = kernel.lo.sum(-1)
    hi_sum = kernel.hi.sum(-1)
    bad = (lo_sum > 1 + tol) | (hi_sum < 1 - tol) | (kernel.lo > kernel.hi + tol).any(-1)
    if bad.any():
        s, a = np.argwhere(bad)[0]
        raise ValueError(
            f"transition intervals at state {s}, action index {a} admit no distribution "
            f"(sum lo = {lo_sum[s, a]:.6g}, sum hi = {hi_sum[s, a]:.6g}); bounds must satisfy sum lo <= 1 <= sum hi"
        )


def extreme_expectation(values: np.ndarray, kernel: SuccessorIntervals, *, maximize: bool) -> np.ndarray:
    """``max`` (or ``min``) of ``p . values`` over ``{lo <= p <= hi, sum p = 1}`` for every ``(s, a)``.

    Args:
        values: shape (S,).
        kernel: successor intervals, feasible.

    Returns:
        shape (S, A).
    """
    v = values[kernel.succ]  # (S, A, K)
    room = kernel.hi - kernel.lo
    # Padding has no room, so its place in the order does not matter.
    order = np.argsort(-v if maximize else v, axis=-1, kind="stable")
    v_sorted = np.take_along_axis(v, order, -1)
    room_sorted = np.take_along_axis(room, order, -1)
    slack = 1.0 - kernel.lo.sum(-1, keepdims=True)
    before = np.cumsum(room_sorted, axis=-1) - room_sorted
    extra = np.clip(slack - before, 0.0, room_sorted)
    return (kernel.lo * v).sum(-1) + (extra * v_sorted).sum(-1)


def outer_bounds(Q: np.ndarray, V: np.ndarray, gamma: float, *, maximize: bool, live: np.ndarray | None = None) -> np.ndarray:
    """One side's last backup, moved outward so that it bounds the fixed point instead of only approximating it.

    ``Q = B(V)`` is the backup of the last iterate ``V`` under a monotone operator ``T = max_a B``
    with ``T(V + c) = T V + gamma c``. Upper side: with ``rho = max_s (T V - V)(s)``, positive part,
    ``V + rho / (1 - gamma)`` is a supersolution (``T`` of it lies below it), so the fixed point
    lies below ``T`` of it, ``T V + gamma rho / (1 - gamma)``, and every ``Q`` of the fixed point
    below ``Q + gamma rho / (1 - gamma)``. The lower side is the mirror image. Stopped at
    ``tol`` the shift is at most ``tol``; stopped early (``max_iter``) it may be large, but the
    result is still a bound. A residual within rounding of the values' scale is taken as 0,
    so a converged solve keeps its numbers to the bit.

    Args:
        Q: shape (S, A), the backup of ``V``.
        V: shape (S,), the iterate the backup was taken at.
        gamma: discount in (0, 1).
        maximize: the upper side (``Q_hi``); else the lower one.
        live: shape (S,) bool, the states whose values move (absorbing states, held at 0 by the
            operator, are not shifted); None: every state.

    Returns:
        shape (S, A), ``Q`` shifted outward on the live states.
    """
    live = np.ones(V.shape[0], dtype=bool) if live is None else np.asarray(live, dtype=bool)
    if not live.any():
        return Q
    gap = (Q.max(axis=1) - V)[live] * (1.0 if maximize else -1.0)
    scale = max(1.0, float(np.abs(V).max(initial=0.0)), float(np.abs(Q).max(initial=0.0)))
    rho = float(gap.max())
    if rho <= 64 * np.finfo(float).eps * scale:
        return Q
    shift = gamma * rho / (1.0 - gamma)
    out = Q.copy()
    out[live] += shift if maximize else -shift
    return out


IVIMethod = Literal["auto", "policy_iteration", "value_iteration", "cached_vertex", "gauss_seidel"]


def interval_value_iteration(
    r_lo: np.ndarray,
    r_hi: np.ndarray,
    p_lo,
    p_hi,
    gamma: float,
    *,
    tol: float = 1e-10,
    max_iter: int = 100_000,
    method: IVIMethod = "auto",
    solver: Literal["auto", "direct", "iterative"] = "auto",
) -> ValueBounds:
    """Bounds ``[V_lo, V_hi]`` on ``V*`` and ``[Q_lo, Q_hi]`` on ``Q*`` over the interval MDP.

    Every method computes the same fixed point to within ``tol``; they differ in speed
    (see :mod:`causalnav.bounds.solvers` and ``benchmarks/bench_bounds.py``). The result is
    on the outer side of the fixed point (:func:`outer_bounds`): ``V_hi`` at or above the
    exact upper bound, ``V_lo`` at or below the exact lower bound, so a loose ``tol`` or a
    ``max_iter`` cap gives wider bounds, never invalid ones.

    Args:
        r_lo, r_hi: shape (S, A), reward intervals.
        p_lo, p_hi: transition intervals: dense (S, A, S), scipy.sparse (S * A, S), or
            both the same :class:`SuccessorIntervals` (pass it twice).
        gamma: discount in (0, 1).
        tol: sup-norm accuracy of the returned values (each side is at most ``tol`` outside the
            exact bound, up to rounding).
        max_iter: cap on sweeps (or on policy-iteration steps); reaching it gives valid, wider bounds.
        method: ``"policy_iteration"`` (cached-vertex sweeps, then sparse linear solves),
            ``"value_iteration"`` (the plain sweeps, the reference), ``"cached_vertex"``
            (sweeps that re-sort the successors only now and then), ``"gauss_seidel"``
            (cached-vertex sweeps over colour classes of the successor graph), or ``"auto"``
            (the default): policy iteration up to
            :data:`causalnav.bounds.solvers.AUTO_POLICY_ITERATION_MAX_STATES` states, cached-vertex
            sweeps above (where values a few hundred states apart cannot matter at ``tol``
            and policy iteration would need about one solve per state of distance).
        solver: policy iteration's linear solver: sparse LU (``"direct"``), BiCGSTAB
            (``"iterative"``), or by size (``"auto"``).

    Returns:
        :class:`ValueBounds`; ``iterations`` counts sweeps plus linear solves.

    Raises:
        ValueError: shapes disagree, a reward end not finite, ``r_lo > r_hi``, transition ends outside
            [0, 1], an empty interval simplex, or an unknown method.
    """
    r_lo = np.asarray(r_lo, dtype=float)
    r_hi = np.asarray(r_hi, dtype=float)
    if r_lo.shape != r_hi.shape or r_lo.ndim != 2:
        raise ValueError(f"r_lo and r_hi must both have shape (S, A), got {r_lo.shape} and {r_hi.shape}")
    if not (np.isfinite(r_lo).all() and np.isfinite(r_hi).all()):
        # A NaN or infinite reward end makes every value it reaches NaN (inf * 0 in the backup), silently.
        s, a = np.argwhere(~np.isfinite(r_lo) | ~np.isfinite(r_hi))[0]
        raise ValueError(f"reward interval at state {s}, action index {a} is not finite: [{r_lo[s, a]}, {r_hi[s, a]}]; "
                         "bound an unknown reward by the reward alphabet's range instead")
    if (r_lo > r_hi + 1e-12).any():
        s, a = np.argwhere(r_lo > r_hi + 1e-12)[0]
        raise ValueError(f"reward interval at state {s}, action index {a} is empty: {r_lo[s, a]} > {r_hi[s, a]}")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must lie in (0, 1), got {gamma}")
    if method not in ("auto", "policy_iteration", "value_iteration", "cached_vertex", "gauss_seidel"):
        raise ValueError(f"method must be 'auto', 'policy_iteration', 'value_iteration', 'cached_vertex' or 'gauss_seidel', got {method!r}")
    kernel = as_successor_intervals(p_lo, p_hi, n_actions=r_lo.shape[1])
    if kernel.shape != r_lo.shape:
        raise ValueError(f"kernel covers {kernel.shape} state-action pairs but rewards have shape {r_lo.shape}")
    check_successors(kernel)
    check_feasible(kernel)
    if method == "value_iteration":
        return reference_value_iteration(r_lo, r_hi, kernel, gamma, tol=tol, max_iter=max_iter)
    from causalnav.bounds import solvers

    if method == "auto":
        method = "policy_iteration" if r_lo.shape[0] <= solvers.AUTO_POLICY_ITERATION_MAX_STATES else "cached_vertex"
    flat = solvers.FlatKernel.from_intervals(kernel)
    threshold = tol * (1.0 - gamma) / max(gamma, 1e-12)
    sides = []
    for r, maximize in ((r_hi, True), (r_lo, False)):
        if method == "policy_iteration":
            # Choices change only for gains above threshold / 2, so the polishing sweep below
            # usually sees a change under the reference's threshold and stops at once.
            res = solvers.policy_iteration(r, flat, gamma, maximize=maximize, eps=threshold / 2, max_iter=max_iter, solver=solver)
        elif method == "cached_vertex":
            res = solvers.cached_vertex_sweeps(r, flat, gamma, maximize=maximize, stop=threshold, max_iter=max_iter)
        else:
            res = solvers.gauss_seidel(r, flat, gamma, maximize=maximize, stop=threshold, max_iter=max_iter)
        Q, sweeps, V = solvers.polish(r, flat, gamma, res.V, maximize=maximize, threshold=threshold, max_iter=max_iter, op=res.op)
        sides.append((outer_bounds(Q, V, gamma, maximize=maximize), res.solves + res.sweeps + sweeps))
    (Q_hi, n_hi), (Q_lo, n_lo) = sides
    return ValueBounds(V_lo=Q_lo.max(1), V_hi=Q_hi.max(1), Q_lo=Q_lo, Q_hi=Q_hi, iterations=max(n_hi, n_lo))


def reference_value_iteration(
    r_lo: np.ndarray, r_hi: np.ndarray, kernel: SuccessorIntervals, gamma: float, *, tol: float = 1e-10, max_iter: int = 100_000
) -> ValueBounds:
    """Plain interval value iteration on checked inputs: both sides swept together until the change is below
    ``tol (1 - gamma) / gamma`` (the reference every faster method is tested against), then moved outward by
    :func:`outer_bounds`."""
    S = r_lo.shape[0]
    V_lo = np.zeros(S)
    V_hi = np.zeros(S)
    threshold = tol * (1.0 - gamma) / max(gamma, 1e-12)
    it = 0
    for it in range(1, max_iter + 1):
        Q_hi = r_hi + gamma * extreme_expectation(V_hi, kernel, maximize=True)
        Q_lo = r_lo + gamma * extreme_expectation(V_lo, kernel, maximize=False)
        new_hi, new_lo = Q_hi.max(1), Q_lo.max(1)
        change = max(np.abs(new_hi - V_hi).max(), np.abs(new_lo - V_lo).max())
        V_hi, V_lo = new_hi, new_lo
        if change < threshold:
            break
    Q_hi = outer_bounds(r_hi + gamma * extreme_expectation(V_hi, kernel, maximize=True), V_hi, gamma, maximize=True)
    Q_lo = outer_bounds(r_lo + gamma * extreme_expectation(V_lo, kernel, maximize=False), V_lo, gamma, maximize=False)
    return ValueBounds(V_lo=Q_lo.max(1), V_hi=Q_hi.max(1), Q_lo=Q_lo, Q_hi=Q_hi, iterations=it)

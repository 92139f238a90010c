"""Fast solvers of the interval Bellman equations: policy iteration, cached-vertex sweeps, Gauss-Seidel.

All of them compute the fixed points that plain interval value iteration
(:func:`causalnav.bounds.value.reference_value_iteration`) reaches:

    V_hi = max_a [ r_hi + gamma * max_{p in P(s, a)} p . V_hi ]     (max-max: an MDP)
    V_lo = max_a [ r_lo + gamma * min_{p in P(s, a)} p . V_lo ]     (max-min: a game against nature)

The inner optimum over an interval simplex is a vertex fixed by the order of the
successors' values (the sorted greedy step of :mod:`causalnav.bounds.value`). Two facts
make the fast solvers fast:

- only rows ``(s, a)`` with at least two successors that have room (``hi > lo``) have a
  vertex that depends on ``V``; every other row's vertex is fixed once (in an arena that
  is every cell without a slip or gust), so a refresh sorts the few *active* rows only;
- with the vertices cached, a sweep is one sparse matrix-vector product and a max over
  actions; with the actions fixed too, the Bellman equation is linear.

Methods:

- **cached-vertex sweeps**: value iteration that re-sorts the active rows every
  ``refresh`` sweeps and reuses their vertices in between;
- **policy iteration** (the default): cached-vertex sweeps until the sup change falls
  below a coarse level (information has crossed the arena; policy iteration alone would
  move it one state per linear solve), then exact linear solves of
  ``(I - gamma P_pi) V = r_pi`` (``scipy.sparse.linalg``): Howard's policy iteration over
  (action, vertex) on the upper side, Hoffman and Karp's on the lower side (nature's
  best response by an inner policy iteration, then improve the actions). A step is taken
  only where it gains more than the stopping tolerance, so the loops end;
- **Gauss-Seidel**: sweeps over colour classes of the successor graph (no state lists a
  state of its own class), each class using the values the earlier classes just set.

Each method ends with the reference's own sweep and stopping test on freshly sorted
vertices (a polish that usually takes one sweep), so every answer carries the
reference's guarantee: its sup distance to the fixed point is below ``tol``, and after
:func:`causalnav.bounds.value.outer_bounds` it lies on the outer side of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

Solver = Literal["auto", "direct", "iterative"]

#: Active rows sorted at a time (bounds the temporaries: a few arrays of this many rows by K).
_CHUNK = 1 << 17

#: Above this many states ``solver="auto"`` uses BiCGSTAB instead of a sparse LU.
DIRECT_SOLVER_MAX_STATES = 150_000

#: Policy iteration takes over from the sweeps once their sup change is below this fraction
#: of the value scale ``max |r| / (1 - gamma)``.
SWITCH_FRACTION = 1e-6

#: Linear solves after which policy iteration hands back to the sweeps: each solve moves new
#: information only one state further into a region whose policy is still wrong, so many
#: solves mean that the arena is wider than the sweeps' horizon at the switch.
MAX_SOLVES = 8

#: ``method="auto"`` of :func:`causalnav.bounds.value.interval_value_iteration` uses policy
#: iteration up to this many states and cached-vertex sweeps above (measured on the generated
#: arenas of ``benchmarks/bench_bounds.py``: 1.5x faster than the sweeps at 8,809 states, 1.8x
#: slower at 79,288, where it needs its 8 solves and then the sweeps anyway).
AUTO_POLICY_ITERATION_MAX_STATES = 20_000


@dataclass(frozen=True)
class FlatKernel:
    """Successor intervals on rows ``s * A + a``, split into rows whose extreme vertex is fixed and rows where it moves.

    Attributes:
        succ: shape (S * A, K) int, successor indices.
        lo, room: shape (S * A, K), ``lo`` and ``hi - lo``.
        slack: shape (S * A,), ``1 - sum lo``.
        active: indices of the rows with two or more successors with room: only there does
            the extreme vertex depend on the values.
        fixed: shape (S * A, K), the vertex of every other row (``lo`` plus the slack on the
            one successor with room, if any); zero on active rows.
        n_states, n_actions: S, A.
    """

    succ: np.ndarray
    lo: np.ndarray
    room: np.ndarray
    slack: np.ndarray
    active: np.ndarray
    fixed: np.ndarray
    n_states: int
    n_actions: int

    @classmethod
    def from_intervals(cls, kernel) -> FlatKernel:
        S, A, K = kernel.succ.shape
        index_type = np.int32 if S < 2**31 - 1 else np.int64
        succ = np.ascontiguousarray(kernel.succ.reshape(S * A, K), dtype=index_type)
        lo = np.ascontiguousarray(kernel.lo.reshape(S * A, K), dtype=float)
        room = np.ascontiguousarray(kernel.hi.reshape(S * A, K), dtype=float) - lo
        np.maximum(room, 0.0, out=room)
        slack = 1.0 - lo.sum(1)
        has_room = room > 0
        active = np.flatnonzero(has_room.sum(1) >= 2)
        fixed = lo + np.minimum(room, np.maximum(slack, 0.0)[:, None])
        fixed[active] = 0.0
        return cls(succ=succ, lo=lo, room=room, slack=slack, active=active, fixed=fixed, n_states=S, n_actions=A)


def vertex_rows(V: np.ndarray, k: FlatKernel, rows: np.ndarray, *, maximize: bool) -> np.ndarray:
    """The extreme vertex of the given rows' interval simplices at ``V``, shape (len(rows), K).

    The greedy fill: ``lo``, then the slack to the successors in order of decreasing
    (``maximize``) or increasing value, each up to its room. Ties go in list order, as in
    a stable sort, so the vertex is a function of ``V`` alone.
    """
    K = k.succ.shape[1]
    out = np.empty((len(rows), K))
    tie_ahead = np.triu(np.ones((K, K), dtype=bool), 1)  # slot j before slot i when j < i
    for start in range(0, len(rows), _CHUNK):
        r = rows[start:start + _CHUNK]
        v = V[k.succ[r]]
        room = k.room[r]
        # before[n, i]: room of the successors filled before successor i (pairwise, no sort: K is small).
        vj, vi = v[:, :, None], v[:, None, :]
        ahead = (vj > vi) if maximize else (vj < vi)
        ahead |= (vj == vi) & tie_ahead
        before = np.einsum("nj,nji->ni", room, ahead)
        out[start:start + _CHUNK] = k.lo[r] + np.clip(k.slack[r, None] - before, 0.0, room)
    return out


class VertexMatrix:
    """The current extreme model as a sparse (S * A, S) matrix whose active rows are re-sorted on :meth:`refresh`.

    Args:
        k: the flattened kernel.
        maximize: the vertices maximise (else minimise) ``p . V``.
    """

    def __init__(self, k: FlatKernel, *, maximize: bool) -> None:
        self.k, self.maximize = k, maximize
        SA, K = k.succ.shape
        keep = k.fixed > 0
        keep[k.active] = (k.lo[k.active] + k.room[k.active]) > 0
        row, slot = np.nonzero(keep)
        col = k.succ[row, slot].astype(np.int64)
        # Canonical CSR (sorted columns, no duplicates) so that scipy never reorders P.data in place.
        order = np.lexsort((col, row))
        row_s, col_s = row[order], col[order]
        new_entry = np.ones(len(order), dtype=bool)
        new_entry[1:] = (row_s[1:] != row_s[:-1]) | (col_s[1:] != col_s[:-1])
        entry = np.cumsum(new_entry) - 1  # data index of each kept slot, in sorted order
        pos = np.empty(len(order), dtype=np.int64)
        pos[order] = entry
        n = int(entry[-1]) + 1 if len(entry) else 0
        data = np.bincount(pos, weights=k.fixed[row, slot], minlength=n)
        indptr = np.zeros(SA + 1, dtype=np.int64)
        np.cumsum(np.bincount(row_s[new_entry], minlength=SA), out=indptr[1:])
        self.P = sp.csr_matrix((data, col_s[new_entry], indptr), shape=(SA, k.n_states))
        self.P.has_canonical_format = True
        # The active rows' slots, in row-major order of keep[active], and their data indices.
        is_active = np.zeros(SA, dtype=bool)
        is_active[k.active] = True
        on_active = is_active[row]
        self._active_keep = keep[k.active]
        self._active_pos = pos[on_active]
        self._shared = len(np.unique(self._active_pos)) < len(self._active_pos)

    def refresh(self, V: np.ndarray) -> bool:
        """Re-sort the active rows at ``V``; returns whether any vertex changed."""
        if not len(self.k.active):
            return False
        w = vertex_rows(V, self.k, self.k.active, maximize=self.maximize)[self._active_keep]
        if self._shared:  # a successor listed twice in a row: its slots add up
            old = self.P.data.copy()
            self.P.data[self._active_pos] = 0.0
            np.add.at(self.P.data, self._active_pos, w)
            return not np.array_equal(old, self.P.data)
        changed = not np.array_equal(self.P.data[self._active_pos], w)
        self.P.data[self._active_pos] = w
        return changed

    def q(self, V: np.ndarray, r: np.ndarray, gamma: float) -> np.ndarray:
        """``r + gamma * P V``, shape (S, A)."""
        return r + gamma * (self.P @ V).reshape(r.shape)


def _max_over_actions(Q: np.ndarray) -> np.ndarray:
    """``Q.max(1)`` for shape (S, A): column by column, since numpy reduces a short inner axis slowly (15x here)."""
    m = Q[:, 0].copy()
    for j in range(1, Q.shape[1]):
        np.maximum(m, Q[:, j], out=m)
    return m


def _argmax_over_actions(Q: np.ndarray) -> np.ndarray:
    """``Q.argmax(1)`` (ties to the lowest index), column by column."""
    m = Q[:, 0].copy()
    a = np.zeros(Q.shape[0], dtype=np.int64)
    for j in range(1, Q.shape[1]):
        better = Q[:, j] > m
        a[better] = j
        np.maximum(m, Q[:, j], out=m)
    return a


def _sup(x: np.ndarray) -> float:
    return max(float(x.max()), -float(x.min())) if x.size else 0.0


def _solve(P_pi: sp.csr_matrix, r_pi: np.ndarray, gamma: float, solver: Solver, x0: np.ndarray, target: float) -> np.ndarray:
    """``(I - gamma P_pi) V = r_pi``: sparse LU, or BiCGSTAB from ``x0`` (Jacobi-preconditioned) with iterative
    refinement until the sup-norm residual is at most ``target``.

    Policy iteration compares one-step gains with the residual's size, so the residual,
    not only the error, must be small.
    """
    S = P_pi.shape[0]
    M = (sp.identity(S, format="csr") - gamma * P_pi).tocsr()
    if solver == "auto":
        solver = "direct" if S <= DIRECT_SOLVER_MAX_STATES else "iterative"
    if solver == "direct":
        return spla.spsolve(M.tocsc(), r_pi)
    diag = M.diagonal()
    pre = spla.LinearOperator((S, S), matvec=lambda x: x / diag)
    x = x0.copy()
    for _ in range(8):
        res = r_pi - M @ x
        size = _sup(res)
        if size <= target:
            return x
        # Each pass solves for the correction to a relative accuracy of 1e-6 of the current residual.
        d, _ = spla.bicgstab(M, res, rtol=1e-6, atol=0.0, maxiter=5_000, M=pre)
        if not np.isfinite(d).all():
            break
        x += d
    # Rounding floor reached (or BiCGSTAB broke down): sweeps of the fixed policy always converge, at rate gamma.
    for _ in range(100_000):
        nxt = r_pi + gamma * (P_pi @ x)
        if _sup(nxt - x) <= target:
            return nxt
        x = nxt
    return x


@dataclass
class SideResult:
    """One side's values and the work they took (sweeps, active-row sorts, linear solves)."""

    V: np.ndarray
    sweeps: int = 0
    refreshes: int = 0
    solves: int = 0
    op: VertexMatrix | None = None
    """The side's cached model, for the polish to reuse."""


def cached_vertex_sweeps(r: np.ndarray, k: FlatKernel, gamma: float, *, maximize: bool, stop: float, refresh: int = 20,
                         V0: np.ndarray | None = None, max_iter: int = 100_000, op: VertexMatrix | None = None) -> SideResult:
    """Sweeps ``V <- max_a (r + gamma P V)`` with the active rows re-sorted every ``refresh`` sweeps.

    Stops when a sweep right after a refresh changes ``V`` by less than ``stop`` (sup norm),
    or after ``max_iter`` sweeps.
    """
    op = op or VertexMatrix(k, maximize=maximize)
    V = np.zeros(k.n_states) if V0 is None else V0.copy()
    res = SideResult(V, op=op)
    every = refresh
    while res.sweeps < max_iter:
        # Sort less often while the order stays put (it settles long before the values do).
        every = min(every * 2, 16 * refresh) if not op.refresh(V) else refresh
        res.refreshes += 1
        for j in range(every):
            new = _max_over_actions(op.q(V, r, gamma))
            res.sweeps += 1
            change = _sup(new - V)
            V = new
            if change < stop:
                break
        if j == 0 and change < stop:
            break
    res.V = V
    return res


def policy_iteration(r: np.ndarray, k: FlatKernel, gamma: float, *, maximize: bool, eps: float, max_iter: int = 10_000,
                     solver: Solver = "auto", warm_start: bool = True, max_solves: int = MAX_SOLVES) -> SideResult:
    """One side by policy iteration (see the module docstring).

    Args:
        r: shape (S, A), the side's rewards (``r_hi`` for the upper side).
        maximize: nature maximises (upper side) or minimises (lower side).
        eps: a choice changes only where it gains more than ``eps``; at the end the Bellman
            residual is at most about ``eps``.
        solver: ``"direct"`` (sparse LU), ``"iterative"`` (BiCGSTAB) or ``"auto"`` (by size).
        warm_start: first sweep until the change is below ``SWITCH_FRACTION`` of the value scale.
        max_solves: after this many linear solves, finish with cached-vertex sweeps instead.
    """
    S, A = r.shape
    op = VertexMatrix(k, maximize=maximize)
    scale = max(1.0, float(np.abs(r).max())) / (1.0 - gamma)
    if warm_start:
        res = cached_vertex_sweeps(r, k, gamma, maximize=maximize, stop=max(SWITCH_FRACTION * scale, eps), op=op, max_iter=max_iter)
    else:
        res = SideResult(np.zeros(S))
    res.op = op
    V = res.V
    states = np.arange(S)
    op.refresh(V)
    res.refreshes += 1
    a = _argmax_over_actions(op.q(V, r, gamma))
    last_gain = np.inf
    for _ in range(max_iter):
        if maximize:
            # Howard: evaluate (a, the current vertices), re-sort, improve where it gains > eps.
            V = _solve(op.P[states * A + a], r[states, a], gamma, solver, V, eps / 4)
            res.solves += 1
            op.refresh(V)
            res.refreshes += 1
            Q = op.q(V, r, gamma)
        else:
            # Hoffman-Karp: nature's best response to a (a minimising MDP), then improve a.
            inner_gain = np.inf
            for _ in range(max_iter):
                V = _solve(op.P[states * A + a], r[states, a], gamma, solver, V, eps / 4)
                res.solves += 1
                op.refresh(V)
                res.refreshes += 1
                Q = op.q(V, r, gamma)
                g = float((V - Q[states, a]).max())
                if g <= eps or _in_noise(g, inner_gain, eps) or res.solves >= max_solves:
                    break
                inner_gain = g
        a_new = _argmax_over_actions(Q)
        gain = Q[states, a_new] - V
        better = gain > eps
        g = float(gain.max())
        if not better.any() or _in_noise(g, last_gain, eps):
            break
        if res.solves >= max_solves:
            more = cached_vertex_sweeps(r, k, gamma, maximize=maximize, stop=2 * eps, V0=V, op=op, max_iter=max_iter)
            res.sweeps += more.sweeps
            res.refreshes += more.refreshes
            V = more.V
            break
        last_gain = g
        a = np.where(better, a_new, a)
    res.V = V
    return res


def _in_noise(gain: float, previous: float, eps: float) -> bool:
    """A gain barely above ``eps`` that did not shrink: rounding in the solve, not an improvement (the polish ends it)."""
    return gain < 1e3 * eps and gain >= previous


def colour_classes(k: FlatKernel, seed: int = 0) -> list[np.ndarray]:
    """Classes of states such that no state has another state of its class as a successor (either way).

    Luby's random-priority independent sets, one class per round.
    """
    S, A = k.n_states, k.n_actions
    K = k.succ.shape[1]
    src = np.repeat(np.arange(S), A * K)
    dst = k.succ.reshape(S, A * K).ravel()
    keep = (src != dst) & ((k.lo + k.room).reshape(S, A * K).ravel() > 0)
    adj = sp.csr_matrix((np.ones(int(keep.sum())), (src[keep], dst[keep])), shape=(S, S))
    adj = ((adj + adj.T) > 0).astype(float).tocsr()
    prio = np.random.default_rng(seed).permutation(S).astype(float) + 1.0
    left = np.ones(S, dtype=bool)
    classes = []
    while left.any():
        p = np.where(left, prio, 0.0)
        nb = adj.multiply(p[None, :]).tocsr().max(axis=1).toarray().ravel()
        chosen = left & (p > nb)
        classes.append(np.flatnonzero(chosen))
        left &= ~chosen
    return classes


def gauss_seidel(r: np.ndarray, k: FlatKernel, gamma: float, *, maximize: bool, stop: float, max_iter: int = 100_000,
                 refresh: int = 20) -> SideResult:
    """Cached-vertex sweeps that update one colour class at a time (later classes see the new values)."""
    S, A = r.shape
    op = VertexMatrix(k, maximize=maximize)
    classes = colour_classes(k)
    blocks = []
    for c in classes:
        rows = (c[:, None] * A + np.arange(A)[None, :]).ravel()
        blocks.append((c, rows))
    V = np.zeros(S)
    res = SideResult(V, op=op)
    while res.sweeps < max_iter:
        op.refresh(V)
        res.refreshes += 1
        subs = [op.P[rows] for _, rows in blocks]
        for j in range(refresh):
            change = 0.0
            for (c, rows), Pc in zip(blocks, subs):
                new = _max_over_actions(r[c] + gamma * (Pc @ V).reshape(len(c), A))
                change = max(change, _sup(new - V[c]))
                V[c] = new
            res.sweeps += 1
            if change < stop:
                break
        if j == 0 and change < stop:
            break
    res.V = V
    return res


def polish(r: np.ndarray, k: FlatKernel, gamma: float, V: np.ndarray, *, maximize: bool, threshold: float,
           max_iter: int = 100_000, op: VertexMatrix | None = None) -> tuple[np.ndarray, int]:
    """The reference's sweeps and stopping test from ``V`` (fresh vertices every sweep), then its final backup.

    Returns:
        ``(Q, sweeps, V)``: ``Q`` shape (S, A), the backup of the last sweep's values ``V``, shape (S,)
        (:func:`causalnav.bounds.value.outer_bounds` needs both).
    """
    op = op or VertexMatrix(k, maximize=maximize)
    for it in range(1, max_iter + 1):
        op.refresh(V)
        new = _max_over_actions(op.q(V, r, gamma))
        change = _sup(new - V)
        V = new
        if change < threshold:
            break
    op.refresh(V)
    return op.q(V, r, gamma), it, V

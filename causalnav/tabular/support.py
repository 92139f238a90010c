"""Declared transition supports and terminal states, checked against records of ``(s, a, s')``.

A record is physically possible only if its next cell can be reached from its cell by
the arena's moves (:meth:`causalnav.tabular.arena.Arena.move`: stay, or step to a free
4-neighbour) within the *declared radius* of the start cell: 1 everywhere unless the
config declares a wider one (the simulator's ``bounds.support_radius``). Distances are
counted in moves through free cells, so a record never passes through a wall, even
when the radius allows two cells. A record outside the declared support is a data error
(wrong units, swapped coordinates, a gust the config does not allow for), not something
the bounds may silently absorb: a support mask built from the declaration would give it
probability zero.

The same check serves a user's file, a Minari dataset, the bounds stage and the Monte
Carlo ground truth of the simulator run (:func:`support_violations` takes plain arrays).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from causalnav.tabular.arena import ACTION_NAMES, N_ACTIONS, Arena


class SupportError(ValueError):
    """Records whose transition lies outside the declared support, or that start in a terminal state."""


def move_distances(arena: Arena) -> np.ndarray:
    """Fewest arena moves between free cells (breadth-first through free cells), shape (S, S).

    Unreachable pairs get ``S`` (more than any path), so ``d <= radius`` is false for them.
    """
    S = arena.n_states
    nbrs = [[arena.state_index(arena.move(c, a)) for a in range(1, N_ACTIONS + 1)] for c in arena.cells]
    dist = np.full((S, S), S, dtype=int)
    for s in range(S):
        dist[s, s] = 0
        q = deque([s])
        while q:
            x = q.popleft()
            for y in nbrs[x]:
                if dist[s, y] > dist[s, x] + 1:
                    dist[s, y] = dist[s, x] + 1
                    q.append(y)
    return dist


def within_moves(arena: Arena, radius: np.ndarray | int = 1):
    """``allowed[s, s2]``: ``s2`` is within ``radius[s]`` arena moves of ``s``, a sparse (S, S) bool matrix (CSR).

    A breadth-first search from each cell stopped at its radius: the cost grows with the
    cells within reach, not with ``S^2``, so it serves arenas of any size.

    Args:
        radius: one radius for every state, or one per state, shape (S,); at least 1.
    """
    import scipy.sparse as sp

    S = arena.n_states
    r = np.broadcast_to(np.asarray(radius, dtype=int), (S,))
    if S and (r < 1).any():
        raise ValueError(f"support radii must be at least 1, got {int(r.min())}")
    nbrs = _neighbour_lists(arena)
    rows: list[int] = []
    cols: list[int] = []
    for s in range(S):
        seen = {s}
        frontier = [s]
        for _ in range(int(r[s])):
            frontier = _next_ring(nbrs, frontier, seen)
            if not frontier:
                break
        rows.extend([s] * len(seen))
        cols.extend(seen)
    return sp.csr_matrix((np.ones(len(rows), dtype=bool), (rows, cols)), shape=(S, S))


def support_mask(arena: Arena, radius: np.ndarray | int = 1):
    """``mask[s, s2]``: ``s2`` is within ``radius[s]`` arena moves of ``s``, shape (S, S).

    A dense bool array up to ``DENSE_MAX_STATES`` free cells (the dense model's size), above
    that the sparse matrix of :func:`within_moves` (a 100x100 maze's dense mask would be
    28 MB, a 1000x1000 one's 775 GB).

    Args:
        radius: one radius for every state, or one per state, shape (S,); at least 1.
    """
    from causalnav.tabular.scenario import DENSE_MAX_STATES

    allowed = within_moves(arena, radius)
    return allowed.toarray() if arena.n_states <= DENSE_MAX_STATES else allowed


def moves_between(arena: Arena, s: int, s2: int) -> int:
    """Fewest arena moves from state ``s`` to ``s2`` through free cells; ``S`` when unreachable."""
    nbrs = _neighbour_lists(arena)
    seen, frontier, d = {s}, [s], 0
    while frontier:
        if s2 in seen:
            return d
        frontier = _next_ring(nbrs, frontier, seen)
        d += 1
    return arena.n_states


def _neighbour_lists(arena: Arena) -> list[list[int]]:
    """The state each move leads to from each state (itself when blocked), S lists of N_ACTIONS."""
    return [[arena.state_index(arena.move(c, a)) for a in range(1, N_ACTIONS + 1)] for c in arena.cells]


def _next_ring(nbrs: list[list[int]], frontier: list[int], seen: set[int]) -> list[int]:
    """The states one move beyond ``frontier`` not yet in ``seen`` (added to it): one step of a breadth-first search."""
    ring = []
    for x in frontier:
        for y in nbrs[x]:
            if y not in seen:
                seen.add(y)
                ring.append(y)
    return ring


def support_violations(state: np.ndarray, action: np.ndarray, next_state: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Indices of the records ``(s, a, s')`` outside the support, shape (K,).

    Args:
        state, action, next_state: 0-based indices, shape (N,).
        allowed: shape (S, S) (the same support for every action, dense or sparse) or (S, A, S).
    """
    s, a, s2 = (np.asarray(x, dtype=int) for x in (state, action, next_state))
    if not isinstance(allowed, np.ndarray):  # a sparse (S, S) matrix: indexing gives a (1, N) matrix
        ok = np.asarray(allowed[s, s2]).ravel().astype(bool) if s.size else np.zeros(0, dtype=bool)
    else:
        ok = allowed[s, s2] if allowed.ndim == 2 else allowed[s, a, s2]
    return np.flatnonzero(~ok)


def describe_pair(arena: Arena, s: int, a: int, s2: int) -> str:
    """``[x, y] --right--> [x', y']`` for a 0-based record, for messages."""
    (x, y), (nx, ny) = arena.cell_of(s), arena.cell_of(s2)
    return f"[{x}, {y}] --{ACTION_NAMES[int(a) + 1]}--> [{nx}, {ny}]"


def check_support(
    arena: Arena,
    state: np.ndarray,
    action: np.ndarray,
    next_state: np.ndarray,
    allowed: np.ndarray,
    *,
    where=None,
    radius: np.ndarray | int | None = None,
) -> None:
    """Raise :class:`SupportError` on the first record outside the support.

    The message names the record (``where(i)``, default ``"record i"``), the pair, how far
    the move went, the total number of such records, and what to do.

    Args:
        where: ``callable(i) -> str`` locating record ``i`` (a file line, an episode step).
        radius: the declared radius (for the message only).
    """
    bad = support_violations(state, action, next_state, allowed)
    if bad.size == 0:
        return
    i = int(bad[0])
    s, a, s2 = int(state[i]), int(action[i]), int(next_state[i])
    d = moves_between(arena, s, s2)
    loc = where(i) if where is not None else f"record {i}"
    far = "cannot be reached from there" if d >= arena.n_states else f"is {d} moves away"
    r = "" if radius is None else f" (declared radius {int(np.broadcast_to(np.asarray(radius), (arena.n_states,))[s])} at [{arena.cell_of(s)[0]}, {arena.cell_of(s)[1]}])"
    more = f"; {bad.size} records in all" if bad.size > 1 else ""
    raise SupportError(
        f"{loc}: transition {describe_pair(arena, s, a, s2)} leaves the declared support{r}: the next cell {far} "
        f"through free cells{more}. Fix the record, or declare a wider support (bounds.support_radius)"
    )


def terminal_states(n_states: int, declared: np.ndarray | None, next_state: np.ndarray, terminated: np.ndarray | None) -> np.ndarray:
    """The terminal states: those declared (goals, ``scenario.terminal``) and every ``s'`` a record marks ``terminated``, shape (S,)."""
    out = np.zeros(n_states, dtype=bool) if declared is None else np.asarray(declared, dtype=bool).copy()
    if terminated is not None:
        out[np.asarray(next_state)[np.asarray(terminated, dtype=bool)]] = True
    return out

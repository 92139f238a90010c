"""The context-aware demonstrator in the simulator: K episodes (or independent draws) batched through ``mujoco.rollout``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from causalnav.sim.discretise import lift_macro_steps, simulated_states_of
from causalnav.sim.task import ArenaTask
from causalnav.tabular.arena import ACTION_DELTAS
from causalnav.tabular.demonstrator import Transitions


@dataclass(frozen=True)
class Collected:
    """Demonstrator data and what the recording needs.

    Attributes:
        records: context-free lifted records (what goes into the dataset file).
        contexts: the hidden context of each record, shape (N,) (ground truth; never written to the dataset).
        start, end: positions at the start and end of each macro-step, shape (N, 2).
        paths: per recorded episode, a list of (record index, path (n_phys, 2)) for physics-step replay.
        off_centre_rate: fraction of macro-steps that ended off-centre.
        start_velocity, end_velocity: the robot's velocity at the start and end of each
            macro-step, m/s, shape (N, 2) (with the positions, the ``PointArena-v1`` observation).
    """

    records: Transitions
    contexts: np.ndarray
    start: np.ndarray
    end: np.ndarray
    paths: dict[int, list[tuple[int, np.ndarray]]]
    off_centre_rate: float
    start_velocity: np.ndarray | None = None
    end_velocity: np.ndarray | None = None


#: Paper action index (0-based) -> (dx, dy) of the servo target.
_DELTAS = np.array([ACTION_DELTAS[a] for a in (1, 2, 3, 4)], dtype=float)


def _choose(rng: np.random.Generator, policy: np.ndarray, u: np.ndarray, s: np.ndarray) -> np.ndarray:
    p = policy[u, s]  # (B, A)
    c = np.cumsum(p, axis=1)
    x = rng.random(len(s))[:, None]
    return np.minimum((x > c).sum(axis=1), p.shape[1] - 1)


def collect_demonstrations(
    task: ArenaTask,
    stepper,
    policy: np.ndarray,
    *,
    episodes: int,
    episode_length: int,
    mode: str,
    rng: np.random.Generator,
    record_paths: int = 0,
    progress=None,
) -> Collected:
    """Run the demonstrator ``pi(a | s, u)`` in the simulator, all episodes in lock-step.

    ``trajectories``: ``episodes`` episodes from the start cell, the context drawn per the
    scenario's timing, each ending at a goal or after ``episode_length`` macro-steps; a
    macro-step starts where the previous one ended (not snapped to the centre).
    ``independent``: ``episodes * episode_length`` single macro-steps from the centre of a
    uniformly drawn non-goal cell under a context drawn from the prior.

    Args:
        policy: shape (U, S, A), e.g. per-context value iteration on the lifted model, epsilon-greedy.
        record_paths: keep the physics-step paths of the first this many episodes.
        progress: optional ``callback(done, total)`` per macro-step round.
    """
    arena, cs = task.arena, task.config.cell_size
    rho = np.asarray(task.scenario.context_prior)
    cell_xy = np.array(arena.cells, dtype=float)
    is_goal = np.array([task.is_goal(s) for s in range(arena.n_states)])
    starts, ends, acts, rews, eps, ctxs, v0s, v1s, last = [], [], [], [], [], [], [], [], []
    paths: dict[int, list[tuple[int, np.ndarray]]] = {}
    n_rec = 0
    if mode == "independent":
        free = np.array([s for s in range(arena.n_states) if not task.is_goal(s)])
        n = episodes * episode_length
        s = rng.choice(free, size=n)
        u = rng.choice(len(rho), size=n, p=rho)
        rounds = [(np.arange(n), s, u, np.array([arena.cell_of(x) for x in s], dtype=float) * cs, np.zeros((n, 2)))]
        for idx, s, u, pos, vel in rounds:
            a = _choose(rng, policy, u, s)
            cells = cell_xy[s]
            br, gu = task.forces_batch(rng, u, cells)
            tg = (cells + _DELTAS[a]) * cs
            end, v2, _ = stepper.step(pos, vel, tg, br, gu)
            s2 = simulated_states_of(arena, end, cs)
            r = task.payout_batch(rng, u, s2)
            starts.append(pos), ends.append(end), acts.append(a), rews.append(r), eps.append(np.full(n, -1)), ctxs.append(u)
            v0s.append(vel), v1s.append(v2), last.append(np.ones(n, dtype=bool))
        if progress is not None:
            progress(1, 1)
    elif mode == "trajectories":
        K = episodes
        s0 = arena.state_index(arena.start)
        pos = np.tile(np.asarray(arena.start, dtype=float) * cs, (K, 1))
        vel = np.zeros((K, 2))
        state = np.full(K, s0)
        ctx = rng.choice(len(rho), size=K, p=rho)
        alive = np.ones(K, dtype=bool)
        for t in range(episode_length):
            idx = np.flatnonzero(alive)
            if idx.size == 0:
                break
            if task.per_step and t > 0:
                ctx[idx] = rng.choice(len(rho), size=idx.size, p=rho)
            a = _choose(rng, policy, ctx[idx], state[idx])
            n = idx.size
            cells = cell_xy[state[idx]]
            br, gu = task.forces_batch(rng, ctx[idx], cells)
            tg = (cells + _DELTAS[a]) * cs
            want = record_paths > 0 and idx[0] < record_paths
            end, v2, path = stepper.step(pos[idx], vel[idx], tg, br, gu, trajectory=want)
            s2 = simulated_states_of(arena, end, cs)
            r = task.payout_batch(rng, ctx[idx], s2)
            if want:
                for j, k in enumerate(idx):
                    if k < record_paths:
                        paths.setdefault(int(k), []).append((n_rec + j, path[j]))
            starts.append(pos[idx].copy()), ends.append(end), acts.append(a), rews.append(r), eps.append(idx), ctxs.append(ctx[idx].copy())
            v0s.append(vel[idx].copy()), v1s.append(v2), last.append(np.full(n, t == episode_length - 1))
            n_rec += n
            pos[idx], vel[idx], state[idx] = end, v2, s2
            alive[idx] = ~is_goal[s2]
            if progress is not None:
                progress(t + 1, episode_length)
    else:
        raise ValueError(f"collection mode must be 'trajectories' or 'independent', got {mode!r}")
    start, end = np.concatenate(starts), np.concatenate(ends)
    recs = lift_macro_steps(arena, cs, start, np.concatenate(acts), end, np.concatenate(rews), np.concatenate(eps))
    # Gymnasium's flags: a goal ends the episode; the time limit (or a single independent draw) cuts it.
    terminated = is_goal[recs.next_state]
    recs = dataclasses.replace(recs, terminated=terminated, truncated=np.concatenate(last) & ~terminated)
    from causalnav.sim.discretise import off_centre_rate

    return Collected(records=recs, contexts=np.concatenate(ctxs), start=start, end=end, paths=paths,
                     off_centre_rate=off_centre_rate(end, cs, task.config.centre_tolerance),
                     start_velocity=np.concatenate(v0s), end_velocity=np.concatenate(v1s))

"""The training loop: one learner, one environment, one seed; returns the learning curve and the returns collected."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from causalnav.agents.bound_check import Contradiction, stamp_episodes


class Agent(Protocol):
    """What :func:`train` needs from a learner (every learner in :data:`causalnav.agents.registry.LEARNERS` provides it)."""

    name: str

    def act(self, s: int) -> int: ...

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None: ...

    def value(self, s: int) -> float: ...

    def greedy_policy(self) -> np.ndarray: ...

    def q_table(self) -> np.ndarray: ...


@dataclass(frozen=True)
class TrainResult:
    """A learning curve.

    Attributes:
        values: ``V_hat(start_state)`` after each episode, shape (episodes,).
        policy_values: the true value of the greedy policy after each episode, shape
            (episodes,), or None when no ``eval_policy_value`` was given.
        lengths: steps taken in each episode, shape (episodes,).
        q_table: the learner's final table, shape (S, A).
        returns: the discounted return the learner collected in each episode,
            ``G_k = sum_t gamma**t r_t`` over the episode's steps ``t = 0, 1, ...``
            (truncated episodes end their sum at the time limit), shape (episodes,).
            Online regret is ``sum_k (V*(s0) - G_k)`` when every episode starts at s0.
        policies: the greedy policy after every ``policy_every``-th episode (and the
            first and last), shape (K, S), int8; None when ``policy_every`` was not given.
        policy_episodes: the 1-based episodes those policies were taken after, shape (K,).
        contradictions: the bounds the learner's own data contradicted (learners with a
            ``contradictions()`` method, see :mod:`causalnav.agents.bound_check`), each with
            the episode it was found in; empty for the others.
    """

    values: np.ndarray
    policy_values: np.ndarray | None
    lengths: np.ndarray
    q_table: np.ndarray
    returns: np.ndarray
    policies: np.ndarray | None = None
    policy_episodes: np.ndarray | None = None
    contradictions: tuple[Contradiction, ...] = ()


def train(
    env: Any,
    agent: Agent,
    *,
    episodes: int,
    max_steps: int,
    seed: int,
    start_state: int,
    eval_policy_value: Callable[[np.ndarray], float] | None = None,
    progress: Callable[[int, float], None] | None = None,
    gamma: float | None = None,
    policy_every: int | None = None,
) -> TrainResult:
    """Run ``agent`` on ``env`` for ``episodes`` episodes of at most ``max_steps`` steps.

    The environment is reset with ``seed`` once, then continues its own stream, so a
    (seed, agent generator) pair fixes the whole curve. A terminated step (a goal) is
    learned without bootstrapping; a truncated one (time limit) bootstraps as usual.

    Args:
        env: a Gymnasium environment with Discrete observations and actions (integer obs).
        agent: a learner (see :class:`Agent`).
        episodes: number of episodes.
        max_steps: episode length bound (the environment may truncate earlier).
        seed: passed to the first ``env.reset(seed=...)``.
        start_state: the state whose estimate ``V_hat`` is recorded.
        eval_policy_value: maps a greedy policy (S,) to its true value at the start state.
        progress: called as ``progress(episode_index, V_hat)`` after each episode.
        gamma: the discount of the recorded returns; None: the agent's own ``gamma``.
        policy_every: keep the greedy policy after episodes 1, k, 2k, ... and the last
            (for recordings). Reading the greedy policy draws no random numbers, so the
            curve is the same with or without it.

    Returns:
        A :class:`TrainResult`.

    Raises:
        ValueError: non-positive budgets, or no discount (neither ``gamma`` nor ``agent.gamma``) in [0, 1].
    """
    if episodes < 1 or max_steps < 1:
        raise ValueError("episodes and max_steps must be positive")
    if gamma is None:
        gamma = getattr(agent, "gamma", None)
        if gamma is None:
            raise ValueError(f"agent {type(agent).__name__} has no gamma attribute; pass train(..., gamma=...) for its returns")
    gamma = float(gamma)
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    if policy_every is not None and policy_every < 1:
        raise ValueError(f"policy_every must be a positive number of episodes, got {policy_every}")
    kept: list[np.ndarray] = []
    kept_at: list[int] = []
    returns = np.empty(episodes)
    values = np.empty(episodes)
    lengths = np.empty(episodes, dtype=np.int64)
    policy_values = np.empty(episodes) if eval_policy_value is not None else None
    act, update, step, reset = agent.act, agent.update, env.step, env.reset
    obs, _ = reset(seed=int(seed))
    for ep in range(episodes):
        if ep:
            obs, _ = reset()
        s = int(obs)
        t = 0
        # Bookkeeping only: the return draws nothing and feeds nothing back, so the curves
        # are those of a loop that does not record it.
        g, disc = 0.0, 1.0
        while t < max_steps:
            a = act(s)
            obs, r, terminated, truncated, _ = step(a)
            s2 = int(obs)
            r = float(r)
            update(s, a, r, s2, bool(terminated))
            g += disc * r
            disc *= gamma
            s = s2
            t += 1
            if terminated or truncated:
                break
        lengths[ep] = t
        returns[ep] = g
        values[ep] = agent.value(start_state)
        keep = policy_every is not None and (ep == 0 or (ep + 1) % policy_every == 0 or ep == episodes - 1)
        if policy_values is not None or keep:
            greedy = agent.greedy_policy()
            if policy_values is not None:
                policy_values[ep] = eval_policy_value(greedy)
            if keep:
                kept.append(np.asarray(greedy, dtype=np.int8))
                kept_at.append(ep + 1)
        if progress is not None:
            progress(ep, float(values[ep]))
    policies = np.stack(kept) if policy_every is not None else None
    policy_episodes = np.asarray(kept_at, dtype=np.int64) if policy_every is not None else None
    found = agent.contradictions() if hasattr(agent, "contradictions") else ()
    return TrainResult(values=values, policy_values=policy_values, lengths=lengths, q_table=agent.q_table(), returns=returns,
                       policies=policies, policy_episodes=policy_episodes, contradictions=stamp_episodes(found, lengths))


def cached_policy_evaluator(evaluate: Callable[[np.ndarray], float]) -> Callable[[np.ndarray], float]:
    """Wrap an exact policy evaluator with a cache keyed by the policy (greedy policies repeat across episodes).

    Args:
        evaluate: a deterministic policy, shape (S,) int (an action per state), to its true value.

    Returns:
        the same function of a policy (S,), evaluating each distinct policy once.
    """
    cache: dict[bytes, float] = {}

    def cached(policy: np.ndarray) -> float:
        key = np.ascontiguousarray(policy, dtype=np.int64).tobytes()
        v = cache.get(key)
        if v is None:
            v = cache[key] = float(evaluate(policy))
        return v

    return cached

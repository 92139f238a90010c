"""Tabular learners that cannot see the context, with and without the demonstrator's causal bounds.

Contract (stable; the MuJoCo grid environment uses it too)::

    make_agent(name, *, n_states, n_actions, gamma, hyper, q_bounds=None, reward_range, rng) -> Agent

        name:         "q" | "cbc_q" | "ucb_q" | "cb_ucb_q"
        n_states:     S, size of the Discrete observation space
        n_actions:    A, size of the Discrete action space (4 in the arenas)
        gamma:        discount factor in (0, 1)
        hyper:        QLearningHyper for "q"/"cbc_q", UCBQHyper for "ucb_q"/"cb_ucb_q"
        q_bounds:     (Q_lo, Q_hi), two float arrays of shape (S, A); required by the
                      causal variants "cbc_q" and "cb_ucb_q", ignored by the baselines
        reward_range: (r_min, r_max) of the rewards (UCB-Q's optimistic start and bonus scale)
        rng:          numpy.random.Generator, the agent's only source of randomness

    Agent: act(s) -> a; update(s, a, r, s2, terminated); value(s) -> V_hat(s);
    greedy_policy() -> (S,) int array; q_table() -> (S, A) array.

    train(env, agent, *, episodes, max_steps, seed, start_state, eval_policy_value=None, progress=None,
          policy_every=None) -> TrainResult

        env:               Gymnasium env, Discrete observations (ints) and Discrete(A)
                           actions; terminated=True marks absorbing states (goals)
        seed:              the first env.reset(seed=seed); later resets continue its stream
        start_state:       the state s0 whose V_hat(s0) is recorded after every episode
        eval_policy_value: optional, greedy policy (S,) -> its true value at s0
        progress:          optional callback progress(episode_index, V_hat(s0))

    TrainResult: values (episodes,), policy_values (episodes,) or None, lengths (episodes,),
    q_table (S, A); with policy_every=k also policies (K, S), the greedy policy after
    episodes 1, k, 2k, ... and the last, and policy_episodes (K,).

The naive model-based baseline is :func:`naive_baseline` (value iteration on the
confounded estimates, and the true return of its greedy policy).
"""

from __future__ import annotations

import numpy as np

from causalnav.agents.config import METHODS, GridConfig, LearningConfig, QLearningHyper, UCBQHyper
from causalnav.agents.naive import NaiveBaseline, naive_baseline
from causalnav.agents.tabular import CBCQLearning, CBUCBQLearning, QLearning, UCBQLearning
from causalnav.agents.training import Agent, TrainResult, cached_policy_evaluator, train

_CLASSES = {"q": QLearning, "cbc_q": CBCQLearning, "ucb_q": UCBQLearning, "cb_ucb_q": CBUCBQLearning}
_CAUSAL = {"cbc_q", "cb_ucb_q"}
_HYPER = {"q": QLearningHyper, "cbc_q": QLearningHyper, "ucb_q": UCBQHyper, "cb_ucb_q": UCBQHyper}


def make_agent(
    name: str,
    *,
    n_states: int,
    n_actions: int,
    gamma: float,
    hyper: QLearningHyper | UCBQHyper,
    q_bounds: tuple[np.ndarray, np.ndarray] | None = None,
    reward_range: tuple[float, float],
    rng: np.random.Generator,
) -> Agent:
    """Build a learner by name (see the module docstring for the contract).

    Raises:
        ValueError: an unknown name, a hyperparameter object of the wrong kind, a causal
            variant without ``q_bounds``, or bounds of the wrong shape or crossing.
    """
    if name not in _CLASSES:
        raise ValueError(f"unknown learner {name!r}; choose from {list(METHODS)}")
    if not isinstance(hyper, _HYPER[name]):
        raise ValueError(f"learner {name!r} takes {_HYPER[name].__name__}, got {type(hyper).__name__}")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must lie in (0, 1), got {gamma}")
    kwargs: dict = dict(n_states=int(n_states), n_actions=int(n_actions), gamma=float(gamma), hyper=hyper, rng=rng)
    if name in ("ucb_q", "cb_ucb_q"):
        kwargs["reward_range"] = reward_range
    if name in _CAUSAL:
        if q_bounds is None:
            raise ValueError(f"learner {name!r} needs q_bounds = (Q_lo, Q_hi) from the demonstrator's data")
        kwargs["q_bounds"] = q_bounds
    return _CLASSES[name](**kwargs)


__all__ = [
    "make_agent",
    "train",
    "TrainResult",
    "Agent",
    "cached_policy_evaluator",
    "QLearning",
    "CBCQLearning",
    "UCBQLearning",
    "CBUCBQLearning",
    "QLearningHyper",
    "UCBQHyper",
    "LearningConfig",
    "GridConfig",
    "METHODS",
    "NaiveBaseline",
    "naive_baseline",
]

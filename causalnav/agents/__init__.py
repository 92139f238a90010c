"""Tabular learners that cannot see the context, with and without the demonstrator's causal bounds.

Contract (stable; the MuJoCo grid environment uses it too)::

    make_agent(name, *, n_states, n_actions, gamma, hyper, q_bounds=None, reward_range, rng) -> Agent

        name:         a row of the registry LEARNERS ("q", "cbc_q", "ucb_q", "cb_ucb_q", "cbe_q", ...)
        n_states:     S, size of the Discrete observation space
        n_actions:    A, size of the Discrete action space (4 in the arenas)
        gamma:        discount factor in (0, 1)
        hyper:        the row's hyper_type (QLearningHyper for the Q-learning family, UCBQHyper for UCB-Q's)
        q_bounds:     (Q_lo, Q_hi), two float arrays of shape (S, A); required by every
                      learner that uses the causal bounds, ignored by the baselines
        reward_range: (r_min, r_max) of the rewards (UCB-Q's optimistic start and bonus scale)
        rng:          numpy.random.Generator, the agent's only source of randomness

    Agent: act(s) -> a; update(s, a, r, s2, terminated); value(s) -> V_hat(s);
    greedy_policy() -> (S,) int array; q_table() -> (S, A) array.

    train(env, agent, *, episodes, max_steps, seed, start_state, eval_policy_value=None, progress=None, gamma=None,
          policy_every=None) -> TrainResult

        env:               Gymnasium env, Discrete observations (ints) and Discrete(A)
                           actions; terminated=True marks absorbing states (goals)
        seed:              the first env.reset(seed=seed); later resets continue its stream
        start_state:       the state s0 whose V_hat(s0) is recorded after every episode
        eval_policy_value: optional, greedy policy (S,) -> its true value at s0
        progress:          optional callback progress(episode_index, V_hat(s0))
        gamma:             discount of the recorded returns (default: agent.gamma)

    TrainResult: values (episodes,), policy_values (episodes,) or None, lengths (episodes,),
    q_table (S, A), returns (episodes,): the discounted return collected in each episode; with
    policy_every=k also policies (K, S), the greedy policy after episodes 1, k, 2k, ... and the
    last, and policy_episodes (K,); contradictions (the bounds the learner's data contradicted, with episodes).

Adding a learner: one class plus one row of :data:`causalnav.agents.registry.LEARNERS`.
The naive model-based baseline is :func:`causalnav.bounds.naive_baseline` (value
iteration on the confounded estimates, and the true return of its greedy policy).
"""

from causalnav.agents.bound_check import BoundMonitor, Contradiction, contradictions_array, contradictions_records
from causalnav.agents.bound_learners import (
    BOUCBQLearning,
    CBCEQLearning,
    CBECBUCBQLearning,
    CBEQLearning,
    CBEUCBQLearning,
    SHUCBQLearning,
    SRCBCQLearning,
    eliminated_mask,
)
from causalnav.agents.hyper import QLearningHyper, UCBQHyper
from causalnav.agents.learners import CBCQLearning, CBUCBQLearning, QLearning, UCBQLearning
from causalnav.agents.registry import LEARNERS, METHODS, LearnerSpec, comparisons, learner, make_agent
from causalnav.agents.training import Agent, TrainResult, cached_policy_evaluator, train

__all__ = [
    "make_agent",
    "learner",
    "comparisons",
    "LEARNERS",
    "LearnerSpec",
    "METHODS",
    "train",
    "TrainResult",
    "Agent",
    "cached_policy_evaluator",
    "QLearning",
    "CBCQLearning",
    "UCBQLearning",
    "CBUCBQLearning",
    "CBEQLearning",
    "CBCEQLearning",
    "CBEUCBQLearning",
    "BOUCBQLearning",
    "CBECBUCBQLearning",
    "SHUCBQLearning",
    "SRCBCQLearning",
    "eliminated_mask",
    "BoundMonitor",
    "Contradiction",
    "contradictions_array",
    "contradictions_records",
    "QLearningHyper",
    "UCBQHyper",
]

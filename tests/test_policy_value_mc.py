"""``policy_value`` (every reported final policy value rests on it) against Monte Carlo rollouts of the learner's environment."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_agents import chain_mdp

from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.model import ContextualMDP, policy_value


def retry_mdp(timing: str) -> ContextualMDP:
    """State 0: 'try' (action 0) reaches the goal (state 1, absorbing) with probability 0.9 under u = 0 and 0.1
    under u = 1, paying 10 (u = 0) or 6 (u = 1), else stays and pays -1; 'wait' (action 1) stays and pays -0.5.

    One context per episode makes retries pay off very differently from a context redrawn at each step,
    so the two timings have far apart values (4.10 against 7.82 for 'always try').
    """
    values = np.array([-1.0, -0.5, 0.0, 6.0, 10.0])
    j = {v: i for i, v in enumerate(values)}
    U, S, A = 2, 2, 2
    P = np.zeros((U, S, A, S))
    R = np.zeros((U, S, A, S, len(values)))
    for u, (p, win) in enumerate([(0.9, 10.0), (0.1, 6.0)]):
        P[u, 0, 0] = [1 - p, p]
        R[u, 0, 0, 0, j[-1.0]] = 1.0
        R[u, 0, 0, 1, j[win]] = 1.0
        P[u, 0, 1, 0] = 1.0
        R[u, 0, 1, 0, j[-0.5]] = 1.0
        P[u, 1, :, 1] = 1.0
        R[u, 1, :, 1, j[0.0]] = 1.0
    return ContextualMDP(P=P, reward_values=values, reward_probs=R, rho=np.array([0.5, 0.5]), start=np.array([1.0, 0.0]), gamma=0.9,
                         absorbing=np.array([False, True]), timing=timing)


def monte_carlo_value(model: ContextualMDP, policy: np.ndarray, episodes: int, seed: int) -> tuple[float, float, float]:
    """Mean and standard error of the discounted return from the start state over episodes of the environment,
    and the largest bias that cutting episodes at the horizon can cause.
    """
    rng = np.random.default_rng(seed)
    r_max = float(np.abs(model.reward_values).max())
    horizon = 110  # 0.9 ** 110 * r_max / (1 - gamma) < 1e-3 for these models
    env = TabularArenaEnv(model=model, max_episode_steps=horizon)
    probs = np.eye(model.n_actions)[policy] if policy.ndim == 1 else policy
    cum = np.cumsum(probs, axis=1).tolist()
    returns = np.empty(episodes)
    s, _ = env.reset(seed=seed)
    for e in range(episodes):
        if e:
            s, _ = env.reset()
        g, disc, done = 0.0, 1.0, False
        while not done:
            x = rng.random()
            a = next(i for i, c in enumerate(cum[s]) if x < c)
            s, r, term, trunc, _ = env.step(a)
            g += disc * r
            disc *= model.gamma
            done = term or trunc
        returns[e] = g
    bias = model.gamma**horizon * r_max / (1 - model.gamma)
    return float(returns.mean()), float(returns.std(ddof=1) / np.sqrt(episodes)), bias


CASES = [
    ("retry", np.array([0, 0])),
    ("retry", np.array([[0.6, 0.4], [1.0, 0.0]])),  # a stochastic policy
    ("chain", np.array([0, 0, 0, 0])),
    ("chain", np.array([[0.5, 0.0, 0.0, 0.5], [0.7, 0.3, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])),
]


@pytest.mark.parametrize("timing", ["per_episode", "per_step"])
@pytest.mark.parametrize("case", range(len(CASES)))
def test_policy_value_matches_rollouts_of_the_environment(timing, case):
    name, policy = CASES[case]
    model = retry_mdp(timing) if name == "retry" else replace(chain_mdp(stochastic_reward=True), timing=timing)
    exact = policy_value(model, policy)
    s0 = int(np.argmax(model.start))
    mean, se, bias = monte_carlo_value(model, policy, episodes=1500, seed=100 + case)
    # Five standard errors (a false alarm has probability below 1e-6 per case, by the CLT) plus the cut-off bias.
    assert abs(exact[s0] - mean) <= 5 * se + bias, (exact[s0], mean, se)
    assert np.all(exact[model.absorbing] == 0)


def test_the_two_timings_are_told_apart():
    """The check above has the power to see a timing mix-up: the timings' values lie many standard errors apart."""
    pol = np.array([0, 0])
    ep, st = policy_value(retry_mdp("per_episode"), pol)[0], policy_value(retry_mdp("per_step"), pol)[0]
    _, se, _ = monte_carlo_value(retry_mdp("per_episode"), pol, episodes=1500, seed=1)
    assert abs(ep - st) > 20 * se

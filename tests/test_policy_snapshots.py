"""The thinned greedy policies that ``train`` keeps for recordings, and the demonstrator's hidden contexts:
neither changes a learning result or a dataset."""

from __future__ import annotations

import numpy as np
import pytest

from causalnav.agents import QLearningHyper, UCBQHyper, cached_policy_evaluator, make_agent, train
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.model import policy_value


def _reward_scenario():
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.scenario import build_model

    cfg = load_run_config("paper-reward")
    return cfg, build_model(cfg.scenario)


@pytest.mark.parametrize("name,hyper", [("q", QLearningHyper(epsilon=0.1, lr_exponent=0.8)), ("ucb_q", UCBQHyper(bonus_scale=0.001, horizon=5.0))])
def test_keeping_policies_changes_no_result(name, hyper):
    _, sc = _reward_scenario()
    m, s0 = sc.model, sc.start_state
    runs = []
    for every in (None, 7):
        agent = make_agent(name, n_states=m.n_states, n_actions=m.n_actions, gamma=m.gamma, hyper=hyper, reward_range=m.reward_range,
                           rng=np.random.default_rng(3))
        env = TabularArenaEnv(model=m, max_episode_steps=40)
        ev = cached_policy_evaluator(lambda pi: policy_value(m, pi)[s0])
        runs.append(train(env, agent, episodes=60, max_steps=40, seed=11, start_state=s0, eval_policy_value=ev, policy_every=every))
    plain, kept = runs
    for k in ("values", "policy_values", "lengths", "q_table"):
        np.testing.assert_array_equal(getattr(plain, k), getattr(kept, k))
    assert plain.policies is None and plain.policy_episodes is None
    assert kept.policy_episodes.tolist() == [1, *range(7, 60, 7), 60]
    assert kept.policies.shape == (len(kept.policy_episodes), m.n_states)
    # The last snapshot is the final greedy policy; its true value is the curve's last point.
    np.testing.assert_array_equal(kept.policies[-1], np.argmax(kept.q_table, axis=1))
    assert policy_value(m, kept.policies[-1].astype(int))[s0] == pytest.approx(kept.policy_values[-1])


def test_policy_every_must_be_positive():
    _, sc = _reward_scenario()
    m = sc.model
    agent = make_agent("q", n_states=m.n_states, n_actions=m.n_actions, gamma=m.gamma, hyper=QLearningHyper(), reward_range=m.reward_range,
                       rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="policy_every"):
        train(TabularArenaEnv(model=m, max_episode_steps=5), agent, episodes=2, max_steps=5, seed=0, start_state=0, policy_every=0)


@pytest.mark.parametrize("mode", ["trajectories", "independent"])
def test_collect_with_contexts_is_collect_plus_the_hidden_contexts(mode):
    from causalnav.tabular.demonstrator import collect, collect_with_contexts, demonstrator_policy

    cfg, sc = _reward_scenario()
    pi = demonstrator_policy(sc, cfg.demonstrator)
    # 200 episodes put at least 20 records of each context at [1, 4] in both modes (23 and 55 under u = 0).
    a = collect(sc, pi, episodes=200, episode_length=30, rng=np.random.default_rng(5), mode=mode)
    b, u = collect_with_contexts(sc, pi, episodes=200, episode_length=30, rng=np.random.default_rng(5), mode=mode)
    for k in ("state", "action", "next_state", "reward", "episode"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert u.shape == (len(b),) and set(u.tolist()) <= {0, 1}
    if mode == "trajectories":  # one context per episode in this scenario
        for k in np.unique(b.episode):
            assert len(set(u[b.episode == k].tolist())) == 1
    # The contexts are the ones the records were drawn under: at [1, 4] the demonstrator turns left
    # (action index 3, the paper's action 4) with probability 0.7 under u = 0 and 0.1 under u = 1, so each
    # context's frequency of left lies within 4 binomial standard errors of its own probability, and a
    # swapped or shuffled context (0.6 apart) would not.
    s = sc.state((1, 4))
    at = b.state == s
    left = b.action == 3
    for context in (0, 1):
        mine = at & (u == context)
        assert mine.sum() >= 20, f"too few records of context {context} at [1, 4] to test: {mine.sum()}"
        p = pi[context, s, 3]
        assert abs(left[mine].mean() - p) <= 4 * np.sqrt(p * (1 - p) / mine.sum())

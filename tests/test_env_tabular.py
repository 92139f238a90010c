"""The learner's environment: Gymnasium-conformant, seeded, and it never shows the hidden context."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from tests_support import steps_to_truncation

import causalnav  # noqa: F401  (registers the environment ids)
from causalnav.experiments.config import load_run_config
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.scenario import build_model


@pytest.fixture(scope="module")
def transition_model():
    return build_model(load_run_config("paper-transition").scenario).model


@pytest.mark.parametrize("config", ["paper-reward", "paper-transition"])
def test_check_env_passes_without_warnings(config):
    env = gym.make("causalnav/TabularArena-v0", config=config)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_observation_and_info_carry_no_context(transition_model):
    env = TabularArenaEnv(model=transition_model, max_episode_steps=50)
    assert env.observation_space == gym.spaces.Discrete(transition_model.n_states)
    assert env.action_space == gym.spaces.Discrete(4)
    rng = np.random.default_rng(0)
    for episode in range(20):
        obs, info = env.reset(seed=episode)
        assert info == {} and type(obs) is int
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(int(rng.integers(4)))
            assert info == {} and type(obs) is int and env.observation_space.contains(obs)
            done = term or trunc


def test_context_prior_and_timing(transition_model):
    from dataclasses import replace

    rho = transition_model.rho
    per_episode = TabularArenaEnv(model=replace(transition_model, timing="per_episode"), max_episode_steps=10)
    per_step = TabularArenaEnv(model=replace(transition_model, timing="per_step"), max_episode_steps=10)
    drawn, changed = [], 0
    for k in range(2000):
        per_episode.reset(seed=k)
        u0 = per_episode.hidden_context()
        drawn.append(u0)
        per_episode.step(1)  # 'right' from the start never ends an episode
        assert per_episode.hidden_context() == u0  # one context for the whole episode
    per_step.reset(seed=0)
    us = []
    for _ in range(2000):
        us.append(per_step.hidden_context())
        _, _, term, trunc, _ = per_step.step(1)
        if term or trunc:
            per_step.reset()
    changed = sum(a != b for a, b in zip(us, us[1:]))
    assert abs(np.mean(drawn) - rho[1]) < 0.04
    assert abs(np.mean(us) - rho[1]) < 0.04
    assert changed > 200  # redrawn at every step: consecutive contexts differ about 2 * 0.2 * 0.8 of the time


def test_same_seed_same_episodes_and_gymnasium_make_matches(transition_model):
    def rollout(env, seed):
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(123)
        trace = [obs]
        for _ in range(300):
            obs, r, term, trunc, _ = env.step(int(rng.integers(4)))
            trace += [obs, r, term, trunc]
            if term or trunc:
                trace.append(env.reset()[0])
        return trace

    steps = load_run_config("paper-transition").learning.max_steps  # the registered factory's truncation
    a = rollout(TabularArenaEnv(transition_model, max_episode_steps=steps), 7)
    b = rollout(gym.make("causalnav/TabularArena-v0", config="paper-transition"), 7)
    c = rollout(TabularArenaEnv(transition_model, max_episode_steps=steps), 8)
    assert a == b
    assert a != c


def test_termination_at_goals_and_truncation(transition_model):
    model = transition_model
    env = TabularArenaEnv(model=model, max_episode_steps=3)
    env.reset(seed=0)
    for t in range(3):
        _, _, term, trunc, _ = env.step(2)  # 'down' from the start: bumps the border, never a goal
        assert not term and trunc == (t == 2)
    with pytest.raises(RuntimeError, match=r"after the episode ended \(terminated or truncated\): call reset\(\)"):
        env.step(0)
    # Walk into the green goal along x = 4: right twice from [2, 0], then up.
    env = TabularArenaEnv(model=model, max_episode_steps=100)
    env.reset(seed=0)
    for a in (1, 1):
        env.step(a)
    term = False
    for _ in range(30):
        _, _, term, _, _ = env.step(0)
        if term:
            break
    assert term and model.absorbing[env._state]
    with pytest.raises(RuntimeError, match=r"after the episode ended \(terminated or truncated\): call reset\(\)"):
        env.step(0)
    env.reset()
    env.step(0)  # a new episode steps again


def test_empirical_kernel_is_the_marginal_under_per_step(transition_model):
    """Under per-step contexts the learner faces the marginal MDP: check the slipping move's frequencies."""
    model = transition_model
    P_bar, _ = model.marginal()
    env = TabularArenaEnv(model=model, max_episode_steps=1)
    # [0, 2] 'up' is one of the two context-dependent moves; put the robot there directly.
    from causalnav.tabular.scenario import build_model as _bm

    sc = _bm(load_run_config("paper-transition").scenario)
    s = sc.state((0, 2))
    counts = np.zeros(model.n_states)
    env.reset(seed=3)
    n = 4000
    for _ in range(n):
        env.reset()
        env._state = s  # test-only teleport: the start state is [2, 0]
        s2, *_ = env.step(0)
        counts[s2] += 1
    assert np.abs(counts / n - P_bar[s, 0]).max() < 0.03


def test_bad_arguments(transition_model):
    with pytest.raises(TypeError, match="ContextualMDP"):
        TabularArenaEnv("paper-reward")  # a config name goes through gymnasium.make
    with pytest.raises(ValueError):
        TabularArenaEnv(transition_model, max_episode_steps=0)
    env = TabularArenaEnv(transition_model)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(4)


def test_setting_np_random_restarts_the_stream():
    """Gymnasium's public ``np_random`` setter: two envs given equal generators then give equal episodes,
    whatever their earlier streams (the pre-drawn block of the old generator is dropped)."""
    from conftest import random_contextual_mdp

    model = random_contextual_mdp(np.random.default_rng(0), S=5, A=4)  # every step draws a successor and a reward

    def episodes(env):
        rng = np.random.default_rng(9)
        trace = []
        for _ in range(200):
            obs, r, term, trunc, _ = env.step(int(rng.integers(4)))
            trace += [obs, r]
            if term or trunc:
                env.reset()
        return trace

    a, b = TabularArenaEnv(model, max_episode_steps=20), TabularArenaEnv(model, max_episode_steps=20)
    a.reset(seed=1)
    b.reset(seed=2)
    for env in (a, b):
        env.np_random = np.random.default_rng(42)
        env.reset()  # no seed: the episode's start and context come from the new generator
    assert isinstance(a.np_random, np.random.Generator)
    assert episodes(a) == episodes(b)


def test_the_registered_limits_are_the_default_configs():
    """The ids' spec ``max_episode_steps`` (written out in causalnav.registration) equals the limit the default config sets."""
    from causalnav.registration import ENVIRONMENTS
    from causalnav.sim.envs import PointArenaEnv

    limits = {env_id: limit for env_id, (_, _, limit) in ENVIRONMENTS.items()}
    assert limits["causalnav/TabularArena-v0"] == load_run_config(ENVIRONMENTS["causalnav/TabularArena-v0"][1]).learning.max_steps
    wind = load_run_config(ENVIRONMENTS["causalnav/PointArenaGrid-v1"][1])
    assert limits["causalnav/PointArenaGrid-v1"] == wind.mujoco.max_steps
    assert limits["causalnav/PointArena-v1"] == PointArenaEnv(wind.scenario, wind.mujoco)._limit
    for env_id, limit in limits.items():
        assert gym.spec(env_id).max_episode_steps == limit


def test_the_spec_states_the_step_limit_and_make_sets_it_exactly():
    from gymnasium.wrappers import TimeAwareObservation

    left = 3  # along the bottom row from the start [2, 0]: never a goal
    env = gym.make("causalnav/TabularArena-v0")
    assert env.spec.max_episode_steps == 100 == steps_to_truncation(env, left)
    for n in (7, 130):  # shorter and longer than the default config's 100
        env = gym.make("causalnav/TabularArena-v0", config="paper-transition", max_episode_steps=n)
        assert env.spec.max_episode_steps == n == steps_to_truncation(env, left)
    timed = TimeAwareObservation(gym.make("causalnav/TabularArena-v0"), flatten=False)
    assert timed.observation_space["time"].high[0] == 100  # read from the spec
    timed.reset(seed=0)
    assert timed.step(left)[0]["time"][0] == 1
    # Built directly (as the project's runs do), the environment keeps its own limit.
    assert steps_to_truncation(TabularArenaEnv(build_model(load_run_config("paper-reward").scenario).model, max_episode_steps=12), left) == 12
    assert steps_to_truncation(TabularArenaEnv(build_model(load_run_config("paper-reward").scenario).model, max_episode_steps=None), left, cap=500) is None


@pytest.mark.parametrize("config", ["paper-reward", "paper-transition"])
def test_a_context_fixed_at_reset_gives_each_contexts_own_value(config):
    """reset(options={"context": u}) runs the episode under u at every step (per-step timing too): the Monte Carlo
    return of a fixed policy from the start matches V^pi_u of the per-context MDP, computed exactly from the model."""
    from causalnav.tabular.model import learner_optimum, policy_evaluation

    model = build_model(load_run_config(config).scenario).model
    policy = learner_optimum(model).policy
    env = TabularArenaEnv(model)
    env.reset(seed=11)
    s0 = int(np.flatnonzero(model.start)[0])
    values = []
    for u in range(model.n_contexts):
        exact = policy_evaluation(*model.context_mdp(u), model.gamma, policy)[s0]
        returns = []
        for _ in range(3000):
            s, _ = env.reset(options={"context": u})
            g, disc, done = 0.0, 1.0, False
            while not done:
                assert env.hidden_context() == u  # never redrawn
                s, r, term, trunc, _ = env.step(int(policy[s]))
                g += disc * r
                disc *= model.gamma
                done = term or trunc
            returns.append(g)
        se = np.std(returns) / np.sqrt(len(returns))
        assert abs(np.mean(returns) - exact) <= 5 * se + 1e-9, (u, np.mean(returns), exact, se)
        values.append(exact)
    assert abs(values[0] - values[1]) > 0.1  # the contexts differ, so the check has the power to see a wrong one
    # Without the option the context is drawn again (from the prior: both seen), and bad options are refused.
    seen = set()
    for _ in range(200):
        env.reset()
        seen.add(env.hidden_context())
    assert seen == {0, 1}
    for bad in ({"context": 2}, {"context": 1.0}, {"ctx": 0}):
        with pytest.raises(ValueError, match="options"):
            env.reset(options=bad)

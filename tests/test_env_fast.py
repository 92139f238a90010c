"""The tabular environment's fast step gives, seed for seed, the trajectories of the original implementation;
the successor-list (large-arena) model gives those of the dense one."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_contextual_mdp
from gymnasium.utils import seeding

from causalnav.config import load_run_config
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.scenario import build_model


class OriginalStep:
    """The environment's sampling before the hot path was inlined, kept as the reference: blocks of 1024
    uniforms from the reset seed's generator; the next state by inverse CDF over its support in index
    order, then the reward (if it has more than one value), then the next context (per-step timing)."""

    def __init__(self, model, max_steps: int) -> None:
        self.m, self.max_steps = model, max_steps

    def _u(self) -> float:
        if self.i >= len(self.buf):
            self.buf = self.rng.random(1024).tolist()
            self.i = 0
        self.i += 1
        return self.buf[self.i - 1]

    @staticmethod
    def _draw(probs: np.ndarray, x: float | None) -> int:
        support = np.flatnonzero(probs > 0)
        if len(support) == 1:
            return int(support[0])
        cum = np.cumsum(probs[support])
        cum[-1] = 1.0
        for c, k in zip(cum, support):
            if x < c:
                return int(k)
        return int(support[-1])

    def _pick(self, probs: np.ndarray) -> int:
        return self._draw(probs, self._u() if (probs > 0).sum() > 1 else None)

    def reset(self, seed=None):
        if seed is not None:
            self.rng, _ = seeding.np_random(seed)
            self.buf, self.i = [], 0
        self.s = self._pick(self.m.start)
        self.u = self._pick(self.m.rho)
        self.t = 0
        return self.s

    def step(self, a: int):
        m = self.m
        s2 = self._pick(m.P[self.u, self.s, a])
        law = m.reward_probs[self.u, self.s, a, s2]
        r = float(m.reward_values[self._pick(law)])
        self.s = s2
        self.t += 1
        if m.timing == "per_step":
            self.u = self._pick(m.rho)
        term = bool(m.absorbing[s2])
        return s2, r, term, (not term) and self.t >= self.max_steps


def _trajectories(env, actions, seed):
    """(obs after reset, then (obs, reward, terminated, truncated) per step and the obs after each reset)."""
    def reset(**kw):
        out = env.reset(**kw)
        return int(out[0] if isinstance(out, tuple) else out)

    out = [reset(seed=seed)]
    for a in actions:
        s2, r, term, trunc = env.step(int(a))[:4]
        out.append((int(s2), float(r), bool(term), bool(trunc)))
        if term or trunc:
            out.append(reset())
    return out


@pytest.mark.parametrize("timing", ["per_step", "per_episode"])
@pytest.mark.parametrize("seed", range(3))
def test_fast_step_reproduces_the_original_trajectories_on_random_models(seed, timing):
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=6, A=3, U=3, R=3, timing=timing)
    actions = rng.integers(0, 3, 3000)
    ref = OriginalStep(model, max_steps=7)
    env = TabularArenaEnv(model=model, max_episode_steps=7)
    assert _trajectories(env, actions, 11) == _trajectories(ref, actions, 11)


@pytest.mark.parametrize("config", ["paper-reward", "paper-transition", "maze-20"])
def test_fast_step_reproduces_the_original_trajectories_on_the_shipped_scenarios(config):
    model = build_model(load_run_config(config).scenario).model
    actions = np.random.default_rng(5).integers(0, 4, 5000)
    ref = OriginalStep(model, max_steps=60)
    env = TabularArenaEnv(model=model, max_episode_steps=60)
    assert _trajectories(env, actions, 3) == _trajectories(ref, actions, 3)


def test_successor_list_model_gives_the_dense_models_trajectories():
    cfg = load_run_config("maze-20").scenario
    dense = TabularArenaEnv(model=build_model(cfg).model, max_episode_steps=80)
    listed = TabularArenaEnv(model=build_model(cfg, sparse=True).model, max_episode_steps=80)
    actions = np.random.default_rng(2).integers(0, 4, 5000)
    assert _trajectories(dense, actions, 9) == _trajectories(listed, actions, 9)

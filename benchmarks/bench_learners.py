"""Learner throughput on a large maze (not part of the tests).

    python benchmarks/bench_learners.py [--config maze-100] [--seconds 5]

1. The tabular environment's cost per step: ``TabularArenaEnv`` (random actions, resets
   included) against two environments on the same MDP in the style of Gymnasium's
   FrozenLake, whose dynamics are a dict ``P[u][s][a]`` of ``(probability, next state,
   reward, terminated)`` lists:

   - *minimal*: the lookup and an inverse-CDF draw from a block of pre-drawn uniforms,
     nothing else (no checks, no truncation, no info): the floor for a Python environment;
   - *FrozenLake*: FrozenLake's own ``step`` (``categorical_sample`` over the list, one
     ``np_random.random()`` per draw).

   The ratio ``TabularArenaEnv / minimal`` is the environment's overhead (target <= 1.5).
2. Each tabular learner's environment steps per second through ``causalnav.agents.train``
   (act, step, update), without and with the per-episode exact evaluation of the greedy
   policy that ``causalnav reproduce`` records.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

_BLOCK = 1024


def frozenlake_table(model) -> list:
    """``P[u][s][a]``: FrozenLake-style lists of ``(probability, next state, reward, terminated)``."""
    from causalnav.tabular.sparse import SparseContextualMDP

    U, S, A = model.n_contexts, model.n_states, model.n_actions
    rv = model.reward_values.tolist()
    table = []
    for u in range(U):
        Pu = []
        for s in range(S):
            Ps = []
            for a in range(A):
                rows = []
                if isinstance(model, SparseContextualMDP):
                    pairs = [(int(model.succ[s, a, k]), float(model.probs[u, s, a, k]), model.reward_probs[u, s, a, k]) for k in range(model.succ.shape[2])]
                else:
                    pairs = [(int(s2), float(model.P[u, s, a, s2]), model.reward_probs[u, s, a, s2]) for s2 in np.flatnonzero(model.P[u, s, a] > 0)]
                for s2, p, law in pairs:
                    if p <= 0:
                        continue
                    for j in np.flatnonzero(law > 0):
                        rows.append((p * float(law[j]), s2, rv[j], bool(model.absorbing[s2])))
                Ps.append(rows)
            Pu.append(Ps)
        table.append(Pu)
    return table


class MinimalEnv:
    """The floor: a dict lookup and an inverse-CDF draw per step (context redrawn per step, as in the maze configs)."""

    def __init__(self, table: list, rho: np.ndarray, start: int, seed: int) -> None:
        self.table = [[[self._cum(rows) for rows in Ps] for Ps in Pu] for Pu in table]
        self.rho_cum = np.cumsum(rho).tolist()
        self.rng = np.random.default_rng(seed)
        self.buf: list[float] = []
        self.i = 0
        self.start = start
        self.s = start
        self.u = 0

    @staticmethod
    def _cum(rows):
        acc, out = 0.0, []
        for p, s2, r, t in rows:
            acc += p
            out.append((acc, s2, r, t))
        return tuple(out)

    def _x(self) -> float:
        if self.i >= len(self.buf):
            self.buf = self.rng.random(_BLOCK).tolist()
            self.i = 0
        self.i += 1
        return self.buf[self.i - 1]

    def reset(self) -> int:
        self.s = self.start
        return self.s

    def step(self, a: int):
        x = self._x()
        u = 0
        for c in self.rho_cum:
            if x < c:
                break
            u += 1
        rows = self.table[u][self.s][a]
        if len(rows) > 1:
            x = self._x()
            for row in rows:
                if x < row[0]:
                    break
        else:
            row = rows[0]
        self.s = row[1]
        return row[1], row[2], row[3], False, {}


class FrozenLakeStyleEnv:
    """Gymnasium FrozenLake's ``step``: ``categorical_sample`` over ``P[s][a]`` with ``np_random``."""

    def __init__(self, table: list, rho: np.ndarray, start: int, seed: int) -> None:
        from gymnasium.utils import seeding

        self.P = table
        self.rho = rho
        self.np_random, _ = seeding.np_random(seed)
        self.start = start
        self.s = start

    def reset(self) -> int:
        self.s = self.start
        return self.s

    def step(self, a: int):
        from gymnasium.envs.toy_text.utils import categorical_sample

        u = categorical_sample(self.rho, self.np_random)
        transitions = self.P[u][self.s][a]
        i = categorical_sample([t[0] for t in transitions], self.np_random)
        p, s, r, t = transitions[i]
        self.s = s
        return int(s), r, t, False, {"prob": p}


def _burst(env, actions: np.ndarray, n: int, max_steps: int) -> float:
    """Seconds for ``n`` random steps (resets included)."""
    step, reset = env.step, env.reset
    reset()
    t = 0
    t0 = time.perf_counter()
    for k in range(n):
        _, _, term, trunc, _ = step(int(actions[k]))
        t += 1
        if term or trunc or t >= max_steps:
            reset()
            t = 0
    return time.perf_counter() - t0


def _rates(envs: dict, actions: np.ndarray, seconds: float, max_steps: int, n: int = 50_000) -> dict[str, float]:
    """Steps per second of each environment: bursts of ``n`` steps taken in turn until ``seconds`` each, best burst kept
    (on a shared machine the best burst is the least disturbed one)."""
    best = {name: np.inf for name in envs}
    spent = {name: 0.0 for name in envs}
    while min(spent.values()) < seconds:
        for name, env in envs.items():
            dt = _burst(env, actions, n, max_steps)
            best[name] = min(best[name], dt)
            spent[name] += dt
    return {name: n / dt for name, dt in best.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="maze-100")
    ap.add_argument("--seconds", type=float, default=5.0, help="wall-clock per measurement")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per learner measurement")
    ap.add_argument("--max-steps", type=int, default=None, help="episode length (default: the config's learning.max_steps)")
    args = ap.parse_args(argv)

    from causalnav.agents import cached_policy_evaluator, make_agent, train
    from causalnav.experiments.bounds_stage import compute_bounds
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.env import TabularArenaEnv
    from causalnav.tabular.model import policy_value

    cfg = load_run_config(args.config)
    t0 = time.perf_counter()
    res = compute_bounds(cfg)
    t_bounds = time.perf_counter() - t0
    model, s0 = res.scenario.model, res.scenario.start_state
    max_steps = args.max_steps or cfg.learning.max_steps
    print(f"config {args.config}: {model.n_states:,} states, {model.n_contexts} contexts ({model.timing}), {type(model).__name__}, "
          f"bounds stage {t_bounds:.1f} s; {os.cpu_count()} cores, shared (timings under load)")

    # 1. Environment cost per step.
    t0 = time.perf_counter()
    env = TabularArenaEnv(model=model, max_episode_steps=max_steps)
    t_env = time.perf_counter() - t0
    env.reset(seed=0)
    table = frozenlake_table(model)
    actions = np.random.default_rng(0).integers(0, model.n_actions, size=50_000)

    class Ours:
        def reset(self):
            return env.reset()

        step = staticmethod(env.step)

    rates = _rates({"TabularArenaEnv": Ours(), "minimal dict lookup": MinimalEnv(table, model.rho, s0, 0),
                    "FrozenLake-style step": FrozenLakeStyleEnv(table, model.rho, s0, 0)}, actions, args.seconds, max_steps)
    print(f"environment steps per second (random actions, resets included, best of interleaved 50,000-step bursts; "
          f"TabularArenaEnv built in {t_env:.2f} s):")
    for name, r in rates.items():
        print(f"  {name:<24} {r:12,.0f} steps/s   {1e9 / r:8.0f} ns/step")
    ratio = rates["minimal dict lookup"] / rates["TabularArenaEnv"]
    print(f"  cost per step, TabularArenaEnv / minimal: {ratio:.2f}x (target <= 1.5); "
          f"FrozenLake-style / TabularArenaEnv: {rates['TabularArenaEnv'] / rates['FrozenLake-style step']:.2f}x")

    # 2. Learners through train().
    L = cfg.learning
    print(f"learners through causalnav.agents.train, {args.episodes} episodes of at most {max_steps} steps:")
    for method in ("q", "cbc_q", "ucb_q", "cb_ucb_q"):
        hyper = L.q if method in ("q", "cbc_q") else L.ucb
        line = f"  {method:<9}"
        for with_eval in (False, True):
            env = TabularArenaEnv(model=model, max_episode_steps=max_steps)
            agent = make_agent(method, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=hyper,
                               q_bounds=(res.values.Q_lo, res.values.Q_hi), reward_range=model.reward_range, rng=np.random.default_rng(1))
            evaluate = cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0]) if with_eval else None
            t0 = time.perf_counter()
            out = train(env, agent, episodes=args.episodes, max_steps=max_steps, seed=0, start_state=s0, eval_policy_value=evaluate)
            dt = time.perf_counter() - t0
            steps = int(out.lengths.sum())
            line += f"   {'with' if with_eval else 'without'} policy evaluation: {steps / dt:10,.0f} steps/s ({steps:,} steps in {dt:.2f} s)"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())

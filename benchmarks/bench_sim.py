"""Benchmark of the MuJoCo testbed (not part of the tests): environment overhead and batched data collection.

    python benchmarks/bench_sim.py [--config mujoco-wind] [--seconds 5]    (mujoco-maze-20: the generated 20x20 maze)

1. Physics steps per second of ``causalnav/PointArenaGrid-v1`` (random macro-actions,
   resets included) against raw ``mujoco.mj_step`` on the same compiled model, as the
   ratio raw / env (the environment's overhead; target <= 1.5). Raw is measured two ways:
   ``mj_step(m, d, nstep=n)`` (C loop, what the environment calls) and one ``mj_step``
   call per step from Python.
2. The context-aware demonstrator's data collection through ``mujoco.rollout`` (batched,
   all episodes in lock-step), in macro-steps and physics steps per second, against the
   same demonstrator stepping one ``PointArenaGrid-v1`` environment.
3. The Monte Carlo lifted model, rollouts per second.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _timed(fn, seconds: float) -> tuple[int, float]:
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        n += fn()
    return n, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="mujoco-wind", help="a run config with a [mujoco] table, e.g. mujoco-maze-20")
    ap.add_argument("--seconds", type=float, default=5.0, help="wall-clock per measurement")
    ap.add_argument("--episodes", type=int, default=1000, help="demonstrator episodes for the collection benchmark")
    ap.add_argument("--overhead-only", action="store_true", help="measure the environment's overhead only (skip 2 and 3)")
    args = ap.parse_args(argv)

    import gymnasium as gym

    import causalnav  # noqa: F401
    from causalnav.sim.collect import collect_demonstrations
    from causalnav.sim.discretise import estimate_lifted_model
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics, mujoco
    from causalnav.sim.task import ArenaTask
    from causalnav.tabular.demonstrator import demonstrator_policy

    env = gym.make("causalnav/PointArenaGrid-v1", config=args.config).unwrapped
    cfg = env.cfg
    per_macro = cfg.move_steps + cfg.settle_steps
    print(f"config {args.config}: timestep {cfg.timestep} s, {per_macro} physics steps per macro-step, {os.cpu_count()} cores, mujoco {mujoco.__version__}")
    from causalnav.sim.physics import merged_wall_boxes

    arena = env.arena
    print(f"arena {arena.width}x{arena.height}: {arena.n_states} free cells, {len(arena.walls)} wall cells merged into "
          f"{len(merged_wall_boxes(arena))} boxes; model: {env.physics.model.ngeom} geoms, {env.physics.model.nbody} bodies")

    # 1. Environment against raw physics on the same model.
    m, d = env.physics.model, env.physics.data
    env.reset(seed=0)
    d.ctrl[:2] = [2.0, 1.0]

    def raw_c() -> int:
        mujoco.mj_step(m, d, nstep=per_macro)
        return per_macro

    def raw_py() -> int:
        for _ in range(per_macro):
            mujoco.mj_step(m, d)
        return per_macro

    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, size=1_000_000)
    k = [0]
    deltas = np.array([[0, 1], [1, 0], [0, -1], [-1, 0]], dtype=float) * cfg.cell_size
    cs = cfg.cell_size

    def raw_macro() -> int:
        # The environment's physics without the environment: a random neighbour's centre as the
        # servo target for the move phase, then the nearest centre for the settle phase.
        a = int(actions[k[0] % len(actions)])
        k[0] += 1
        d.ctrl[0] = round(float(d.qpos[0]) / cs) * cs + deltas[a, 0]
        d.ctrl[1] = round(float(d.qpos[1]) / cs) * cs + deltas[a, 1]
        mujoco.mj_step(m, d, nstep=cfg.move_steps)
        d.ctrl[0] = round(float(d.qpos[0]) / cs) * cs
        d.ctrl[1] = round(float(d.qpos[1]) / cs) * cs
        if cfg.settle_steps:
            mujoco.mj_step(m, d, nstep=cfg.settle_steps)
        return per_macro

    def env_step() -> int:
        _, _, term, trunc, _ = env.step(int(actions[k[0] % len(actions)]))
        k[0] += 1
        if term or trunc:
            env.reset()
        return per_macro

    def prepare_raw():
        env.reset(seed=0)
        d.ctrl[:2] = [2.0, 1.0]

    # Bursts of each measurement in turn, best burst kept: on a shared machine the least disturbed one.
    runs = {"raw_c": (raw_c, prepare_raw), "raw_py": (raw_py, prepare_raw), "raw_macro": (raw_macro, lambda: env.reset(seed=0)),
            "env": (env_step, lambda: env.reset(seed=0))}
    best = {name: 0.0 for name in runs}
    spent = {name: 0.0 for name in runs}
    burst = min(1.0, args.seconds / 4)
    while min(spent.values()) < args.seconds:
        for name, (fn, prep) in runs.items():
            prep()
            n, t = _timed(fn, burst)
            best[name] = max(best[name], n / t)
            spent[name] += t
    raw_c_rate, raw_py_rate, raw_macro_rate, env_rate = best["raw_c"], best["raw_py"], best["raw_macro"], best["env"]
    print(f"(best of interleaved {burst:.1f} s bursts, {args.seconds:g} s each)")
    print(f"raw mj_step(nstep={per_macro}):     {raw_c_rate:12,.0f} physics steps/s")
    print(f"raw mj_step, one call per step:   {raw_py_rate:12,.0f} physics steps/s")
    print(f"raw macro-steps (random moves):   {raw_macro_rate:12,.0f} physics steps/s (the env's physics, no env)")
    print(f"PointArenaGrid-v1 (random moves): {env_rate:12,.0f} physics steps/s ({env_rate / per_macro:,.0f} macro-steps/s)")
    print(f"overhead ratio raw(nstep) / env:  {raw_c_rate / env_rate:.3f}  (target <= 1.5)")
    print(f"ratio raw(per call) / env:        {raw_py_rate / env_rate:.3f}")
    print(f"ratio raw macro-steps / env:      {raw_macro_rate / env_rate:.3f}")

    # Contacts per physics step over random macro-steps (one step at a time, through the recording hook).
    ncon: list[int] = []
    probe = gym.make("causalnav/PointArenaGrid-v1", config=args.config, on_physics_step=lambda ph: ncon.append(int(ph.data.ncon))).unwrapped
    probe.reset(seed=1)
    for a in rng.integers(0, 4, size=300):
        _, _, term, trunc, _ = probe.step(int(a))
        if term or trunc:
            probe.reset()
    ncon_arr = np.array(ncon)
    print(f"contacts per physics step over 300 random macro-steps: mean {ncon_arr.mean():.2f}, max {ncon_arr.max()}, "
          f"{(ncon_arr > 0).mean():.1%} of steps with any")

    if args.overhead_only:
        return 0

    # 2. Demonstrator data collection: batched through mujoco.rollout vs one environment.
    from causalnav.experiments.config import load_run_config

    rc = load_run_config(args.config)
    task = ArenaTask.build(rc.scenario, rc.mujoco)
    ph = Physics.build(task.arena, rc.mujoco, goals=task.goals_by_name(), wind_cells=list(task.wind_of))
    stepper = BatchStepper(ph)
    t0 = time.perf_counter()
    lm = estimate_lifted_model(task, stepper, rollouts=100, rng=np.random.default_rng(1))
    t_mc = time.perf_counter() - t0
    n_mc = int(lm.counts.sum())
    print(f"MC lifted model through mujoco.rollout: {n_mc / t_mc:,.0f} macro-step rollouts/s ({n_mc * per_macro / t_mc:,.0f} physics steps/s)")
    policy = demonstrator_policy(lm.scenario, rc.demonstrator)
    b = rc.bounds
    t0 = time.perf_counter()
    col = collect_demonstrations(task, stepper, policy, episodes=args.episodes, episode_length=b.episode_length, mode="trajectories",
                                 rng=np.random.default_rng(2))
    t_col = time.perf_counter() - t0
    n_col = len(col.records)
    print(f"demonstrator, {args.episodes} episodes through mujoco.rollout ({stepper.threads or len(stepper._datas)} threads): "
          f"{n_col / t_col:,.0f} macro-steps/s ({n_col * per_macro / t_col:,.0f} physics steps/s), {n_col} records in {t_col:.2f} s")

    # The same demonstrator, one environment, one macro-step at a time.
    demo_env = gym.make("causalnav/PointArenaGrid-v1", config=args.config).unwrapped
    prng = np.random.default_rng(3)
    state = {"s": demo_env.reset(seed=0)[0], "t": 0}

    def demo_step() -> int:
        u = demo_env.hidden_context()
        a = int(prng.choice(4, p=policy[u, state["s"]]))
        s2, _, term, trunc, _ = demo_env.step(a)
        state["t"] += 1
        if term or trunc or state["t"] >= b.episode_length:
            s2, _ = demo_env.reset()
            state["t"] = 0
        state["s"] = s2
        return 1

    n_seq, t_seq = _timed(demo_step, args.seconds)
    print(f"demonstrator, one environment:      {n_seq / t_seq:,.0f} macro-steps/s; batched speed-up {n_col / t_col / (n_seq / t_seq):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())

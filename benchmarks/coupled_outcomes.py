"""What bounding the next state and the reward as one outcome buys: the start state's value interval, apart and coupled.

Three kinds of problem:

- the shipped scenarios: the paper's two (exact joints) and the two MuJoCo configs (a dataset
  from the simulator's demonstrator, as ``causalnav collect CONFIG --source mujoco`` writes it,
  plug-in and at ``delta = 0.05``), each with and without the shipped floor ``f = 0.1``, and
  mujoco-wind with its wind moved below the goals (:func:`wind_below_the_goals`);
- random confounded contextual MDPs (the test helpers' generator; exact joints), whose rewards
  depend on the next state;
- the toy of ``tests/test_bounds_coupled.py``, where entering the goal is uncertain;
- a large arena (``maze-100``, 5,258 cells, on successor lists), exact and sampled: the bounds and
  how long they take, apart and coupled, and the coupled iteration started from 0 instead of
  from the separate bounds (``--large``).

Run: ``python benchmarks/coupled_outcomes.py [--random 200] [--large]`` (about a minute on 2 cores; ``--large``
about 4 minutes more).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from causalnav.bounds import interval_value_iteration, model_intervals  # noqa: E402
from causalnav.bounds.coupled import coupled_value_iteration, listed_outcomes, outcome_box, outcome_support  # noqa: E402
from causalnav.configio import ConfigError  # noqa: E402
from causalnav.experiments.bounds_stage import bounds_from_data, compute_bounds, prior_transition_support  # noqa: E402
from causalnav.experiments.config import load_run_config  # noqa: E402
from causalnav.experiments.dataset_io import collect_demonstrator  # noqa: E402
from causalnav.tabular.demonstrator import demonstrator_policy  # noqa: E402
from causalnav.tabular.model import learner_optimum  # noqa: E402
from causalnav.tabular.observational import empirical_joints, exact_joints  # noqa: E402
from causalnav.tabular.scenario import build_model  # noqa: E402


def _coupled(cfg):
    return dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, couple_outcomes=True))


def _row(name: str, data: str, apart, coupled, s0: int, v_star: float) -> str:
    w0, w1 = apart.V_hi[s0] - apart.V_lo[s0], coupled.V_hi[s0] - coupled.V_lo[s0]
    change = 100 * (w1 / w0 - 1)
    change = 0.0 if abs(change) < 0.05 else change  # rounding, not a change
    moved = int(np.sum(np.abs(coupled.Q_hi - apart.Q_hi) > 1e-9) + np.sum(np.abs(coupled.Q_lo - apart.Q_lo) > 1e-9))
    return (f"| {name} | {data} | [{apart.V_lo[s0]:.4f}, {apart.V_hi[s0]:.4f}] | [{coupled.V_lo[s0]:.4f}, {coupled.V_hi[s0]:.4f}] "
            f"| {change:+.1f} % | {moved} | {v_star:.4f} | {_inside(apart, v_star, s0)} / {_inside(coupled, v_star, s0)} |")


def _inside(vb, v_star: float, s0: int) -> str:
    return "yes" if vb.V_lo[s0] - 1e-9 <= v_star <= vb.V_hi[s0] + 1e-9 else "NO"


def _lifted_v_star(cfg, name: str) -> float:
    """``V*(s0)`` of the simulator's Monte Carlo lifted model (ground truth; about 5 s)."""
    import tempfile

    from causalnav.experiments.sim_stages import SimWorld, lift

    with tempfile.TemporaryDirectory() as work:
        lifted = lift(cfg, SimWorld.build(cfg, name), Path(work), show_progress=False, log=lambda msg: None)
    return float(learner_optimum(lifted.scenario.model).V[lifted.scenario.start_state])


def wind_below_the_goals():
    """mujoco-wind with its two wind cells moved to the cells below the goals, [0, 3] and [4, 3] (not a shipped config).

    A climb into a goal then succeeds or is blown back with a context-dependent probability, so the
    payout depends on an uncertain next state: the case coupling is for.
    """
    cfg = load_run_config("mujoco-wind")
    wind = tuple(dataclasses.replace(w, cell=(w.cell[0], 3)) for w in cfg.mujoco.wind)
    return dataclasses.replace(cfg, mujoco=dataclasses.replace(cfg.mujoco, wind=wind))


def shipped(episodes: int) -> list[str]:
    rows = []
    for name in ("paper-reward", "paper-transition", "paper-reward-floor", "paper-transition-floor"):
        cfg = load_run_config(name)
        a, c = compute_bounds(cfg), compute_bounds(_coupled(cfg))
        rows.append(_row(name, "exact", a.values, c.values, a.scenario.start_state, float(a.optimum.V[a.scenario.start_state])))
    below = wind_below_the_goals()
    observed_only = dataclasses.replace(below, bounds=dataclasses.replace(below.bounds, support_radius=None))
    for name, cfg in (("mujoco-wind", load_run_config("mujoco-wind")), ("mujoco-lighting", load_run_config("mujoco-lighting")),
                      ("mujoco-wind, wind below the goals", below),
                      ("the same, observed next states only (no support_radius)", observed_only)):
        v_star = _lifted_v_star(cfg, name)
        scenario = build_model(cfg.scenario)
        col = collect_demonstrator(cfg, scenario, source="mujoco", episodes=episodes, episode_length=cfg.bounds.episode_length,
                                   mode=cfg.bounds.collection, seed=cfg.seed)
        recs, m = col.records, scenario.model
        data = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions,
                                reward_values=m.reward_values, outcomes=True)
        policy = demonstrator_policy(scenario, cfg.demonstrator)
        for floor in (0.0, 0.1):
            for delta in (None, 0.05):
                c = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, data="sampled", delta=delta, behaviour_floor=floor))
                label = f"{len(recs)} simulator records, {'plug-in' if delta is None else 'delta = 0.05'}, f = {floor}"
                try:
                    a, b = bounds_from_data(c, scenario, policy, data), bounds_from_data(_coupled(c), scenario, policy, data)
                except ConfigError:  # plug-in frequencies below the true floor: contradicted, as causalnav bounds says
                    rows.append(f"| {name} | {label} | floor contradicted by the plug-in frequencies | | | | | |")
                    continue
                rows.append(_row(name, label, a.values, b.values, scenario.start_state, v_star))
    return rows


def random_problems(count: int) -> list[str]:
    from conftest import random_confounding_policy, random_contextual_mdp

    rng = np.random.default_rng(2026)
    cuts: dict[float, list[float]] = {0.0: [], 0.05: []}
    for _ in range(count):
        model = random_contextual_mdp(rng, S=6, A=3, U=2, R=3)
        data = exact_joints(model, random_confounding_policy(rng, 2, 6, 3, floor=0.05), outcomes=True)
        terminal = np.zeros(6, dtype=bool)
        for f in cuts:
            iv = model_intervals(data, behaviour_floor=f)
            apart = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, model.gamma)
            mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
            box = outcome_box(data.outcome_joint, mask, behaviour_floor=f, terminal=terminal)
            coupled = coupled_value_iteration(*box, data.reward_values, model.gamma, terminal=terminal)
            cuts[f].append(1 - (coupled.V_hi[0] - coupled.V_lo[0]) / (apart.V_hi[0] - apart.V_lo[0]))
    rows = []
    for f, c in cuts.items():
        c = np.asarray(c)
        rows.append(f"| f = {f} | {count} | {100 * np.median(c):.1f} % | {100 * c.mean():.1f} % | {100 * c.max():.1f} % | "
                    f"{100 * np.mean(c > 0.01):.0f} % | {c.min():.1e} |")
    return rows


def large_arena() -> list[str]:
    """maze-100 on successor lists: the start's interval and the wall time, apart and coupled; the coupled iteration cold."""
    import time

    base = load_run_config("maze-100")
    sampled = dataclasses.replace(base.bounds, data="sampled", collection="independent", episodes=4000, episode_length=50,
                                  delta=0.05)
    rows = []
    for label, cfg in (("exact", base), ("4,000 x 50 independent draws, delta = 0.05", dataclasses.replace(base, bounds=sampled))):
        t = time.perf_counter()
        apart = compute_bounds(cfg)
        t_apart = time.perf_counter() - t
        t = time.perf_counter()
        coupled = compute_bounds(_coupled(cfg))
        t_coupled = time.perf_counter() - t
        # The coupled iteration alone, from 0 and from the separate bounds, on the coupled run's own data.
        d, m, b = coupled.data, coupled.scenario.model, _coupled(cfg).bounds
        terminal = m.absorbing
        iv = model_intervals(d, delta=None if b.delta is None else b.delta * 2 / 3, terminal=terminal, concentration=b.reward_concentration,
                             transition_support=prior_transition_support(cfg, coupled.scenario, d))
        kernel = iv.p_hi
        joint, index = listed_outcomes(d.outcome_joint, kernel.succ, d.reward_values.size, kernel.hi > 0)
        mask = outcome_support(joint, kernel.hi > 0, support=b.support)
        finite = b.delta is not None
        box = outcome_box(joint, mask, counts=d.counts, level=b.delta / (3 * m.n_states) if finite else None, terminal=terminal)
        sweeps = {}
        for start in ("zero", "separate"):
            t = time.perf_counter()
            vb = coupled_value_iteration(*box, d.reward_values, m.gamma, terminal=terminal, separate=(iv.r_lo, iv.r_hi, kernel),
                                         outcome_index=index,
                                         start=None if start == "zero" else (apart.values.V_lo, apart.values.V_hi))
            sweeps[start] = (time.perf_counter() - t, vb.iterations)
        s0 = coupled.scenario.start_state
        v_star = float(coupled.optimum.V[s0])
        rows.append(_row("maze-100", label, apart.values, coupled.values, s0, v_star) +
                    f" {t_apart:.1f} s / {t_coupled:.1f} s | {sweeps['zero'][0]:.1f} s, {sweeps['zero'][1]} sweeps / "
                    f"{sweeps['separate'][0]:.1f} s, {sweeps['separate'][1]} sweeps |")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--random", type=int, default=200, help="random problems to draw")
    p.add_argument("--episodes", type=int, default=1000, help="simulator demonstrator episodes per MuJoCo config")
    p.add_argument("--large", action="store_true", help="also maze-100 on successor lists, with wall times")
    p.add_argument("--only-large", action="store_true", help="only maze-100")
    args = p.parse_args(argv)
    if args.large or args.only_large:
        print("| scenario | data | apart | coupled | width | Q bounds moved | V*(s0) | inside, apart / coupled | bounds stage, apart / coupled "
              "| coupled iteration from 0 / from the separate bounds |")
        print("| --- | --- | --- | --- | ---: | ---: | ---: | --- | ---: | ---: |")
        for row in large_arena():
            print(row, flush=True)
        print()
        if args.only_large:
            return 0
    print("| scenario | data | apart | coupled | width | Q bounds moved | V*(s0) | inside, apart / coupled |")
    print("| --- | --- | --- | --- | ---: | ---: | ---: | --- |")
    for row in shipped(args.episodes):
        print(row, flush=True)
    print()
    print("| random problems (S = 6, A = 3, exact) | drawn | median width cut | mean | max | share cut > 1 % | least cut (a fraction) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for row in random_problems(args.random):
        print(row, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""How the start state's value interval shrinks with the behaviour floor f: a sweep per scenario, a CSV and a plot.

The tabular paper scenarios use their exact observational joints (``compute_bounds``); the
MuJoCo configs use the simulator's demonstrator dataset and the simulator's bounds
(finite-sample at the config's ``delta``), from a work folder that the simulator run's
stages 1-2 fill once (reused when their fingerprints match).

Run: ``python scripts/floor_sensitivity.py`` (writes ``docs/floor-sensitivity.png`` and ``.csv``).
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from causalnav.configio import ConfigError
from causalnav.experiments import seeds
from causalnav.experiments.bounds_stage import bounds_from_data, observational_data
from causalnav.experiments.config import RunConfig, load_run_config
from causalnav.tabular.demonstrator import demonstrator_policy
from causalnav.tabular.observational import ObservationalData
from causalnav.tabular.scenario import Scenario, build_model

#: Floors swept by default: 0 to 1/4 (the largest floor four actions admit) in steps of 0.005.
DEFAULT_FLOORS = tuple(np.round(np.arange(0.0, 0.25 + 1e-9, 0.005), 4))



@dataclass(frozen=True)
class FloorPoint:
    """The value interval at the start state for one floor.

    Attributes:
        scenario: config name.
        floor: ``f``.
        feasible: whether the data admit the floor (else the bounds are absent, NaN).
        V_lo, V_hi: the interval on ``V*(s0)``.
        V_star: the true ``V*(s0)`` of the learner's problem.
        data: ``"exact"`` or ``"sampled"``.
    """

    scenario: str
    floor: float
    feasible: bool
    V_lo: float
    V_hi: float
    V_star: float
    data: str

    @property
    def width(self) -> float:
        return self.V_hi - self.V_lo


@dataclass(frozen=True)
class SweepInputs:
    """What a sweep re-bounds at every floor: the data stay fixed."""

    name: str
    config: RunConfig
    scenario: Scenario
    policy: np.ndarray
    data: ObservationalData


def tabular_inputs(name: str) -> SweepInputs:
    """A tabular config's scenario, demonstrator and observational data (exact or sampled per its ``bounds.data``)."""
    cfg = load_run_config(name)
    scenario = build_model(cfg.scenario)
    policy = demonstrator_policy(scenario, cfg.demonstrator)
    data = observational_data(cfg, scenario, policy, np.random.default_rng([cfg.seed, seeds.TABULAR_DATA]))
    return SweepInputs(name, cfg, scenario, policy, data)


def mujoco_inputs(name: str, work: Path, *, log: Callable[[str], None] = print) -> SweepInputs:
    """A MuJoCo config's lifted scenario, demonstrator and simulator dataset, built in (or reused from) ``work``.

    Stages 1 and 2 of ``causalnav run`` (:mod:`causalnav.experiments.sim_stages`) write the
    Monte Carlo lifted model and the demonstrator's dataset into ``work`` exactly as a full
    run does, with the same seeds and fingerprints; no learner runs.
    """
    from causalnav.experiments.sim_stages import SimWorld, check_sim_config, collect, lift
    from causalnav.tabular.dataset import load_dataset
    from causalnav.tabular.observational import empirical_joints

    cfg = load_run_config(name)
    check_sim_config(cfg, name)
    quiet = lambda msg: None  # noqa: E731
    world = SimWorld.build(cfg, name)
    lifted = lift(cfg, world, work, show_progress=False, log=quiet)
    demos = collect(cfg, world, lifted, work, name=name, show_progress=False, log=quiet)
    scenario = lifted.scenario
    model = scenario.model
    recs = load_dataset(demos.path, world.task.arena, reward_values=model.reward_values)
    data = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=model.n_states,
                            n_actions=model.n_actions, reward_values=model.reward_values, outcomes=cfg.bounds.couple_outcomes)
    log(f"{name}: {len(recs)} demonstrator records from {work}")
    return SweepInputs(name, cfg, scenario, demos.policy, data)


def sweep(inputs: SweepInputs, floors: Sequence[float] = DEFAULT_FLOORS) -> list[FloorPoint]:
    """The start state's value interval at every floor; floors the data contradict are marked infeasible."""
    out = []
    s0 = inputs.scenario.start_state
    b = inputs.config.bounds
    for f in floors:
        cfg = dataclasses.replace(inputs.config, bounds=dataclasses.replace(b, behaviour_floor=float(f)))
        try:
            res = bounds_from_data(cfg, inputs.scenario, inputs.policy, inputs.data)
        except ConfigError:
            out.append(FloorPoint(inputs.name, float(f), False, np.nan, np.nan, np.nan, b.data))
            continue
        out.append(FloorPoint(inputs.name, float(f), True, float(res.values.V_lo[s0]), float(res.values.V_hi[s0]), float(res.optimum.V[s0]), b.data))
    return out


def write_csv(path: Path, points: Sequence[FloorPoint]) -> None:
    """One row per (scenario, floor): ``scenario, data, floor, feasible, V_lo, V_hi, width, relative_width, V_star``."""
    base = {p.scenario: p.width for p in points if p.floor == 0.0 and p.feasible}
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["scenario", "data", "floor", "feasible", "V_lo", "V_hi", "width", "relative_width", "V_star"])
        for p in points:
            rel = p.width / base[p.scenario] if p.feasible and p.scenario in base else float("nan")
            w.writerow([p.scenario, p.data, f"{p.floor:.4f}", int(p.feasible), f"{p.V_lo:.6f}", f"{p.V_hi:.6f}", f"{p.width:.6f}", f"{rel:.6f}", f"{p.V_star:.6f}"])

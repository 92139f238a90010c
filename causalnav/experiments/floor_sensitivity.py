"""``causalnav floor-sensitivity``: how the start state's value interval shrinks with the behaviour floor f, per scenario or for your own dataset.

The tabular paper scenarios use their exact observational joints (``compute_bounds``); the
MuJoCo configs use the simulator's demonstrator dataset and the simulator's bounds
(finite-sample at the config's ``delta``), from a work folder that the simulator run's
stages 1-2 fill once (reused when their fingerprints match). With ``--dataset`` the data are
a user's own records (:func:`dataset_inputs`), bounded as ``causalnav bounds`` bounds them; the
truth ``V*`` is then unknown.

Writes ``floor-sensitivity.csv`` and ``floor-sensitivity.png`` into the run folder;
``python scripts/floor_sensitivity.py`` regenerates ``docs/floor-sensitivity.png`` and ``.csv``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from causalnav.atomicio import atomic_write_text
from causalnav.configio import ConfigError, to_dict
from causalnav.experiments import seeds
from causalnav.experiments.bounds_stage import bounds_from_data, observational_data, records_data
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
        data: ``"exact"`` or ``"sampled"`` (the config's demonstrator), or ``"dataset"`` (a user's own records).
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
    truth_known: bool = True
    """Whether the scenario's ``V*`` is the truth of the data (not for a user's own records)."""
    warnings: tuple[str, ...] = ()
    """What the data's plausibility checks found (a user's own records)."""
    dataset: dict | None = None
    """A user's dataset: its name, record count and digest (:func:`causalnav.experiments.dataset_io.records_digest`)."""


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

    cfg = load_run_config(name)
    check_sim_config(cfg, name)
    quiet = lambda msg: None  # noqa: E731
    world = SimWorld.build(cfg, name)
    lifted = lift(cfg, world, work, show_progress=False, log=quiet)
    demos = collect(cfg, world, lifted, work, name=name, show_progress=False, log=quiet)
    scenario = lifted.scenario
    model = scenario.model
    recs = load_dataset(demos.path, world.task.arena, reward_values=model.reward_values)
    data = records_data(recs, model, outcomes=cfg.bounds.couple_outcomes)
    log(f"{name}: {len(recs)} demonstrator records from {work}")
    return SweepInputs(name, cfg, scenario, demos.policy, data)


def dataset_inputs(name: str, dataset: str, *, delta: float | None, ignore_columns: Sequence[str] = (),
                   cell_size: float | None = None) -> SweepInputs:
    """A user's own records (a CSV or a Minari dataset, read and checked as ``causalnav bounds`` reads them) against a config.

    Args:
        delta: the finite-sample level, or None for plug-in bounds.

    Raises:
        DatasetError: the file cannot be read as records of the config's world.
    """
    from causalnav.experiments import dataset_io

    cfg = load_run_config(name)
    cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, data="sampled", delta=delta))
    scenario = build_model(cfg.scenario)
    recs = dataset_io.load_records(dataset, cfg, scenario, ignore_columns=ignore_columns, cell_size=cell_size).records
    data = records_data(recs, scenario.model, outcomes=cfg.bounds.couple_outcomes)
    return SweepInputs(name, cfg, scenario, demonstrator_policy(scenario, cfg.demonstrator), data, truth_known=False,
                       warnings=tuple(dataset_io.plausibility_warnings(cfg, scenario, recs)),
                       dataset={"name": dataset, "records": len(recs), "sha256": dataset_io.records_digest(recs)})


def sweep(inputs: SweepInputs, floors: Sequence[float] = DEFAULT_FLOORS) -> list[FloorPoint]:
    """The start state's value interval at every floor; floors the data contradict are marked infeasible."""
    out = []
    s0 = inputs.scenario.start_state
    b = inputs.config.bounds
    data = b.data if inputs.truth_known else "dataset"  # a user's own records, not the config's demonstrator
    for f in floors:
        cfg = dataclasses.replace(inputs.config, bounds=dataclasses.replace(b, behaviour_floor=float(f)))
        try:
            res = bounds_from_data(cfg, inputs.scenario, inputs.policy, inputs.data)
        except ConfigError:
            out.append(FloorPoint(inputs.name, float(f), False, np.nan, np.nan, np.nan, data))
            continue
        v_star = float(res.optimum.V[s0]) if inputs.truth_known else float("nan")
        out.append(FloorPoint(inputs.name, float(f), True, float(res.values.V_lo[s0]), float(res.values.V_hi[s0]), v_star, data))
    return out


def write_csv(path: Path, points: Sequence[FloorPoint]) -> None:
    """One row per (scenario, floor): ``scenario, data, floor, feasible, V_lo, V_hi, width, relative_width, V_star``."""
    base = {p.scenario: p.width for p in points if p.floor == 0.0 and p.feasible}
    buf = io.StringIO()
    w = csv.writer(buf)  # csv's own line ends (\r\n), as the file always had
    w.writerow(["scenario", "data", "floor", "feasible", "V_lo", "V_hi", "width", "relative_width", "V_star"])
    for p in points:
        rel = p.width / base[p.scenario] if p.feasible and p.scenario in base else float("nan")
        w.writerow([p.scenario, p.data, f"{p.floor:.4f}", int(p.feasible), f"{p.V_lo:.6f}", f"{p.V_hi:.6f}", f"{p.width:.6f}", f"{rel:.6f}", f"{p.V_star:.6f}"])
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, buf.getvalue())


#: The floors the printed table shows by default (those on the grid); a grid of at most this many is shown whole.
REPORT_FLOORS, REPORT_WHOLE_GRID = (0.0, 0.075, 0.1), 12


def report(points: Sequence[FloorPoint], marks: Sequence[float] | None = None) -> list[str]:
    """The printed table: per scenario the interval at every floor of a short grid (else at ``marks``, by default
    :data:`REPORT_FLOORS`, those on the grid), and the largest admitted floor."""
    if marks is None:
        grid = sorted({round(pt.floor, 4) for pt in points})
        marks = grid if len(grid) <= REPORT_WHOLE_GRID else REPORT_FLOORS
    lines = [f"{'scenario':18s} {'data':8s} {'f':>6s} {'V_lo':>9s} {'V_hi':>9s} {'width':>8s} {'vs f=0':>8s} {'V*':>9s}"]
    for name in dict.fromkeys(pt.scenario for pt in points):
        pts = {round(pt.floor, 4): pt for pt in points if pt.scenario == name}
        w0 = pts[0.0].width if 0.0 in pts and pts[0.0].feasible else float("nan")
        for f in marks:
            pt = pts.get(round(f, 4))
            if pt is None:
                continue
            if not pt.feasible:
                lines.append(f"{name:18s} {pt.data:8s} {f:6.3f} the data contradict this floor")
                continue
            v_star = "unknown" if np.isnan(pt.V_star) else f"{pt.V_star:9.4f}"
            change = "-" if np.isnan(w0) else f"{pt.width / w0 - 1:+.1%}"  # no f = 0 on the grid: nothing to compare with
            lines.append(f"{name:18s} {pt.data:8s} {f:6.3f} {pt.V_lo:9.4f} {pt.V_hi:9.4f} {pt.width:8.4f} {change:>8s} {v_star:>9s}")
        feasible = [pt.floor for pt in pts.values() if pt.feasible]
        largest = (f"{max(feasible):.3f}" if feasible else
                   "none (every floor asked for is above what the data admit; causalnav bounds ... --behaviour-floor F names the largest)")
        lines.append(f"{name:18s} largest floor the data admit on the grid: {largest}")
    return lines


DEFAULT_CONFIGS = ("paper-reward", "paper-transition", "mujoco-wind", "mujoco-lighting")
"""The study's scenarios when none is named: both paper scenarios and both MuJoCo configs."""

MARKS = {"epsilon / A = 0.075": 0.075, "shipped demonstrator: 0.1": 0.1}
"""The floors marked on the plot: the paper's demonstrator (epsilon-greedy, epsilon 0.3) spread over all A = 4 actions,
or over the 3 others."""


def register(sub) -> None:
    p = sub.add_parser("floor-sensitivity", help="the start state's value interval against the behaviour floor f (CSV and "
                       "plot): what knowing that the demonstrator explored buys, per config or for your own dataset",
                       description=__doc__.split("\n\n")[0])
    from causalnav.experiments.arguments import add_config_argument, add_dataset_reading_arguments

    add_config_argument(p, multiple=True, default=DEFAULT_CONFIGS)
    p.add_argument("--dataset", default=None, help="your own records (a CSV or a Minari dataset, as for causalnav bounds), "
                   "against one CONFIG: the truth is then unknown")
    p.add_argument("--delta", default=None, help="with --dataset: finite-sample level in (0, 1), or 'none' for plug-in "
                   "bounds (default: the config's bounds.delta)")
    add_dataset_reading_arguments(p, with_dataset=True)
    p.add_argument("--floors", type=float, nargs="+", default=None, help="floors to sweep (default 0 to 0.25 in steps of 0.005)")
    p.add_argument("--out", default=None, help="output folder (default: runs/out/floor-sensitivity-[<config>-]<timestamp>/); the "
                   "MuJoCo configs' simulator data are kept there and reused")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from causalnav import argcheck
    from causalnav.errors import UserError
    from causalnav.experiments.arguments import configs_of, dataset_reading, run_dir
    from causalnav.experiments.config import config_name
    from causalnav.experiments.plots import plot_floor_sensitivity
    from causalnav.experiments.runfolder import claim_run_folder
    from causalnav.experiments.runlock import run_lock

    names = configs_of(args)
    floors = DEFAULT_FLOORS if args.floors is None else tuple(sorted({round(float(f), 6) for f in args.floors}))
    if not all(np.isfinite(f) and 0.0 <= f <= 0.25 for f in floors):
        raise UserError(f"--floors must lie in [0, 0.25] (four actions admit at most 1/4 each), got {list(args.floors)}")
    reading = dataset_reading(args)
    if args.dataset is None:
        if args.delta is not None:
            raise UserError("--delta reads a dataset of your own: add --dataset FILE")
        configs = [load_run_config(n) for n in names]  # every config checked before any work
        inputs_of = None
    else:
        if len(names) != 1:
            raise UserError(f"--dataset bounds one config's world: give exactly one CONFIG, got {len(names)}")
        configs = [load_run_config(names[0])]
        text = argcheck.delta(args.delta)
        delta = configs[0].bounds.delta if text is None else (None if text == "none" else float(text))
        inputs_of = dataset_inputs(names[0], args.dataset, delta=delta, **reading)
        for w in inputs_of.warnings:
            print(f"causalnav floor-sensitivity: warning: {w}", file=sys.stderr)
    out = run_dir(f"floor-sensitivity-{config_name(names[0])}" if len(names) == 1 else "floor-sensitivity", args.out)
    inputs_record = {"configs": [to_dict(c) for c in configs], "floors": list(floors)}
    if inputs_of is not None:
        inputs_record["dataset"] = inputs_of.dataset  # the records themselves: a changed file is another run
    with run_lock(out):
        claim_run_folder(out, command="floor-sensitivity", studies=[config_name(n) for n in names], inputs=inputs_record)
        if inputs_of is not None:
            inputs = [inputs_of]
        else:
            inputs = [mujoco_inputs(n, out / config_name(n)) if c.mujoco is not None else tabular_inputs(n) for n, c in zip(names, configs, strict=True)]
        points = [pt for inp in inputs for pt in sweep(inp, floors)]
        write_csv(out / "floor-sensitivity.csv", points)
        plot_floor_sensitivity(out / "floor-sensitivity.png", points, marks=MARKS)
    for line in report(points):
        print(line)
    print(f"wrote {out / 'floor-sensitivity.csv'} and {out / 'floor-sensitivity.png'}")
    return 0

"""``causalnav run CONFIG``: the MuJoCo testbed end to end, from the simulator's demonstrator to the learners.

One function per stage, each written atomically into the run folder and skipped on a
rerun with the same ``--out`` when its inputs have not changed (a fingerprint). Stages 1-3
are shared with ``causalnav sweep`` and the floor-sensitivity study, so they live in
:mod:`causalnav.experiments.sim_stages`:

1. :func:`~causalnav.experiments.sim_stages.lift`: ``lifted_model.npz``, the Monte Carlo lifted per-context model (ground truth only);
2. :func:`~causalnav.experiments.sim_stages.collect`: ``dataset.csv``, the context-aware demonstrator (per-context value
   iteration on the lifted model, epsilon-greedy) in the simulator, in the dataset file format;
3. :func:`~causalnav.experiments.sim_stages.bound`: bounds from that file through the one bounds stage
   (:func:`causalnav.experiments.bounds_stage.bounds_from_data`, with the wind cells as the
   context-dependent cells), and ``bounds_coverage`` against the MC truth;
4. :func:`learn`: the config's learners in ``PointArenaGrid-v1`` through the shared trial
   runner (:mod:`causalnav.experiments.trials`), in parallel;
5. :func:`score` and :func:`report`: ``summary.json``, ``curves.csv``, the plots and ``<name>.rrd``.

Randomness: every stage has its own generator from ``SeedSequence([seed, tag, ...])`` (:mod:`causalnav.experiments.seeds`);
a learner trial's seeds follow the trial runner's (seed key: the scenario's name), so
nothing depends on ``--workers``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.agents import learner
from causalnav.atomicio import atomic_write_json
from causalnav.configio import to_dict
from causalnav.errors import UserError
from causalnav.experiments.backends import Backend
from causalnav.experiments.bounds_stage import BoundsResult
from causalnav.experiments.config import RunConfig, config_name, load_run_config
from causalnav.experiments.runfolder import claim_run_folder
from causalnav.experiments.scoring import format_hyper_blocks, hyper_blocks, scenario_comparisons, score_method, write_curves_csv
from causalnav.experiments.sim_stages import (
    Demonstrations,
    Lifted,
    SimWorld,
    bound,
    check_sim_config,
    collect,
    demonstrations_for_recording,
    lift,
    stand_in_bounds,
)
from causalnav.experiments.trials import (
    BASELINE_VALUES_SUFFIX,
    FINGERPRINT_VERSION,
    MEASURE,
    SimEnvFactory,
    TrialSpec,
    contradicted_pairs,
    run_trials,
    stack_results,
)


def learn(cfg: RunConfig, bres: BoundsResult, out: Path, *, workers: int, show_progress: bool, backend: Backend | None = None,
          on_trial: Callable[[TrialSpec, dict[str, np.ndarray]], None] | None = None,
          ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, np.ndarray]], float]:
    """Stage 4: the config's learners in ``PointArenaGrid-v1`` (resumable trials).

    Each learner runs with its values under ``learning.hyper``'s main setting; under
    ``hyper = "both"`` the causal learners whose values differ from their baseline's run
    again with the baseline's (``trials/<method>@baseline-values/``), on the same seeds.

    ``on_trial``: as in :func:`causalnav.experiments.trials.run_trials` (a live view's hook).

    Returns:
        per method the stacked curves (trials, E), the same for the reruns, the bounds each learner's data
        contradicted (per method, per trial; :func:`causalnav.experiments.trials.contradicted_pairs`), and the seconds it took.
    """
    L = cfg.learning
    model, s0 = bres.scenario.model, bres.scenario.start_state
    max_steps = min(L.max_steps, cfg.mujoco.max_steps)
    env = SimEnvFactory(cfg.scenario, cfg.mujoco)

    def specs_of(methods, setting: str) -> list[TrialSpec]:
        folder = lambda m: m + (BASELINE_VALUES_SUFFIX if setting == "baseline" and learner(m).baseline is not None else "")  # noqa: E731
        return [TrialSpec(key=cfg.scenario.name, method=m, trial=k, seed=cfg.seed, purpose=MEASURE, episodes=L.episodes,
                          max_steps=max_steps, hyper=L.hyper_in(m, setting), model=model, env=env, q_lo=bres.values.Q_lo,
                          q_hi=bres.values.Q_hi, start_state=s0, path=str(out / "trials" / folder(m) / f"trial-{k:03d}.npz"))
                for m in methods for k in range(L.trials)]

    specs = specs_of(L.methods, L.primary_setting)
    again = specs_of(L.rerun_with_baseline_values(), "baseline")
    t = time.perf_counter()
    results = run_trials(specs + again, workers=workers, desc="learners in the simulator", show_progress=show_progress, backend=backend,
                         on_trial=on_trial)
    main = stack_results(specs, results[: len(specs)])[cfg.scenario.name]
    found = contradicted_pairs(specs, results[: len(specs)], cell=bres.scenario.cell).get(cfg.scenario.name, {})
    contradicted = {m: per_trial for m, per_trial in found.items() if any(per_trial)}  # plain data, for summary.json
    rerun = stack_results(again, results[len(specs):]).get(cfg.scenario.name, {})
    return main, rerun, contradicted, time.perf_counter() - t


def _paper_comparison(cfg: RunConfig, arena, model) -> list[dict[str, Any]]:
    """The scenario's tabular slips (the paper's model) beside the lifted success probabilities."""
    rows = []
    for sl in cfg.scenario.slips:
        s = arena.state_index(sl.state)
        a = sl.action - 1
        s_ok = arena.state_index(arena.move(tuple(sl.state), sl.action))
        s_fail = arena.state_index(arena.move(tuple(sl.state), sl.failure_action))
        rows.append({"state": list(sl.state), "action": sl.action, "paper_success": list(sl.success_probability),
                     "lifted_success": [float(model.P[u, s, a, s_ok]) for u in range(model.n_contexts)],
                     "lifted_failure": [float(model.P[u, s, a, s_fail]) for u in range(model.n_contexts)]})
    return rows


def score(cfg: RunConfig, name: str, lifted: Lifted, demos: Demonstrations, bres: BoundsResult, coverage: dict[str, Any],
          records: int, curves: dict[str, dict[str, np.ndarray]], learn_seconds: float, arena,
          rerun: dict[str, dict[str, np.ndarray]] | None = None) -> dict[str, Any]:
    """Stage 5a: the run's summary (``summary.json``); ``rerun``: the causal learners with their baseline's values."""

    L, b = cfg.learning, cfg.bounds
    s0 = bres.scenario.start_state
    v_star = float(bres.optimum.V[s0])
    return {
        "config": name,
        "start_state": bres.scenario.cell(s0),
        "context_timing": cfg.scenario.context_timing,
        "V_star": v_star,
        "naive_value": float(bres.naive.V[s0]),
        "naive_policy_return": float(bres.naive_policy_return[s0]),
        "value_bounds": [float(bres.values.V_lo[s0]), float(bres.values.V_hi[s0])],
        # The bounds' max-min policy argmax_a Q_lo, what a learner started at Q_lo reports first: true value >= V_lo.
        "max_min_policy_return": float(bres.max_min_policy_return[s0]),
        "band": L.band,
        "trials": L.trials,
        "episodes": L.episodes,
        "max_steps": min(L.max_steps, cfg.mujoco.max_steps),
        "methods": {m: score_method(c["values"], c["policy_values"], v_star, L.band, returns=c.get("returns"))
                    for m, c in curves.items()},
        "comparisons": scenario_comparisons(curves, v_star, seed=cfg.seed, key=cfg.scenario.name),
        **hyper_blocks(L, curves, rerun, v_star, seed=cfg.seed, key=cfg.scenario.name),
        "bounds_coverage": coverage,
        "bounds": {"delta": b.delta, "method": b.method, "support": b.support, "collection": b.collection, "records": int(records),
                   "behaviour_floor": b.behaviour_floor},
        "lifted_model": {"rollouts_per_pair": cfg.simulate.mc_rollouts, "calm_landing_rate": lifted.calm_landing_rate,
                         "off_centre_rate": lifted.off_centre_rate},
        "demonstrator": {"off_centre_rate": demos.meta.get("off_centre_rate"), "macro_steps_per_second": demos.meta.get("macro_steps_per_second")},
        "paper_comparison": _paper_comparison(cfg, arena, lifted.scenario.model),
        "learning_seconds": learn_seconds,
    }


def report(cfg: RunConfig, world: SimWorld, demos: Demonstrations, bres: BoundsResult, summary: dict[str, Any],
           curves: dict[str, dict[str, np.ndarray]], out: Path, *, rerun: bool, log: Callable[[str], None], live: Any = None,
           baseline_values: dict[str, dict[str, np.ndarray]] | None = None) -> None:
    """Stage 5b: ``curves.csv``, the comparison plots and the Rerun recording."""
    from causalnav.experiments.plots import plot_comparisons, plot_ratios

    key = cfg.scenario.name
    write_curves_csv(out / "curves.csv", {key: curves}, {key: summary["V_star"]})
    plot_comparisons(out, key, summary, curves, figure_numbers={}, rerun=baseline_values,
                     title=f"{key} (MuJoCo), {summary['trials']} trials, start {summary['start_state']}")
    plot_ratios(out, key, summary, title=f"{key} (MuJoCo), {summary['trials']} trials of {summary['episodes']} episodes")
    if not rerun:
        return
    from causalnav.experiments.recording import record_sim_run

    collected = demonstrations_for_recording(cfg, world, demos)  # the same episodes whether or not the run was resumed
    record_sim_run(out / f"{key}.rrd", task=world.task, physics=world.physics, collected=collected, bounds=bres, curves=curves,
                   v_star=summary["V_star"], frame_every=cfg.simulate.rerun_frame_every, episodes_shown=cfg.simulate.rerun_episodes,
                   log=log, live=live)


def prepare(config: str | Path, *, trials: int | None, episodes: int | None, seed: int | None,
            hyper: str | None = None) -> RunConfig:
    """Load a simulator config and apply the command-line overrides.

    Raises:
        ConfigError: no ``[mujoco]`` table, or bounds that are not from sampled data.
    """
    name = config_name(config)
    cfg = load_run_config(config)
    check_sim_config(cfg, name)
    try:
        L = dataclasses.replace(cfg.learning, **{k: v for k, v in (("trials", trials), ("episodes", episodes), ("hyper", hyper))
                                                 if v is not None})
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return dataclasses.replace(cfg, learning=L, seed=cfg.seed if seed is None else seed)


def _check_camera_before_work(log: Callable[[str], None]) -> None:
    """The recording's camera frames, checked before the long work rather than found missing at its end.

    Raises:
        RenderingUnavailable: ``MUJOCO_GL`` names a backend that cannot render here (the user asked for it).
    """
    from causalnav.sim.gl import rendering_problem

    found = rendering_problem()
    if found is None:
        return
    kind, exc = found
    if kind == "explicit":
        raise exc
    log(f"rerun: the recording will have no camera frames ({exc})")


def run(config: str | Path, *, out: Path, trials: int | None = None, episodes: int | None = None, seed: int | None = None,
        workers: int = 1, show_progress: bool = True, rerun: bool = True, hyper: str | None = None,
        log: Callable[[str], None] = print, backend: Backend | None = None, rerun_live: Any = None) -> dict[str, Any]:
    """The whole MuJoCo job into ``out``; returns the summary (also ``summary.json``).

    Args:
        rerun_live: a :class:`causalnav.experiments.recording.LiveViewing` to also serve or stream the recording.
    """
    t0 = time.perf_counter()
    name = config_name(config)
    cfg = prepare(config, trials=trials, episodes=episodes, seed=seed, hyper=hyper)
    if rerun and cfg.simulate.rerun_frame_every > 0:
        _check_camera_before_work(log)
    claim_run_folder(out, command="run", studies=[cfg.scenario.name], log=log,
                     inputs={"config": to_dict(cfg), "trial_format": FINGERPRINT_VERSION, "rerun": rerun})
    world = SimWorld.build(cfg, name)
    atomic_write_json(out / "config.json", {"config_name": name, **to_dict(cfg)})
    lifted = lift(cfg, world, out, show_progress=show_progress, log=log)
    demos = collect(cfg, world, lifted, out, name=name, show_progress=show_progress, log=log)
    bres, coverage, records = bound(cfg, world, lifted, demos, out)
    from causalnav.experiments.recording import sim_progress, streamed_trials

    # The recording is made at the end; a reviewer watching live sees each trial as it finishes.
    key = cfg.scenario.name
    with streamed_trials(rerun_live if rerun else None, lambda: {key: sim_progress(rerun_live, world.task, bres, key=key, log=log)},
                         log) as on_trial:
        curves, again, contradicted, learn_s = learn(cfg, bres, out, workers=workers, show_progress=show_progress, backend=backend,
                                                     on_trial=on_trial)
    summary = score(cfg, name, lifted, demos, bres, coverage, records, curves, learn_s, world.task.arena, rerun=again)
    # Bounds a learner's own experience contradicted (causalnav.agents.bound_check): per method, per trial.
    summary["contradicted_bounds"] = contradicted
    atomic_write_json(out / "summary.json", summary)
    report(cfg, world, demos, bres, summary, curves, out, rerun=rerun, log=log, live=rerun_live, baseline_values=again)
    summary["seconds"] = time.perf_counter() - t0
    atomic_write_json(out / "summary.json", summary)
    log(format_run(summary))
    log(f"wrote {out} in {summary['seconds']:.1f} s")
    return summary


def tune(config: str | Path, *, out: Path, episodes: int | None = None, seed: int | None = None, workers: int = 1,
         show_progress: bool = True, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Screen every learner's grid on a tabular stand-in for the simulator; write ``tuning.json`` and ``tuning-<name>.toml``.

    Stages 1-3 run (or resume) as in :func:`run`; the tuning trials then run in the tabular
    environment over the Monte Carlo lifted model (about ten times faster than the
    simulator, whose grid-level dynamics it estimates), with the bounds from the simulator's
    data, the config's ``max_steps`` and the tuning seeds. The winners are the stand-in's:
    the simulator's own dynamics differ from the lifted model by its Monte Carlo error.
    """
    from causalnav.experiments.trials import TabularEnvFactory
    from causalnav.experiments.tuning import TuneTarget, tune_target, write_tuning

    name = config_name(config)
    cfg = prepare(config, trials=None, episodes=None, seed=seed)
    claim_run_folder(out, command="run --tune", studies=[cfg.scenario.name], log=log,
                     inputs={"config": to_dict(cfg), "episodes": episodes, "trial_format": FINGERPRINT_VERSION})
    bres, _records = stand_in_bounds(cfg, name, out=out, show_progress=show_progress, log=log)
    L = cfg.learning
    model, s0 = bres.scenario.model, bres.scenario.start_state
    max_steps = min(L.max_steps, cfg.mujoco.max_steps)
    target = TuneTarget(key=cfg.scenario.name, seed=cfg.seed, learning=L, model=model, start_state=s0,
                        v_star=float(bres.optimum.V[s0]), q_lo=bres.values.Q_lo, q_hi=bres.values.Q_hi,
                        env=TabularEnvFactory(model, max_steps), max_steps=max_steps,
                        env_note=f"tabular stand-in for the simulator: the Monte Carlo lifted model "
                                 f"({cfg.simulate.mc_rollouts} rollouts per (u, s, a)), bounds from the simulator's data")
    report = {cfg.scenario.name: tune_target(target, out=out, workers=workers, episodes=episodes, show_progress=show_progress, log=log)}
    write_tuning(out, report, {cfg.scenario.name: L}, log=log)
    return report


def format_run(S: dict[str, Any]) -> str:
    """A readable table of a simulator run's summary."""
    c = S["bounds_coverage"]
    lines = [
        f"{S['config']}: V*(s0) = {S['V_star']:.4f}, value bounds [{S['value_bounds'][0]:.4f}, {S['value_bounds'][1]:.4f}], "
        f"naive value {S['naive_value']:.4f}, naive policy return {S['naive_policy_return']:.4f}",
        f"  bounds coverage: {c['covered']} / {c['pairs']} (s, a) pairs at delta = {S['bounds']['delta']}; "
        f"calm landing rate {S['lifted_model']['calm_landing_rate']:.4f}; off-centre {S['lifted_model']['off_centre_rate']:.4f} (MC), "
        f"{S['demonstrator']['off_centre_rate']:.4f} (demonstrator)",
        *format_hyper_blocks(S),
    ]
    return "\n".join(lines)


def register(subparsers: argparse._SubParsersAction) -> None:
    from causalnav.experiments.arguments import add_config_argument, add_learning_arguments

    p = subparsers.add_parser(
        "run",
        help="the MuJoCo testbed: demonstrator in the simulator, causal bounds from its data, the learners in the simulator",
        description="Monte Carlo lifted model, the context-aware demonstrator's dataset (dataset.csv), finite-sample causal "
                    "bounds from it and their coverage, the config's learners in causalnav/PointArenaGrid-v1, plots, "
                    "summary.json and a Rerun recording. Rerunning with the same --out resumes.",
    )
    add_config_argument(p, multiple=False, example="mujoco-wind")  # run needs a [mujoco] table
    add_learning_arguments(p, out_default="runs/out/<config>-<timestamp>/")
    p.add_argument("--tune", action="store_true",
                   help="screen every learner's hyperparameter grid instead, on a tabular stand-in for the simulator (the "
                        "Monte Carlo lifted model, with the bounds from the simulator's data); writes tuning.json")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from causalnav.experiments.arguments import backend_of, check_learning_arguments, configs_of, run_dir
    from causalnav.experiments.runlock import run_lock
    from causalnav.sim.gl import RenderingUnavailable
    from causalnav.sim.physics import SimulationError

    check_learning_arguments(args)
    (config,) = configs_of(args)
    cfg = prepare(config, trials=args.trials, episodes=args.episodes, seed=args.seed)  # fail before any run folder is made
    if not args.tune and args.rerun == "on" and cfg.simulate.rerun_frame_every > 0:
        try:
            _check_camera_before_work(lambda _: None)  # likewise a MUJOCO_GL that cannot render; run() says the rest
        except RenderingUnavailable as exc:
            raise UserError(str(exc)) from None
    from causalnav.experiments.recording import LiveViewing

    live = None if args.tune else LiveViewing.from_flags(args.rerun_serve, args.rerun_connect)  # likewise a bad or silent viewer
    from contextlib import nullcontext

    from causalnav.experiments.backends import session

    backend = backend_of(args)
    # Likewise a Ray cluster that cannot be joined (an address where something else answers): joined here, not after
    # the lifted-model and demonstrator stages, and kept for the learners (--tune's trials run on the local backend).
    with nullcontext() if args.tune else session(backend):
        out = run_dir(config_name(config), args.out)
        try:
            with run_lock(out):
                if args.tune:
                    tune(config, out=out, episodes=args.episodes, seed=args.seed, workers=args.workers,
                         show_progress=not args.no_progress)
                else:
                    run(config, out=out, trials=args.trials, episodes=args.episodes, seed=args.seed, workers=args.workers,
                        show_progress=not args.no_progress, rerun=args.rerun == "on", hyper=args.hyper, backend=backend,
                        rerun_live=live)
        except (SimulationError, RenderingUnavailable) as exc:
            raise UserError(str(exc)) from None
    return 0

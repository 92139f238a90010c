"""``causalnav reproduce``: the paper's learning experiments (Figs. 4-7), from the demonstrator's data to the learning curves.

For each scenario config: the bounds stage (:func:`~causalnav.experiments.bounds_stage.compute_bounds`),
then the config's learners over independent seeded trials, run in parallel by the
shared trial runner (:mod:`causalnav.experiments.trials`: atomic per-trial files under
``trials/<scenario>/<method>/trial-NNN.npz``, resumed on a rerun with the same ``--out``;
seeds paired across learners, independent of ``--workers``).

Outputs: ``summary.json``, ``curves.csv``, ``tables.json``, ``diagnostics.json`` (the
noise floor: Q-learning started at the exact ``Q*``, see :data:`NOISE_FLOOR`), the
figures ``fig4``-``fig7`` (``<scenario>-<base>-vs-<causal>.png`` for other configs),
``config-<scenario>.json`` (the resolved config) and ``trials/``.

Ground truth: ``V_star`` is ``V*(s0)`` of the context-marginal MDP (:func:`learner_optimum`),
exact for per-step contexts and for the reward scenario; the greedy policies' true values
come from :func:`policy_value`, under the config's context timing. Under per-episode
contexts in the transition scenario (``runs/paper-transition-episodic.toml``) the learner
faces a latent MDP, and the gap between ``V_star`` and what it reaches is the effect to measure.

Scoring: ``V_hat(s0)`` after each episode; ``episodes_to_band`` of a trial is the
1-based number ``n`` of the first episode after which ``|V_hat(s0) - V*(s0)| <= band``
holds at every later episode end (None if it fails at the last one).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.agents import learner
from causalnav.atomicio import atomic_write_json
from causalnav.configio import to_dict
from causalnav.errors import UserError
from causalnav.experiments import seeds
from causalnav.experiments.backends import Backend
from causalnav.experiments.config import LearningConfig, load_run_config, scenario_key
from causalnav.experiments.plots import plot_comparisons, plot_ratios
from causalnav.experiments.runfolder import claim_run_folder
from causalnav.experiments.scoring import format_hyper_blocks, hyper_blocks, scenario_comparisons, score_method, write_curves_csv
from causalnav.experiments.trials import (
    BASELINE_VALUES_SUFFIX,
    FINGERPRINT_VERSION,
    MEASURE,
    TabularEnvFactory,
    TrialSpec,
    contradicted_pairs,
    run_trials,
    stack_results,
)

DEFAULT_CONFIGS = ("paper-reward", "paper-transition")

#: The paper's figure numbers: (scenario key, causal learner) -> figure. Figs. 4 and 6 also
#: draw the naive model's value and its policy's true return.
PAPER_FIGURES = {("reward", "cbc_q"): 4, ("reward", "cb_ucb_q"): 5, ("transition", "cbc_q"): 6, ("transition", "cb_ucb_q"): 7}

#: Name of the noise-floor diagnostic (Q-learning started at Q*) in diagnostics.json and trials/.
NOISE_FLOOR = "q_from_q_star"


# ---------------------------------------------------------------------------- the job


@dataclass(frozen=True)
class ScenarioRun:
    """One scenario's inputs: its name, key, resolved config and bounds."""

    name: str
    key: str
    config: Any
    bounds: Any

    @property
    def learning(self) -> LearningConfig:
        return self.config.learning


def make_specs(run: ScenarioRun, methods: Iterable[str], *, trials: int, purpose: int, out: Path | None,
               hyper_override: dict[str, Any] | None = None, q_start: np.ndarray | None = None,
               folder: str | None = None, setting: str | None = None) -> list[TrialSpec]:
    """The trial specs of one scenario (``out`` None: results are returned, not written).

    ``setting`` (``each_tuned`` or ``baseline``; default the config's main setting) picks
    each learner's values (:meth:`LearningConfig.hyper_in`); under ``baseline`` a causal
    learner's trials go to ``<method>@baseline-values``. ``q_start`` and ``folder`` serve
    the noise-floor diagnostic: Q-learning on the same seeds as its measured trials,
    started at a given table, written under ``folder``.
    """
    b, L = run.bounds, run.learning
    model, s0 = b.scenario.model, b.scenario.start_state
    env = TabularEnvFactory(model, L.max_steps)
    setting = setting or L.primary_setting
    specs = []
    for method in methods:
        hyper = (hyper_override or {}).get(method) or L.hyper_in(method, setting)
        tail = BASELINE_VALUES_SUFFIX if setting == "baseline" and learner(method).baseline is not None else ""
        for k in range(trials):
            path = None if out is None else str(out / "trials" / run.key / (folder or method + tail) / f"trial-{k:03d}.npz")
            specs.append(TrialSpec(key=run.key, method=method, trial=k, seed=run.config.seed, purpose=purpose, episodes=L.episodes,
                                   max_steps=L.max_steps, hyper=hyper, model=model, env=env, q_lo=b.values.Q_lo,
                                   q_hi=b.values.Q_hi, start_state=s0, path=path, q_start=q_start))
    return specs


def prepare(config_names: list[str], *, trials: int | None, episodes: int | None, seed: int | None,
            hyper: str | None = None) -> list[ScenarioRun]:
    """Load each config, apply the command-line overrides (``hyper``: ``learning.hyper``), and compute its bounds.

    A config with a ``[mujoco]`` table runs on its tabular stand-in for the simulator
    (:func:`causalnav.experiments.sim_stages.stand_in_bounds`), with the episode limit of
    ``causalnav run`` (the smaller of ``learning.max_steps`` and ``mujoco.max_steps``).
    """
    from causalnav.experiments.bounds_stage import compute_bounds

    runs, keys = [], set()
    for name in config_names:
        cfg = load_run_config(name)
        L = cfg.learning
        try:
            L = dataclasses.replace(L, **{k: v for k, v in (("trials", trials), ("episodes", episodes), ("hyper", hyper)) if v is not None})
        except ValueError as exc:
            raise UserError(str(exc)) from None
        cfg = dataclasses.replace(cfg, learning=L, seed=cfg.seed if seed is None else seed)
        # The scenario's own name, not the file's: a config that extends another keeps its seeds.
        key = scenario_key(cfg.scenario.name)
        if key in keys:
            raise UserError(f"two configs map to the scenario key {key!r}; give each scenario once")
        keys.add(key)
        if cfg.mujoco is None:
            bounds = compute_bounds(cfg)
        else:
            # A MuJoCo config's [scenario] slips are kept only for comparison: its tabular world is the stand-in
            # for the simulator (the Monte Carlo lifted model, the bounds from the simulator's data), as `run --tune` learns in.
            from causalnav.experiments.sim_stages import stand_in_bounds

            bounds, _records = stand_in_bounds(cfg, name)
            cfg = dataclasses.replace(cfg, learning=dataclasses.replace(L, max_steps=min(L.max_steps, cfg.mujoco.max_steps)))
        runs.append(ScenarioRun(name=name, key=key, config=cfg, bounds=bounds))
    return runs


def scenario_summary(run: ScenarioRun, curves: dict[str, dict[str, np.ndarray]],
                     rerun: dict[str, dict[str, np.ndarray]] | None = None) -> dict[str, Any]:
    """The ``S`` object of ``summary.json`` for one scenario.

    Args:
        curves: per method, the main block's curves.
        rerun: under ``hyper = "both"``, the causal learners rerun with their baseline's values.
    """
    b, L = run.bounds, run.learning
    s0 = b.scenario.start_state
    v_star = float(b.optimum.V[s0])
    S = {
        "start_state": b.scenario.cell(s0),
        "V_star": v_star,
        "naive_value": float(b.naive.V[s0]),
        "naive_policy_return": float(b.naive_policy_return[s0]),
        "value_bounds": [float(b.values.V_lo[s0]), float(b.values.V_hi[s0])],
        # The bounds' max-min policy argmax_a Q_lo, what a learner started at Q_lo reports first: true value >= V_lo.
        "max_min_policy_return": float(b.max_min_policy_return[s0]),
        "band": L.band,
        "trials": L.trials,
        "episodes": L.episodes,
        "methods": {m: score_method(c["values"], c["policy_values"], v_star, L.band, returns=c.get("returns"))
                    for m, c in curves.items()},
        "comparisons": scenario_comparisons(curves, v_star, seed=run.config.seed, key=run.key),
        **hyper_blocks(L, curves, rerun, v_star, seed=run.config.seed, key=run.key),
    }
    return S


def write_tables(out: Path, runs: list[ScenarioRun]) -> None:
    """The foundation issue's tables (``causalnav tables --json``) from the bounds already computed."""
    from causalnav.experiments.paper_tables import build_tables

    atomic_write_json(out / "tables.json", build_tables([r.config for r in runs], [r.bounds for r in runs]))


def record_rerun(out: Path, runs: list[ScenarioRun], all_curves: dict[str, dict[str, dict[str, np.ndarray]]],
                 live: Any = None) -> None:
    """One Rerun recording per scenario, ``<key>.rrd`` (see :mod:`causalnav.experiments.recording`); ``live``: a
    :class:`causalnav.experiments.recording.LiveViewing` to also serve or stream it."""
    from causalnav.experiments.recording import record_tabular_run, tabular_demonstrations

    for r in runs:
        s0 = r.bounds.scenario.start_state
        demos = tabular_demonstrations(r.bounds.scenario, r.bounds.policy, episode_length=r.learning.max_steps,
                                       rng=np.random.default_rng([r.config.seed, zlib.crc32(r.key.encode()), seeds.RECORDING]))
        record_tabular_run(out / f"{r.key}.rrd", scenario=r.bounds.scenario, bounds=r.bounds, curves=all_curves[r.key],
                           v_star=float(r.bounds.optimum.V[s0]), demonstrations=demos, live=live)


def reproduce(config_names: list[str], *, out: Path, trials: int | None = None, episodes: int | None = None,
              seed: int | None = None, workers: int = 1, show_progress: bool = True, rerun: bool = False,
              hyper: str | None = None, log: Callable[[str], None] = print, backend: Backend | None = None,
              rerun_live: Any = None) -> dict[str, Any]:
    """Run the whole job into ``out``; returns the summary (also written as ``summary.json``).

    ``hyper`` overrides every config's ``learning.hyper`` (``each_tuned``, ``baseline`` or ``both``);
    ``rerun_live``, a :class:`causalnav.experiments.recording.LiveViewing`, also serves or streams the recordings.
    """
    t0 = time.perf_counter()
    runs = prepare(config_names, trials=trials, episodes=episodes, seed=seed, hyper=hyper)
    claim_run_folder(out, command="reproduce", studies=[r.key for r in runs], log=log,
                     inputs={"configs": {r.key: to_dict(r.config) for r in runs}, "trial_format": FINGERPRINT_VERSION,
                             "rerun": rerun})
    for r in runs:
        atomic_write_json(out / f"config-{r.key}.json", {"config_name": r.name, **to_dict(r.config)})
    specs = [s for r in runs for s in make_specs(r, r.learning.methods, trials=r.learning.trials, purpose=MEASURE, out=out)]
    # Noise floor: Q-learning started at the exact Q*, on the measured Q-learning trials' seeds.
    # No initial bias is left to remove, so its episodes-to-band is what the reward and
    # transition noise alone cost; no bound-based speed-up can beat it by much.
    floor = [s for r in runs if "q" in r.learning.methods
             for s in make_specs(r, ["q"], trials=r.learning.trials, purpose=MEASURE, out=out,
                                 q_start=r.bounds.optimum.Q, folder=NOISE_FLOOR)]
    # hyper = "both": the causal learners whose own values differ from their baseline's, again with the baseline's.
    again = [s for r in runs for s in make_specs(r, r.learning.rerun_with_baseline_values(), trials=r.learning.trials,
                                                  purpose=MEASURE, out=out, setting="baseline")]
    from causalnav.experiments.recording import streamed_trials, tabular_progress

    # The recording is made at the end; a reviewer watching live sees each trial as it finishes.
    streams = lambda: {r.key: tabular_progress(rerun_live, r.bounds.scenario, r.bounds, key=r.key, log=log) for r in runs}  # noqa: E731
    with streamed_trials(rerun_live if rerun else None, streams, log) as on_trial:
        results = run_trials(specs + floor + again, workers=workers, desc="reproduce", show_progress=show_progress, backend=backend,
                             on_trial=on_trial)
    results, floor_results, again_results = (results[: len(specs)], results[len(specs):len(specs) + len(floor)],
                                             results[len(specs) + len(floor):])

    stacked = stack_results(specs, results)
    all_curves: dict[str, dict[str, dict[str, np.ndarray]]] = {r.key: stacked.get(r.key, {}) for r in runs}
    stacked_again = stack_results(again, again_results)
    rerun_curves = {r.key: stacked_again.get(r.key, {}) for r in runs}

    summary = {"scenarios": {r.key: scenario_summary(r, all_curves[r.key], rerun_curves[r.key]) for r in runs}}
    # Bounds a learner's own experience contradicted (with a stated confidence; causalnav.agents.bound_check):
    # per method, per trial, the pairs it stopped trusting and the episode it did.
    contradicted = contradicted_pairs(specs, results)
    for r in runs:
        found = {m: per_trial for m, per_trial in contradicted.get(r.key, {}).items() if any(per_trial)}
        summary["scenarios"][r.key]["contradicted_bounds"] = {
            m: [[{**c, "state": r.bounds.scenario.cell(c["state"])} for c in trial] for trial in per_trial] for m, per_trial in found.items()}
        for m, per_trial in found.items():
            log(f"{r.key} {m}: {sum(map(len, per_trial))} causal bound(s) contradicted by the learner's own data, in "
                f"{sum(1 for t in per_trial if t)} of {len(per_trial)} trials (dropped; see summary.json contradicted_bounds)")
    atomic_write_json(out / "summary.json", summary)
    diagnostics: dict[str, Any] = {}
    for key in all_curves:
        rs = [res for spec, res in zip(floor, floor_results) if spec.key == key]
        if rs:
            S = summary["scenarios"][key]
            vals = np.stack([x["values"] for x in rs])
            pols = np.stack([x["policy_values"] for x in rs])
            diagnostics[key] = {NOISE_FLOOR: score_method(vals, pols, S["V_star"], S["band"], returns=np.stack([x["returns"] for x in rs]))}
    atomic_write_json(out / "diagnostics.json", {
        "note": f"{NOISE_FLOOR}: Q-learning with the config's hyperparameters, started at the exact Q* on the "
                "same seeds as the measured Q-learning trials. It has no initial bias to remove, so its "
                "episodes_to_band is the cost of the reward and transition noise alone.",
        "scenarios": diagnostics})
    write_curves_csv(out / "curves.csv", all_curves, {k: S["V_star"] for k, S in summary["scenarios"].items()})
    write_tables(out, runs)

    for r in runs:
        S = summary["scenarios"][r.key]
        plot_comparisons(out, r.key, S, all_curves[r.key], figure_numbers=PAPER_FIGURES, rerun=rerun_curves[r.key],
                         title=f"{r.key} scenario ({r.name}), {S['trials']} trials, start {S['start_state']}")
        plot_ratios(out, r.key, S, title=f"{r.key} ({r.name}), {S['trials']} trials of {S['episodes']} episodes")
    if rerun:
        record_rerun(out, runs, all_curves, live=rerun_live)
    elapsed = time.perf_counter() - t0
    log(format_summary(summary))
    for key, D in diagnostics.items():
        e = D[NOISE_FLOOR]["episodes_to_band"]
        log(f"{key}: noise floor (Q-learning started at Q*): episodes to band q25 / median / q75 = "
            f"{e['q25']} / {e['median']} / {e['q75']}")
    log(f"wrote {out} in {elapsed:.1f} s")
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """A readable table of the summary."""
    lines = []
    for key, S in summary["scenarios"].items():
        lines.append(f"{key}: V*(s0) = {S['V_star']:.4f}, naive value {S['naive_value']:.4f}, naive policy return "
                     f"{S['naive_policy_return']:.4f}, value bounds [{S['value_bounds'][0]:.4f}, {S['value_bounds'][1]:.4f}], "
                     f"{S['trials']} trials x {S['episodes']} episodes")
        lines += format_hyper_blocks(S)
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the grid


def tune_target_of(run: ScenarioRun) -> Any:
    """The tuning target of a tabular scenario: its model, bounds and environment (:class:`~causalnav.experiments.tuning.TuneTarget`)."""
    from causalnav.experiments.tuning import TuneTarget

    b, L = run.bounds, run.learning
    s0 = b.scenario.start_state
    return TuneTarget(key=run.key, seed=run.config.seed, learning=L, model=b.scenario.model, start_state=s0,
                      v_star=float(b.optimum.V[s0]), q_lo=b.values.Q_lo, q_hi=b.values.Q_hi,
                      env=TabularEnvFactory(b.scenario.model, L.max_steps), max_steps=L.max_steps,
                      env_note="the tabular scenario (TabularArena-v0), as measured")


def tune(config_names: list[str], *, out: Path, episodes: int | None, seed: int | None, workers: int,
         show_progress: bool = True, log: Callable[[str], None] = print, backend: Backend | None = None) -> dict[str, Any]:
    """Screen every learner of each config on its family's grid (:mod:`causalnav.experiments.tuning`); write ``tuning.json``.

    A grid point's score is the learner's mean greedy-policy regret over ``grid.trials``
    tuning trials of ``grid.episodes`` (default ``learning.episodes``; ``--episodes``
    overrides both) episodes, on seeds disjoint from the measurement's; edge winners extend
    their axis. Also writes ``tuning-<scenario>.toml``, the winners as config tables.
    """
    from causalnav.experiments.tuning import tune_target, write_tuning

    runs = prepare(config_names, trials=None, episodes=None, seed=seed)
    claim_run_folder(out, command="reproduce --tune", studies=[r.key for r in runs], log=log,
                     inputs={"configs": {r.key: to_dict(r.config) for r in runs}, "episodes": episodes,
                             "trial_format": FINGERPRINT_VERSION})
    report = {}
    for r in runs:
        report[r.key] = tune_target(tune_target_of(r), out=out, workers=workers, episodes=episodes,
                                    show_progress=show_progress, log=log)
        write_tuning(out, report, {x.key: x.learning for x in runs if x.key in report}, log=lambda _: None)
    write_tuning(out, report, {x.key: x.learning for x in runs}, log=log)
    return report


# ---------------------------------------------------------------------------- CLI


def register(subparsers: argparse._SubParsersAction) -> None:
    from causalnav.experiments.arguments import add_config_argument, add_learning_arguments

    p = subparsers.add_parser(
        "reproduce",
        help="the paper's learning experiments: bounds, Q / CBC-Q / UCB-Q / CB-UCB-Q over seeded trials, Figs. 4-7",
        description="For each scenario config: the demonstrator's data, the causal bounds, then the config's learners over "
                    "independent seeded trials. Writes summary.json, curves.csv, tables.json, the figures and the resolved "
                    "configs into the run folder; rerunning with the same --out resumes.",
    )
    add_config_argument(p, multiple=True, default=DEFAULT_CONFIGS)
    add_learning_arguments(p, out_default="runs/out/reproduce-<timestamp>/")
    p.add_argument("--tune", action="store_true",
                   help="screen every learner's hyperparameter grid instead, by mean greedy-policy regret on tuning seeds "
                        "(writes tuning.json and the winners as config tables)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from causalnav.experiments.arguments import backend_of, check_learning_arguments, configs_of, run_dir
    from causalnav.experiments.runlock import run_lock

    check_learning_arguments(args)
    names = configs_of(args)
    for name in names:  # a bad config fails before any run folder is made
        load_run_config(name)
    from causalnav.experiments.recording import LiveViewing

    live = None if args.tune else LiveViewing.from_flags(args.rerun_serve, args.rerun_connect)  # a bad or silent viewer: before any folder
    from causalnav.experiments.backends import session

    backend = backend_of(args)
    with session(backend):  # a Ray cluster that cannot be joined: likewise before any folder, not after the bounds
        out = run_dir("tune" if args.tune else "reproduce", args.out)
        with run_lock(out):
            if args.tune:
                tune(names, out=out, episodes=args.episodes, seed=args.seed, workers=args.workers, show_progress=not args.no_progress,
                     backend=backend)
            else:
                reproduce(names, out=out, trials=args.trials, episodes=args.episodes, seed=args.seed, workers=args.workers,
                          show_progress=not args.no_progress, rerun=args.rerun == "on", hyper=args.hyper, backend=backend,
                          rerun_live=live)
    return 0

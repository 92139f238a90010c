"""``causalnav run CONFIG``: the MuJoCo testbed end to end, from the simulator's demonstrator to the learners.

Stages, each written atomically into the run folder and skipped on a rerun with the same
``--out`` when its inputs have not changed (a fingerprint of the config):

1. ``lifted_model.npz``: the Monte Carlo lifted per-context model (ground truth only);
2. ``dataset.csv``: the context-aware demonstrator (per-context value iteration on the
   lifted model, epsilon-greedy) in the simulator, in the dataset file format;
3. bounds from that file (``bounds.delta``), and ``bounds_coverage`` against the MC truth;
4. ``trials/<method>/trial-NNN.npz``: the four learners in ``PointArenaGrid-v0``, in parallel;
5. ``summary.json``, ``curves.csv``, the plots and ``<name>.rrd``.

Randomness: every stage has its own generator from ``SeedSequence([seed, stage, ...])``;
a learner trial's environment and agent seeds follow ``causalnav reproduce``, so nothing
depends on ``--workers``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

_STAGE_MC, _STAGE_DEMO, _STAGE_REC = 1, 2, 3


def _fingerprint(obj: Any, *arrays: np.ndarray) -> str:
    from causalnav.configio import to_dict

    h = hashlib.sha256(json.dumps(to_dict(obj), sort_keys=True, default=str).encode())
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()[:20]


def _rec_candidates(M) -> int:
    """Demonstrator episodes whose physics paths are kept: the recording shows ``rerun_episodes`` of them,
    chosen to include every context (keeping paths draws no random numbers)."""
    return 0 if M.rerun_episodes == 0 else max(M.rerun_episodes, 12)


@dataclass(frozen=True)
class SimTrialSpec:
    """One learner trial in the simulator; picklable for a spawned worker."""

    config: Any
    method: str
    trial: int
    episodes: int
    max_steps: int
    q_lo: np.ndarray
    q_hi: np.ndarray
    model: Any
    start_state: int
    path: str | None
    fingerprint: str

    def seeds(self) -> tuple[int, np.random.Generator]:
        from causalnav.agents import METHODS

        c = zlib.crc32(self.config.scenario.name.encode())
        env_seed = int(np.random.SeedSequence([self.config.seed, c, self.trial]).generate_state(1)[0])
        return env_seed, np.random.default_rng(np.random.SeedSequence([self.config.seed, c, METHODS.index(self.method), self.trial]))


def run_sim_trial(spec: SimTrialSpec) -> dict[str, np.ndarray]:
    """Train one learner in ``PointArenaGrid-v0``; write the result atomically if ``spec.path`` is set."""
    from causalnav.agents import cached_policy_evaluator, make_agent, train
    from causalnav.sim.envs import PointArenaGridEnv
    from causalnav.tabular.model import policy_value

    L = spec.config.learning
    hyper = L.q if spec.method in ("q", "cbc_q") else L.ucb
    env = PointArenaGridEnv(spec.config)
    env_seed, rng = spec.seeds()
    m, s0 = spec.model, spec.start_state
    agent = make_agent(spec.method, n_states=m.n_states, n_actions=m.n_actions, gamma=m.gamma, hyper=hyper,
                       q_bounds=(spec.q_lo, spec.q_hi), reward_range=m.reward_range, rng=rng)
    evaluate = cached_policy_evaluator(lambda pi: policy_value(m, pi)[s0])
    from causalnav.experiments.reproduce import POLICY_SNAPSHOTS

    res = train(env, agent, episodes=spec.episodes, max_steps=spec.max_steps, seed=env_seed, start_state=s0, eval_policy_value=evaluate,
                policy_every=max(1, spec.episodes // POLICY_SNAPSHOTS))
    env.close()
    out = {"values": res.values, "policy_values": res.policy_values, "lengths": res.lengths,
           "policies": res.policies, "policy_episodes": res.policy_episodes}
    if spec.path is not None:
        from causalnav.runio import atomic_save_npz

        atomic_save_npz(spec.path, fingerprint=np.array(spec.fingerprint), **out)
    return out


def _run_trials(specs: list[SimTrialSpec], *, workers: int, show_progress: bool) -> list[dict[str, np.ndarray]]:
    """The learners' trials in spawned processes (each worker compiles its own model), resuming finished ones."""
    from causalnav.experiments.reproduce import run_trials

    return run_trials(specs, workers=workers, desc="learners in the simulator", show_progress=show_progress, trial_fn=run_sim_trial)


def _bar(desc: str, total: int, show: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not show, file=sys.stderr, dynamic_ncols=True)


def run(config_name: str, *, out: Path, trials: int | None = None, episodes: int | None = None, seed: int | None = None,
        workers: int = 1, show_progress: bool = True, rerun: bool = True, log: Callable[[str], None] = print,
        rerun_live: Any = None) -> dict[str, Any]:
    """The whole MuJoCo job into ``out``; returns the summary (also ``summary.json``)."""
    from causalnav.cli import UserError
    from causalnav.config import load_run_config
    from causalnav.configio import ConfigError, to_dict
    from causalnav.experiments.pipeline import bounds_from_data
    from causalnav.experiments.reproduce import COMPARISONS, score_method, stack_trials, write_curves_csv
    from causalnav.runio import atomic_save_npz, atomic_write_json
    from causalnav.sim.collect import collect_demonstrations
    from causalnav.sim.discretise import bounds_coverage, estimate_lifted_model, lifted_scenario
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics
    from causalnav.sim.task import ArenaTask
    from causalnav.tabular.dataset import load_dataset, write_dataset
    from causalnav.tabular.demonstrator import demonstrator_policy
    from causalnav.tabular.observational import empirical_joints

    t0 = time.perf_counter()
    cfg = load_run_config(config_name)
    if cfg.mujoco is None:
        raise ConfigError(f"{config_name}: `causalnav run` needs a [mujoco] table (see runs/mujoco-wind.toml); for the tabular scenarios use `causalnav reproduce`")
    if cfg.bounds.data != "sampled":
        raise ConfigError(f"{config_name}: bounds.data must be 'sampled' for `causalnav run` (the demonstrator's data come from the simulator)")
    try:
        L = dataclasses.replace(cfg.learning, **{k: v for k, v in (("trials", trials), ("episodes", episodes)) if v is not None})
    except ValueError as exc:
        raise UserError(str(exc)) from None
    cfg = dataclasses.replace(cfg, learning=L, seed=cfg.seed if seed is None else seed)
    M = cfg.mujoco
    try:
        task = ArenaTask.build(cfg.scenario, M)
    except ValueError as exc:
        raise ConfigError(f"{config_name}: {exc}") from None
    atomic_write_json(out / "config.json", {"config_name": config_name, **to_dict(cfg)})
    physics = Physics.build(task.arena, M, goals=task.goals_by_name(), wind_cells=list(task.wind_of))
    stepper = BatchStepper(physics)

    # 1. The Monte Carlo lifted model (ground truth for validation and the demonstrator's planning).
    fp_mc = _fingerprint({"scenario": cfg.scenario, "mujoco": M, "seed": cfg.seed, "v": 1})
    mc_path = out / "lifted_model.npz"
    lifted = None
    if mc_path.is_file():
        with np.load(mc_path) as z:
            if str(z["fingerprint"]) == fp_mc:
                counts = z["counts"]
                lifted = (lifted_scenario(task, counts), counts, float(z["off_centre_rate"]), float(z["calm_landing_rate"]))
    if lifted is None:
        t = time.perf_counter()
        bar = _bar("Monte Carlo lifted model (contexts)", task.n_contexts, show_progress)
        lm = estimate_lifted_model(task, stepper, rollouts=M.mc_rollouts, rng=np.random.default_rng([cfg.seed, _STAGE_MC]),
                                   progress=lambda d, n: bar.update())
        bar.close()
        atomic_save_npz(mc_path, fingerprint=np.array(fp_mc), counts=lm.counts, off_centre_rate=np.array(lm.off_centre_rate),
                        calm_landing_rate=np.array(lm.calm_landing_rate))
        lifted = (lm.scenario, lm.counts, lm.off_centre_rate, lm.calm_landing_rate)
        log(f"lifted model: {M.mc_rollouts} rollouts per (u, s, a) in {time.perf_counter() - t:.1f} s")
    scenario, counts, mc_off, calm_rate = lifted
    model = scenario.model

    # 2. The demonstrator's data, in the dataset file format.
    try:
        policy = demonstrator_policy(scenario, cfg.demonstrator)
    except ValueError as exc:
        raise ConfigError(f"{config_name}: demonstrator: {exc}") from None
    b = cfg.bounds
    ds_path = out / "dataset.csv"
    fp_demo = _fingerprint({"fp": fp_mc, "demo": cfg.demonstrator, "bounds": b}, policy)
    meta_path = out / "dataset.json"
    collected = None
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    if not (ds_path.is_file() and meta.get("fingerprint") == fp_demo):
        t = time.perf_counter()
        bar = _bar("demonstrator in the simulator (macro-step rounds)", b.episode_length if b.collection == "trajectories" else 1, show_progress)
        collected = collect_demonstrations(task, stepper, policy, episodes=b.episodes, episode_length=b.episode_length, mode=b.collection,
                                           rng=np.random.default_rng([cfg.seed, _STAGE_DEMO]), record_paths=_rec_candidates(M),
                                           progress=lambda d, n: bar.update())
        bar.close()
        dt = time.perf_counter() - t
        write_dataset(ds_path, collected.records, task.arena)
        meta = {"fingerprint": fp_demo, "records": len(collected.records), "off_centre_rate": collected.off_centre_rate,
                "seconds": dt, "macro_steps_per_second": len(collected.records) / dt}
        atomic_write_json(meta_path, meta)
        log(f"demonstrator: {len(collected.records)} macro-steps in {dt:.1f} s ({meta['macro_steps_per_second']:.0f}/s through mujoco.rollout)")

    # 3. Bounds from the file, and their coverage of the MC interventional truth.
    recs = load_dataset(ds_path, task.arena, reward_values=model.reward_values)
    data = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=model.n_states,
                            n_actions=model.n_actions, reward_values=model.reward_values)
    bres = sim_bounds(cfg, bounds_from_data(cfg, scenario, policy, data), task.arena, model.absorbing)
    coverage = bounds_coverage(model, bres.intervals, task.arena)
    atomic_save_npz(out / "bounds.npz", r_lo=bres.intervals.r_lo, r_hi=bres.intervals.r_hi, p_lo=bres.intervals.p_lo, p_hi=bres.intervals.p_hi,
                    V_lo=bres.values.V_lo, V_hi=bres.values.V_hi, Q_lo=bres.values.Q_lo, Q_hi=bres.values.Q_hi, V_star=bres.optimum.V, Q_star=bres.optimum.Q)
    s0 = scenario.start_state

    # 4. The learners in the simulator.
    specs = []
    max_steps = min(L.max_steps, M.max_steps)
    for method in L.methods:
        for k in range(L.trials):
            fp = _fingerprint({"fp": fp_demo, "learning": L, "method": method, "trial": k, "max_steps": max_steps}, bres.values.Q_lo, bres.values.Q_hi)
            specs.append(SimTrialSpec(config=cfg, method=method, trial=k, episodes=L.episodes, max_steps=max_steps, q_lo=bres.values.Q_lo,
                                      q_hi=bres.values.Q_hi, model=model, start_state=s0,
                                      path=str(out / "trials" / method / f"trial-{k:03d}.npz"), fingerprint=fp))
    t = time.perf_counter()
    results = _run_trials(specs, workers=workers, show_progress=show_progress)
    learn_s = time.perf_counter() - t
    curves: dict[str, dict[str, np.ndarray]] = {}
    for method in L.methods:
        rs = [r for sp, r in zip(specs, results) if sp.method == method]
        curves[method] = stack_trials(rs)

    # 5. Summary, curves, plots, recording.
    v_star = float(bres.optimum.V[s0])
    summary = {
        "config": config_name,
        "start_state": scenario.cell(s0),
        "context_timing": cfg.scenario.context_timing,
        "V_star": v_star,
        "naive_value": float(bres.naive.V[s0]),
        "naive_policy_return": float(bres.naive_policy_return[s0]),
        "value_bounds": [float(bres.values.V_lo[s0]), float(bres.values.V_hi[s0])],
        "band": L.band,
        "trials": L.trials,
        "episodes": L.episodes,
        "max_steps": max_steps,
        "methods": {m: score_method(c["values"], c["policy_values"], v_star, L.band) for m, c in curves.items()},
        "bounds_coverage": coverage,
        "bounds": {"delta": b.delta, "method": b.method, "support": b.support, "collection": b.collection, "records": int(len(recs))},
        "lifted_model": {"rollouts_per_pair": M.mc_rollouts, "calm_landing_rate": calm_rate, "off_centre_rate": mc_off},
        "demonstrator": {"off_centre_rate": meta.get("off_centre_rate"), "macro_steps_per_second": meta.get("macro_steps_per_second")},
        "paper_comparison": _paper_comparison(cfg, task, model),
        "learning_seconds": learn_s,
    }
    atomic_write_json(out / "summary.json", summary)
    write_curves_csv(out / "curves.csv", {cfg.scenario.name: curves}, {cfg.scenario.name: v_star})
    _plots(out, cfg.scenario.name, summary, curves, COMPARISONS)
    if rerun:
        from causalnav.viz.recording import record_sim_run

        if collected is None or not collected.paths:
            # Resumed, or independent draws (no episodes): record a few demonstrator episodes afresh.
            collected = collect_demonstrations(task, stepper, policy, episodes=_rec_candidates(M), episode_length=b.episode_length,
                                               mode="trajectories", rng=np.random.default_rng([cfg.seed, _STAGE_REC]),
                                               record_paths=_rec_candidates(M))
        record_sim_run(out / f"{cfg.scenario.name}.rrd", task=task, physics=physics, collected=collected, bounds=bres,
                       curves=curves, v_star=v_star, log=log, live=rerun_live)
    summary["seconds"] = time.perf_counter() - t0
    atomic_write_json(out / "summary.json", summary)
    log(_format(summary))
    log(f"wrote {out} in {summary['seconds']:.1f} s")
    return summary


def reachable_mask(arena, radius: int) -> np.ndarray:
    """``mask[s, s2]``: ``s2`` lies within Manhattan distance ``radius`` of ``s``, shape (S, S)."""
    c = np.array(arena.cells)
    return np.abs(c[:, None, :] - c[None, :, :]).sum(-1) <= radius


def sim_bounds(cfg, bres, arena, terminal: np.ndarray):
    """The causal bounds of a simulator run, from the same data as ``bres`` (``bounds_from_data``), with two pieces
    of prior knowledge that every learner in the simulator has:

    - transition support: with ``mujoco.support_radius`` set, the next states allowed under
      ``do(a)`` at ``s`` are the free cells within that Manhattan distance of ``s`` (no
      macro-step carries the robot further); rewards keep ``bounds.support``;
    - goals are terminal: the demonstrator's episodes stop there, so the data hold no record
      from them and their intervals would be vacuous (``V_hi(goal) = r_max / (1 - gamma)``)
      and leak into every bound upstream. A goal ends the learner's episode too
      (``terminated``), whatever the context: its rows become reward 0 and a self-loop.

    The finite-sample split of ``delta`` is that of :func:`causalnav.bounds.model_intervals`.
    """
    from causalnav.bounds import ModelIntervals, interval_value_iteration, reward_bounds, transition_bounds
    from causalnav.bounds.paper import paper_value_bounds

    b, M = cfg.bounds, cfg.mujoco
    iv = bres.intervals
    r_lo, r_hi, p_lo, p_hi = iv.r_lo.copy(), iv.r_hi.copy(), iv.p_lo.copy(), iv.p_hi.copy()
    data = bres.data
    if M.support_radius is not None:
        if b.method != "closed_form":
            raise ValueError("mujoco.support_radius needs bounds.method = 'closed_form'")
        reach = reachable_mask(arena, M.support_radius)
        visited = data.counts > 0
        # The same split as model_intervals: a union bound over all states, fixed before the data.
        level = b.delta / (2 * data.n_states) if b.delta is not None else None
        sup = None if b.support == "global" else "observed"
        if M.support_radius_at == "wind_cells":
            windy = np.zeros(data.n_states, dtype=bool)
            windy[[arena.state_index(w.cell) for w in M.wind]] = True
        else:
            windy = np.ones(data.n_states, dtype=bool)
        for s in np.flatnonzero(visited):
            n = int(data.counts[s]) if level is not None else None
            r_lo[s], r_hi[s] = reward_bounds(data.reward_joint[s], data.reward_values, support=sup, n=n, delta=level)
            observed = data.transition_joint[s] > 0  # (A, S)
            if windy[s]:
                mask = np.broadcast_to(reach[s] | observed.any(0), observed.shape).copy()
            else:
                mask = observed.copy()
                mask[~mask.any(1)] = reach[s]  # an action never seen at s: any neighbour
            p_lo[s], p_hi[s] = transition_bounds(data.transition_joint[s], support=mask, n=n, delta=level)
    for g in np.flatnonzero(terminal):
        r_lo[g] = r_hi[g] = 0.0
        p_lo[g] = p_hi[g] = 0.0
        p_lo[g, :, g] = p_hi[g, :, g] = 1.0
    intervals = ModelIntervals(r_lo, r_hi, p_lo, p_hi)
    values = interval_value_iteration(r_lo, r_hi, p_lo, p_hi, bres.scenario.model.gamma)
    vals = bres.data.reward_values
    paper = paper_value_bounds(values, r_lo, r_hi, p_lo, p_hi, reward_min=float(vals.min()), reward_max=float(vals.max()),
                               gamma=bres.scenario.model.gamma, target_weight=cfg.bounds.theorem1_target_weight)
    return dataclasses.replace(bres, intervals=intervals, values=values, paper_values=paper)


def _paper_comparison(cfg, task, model) -> list[dict[str, Any]]:
    """The scenario's tabular slips (the paper's model) beside the lifted success probabilities."""
    rows = []
    arena = task.arena
    for sl in cfg.scenario.slips:
        s = arena.state_index(sl.state)
        a = sl.action - 1
        s_ok = arena.state_index(arena.move(tuple(sl.state), sl.action))
        s_fail = arena.state_index(arena.move(tuple(sl.state), sl.failure_action))
        rows.append({"state": list(sl.state), "action": sl.action, "paper_success": list(sl.success_probability),
                     "lifted_success": [float(model.P[u, s, a, s_ok]) for u in range(model.n_contexts)],
                     "lifted_failure": [float(model.P[u, s, a, s_fail]) for u in range(model.n_contexts)]})
    return rows


def _plots(out: Path, name: str, S: dict[str, Any], curves, comparisons) -> None:
    from causalnav.experiments.plots import plot_comparison

    for comp, (base, causal) in comparisons.items():
        if base not in curves and causal not in curves:
            continue
        lines = {"V* (true model)": S["V_star"]}
        if comp == "q":
            lines = {"naive model value": S["naive_value"], "naive policy, true return": S["naive_policy_return"], **lines}
        plot_comparison(out / f"{name}-{base}-vs-{causal}.png", {m: curves[m] for m in (base, causal) if m in curves}, lines=lines,
                        band=(S["V_star"] - S["band"], S["V_star"] + S["band"]), value_bounds=tuple(S["value_bounds"]),
                        title=f"{name} (MuJoCo), {S['trials']} trials, start {S['start_state']}")


def _format(S: dict[str, Any]) -> str:
    from causalnav.experiments.reproduce import format_methods

    c = S["bounds_coverage"]
    lines = [
        f"{S['config']}: V*(s0) = {S['V_star']:.4f}, value bounds [{S['value_bounds'][0]:.4f}, {S['value_bounds'][1]:.4f}], "
        f"naive value {S['naive_value']:.4f}, naive policy return {S['naive_policy_return']:.4f}",
        f"  bounds coverage: {c['covered']} / {c['pairs']} (s, a) pairs at delta = {S['bounds']['delta']}; "
        f"calm landing rate {S['lifted_model']['calm_landing_rate']:.4f}; off-centre {S['lifted_model']['off_centre_rate']:.4f} (MC), "
        f"{S['demonstrator']['off_centre_rate']:.4f} (demonstrator)",
        *format_methods(S["methods"]),
    ]
    return "\n".join(lines)


def register(subparsers: argparse._SubParsersAction) -> None:
    from causalnav.cli import add_learning_arguments

    p = subparsers.add_parser(
        "run",
        help="the MuJoCo testbed: demonstrator in the simulator, causal bounds from its data, the four learners in the simulator",
        description="Monte Carlo lifted model, the context-aware demonstrator's dataset (dataset.csv), finite-sample causal "
                    "bounds from it and their coverage, Q / CBC-Q / UCB-Q / CB-UCB-Q in causalnav/PointArenaGrid-v0, plots, "
                    "summary.json and a Rerun recording. Rerunning with the same --out resumes.",
    )
    p.add_argument("config", help="a run config with a [mujoco] table (name in runs/ such as mujoco-wind, or a path)")
    add_learning_arguments(p, out_default="runs/out/<config>-<timestamp>/")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from causalnav.cli import UserError, check_learning_arguments
    from causalnav.runio import run_dir
    from causalnav.sim.gl import RenderingUnavailable

    check_learning_arguments(args)
    from causalnav.config import resolve_config_path

    name = resolve_config_path(args.config).stem
    from causalnav.config import load_run_config

    if load_run_config(args.config).mujoco is None:  # fail before any run folder is made
        raise UserError(f"{name}: `causalnav run` needs a [mujoco] table (see runs/mujoco-wind.toml); for the tabular scenarios use `causalnav reproduce`")
    out = run_dir(name, args.out)
    try:
        from causalnav.sim.physics import SimulationError

        from causalnav.viz.recording import LiveViewing

        run(args.config, out=out, trials=args.trials, episodes=args.episodes, seed=args.seed, workers=args.workers,
            show_progress=not args.no_progress, rerun=args.rerun == "on",
            rerun_live=LiveViewing.from_flags(args.rerun_serve, args.rerun_connect))
    except (SimulationError, RenderingUnavailable) as exc:
        raise UserError(str(exc)) from None
    return 0

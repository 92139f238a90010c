"""``causalnav reproduce``: the paper's learning experiments (Figs. 4-7), from the demonstrator's data to the learning curves.

For each scenario config: the bounds stage (:func:`compute_bounds`), then the four
learners over independent seeded trials, run in parallel. Each finished trial is
written atomically to ``trials/<scenario>/<method>/trial-NNN.npz`` with a
fingerprint of everything that determines it, so rerunning with the same ``--out``
skips finished trials and recomputes only stale or missing ones.

Randomness: trial ``k`` of method ``m`` in scenario ``c`` uses the environment seed
``SeedSequence([seed, crc32(c), k])`` (shared by the methods, so they are compared on
paired environment streams) and the agent generator ``SeedSequence([seed, crc32(c),
index(m), k])`` with ``index`` the method's position in :data:`METHODS`. Nothing
depends on ``--workers`` or on which other scenarios or methods run.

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
import hashlib
import itertools
import json
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from causalnav.agents import METHODS, QLearningHyper, UCBQHyper, cached_policy_evaluator, make_agent, train
from causalnav.agents.config import LearningConfig
from causalnav.tabular.model import ContextualMDP, policy_value

DEFAULT_CONFIGS = ("paper-reward", "paper-transition")

#: Figure numbers of the paper for the shipped scenarios: (scenario key, comparison) -> figure.
PAPER_FIGURES = {("reward", "q"): 4, ("reward", "ucb"): 5, ("transition", "q"): 6, ("transition", "ucb"): 7}

COMPARISONS = {"q": ("q", "cbc_q"), "ucb": ("ucb_q", "cb_ucb_q")}

#: Name of the noise-floor diagnostic (Q-learning started at Q*) in diagnostics.json and trials/.
NOISE_FLOOR = "q_from_q_star"

# Purpose tags in the seed sequences: the hyperparameter grid is screened on seeds the
# measurement never uses, so the choice is not fitted to the measured trials' noise.
_MEASURE, _TUNE = 0, 1


def scenario_key(config_name: str) -> str:
    """Output key of a scenario: the config name without its ``paper-`` prefix (``paper-reward`` -> ``reward``)."""
    stem = Path(config_name).stem
    return stem[len("paper-"):] if stem.startswith("paper-") else stem


# ---------------------------------------------------------------------------- trials


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs; picklable, so it can go to a spawned worker.

    Attributes:
        key: scenario key. method: learner name. trial: trial index.
        seed: root seed. purpose: ``_MEASURE`` or ``_TUNE``.
        episodes, max_steps: the budget.
        hyper: the learner's hyperparameters.
        model: the true contextual MDP (sampled by the environment only).
        q_lo, q_hi: causal Q bounds, shape (S, A).
        start_state: s0.
        path: where the result goes (None: return it, write nothing).
        fingerprint: identifies the inputs, to tell a finished trial from a stale one.
        q_start: optional initial table (S, A) for Q-learning (the noise-floor diagnostic
            starts it at ``Q*``); None: the hyperparameters' ``q_init``.
    """

    key: str
    method: str
    trial: int
    seed: int
    purpose: int
    episodes: int
    max_steps: int
    hyper: QLearningHyper | UCBQHyper
    model: ContextualMDP
    q_lo: np.ndarray
    q_hi: np.ndarray
    start_state: int
    path: str | None
    fingerprint: str
    q_start: np.ndarray | None = None

    def seeds(self) -> tuple[int, np.random.Generator]:
        """The environment seed and the agent's generator (see the module docstring)."""
        c = zlib.crc32(self.key.encode())
        tail = [] if self.purpose == _MEASURE else [self.purpose]
        env_seed = int(np.random.SeedSequence([self.seed, c, self.trial, *tail]).generate_state(1)[0])
        agent_ss = np.random.SeedSequence([self.seed, c, METHODS.index(self.method), self.trial, *tail])
        return env_seed, np.random.default_rng(agent_ss)


def fingerprint(*, key: str, method: str, trial: int, seed: int, purpose: int, episodes: int, max_steps: int,
                hyper: Any, model: ContextualMDP, q_lo: np.ndarray, q_hi: np.ndarray, start_state: int,
                q_start: np.ndarray | None = None) -> str:
    """A hash of every input of a trial."""
    h = hashlib.sha256()
    meta = dict(key=key, method=method, trial=trial, seed=seed, purpose=purpose, episodes=episodes, max_steps=max_steps,
                hyper=dataclasses.asdict(hyper), hyper_type=type(hyper).__name__, gamma=model.gamma, timing=model.timing,
                start_state=start_state, version=1)
    h.update(json.dumps(meta, sort_keys=True).encode())
    extra = () if q_start is None else (np.asarray(q_start),)
    kernel = (model.P,) if isinstance(model, ContextualMDP) else (model.succ, model.probs)  # dense, or successor lists
    for arr in (*kernel, model.reward_values, model.reward_probs, model.rho, model.start, q_lo, q_hi, *extra):
        h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    return h.hexdigest()[:20]


def run_trial(spec: TrialSpec) -> dict[str, np.ndarray]:
    """Train one learner for one trial; write the result atomically if ``spec.path`` is set.

    Returns:
        ``values`` (E,), ``policy_values`` (E,), ``lengths`` (E,).
    """
    from causalnav.tabular.env import TabularArenaEnv

    model, s0 = spec.model, spec.start_state
    env = TabularArenaEnv(model=model, max_episode_steps=spec.max_steps)
    env_seed, rng = spec.seeds()
    agent = make_agent(spec.method, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=spec.hyper,
                       q_bounds=(spec.q_lo, spec.q_hi), reward_range=model.reward_range, rng=rng)
    if spec.q_start is not None:
        agent.Q = np.asarray(spec.q_start, dtype=float).tolist()
    evaluate = cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0])
    res = train(env, agent, episodes=spec.episodes, max_steps=spec.max_steps, seed=env_seed, start_state=s0,
                eval_policy_value=evaluate)
    out = {"values": res.values, "policy_values": res.policy_values, "lengths": res.lengths}
    if spec.path is not None:
        from causalnav.runio import atomic_save_npz

        atomic_save_npz(spec.path, fingerprint=np.array(spec.fingerprint), **out)
    return out


def load_finished(path: str | Path, expected_fingerprint: str) -> dict[str, np.ndarray] | None:
    """A finished trial's arrays, or None if missing, unreadable or computed from other inputs."""
    try:
        with np.load(path) as z:
            if str(z["fingerprint"]) != expected_fingerprint:
                return None
            return {k: z[k] for k in ("values", "policy_values", "lengths")}
    except (OSError, KeyError, ValueError):
        return None


def run_trials(specs: list[Any], *, workers: int, desc: str, show_progress: bool = True,
               trial_fn: Callable[[Any], dict[str, np.ndarray]] | None = None) -> list[dict[str, np.ndarray]]:
    """Run trials (skipping finished ones) over ``workers`` spawned processes; results in the order of ``specs``.

    Args:
        specs: trial specs with ``path`` and ``fingerprint`` (a finished trial's file is reused
            only if its fingerprint matches).
        trial_fn: a picklable top-level function running one spec (default :func:`run_trial`);
            the simulator passes its own.
    """
    from tqdm import tqdm

    trial_fn = trial_fn or run_trial

    results: list[dict[str, np.ndarray] | None] = [None] * len(specs)
    todo = []
    for i, spec in enumerate(specs):
        done = load_finished(spec.path, spec.fingerprint) if spec.path else None
        if done is None:
            todo.append(i)
        else:
            results[i] = done
    skipped = len(specs) - len(todo)
    bar = tqdm(total=len(specs), initial=skipped, desc=desc, unit="trial", disable=not show_progress, file=sys.stderr,
               dynamic_ncols=True)
    try:
        if workers <= 1 or len(todo) <= 1:
            for i in todo:
                results[i] = trial_fn(specs[i])
                bar.update()
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            ctx = multiprocessing.get_context("spawn")  # fork is unsafe with threads and absent on some platforms
            with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
                futures = {pool.submit(trial_fn, specs[i]): i for i in todo}
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update()
    finally:
        bar.close()
    return results  # type: ignore[return-value]


# ---------------------------------------------------------------------------- scoring


def episodes_to_band(values: np.ndarray, v_star: float, band: float) -> int | None:
    """1-based first episode after which ``|values - v_star| <= band`` holds to the end; None if the last fails.

    Args:
        values: ``V_hat(s0)`` after each episode, shape (E,).
    """
    bad = np.flatnonzero(np.abs(np.asarray(values) - v_star) > band)
    if bad.size == 0:
        return 1
    last = int(bad[-1])
    return None if last == len(values) - 1 else last + 2


def quantile_or_none(xs: Iterable[int | None], q: float) -> float | None:
    """Linear-interpolated quantile where None means 'never' (larger than everything); None if it involves a never."""
    vals = sorted((np.inf if x is None else float(x)) for x in xs)
    if not vals:
        return None
    pos = q * (len(vals) - 1)
    lo, hi = int(np.floor(pos)), int(np.ceil(pos))
    if np.isinf(vals[lo]) or np.isinf(vals[hi]):
        return None
    return float(vals[lo] + (vals[hi] - vals[lo]) * (pos - lo))


def score_method(values: np.ndarray, policy_values: np.ndarray, v_star: float, band: float) -> dict[str, Any]:
    """``episodes_to_band`` quantiles, ``final_abs_error`` and ``final_policy_value`` over trials.

    Args:
        values, policy_values: shape (trials, E).
    """
    etb = [episodes_to_band(v, v_star, band) for v in values]
    return {
        "episodes_to_band": {"median": quantile_or_none(etb, 0.5), "q25": quantile_or_none(etb, 0.25), "q75": quantile_or_none(etb, 0.75)},
        "final_abs_error": float(np.mean(np.abs(values[:, -1] - v_star))),
        "final_policy_value": float(np.mean(policy_values[:, -1])),
        # What the paper's figures show: the curve averaged over trials, whose noise
        # shrinks with the number of trials, unlike a single trial's.
        "mean_curve_episodes_to_band": episodes_to_band(values.mean(axis=0), v_star, band),
    }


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


def _hyper_for(method: str, learning: LearningConfig) -> QLearningHyper | UCBQHyper:
    return learning.q if method in ("q", "cbc_q") else learning.ucb


def make_specs(run: ScenarioRun, methods: Iterable[str], *, trials: int, purpose: int, out: Path | None,
               hyper_override: dict[str, Any] | None = None, q_start: np.ndarray | None = None,
               folder: str | None = None) -> list[TrialSpec]:
    """The trial specs of one scenario (``out`` None: results are returned, not written).

    ``q_start`` and ``folder`` serve the noise-floor diagnostic: Q-learning on the same
    seeds as its measured trials, started at a given table, written under ``folder``.
    """
    b, L = run.bounds, run.learning
    model, s0 = b.scenario.model, b.scenario.start_state
    specs = []
    for method in methods:
        hyper = (hyper_override or {}).get(method) or _hyper_for(method, L)
        for k in range(trials):
            kw = dict(key=run.key, method=method, trial=k, seed=run.config.seed, purpose=purpose, episodes=L.episodes,
                      max_steps=L.max_steps, hyper=hyper, model=model, q_lo=b.values.Q_lo, q_hi=b.values.Q_hi, start_state=s0)
            path = None if out is None else str(out / "trials" / run.key / (folder or method) / f"trial-{k:03d}.npz")
            specs.append(TrialSpec(**kw, path=path, fingerprint=fingerprint(**kw, q_start=q_start), q_start=q_start))
    return specs


def prepare(config_names: list[str], *, trials: int | None, episodes: int | None, seed: int | None) -> list[ScenarioRun]:
    """Load each config, apply the command-line overrides, and compute its bounds."""
    from causalnav.cli import UserError
    from causalnav.config import load_run_config
    from causalnav.experiments.pipeline import compute_bounds

    runs, keys = [], set()
    for name in config_names:
        cfg = load_run_config(name)
        L = cfg.learning
        try:
            L = dataclasses.replace(L, **{k: v for k, v in (("trials", trials), ("episodes", episodes)) if v is not None})
        except ValueError as exc:
            raise UserError(str(exc)) from None
        cfg = dataclasses.replace(cfg, learning=L, seed=cfg.seed if seed is None else seed)
        # The scenario's own name, not the file's: a config that extends another keeps its seeds.
        key = scenario_key(cfg.scenario.name)
        if key in keys:
            raise UserError(f"two configs map to the scenario key {key!r}; give each scenario once")
        keys.add(key)
        runs.append(ScenarioRun(name=name, key=key, config=cfg, bounds=compute_bounds(cfg)))
    return runs


def scenario_summary(run: ScenarioRun, curves: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    """The ``S`` object of ``summary.json`` for one scenario."""
    b, L = run.bounds, run.learning
    s0 = b.scenario.start_state
    v_star = float(b.optimum.V[s0])
    return {
        "start_state": b.scenario.cell(s0),
        "V_star": v_star,
        "naive_value": float(b.naive.V[s0]),
        "naive_policy_return": float(b.naive_policy_return[s0]),
        "value_bounds": [float(b.values.V_lo[s0]), float(b.values.V_hi[s0])],
        "band": L.band,
        "trials": L.trials,
        "episodes": L.episodes,
        "methods": {m: score_method(c["values"], c["policy_values"], v_star, L.band) for m, c in curves.items()},
    }


def write_curves_csv(path: Path, all_curves: dict[str, dict[str, dict[str, np.ndarray]]], v_star: dict[str, float]) -> None:
    """Per scenario, method and episode: mean, std, quartiles of ``V_hat(s0)``, the mean ``|V_hat(s0) - V*(s0)|``,
    and mean, std, quartiles of the greedy policy's true value at s0."""
    from causalnav.runio import atomic_write_text

    cols = ["scenario", "method", "episode", "v_hat_mean", "v_hat_std", "v_hat_q25", "v_hat_q75", "abs_error_mean",
            "policy_value_mean", "policy_value_std", "policy_value_q25", "policy_value_q75"]
    lines = [",".join(cols)]
    for key, by_method in all_curves.items():
        for method, c in by_method.items():
            stats = []
            err = np.abs(c["values"] - v_star[key]).mean(0)
            for arr in (c["values"], c["policy_values"]):
                q25, q75 = np.quantile(arr, [0.25, 0.75], axis=0)
                stats += [arr.mean(0), arr.std(0), q25, q75]
            stats.insert(4, err)
            table = np.column_stack(stats)
            for e, row in enumerate(table, start=1):
                lines.append(f"{key},{method},{e}," + ",".join(f"{x:.6g}" for x in row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_tables(out: Path, runs: list[ScenarioRun]) -> None:
    """The foundation issue's tables (``causalnav tables --json``) from the bounds already computed."""
    from causalnav.experiments.tables import build_tables
    from causalnav.runio import atomic_write_json

    atomic_write_json(out / "tables.json", build_tables([r.config for r in runs], [r.bounds for r in runs]))


def record_rerun(out: Path, runs: list[ScenarioRun], all_curves: dict[str, dict[str, dict[str, np.ndarray]]]) -> None:
    """Log the learning curves to a Rerun recording, if the viz module (another issue) exists."""
    try:
        from causalnav.viz.recording import record_tabular_run
    except ImportError:
        print("causalnav reproduce: --rerun on: causalnav.viz.recording is not available yet; no recording written", file=sys.stderr)
        return
    for r in runs:
        s0 = r.bounds.scenario.start_state
        c = all_curves[r.key]
        record_tabular_run(
            out / f"{r.key}.rrd",
            scenario=r.bounds.scenario,
            bounds=r.bounds,
            values={m: v["values"] for m, v in c.items()},
            policy_values={m: v["policy_values"] for m, v in c.items()},
            v_star=float(r.bounds.optimum.V[s0]),
        )


def reproduce(config_names: list[str], *, out: Path, trials: int | None = None, episodes: int | None = None,
              seed: int | None = None, workers: int = 1, show_progress: bool = True, rerun: bool = False,
              log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the whole job into ``out``; returns the summary (also written as ``summary.json``)."""
    from causalnav.configio import to_dict
    from causalnav.experiments.plots import plot_comparison
    from causalnav.runio import atomic_write_json

    t0 = time.perf_counter()
    runs = prepare(config_names, trials=trials, episodes=episodes, seed=seed)
    for r in runs:
        atomic_write_json(out / f"config-{r.key}.json", {"config_name": r.name, **to_dict(r.config)})
    specs = [s for r in runs for s in make_specs(r, r.learning.methods, trials=r.learning.trials, purpose=_MEASURE, out=out)]
    # Noise floor: Q-learning started at the exact Q*, on the measured Q-learning trials' seeds.
    # No initial bias is left to remove, so its episodes-to-band is what the reward and
    # transition noise alone cost; no bound-based speed-up can beat it by much.
    floor = [s for r in runs if "q" in r.learning.methods
             for s in make_specs(r, ["q"], trials=r.learning.trials, purpose=_MEASURE, out=out,
                                 q_start=r.bounds.optimum.Q, folder=NOISE_FLOOR)]
    results = run_trials(specs + floor, workers=workers, desc="reproduce", show_progress=show_progress)
    results, floor_results = results[: len(specs)], results[len(specs):]

    all_curves: dict[str, dict[str, dict[str, np.ndarray]]] = {r.key: {} for r in runs}
    grouped: dict[tuple[str, str], list[dict[str, np.ndarray]]] = {}
    for spec, res in zip(specs, results):
        grouped.setdefault((spec.key, spec.method), []).append(res)
    for (key, method), rs in grouped.items():
        all_curves[key][method] = {k: np.stack([x[k] for x in rs]) for k in ("values", "policy_values", "lengths")}

    summary = {"scenarios": {r.key: scenario_summary(r, all_curves[r.key]) for r in runs}}
    atomic_write_json(out / "summary.json", summary)
    diagnostics: dict[str, Any] = {}
    for key in all_curves:
        rs = [res for spec, res in zip(floor, floor_results) if spec.key == key]
        if rs:
            S = summary["scenarios"][key]
            vals = np.stack([x["values"] for x in rs])
            pols = np.stack([x["policy_values"] for x in rs])
            diagnostics[key] = {NOISE_FLOOR: score_method(vals, pols, S["V_star"], S["band"])}
    atomic_write_json(out / "diagnostics.json", {
        "note": f"{NOISE_FLOOR}: Q-learning with the config's hyperparameters, started at the exact Q* on the "
                "same seeds as the measured Q-learning trials. It has no initial bias to remove, so its "
                "episodes_to_band is the cost of the reward and transition noise alone.",
        "scenarios": diagnostics})
    write_curves_csv(out / "curves.csv", all_curves, {k: S["V_star"] for k, S in summary["scenarios"].items()})
    write_tables(out, runs)

    for r in runs:
        S = summary["scenarios"][r.key]
        for comp, (base, causal) in COMPARISONS.items():
            if base not in all_curves[r.key] and causal not in all_curves[r.key]:
                continue
            fig = PAPER_FIGURES.get((r.key, comp))
            name = f"fig{fig}-{r.key}-{base}-vs-{causal}.png" if fig else f"{r.key}-{base}-vs-{causal}.png"
            lines = {"V* (true model)": S["V_star"]}
            if comp == "q":
                lines = {"naive model value": S["naive_value"], "naive policy, true return": S["naive_policy_return"], **lines}
            label = f"Fig. {fig}: " if fig else ""
            plot_comparison(
                out / name,
                {m: all_curves[r.key][m] for m in (base, causal) if m in all_curves[r.key]},
                lines=lines,
                band=(S["V_star"] - S["band"], S["V_star"] + S["band"]),
                value_bounds=tuple(S["value_bounds"]),
                title=f"{label}{r.key} scenario ({r.name}), {S['trials']} trials, start {S['start_state']}",
            )
    if rerun:
        record_rerun(out, runs, all_curves)
    elapsed = time.perf_counter() - t0
    log(format_summary(summary))
    for key, D in diagnostics.items():
        e = D[NOISE_FLOOR]["episodes_to_band"]
        log(f"{key}: noise floor (Q-learning started at Q*): episodes to band q25 / median / q75 = "
            f"{e['q25']} / {e['median']} / {e['q75']}")
    log(f"wrote {out} in {elapsed:.1f} s")
    return summary


def format_methods(methods: dict[str, dict[str, Any]]) -> list[str]:
    """The per-method rows of a summary, with their header (shared with ``causalnav run``)."""
    f = lambda x: "never" if x is None else f"{x:.0f}"  # noqa: E731
    lines = [f"  {'method':<9} {'to band (q25 / median / q75)':>30} {'mean curve to band':>19} {'final |err|':>12} {'final policy value':>19}"]
    for m, M in methods.items():
        e = M["episodes_to_band"]
        lines.append(f"  {m:<9} {f(e['q25']) + ' / ' + f(e['median']) + ' / ' + f(e['q75']):>30} {f(M.get('mean_curve_episodes_to_band')):>19} "
                     f"{M['final_abs_error']:>12.4f} {M['final_policy_value']:>19.4f}")
    return lines


def format_summary(summary: dict[str, Any]) -> str:
    """A readable table of the summary."""
    lines = []
    for key, S in summary["scenarios"].items():
        lines.append(f"{key}: V*(s0) = {S['V_star']:.4f}, naive value {S['naive_value']:.4f}, naive policy return "
                     f"{S['naive_policy_return']:.4f}, value bounds [{S['value_bounds'][0]:.4f}, {S['value_bounds'][1]:.4f}], "
                     f"{S['trials']} trials x {S['episodes']} episodes")
        lines += format_methods(S["methods"])
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the grid


def tune(config_names: list[str], *, out: Path, episodes: int | None, seed: int | None, workers: int,
         show_progress: bool = True, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Screen each baseline's grid (``[learning.grid]``) on the baseline alone; write ``tuning.json``.

    A grid point's score is the median episodes-to-band of the baseline over
    ``grid.trials`` tuning trials (never = worse than any number), ties broken by the
    final absolute error. Tuning seeds are disjoint from the measurement's.
    """
    from causalnav.runio import atomic_write_json

    runs = prepare(config_names, trials=None, episodes=episodes, seed=seed)
    report: dict[str, Any] = {}
    for r in runs:
        G = r.learning.grid
        grids = {
            "q": [QLearningHyper(epsilon=e, lr_exponent=w, q_init=r.learning.q.q_init) for e, w in itertools.product(G.q_epsilon, G.q_lr_exponent)],
            "ucb_q": [dataclasses.replace(r.learning.ucb, bonus_scale=c, horizon=h) for c, h in itertools.product(G.ucb_bonus_scale, G.ucb_horizon)],
        }
        specs, index = [], []
        for method, hypers in grids.items():
            for hyper in hypers:
                ss = make_specs(r, [method], trials=G.trials, purpose=_TUNE, out=None, hyper_override={method: hyper})
                specs += ss
                index += [(method, hyper)] * len(ss)
        results = run_trials(specs, workers=workers, desc=f"tune {r.key}", show_progress=show_progress)
        v_star = float(r.bounds.optimum.V[r.bounds.scenario.start_state])
        rows: dict[str, list[dict[str, Any]]] = {"q": [], "ucb_q": []}
        for (method, hyper), chunk_start in _chunks(index, G.trials):
            vals = np.stack([results[chunk_start + i]["values"] for i in range(G.trials)])
            pols = np.stack([results[chunk_start + i]["policy_values"] for i in range(G.trials)])
            sc = score_method(vals, pols, v_star, r.learning.band)
            rows[method].append({"hyper": dataclasses.asdict(hyper), **sc})
        best = {}
        for method, rs in rows.items():
            rs.sort(key=lambda x: (np.inf if x["episodes_to_band"]["median"] is None else x["episodes_to_band"]["median"], x["final_abs_error"]))
            best[method] = rs[0]["hyper"]
            log(f"{r.key} {method}: best {rs[0]['hyper']} -> median episodes to band {rs[0]['episodes_to_band']['median']}, "
                f"final |err| {rs[0]['final_abs_error']:.4f}")
        report[r.key] = {"episodes": r.learning.episodes, "trials": G.trials, "band": r.learning.band, "best": best, "grid": rows}
    atomic_write_json(out / "tuning.json", report)
    log(f"wrote {out / 'tuning.json'}")
    return report


def _chunks(index: list[tuple[str, Any]], size: int) -> Iterable[tuple[tuple[str, Any], int]]:
    for start in range(0, len(index), size):
        yield index[start], start


# ---------------------------------------------------------------------------- CLI


def register(subparsers: argparse._SubParsersAction) -> None:
    from causalnav.cli import add_learning_arguments

    p = subparsers.add_parser(
        "reproduce",
        help="the paper's learning experiments: bounds, Q / CBC-Q / UCB-Q / CB-UCB-Q over seeded trials, Figs. 4-7",
        description="For each scenario config: the demonstrator's data, the causal bounds, then the four learners over "
                    "independent seeded trials. Writes summary.json, curves.csv, tables.json, the figures and the resolved "
                    "configs into the run folder; rerunning with the same --out resumes.",
    )
    p.add_argument("--config", action="append", metavar="NAME",
                   help=f"a run config (name in runs/ or a path); repeat for several (default: {' and '.join(DEFAULT_CONFIGS)})")
    add_learning_arguments(p, out_default="runs/out/reproduce-<timestamp>/")
    p.add_argument("--tune", action="store_true", help="screen the baselines' hyperparameter grid instead (writes tuning.json)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from causalnav.cli import check_learning_arguments
    from causalnav.runio import run_dir

    check_learning_arguments(args)
    names = args.config or list(DEFAULT_CONFIGS)
    from causalnav.config import load_run_config

    for name in names:  # a bad config fails before any run folder is made
        load_run_config(name)
    out = run_dir("tune" if args.tune else "reproduce", args.out)
    if args.tune:
        tune(names, out=out, episodes=args.episodes, seed=args.seed, workers=args.workers, show_progress=not args.no_progress)
    else:
        reproduce(names, out=out, trials=args.trials, episodes=args.episodes, seed=args.seed, workers=args.workers,
                  show_progress=not args.no_progress, rerun=args.rerun == "on")
    return 0

"""How tight the bounds would have to be for CB-UCB-Q to reach 1/5 of UCB-Q's regret (a benchmark, not a test).

CB-UCB-Q reads only the upper bounds: it starts at ``min(r_max / (1 - gamma), Q_hi)`` and caps
every estimate at ``Q_hi``. Its regret against UCB-Q's therefore depends on how far ``Q_hi``
lies above ``Q*``. This script replaces the demonstrator's upper bounds by

    Q_hi(lambda) = Q* + lambda * (Q_hi - Q*),    lambda in [0, 1],

which still contains ``Q*`` (``lambda = 1``: the shipped bounds, ``lambda = 0``: the truth),
keeps ``Q_lo``, and runs CB-UCB-Q with its tuned values on the measured seeds of
``causalnav reproduce`` against UCB-Q with its own, on the same seeds. ``--move both`` moves
``Q_lo`` the same fraction towards ``Q*`` too, for learners that read it (``--methods
cbe_cb_ucb_q bo_ucb_q``); at ``lambda = 0`` those are then pinned to ``Q*``. The bounds the
package computes are sharp (no tighter interval is consistent with the data and the
assumptions), so a ratio that needs ``lambda`` well below 1 says the target needs knowledge
the demonstrator's logs do not hold. ``--floor-config`` adds the sharp bounds under a
behaviour floor as one more row, with the ``lambda`` it amounts to at the start state.

By default the values stay the ones tuned at ``lambda = 1``. ``--retune DIR`` tunes each
learner again at every ``lambda`` (the config's grid, budget and tuning seeds, exactly as
``causalnav reproduce --tune``; resumable, trials under ``DIR``) and measures it with its new
winner: a tighter cap may want another bonus. UCB-Q keeps its tuned values (it reads no bound).
Ratios are of means, with paired bootstrap 95 % intervals over trials.

Usage::

    python benchmarks/upper_bound_tightness.py [--configs paper-reward paper-transition] [--floor-configs paper-reward-floor ...]
                                               [--lambdas 0 0.1 0.2 0.3 0.5 0.75 1] [--trials 30] [--episodes 10000]
                                               [--methods cb_ucb_q ...] [--move upper|both]
                                               [--workers 2] [--plot docs/upper-bound-tightness.png]
                                               [--save-rows rows.json] [--load-rows earlier.json ...]

A MuJoCo config runs on its tabular stand-in (the Monte Carlo lifted model, with the bounds
from the simulator's data), as ``causalnav reproduce`` runs it. ``--save-rows`` and
``--load-rows`` split a long study over several runs and table and plot it as one.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.atomicio import atomic_write_json
from causalnav.configio import ConfigError
from causalnav.errors import UserError
from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.scoring import format_fixed, paired_bootstrap_ratio, policy_is_optimal
from causalnav.experiments.trials import TabularEnvFactory, run_trials
from causalnav.experiments.tuning import TuneTarget, tune_target
from causalnav.tabular.model import learner_optimum

TARGET = 0.2  # the CB-UCB-Q target: at most 1/5 of UCB-Q's greedy-policy regret


def interpolated(q_star: np.ndarray, bound: np.ndarray, lam: float) -> np.ndarray:
    """``Q* + lam (bound - Q*)``, shape (S, A): a bound moved a fraction ``1 - lam`` of the way to the truth."""
    return q_star + lam * (bound - q_star)


def _totals(results: list[dict[str, np.ndarray]], v_star: float) -> tuple[np.ndarray, float]:
    """Each trial's greedy-policy regret, shape (trials,), and the share of trials whose final greedy policy is optimal."""
    pvs = np.array([r["policy_values"] for r in results])
    return np.sum(v_star - pvs, axis=1), float(np.mean(policy_is_optimal(pvs[:, -1], v_star)))


def retuned(run, method: str, lo: np.ndarray, hi: np.ndarray, *, out: Path, workers: int) -> tuple[Any, dict[str, float]]:
    """``method``'s winner on its config's grid when tuned with the bounds ``(lo, hi)``: its hyperparameters and axis values."""
    b, L = run.bounds, run.learning
    s0 = b.scenario.start_state
    target = TuneTarget(key=run.key, seed=run.config.seed, learning=dataclasses.replace(L, methods=(method,)),
                        model=b.scenario.model, start_state=s0, v_star=float(b.optimum.V[s0]), q_lo=lo, q_hi=hi,
                        env=TabularEnvFactory(b.scenario.model, L.max_steps), max_steps=L.max_steps, env_note="benchmark")
    R = tune_target(target, out=out, workers=workers, show_progress=False, log=lambda _: None)["methods"][method]
    return dataclasses.replace(L.hyper_for(method), **R["winner_values"]), R["winner_values"]


def measure(config: str, *, methods: list[str], move: str, lambdas: list[float], trials: int, episodes: int, workers: int,
            floor_config: str | None, seed: int, retune: Path | None = None) -> list[dict]:
    """One row per method and ``lambda`` (and the floor's bounds, if given): the mean regret and its ratio to UCB-Q's."""
    run = prepare([config], trials=trials, episodes=episodes, seed=None)[0]
    b = run.bounds
    model, s0 = b.scenario.model, b.scenario.start_state
    opt = learner_optimum(model)
    q_star, q_lo, q_hi = np.asarray(opt.Q), np.asarray(b.values.Q_lo), np.asarray(b.values.Q_hi)
    outside = int(np.sum((q_hi < q_star - 1e-9) | (q_lo > q_star + 1e-9)))
    if outside:
        raise SystemExit(f"error: {config}'s bounds exclude Q* at {outside} pairs; the interpolation needs bounds that contain the truth")
    v_star = float(opt.V[s0])
    ucb = run_trials(make_specs(run, ["ucb_q"], trials=trials, purpose=0, out=None, setting="each_tuned"),
                     workers=workers, desc=f"{config}: UCB-Q")
    den, den_opt = _totals(ucb, v_star)
    bounds = [(f"lambda = {lam:g}", lam, interpolated(q_star, q_lo, lam) if move == "both" else q_lo,
               interpolated(q_star, q_hi, lam)) for lam in lambdas]
    if floor_config:
        fb = prepare([floor_config], trials=trials, episodes=episodes, seed=None)[0].bounds
        fl_hi = np.asarray(fb.values.Q_hi)
        # Where the floor puts the start state's upper value, max_a Q_hi(s0, a), between V*(s0) (0) and the shipped one (1).
        gap = float(np.max(q_hi[s0]) - v_star)
        lam_s0 = float(np.max(fl_hi[s0]) - v_star) / gap if gap > 0 else float("nan")
        bounds.append((f"{floor_config} (sharp; lambda at s0 = {lam_s0:.2f})", lam_s0, np.asarray(fb.values.Q_lo), fl_hi))
    rows = []
    rng = np.random.default_rng(seed)
    for method in methods:
        base = make_specs(run, [method], trials=trials, purpose=0, out=None, setting="each_tuned")
        for i, (label, lam, lo, hi) in enumerate(bounds):
            values = "tuned at lambda = 1"
            if retune is not None:
                hyper, values = retuned(run, method, lo, hi, out=retune / config / method / f"bounds-{i}", workers=workers)
                base = [dataclasses.replace(sp, hyper=hyper) for sp in base]
            specs = [dataclasses.replace(sp, q_lo=lo, q_hi=hi) for sp in base]
            res = run_trials(specs, workers=workers, desc=f"{config}: {method}, {label}")
            num, num_opt = _totals(res, v_star)
            ratio, ci = paired_bootstrap_ratio(num, den, rng=rng)
            rows.append(dict(config=config, method=method, label=label, lam=lam, regret=float(np.mean(num)),
                             ucb_regret=float(np.mean(den)), ratio=ratio, ci95=ci, optimal=num_opt, ucb_optimal=den_opt,
                             gap_s0=float(np.max(hi[s0]) - v_star), values=values))
    return rows


def crossing(rows: list[dict]) -> float | None:
    """The largest ``lambda`` of the grid whose ratio's upper 95 % end is at most the target (None: none is)."""
    ok = [r["lam"] for r in rows if r["label"].startswith("lambda") and r["ci95"] is not None and r["ci95"][1] <= TARGET]
    return max(ok) if ok else None


def plot(path: str, rows: list[dict], move: str) -> None:
    from causalnav.experiments.plots import plot_ratio_against

    series: dict[str, list] = {}
    marks = {}
    for r in rows:
        name = f"{r['config']}, {r['method']}"
        if r["ratio"] is None or r["ci95"] is None:
            continue
        if r["label"].startswith("lambda"):
            series.setdefault(name, []).append((r["lam"], r["ratio"], *r["ci95"]))
        else:
            marks[name] = (r["lam"], r["ratio"])
    moved = "Q_hi" if move == "upper" else "Q_lo and Q_hi"
    plot_ratio_against(path, series, marks=marks, target=TARGET,
                       xlabel=f"lambda: {moved} moved to Q* + lambda (bound - Q*)  (1 = the demonstrator's sharp bounds, 0 = Q*)",
                       ylabel="mean greedy-policy regret / UCB-Q's", mark_label="sharp bounds with floor f = 0.1, at its lambda at s0")
    print(f"\nwrote {path}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--configs", nargs="*", default=["paper-reward", "paper-transition"],
                   help="run configs, each on its tabular model as reproduce does (a MuJoCo config: its tabular stand-in, the Monte Carlo lifted model)")
    p.add_argument("--floor-configs", nargs="*", default=None,
                   help="one per --configs entry (the same scenario with bounds.behaviour_floor), or none")
    p.add_argument("--methods", nargs="+", default=["cb_ucb_q"], help="causal UCB-family learners, each with its own tuned values")
    p.add_argument("--move", choices=("upper", "both"), default="upper",
                   help="move only Q_hi towards Q* (CB-UCB-Q reads nothing else), or Q_lo too")
    p.add_argument("--lambdas", nargs="+", type=float, default=[0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0])
    p.add_argument("--trials", type=int, default=30)
    p.add_argument("--episodes", type=int, default=10000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap resampling")
    p.add_argument("--plot", default=None, help="write the ratio against lambda as a PNG here")
    p.add_argument("--retune", type=Path, default=None, metavar="DIR",
                   help="tune each learner again at every lambda, its tuning trials under DIR (resumable)")
    p.add_argument("--save-rows", type=Path, default=None, metavar="JSON",
                   help="also write the measured rows here, so that a study split over several runs can be tabled and plotted as one")
    p.add_argument("--load-rows", type=Path, nargs="*", default=[], metavar="JSON",
                   help="rows written by earlier runs' --save-rows, tabled and plotted before this run's (--configs may then be empty)")
    args = p.parse_args(argv)
    if args.trials < 2 or args.episodes < 1 or args.workers < 1:
        p.error("--trials must be at least 2, --episodes and --workers at least 1")
    if any(not 0.0 <= lam <= 1.0 for lam in args.lambdas):
        p.error("every --lambdas value must lie in [0, 1] (outside it the bounds would exclude Q*)")
    if not args.configs and not args.load_rows:
        p.error("give --configs to measure, or --load-rows to table earlier measurements")
    floors = args.floor_configs or [None] * len(args.configs)
    if len(floors) != len(args.configs):
        p.error(f"--floor-configs needs one entry per --configs entry ({len(args.configs)}), got {len(floors)}")
    rows: list[dict] = []
    for path in args.load_rows:
        try:
            rows += json.loads(path.read_text())["rows"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            p.error(f"--load-rows {path}: not a file of --save-rows ({exc})")
    try:
        for cfg, fl in zip(args.configs, floors):
            rows += measure(cfg, methods=args.methods, move=args.move, lambdas=sorted(args.lambdas), trials=args.trials,
                            episodes=args.episodes, workers=args.workers, floor_config=fl, seed=args.seed,
                            retune=args.retune)
    except (UserError, ConfigError) as exc:
        p.error(str(exc))
    if args.save_rows is not None:
        atomic_write_json(args.save_rows, {"argv": sys.argv[1:] if argv is None else list(argv),
                                           "rows": [r for r in rows if r["config"] in args.configs]})
    print(f"\n{args.trials} trials x {args.episodes} episodes, measured seeds; each learner's own tuned values; "
          f"moved: {'Q_hi' if args.move == 'upper' else 'Q_lo and Q_hi'}; values {'tuned again at each lambda' if args.retune else 'tuned at lambda = 1'}\n")
    print("| config | learner | bounds | max_a Q_hi(s0, a) - V*(s0) | regret (mean) | UCB-Q's (mean) | ratio [95 %] | final optimal "
          "| values |")
    print("| --- | --- | --- | ---: | ---: | ---: | --- | ---: | --- |")
    for r in rows:
        ci = "n/a" if r["ci95"] is None else f"[{format_fixed(r['ci95'][0], 2)}, {format_fixed(r['ci95'][1], 2)}]"
        ratio = "n/a" if r["ratio"] is None else format_fixed(r["ratio"], 2)
        print(f"| {r['config']} | {r['method']} | {r['label']} | {format_fixed(r['gap_s0'], 3)} | {format_fixed(r['regret'], 1)} | "
              f"{format_fixed(r['ucb_regret'], 1)} | {ratio} {ci} | {r['optimal']:.0%} | {r['values']} |")
    for cfg, m in dict.fromkeys((r["config"], r["method"]) for r in rows):
        lam = crossing([r for r in rows if r["config"] == cfg and r["method"] == m])
        print(f"{cfg}, {m}: largest lambda on the grid whose interval lies at or below 1/5: "
              f"{'none' if lam is None else format_fixed(lam, 2)}")
    if args.plot:
        plot(args.plot, rows, args.move)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How often a tuned learner's final greedy policy is not optimal, on many more trials than tuning used (a benchmark, not a test).

Tuning scores a grid point by its mean greedy-policy regret over ``learning.grid.trials``
trials (12 in the shipped configs). A learner whose bonus is (nearly) zero can let the
optimal action's estimate fall below another's after one unlucky move and never retry it;
a 1-in-20 stall of that kind shows in 12 trials less often than not (``0.95 ** 12 = 0.54``),
and it moves a mean by less than the grid's standard errors. This script runs each learner,
at its config's values or at every point of a small grid (``--grid``), for ``--trials``
trials on the tuning seeds (``--seeds tune``, the default: choosing values from them is
still honest) or on the measured seeds of ``causalnav reproduce`` (``--seeds measure``), and
prints the share of trials whose final greedy policy is optimal with its exact 95 %
interval, the mean greedy-policy regret with its standard error, and the trials that stall.

The MuJoCo configs run on their tabular stand-in (the Monte Carlo lifted model, as
``causalnav run --tune`` does), not in the simulator.

Usage::

    python benchmarks/stall_rate.py mujoco-wind [--methods ucb_q] [--trials 200] [--seeds tune|measure]
                                    [--grid bonus_scale=0,1e-5 --grid horizon=80,160] [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys

import numpy as np

from causalnav.configio import ConfigError
from causalnav.errors import UserError
from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.scoring import format_fixed, policy_is_optimal, share_interval, trial_totals
from causalnav.experiments.seeds import MEASURE, TUNE
from causalnav.experiments.trials import run_trials, stack_trials


def grid_points(grid: list[str]) -> list[dict[str, float]]:
    """The cartesian product of ``--grid name=v1,v2`` entries, as dicts of hyperparameter values (one empty dict: none)."""
    axes = []
    for entry in grid:
        name, sep, values = entry.partition("=")
        if not sep or not name or not values:
            raise UserError(f"--grid {entry!r}: write it as name=value1,value2 (e.g. horizon=80,160)")
        try:
            axes.append([(name, float(v)) for v in values.split(",")])
        except ValueError:
            raise UserError(f"--grid {entry!r}: every value must be a number") from None
    return [dict(point) for point in itertools.product(*axes)]


def stall_rows(config: str, *, methods: list[str], points: list[dict[str, float]], trials: int, purpose: int,
               workers: int) -> list[dict]:
    """One row per method and grid point: the final-optimal count, its exact interval, the regret and the stalled trials."""
    run = prepare([config], trials=trials, episodes=None, seed=None)[0]
    s0 = run.bounds.scenario.start_state
    v_star = float(run.bounds.optimum.V[s0])
    rows = []
    for method in methods:
        base = make_specs(run, [method], trials=trials, purpose=purpose, out=None, setting="each_tuned")
        for point in points:
            try:
                hyper = dataclasses.replace(base[0].hyper, **point)
            except (TypeError, ValueError) as exc:
                raise UserError(f"--grid for {method}: {exc}") from None
            res = run_trials([dataclasses.replace(sp, hyper=hyper) for sp in base], workers=workers,
                             desc=f"{config}: {method} {point or 'config values'}")
            pv = stack_trials(res)["policy_values"]
            final = policy_is_optimal(pv[:, -1], v_star)
            regret = trial_totals({"policy_values": pv}, v_star)["greedy_regret"]
            shown = {f.name: getattr(hyper, f.name) for f in dataclasses.fields(hyper)
                     if f.name in ("epsilon", "lr_exponent", "q_init", "bonus_scale", "horizon")}
            rows.append(dict(config=config, method=method, values=shown, optimal=int(final.sum()), trials=trials,
                             ci95=share_interval(int(final.sum()), trials), regret=float(regret.mean()),
                             se=float(regret.std(ddof=1) / np.sqrt(trials)), stalled=np.flatnonzero(~final).tolist()))
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("config", help="a shipped config name or a TOML path")
    p.add_argument("--methods", nargs="+", default=["ucb_q"])
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--seeds", choices=("tune", "measure"), default="tune",
                   help="the tuning seeds (default) or the measured seeds of causalnav reproduce")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2",
                   help="hyperparameter values to run instead of the config's (repeat for a product grid)")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    if args.trials < 1 or args.workers < 1:
        p.error("--trials and --workers must be at least 1")
    try:
        rows = stall_rows(args.config, methods=args.methods, points=grid_points(args.grid), trials=args.trials,
                          purpose=TUNE if args.seeds == "tune" else MEASURE, workers=args.workers)
    except (UserError, ConfigError) as exc:
        p.error(str(exc))
    print(f"\n{args.config}, {args.trials} trials on the {args.seeds} seeds\n")
    print("| learner | values | final optimal | share [exact 95 %] | greedy regret mean (se) | stalled trials |")
    print("| --- | --- | ---: | --- | ---: | --- |")
    for r in rows:
        lo, hi = r["ci95"]
        values = ", ".join(f"{k} {v:g}" for k, v in r["values"].items())
        stalled = ", ".join(map(str, r["stalled"])) or "none"
        print(f"| {r['method']} | {values} | {r['optimal']} / {r['trials']} | {r['optimal'] / r['trials']:.1%} "
              f"[{lo:.1%}, {hi:.1%}] | {format_fixed(r['regret'], 1)} ({format_fixed(r['se'], 1)}) | {stalled} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How often the paired bootstrap's 95 % interval on a regret ratio excludes 1 when the true ratio is 1 (a benchmark, not a test).

Every comparison in ``summary.json`` is a ratio of two learners' mean (or median) regret over
trials, with a paired percentile-bootstrap 95 % interval
(:func:`causalnav.experiments.scoring.paired_bootstrap_ratio`), read as "lower" or "higher" when
the interval excludes 1. A 95 % interval should do that for a learner no better than its baseline
in about 5 % of runs. This measures the rate at a number of trials, on two kinds of null pairs:

- ``lognormal``: paired trials with a shared trial effect (the environment seed both learners
  see) and each learner's own noise, ``exp(N(0, 0.5) + N(0, 0.7))``: regrets that are positive
  and skewed, as greedy-policy regrets are;
- from a run folder (``--runs``): both arms drawn, with replacement, from one learner's own
  per-trial greedy-policy regrets in that run (every block of ``trials/``), so the null has the
  real distribution's tail, one-in-fifty stalls included.

Usage::

    python benchmarks/bootstrap_coverage.py [--trials 3 5 10 20 50] [--repeats 1000] [--runs RUN_FOLDER ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from causalnav.experiments.scoring import MIN_TRIALS_FOR_READING, paired_bootstrap_ratio, trial_totals


def lognormal_pair(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` paired trials of two learners with the same regret law: shape (n,) each."""
    shared = rng.normal(0.0, 0.5, n)
    return np.exp(shared + rng.normal(0.0, 0.7, n)), np.exp(shared + rng.normal(0.0, 0.7, n))


def run_regrets(folder: Path) -> dict[str, np.ndarray]:
    """Per block of ``folder/trials`` (``scenario/method``), the trials' greedy-policy regrets, shape (trials,)."""
    summary = json.loads((folder / "summary.json").read_text())
    if "scenarios" in summary:
        places = [(k, float(v["V_star"]), folder / "trials" / k) for k, v in summary["scenarios"].items()]
    else:
        places = [(summary.get("config", folder.name), float(summary["V_star"]), folder / "trials")]
    out = {}
    for name, v_star, where in places:
        for block in sorted(p for p in where.iterdir() if p.is_dir()):
            files = sorted(block.glob("trial-*.npz"))
            if len(files) >= 10:
                curves = np.stack([np.load(f)["policy_values"] for f in files])
                out[f"{folder.name}:{name}/{block.name}"] = trial_totals({"policy_values": curves}, v_star)["greedy_regret"]
    return out


def false_resolution(draw, n: int, repeats: int, rng: np.random.Generator, statistic: str) -> float:
    """Share of ``repeats`` null samples of ``n`` trials whose interval excludes 1."""
    hits = 0
    for _ in range(repeats):
        num, den = draw(rng, n)
        _, ci = paired_bootstrap_ratio(num, den, rng=rng, statistic=statistic)
        hits += ci is not None and (ci[0] > 1.0 or ci[1] < 1.0)
    return hits / repeats


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, nargs="+", default=[3, 5, 10, 20, 50])
    p.add_argument("--repeats", type=int, default=1000)
    p.add_argument("--runs", type=Path, nargs="*", default=[])
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if min(args.trials) < 2 or args.repeats < 1:
        p.error("--trials must be at least 2 (a paired interval needs two trials) and --repeats at least 1")
    for folder in args.runs:
        if not (folder / "summary.json").is_file():
            p.error(f"--runs {folder}: not a run folder (no summary.json): give the --out of a finished causalnav reproduce or run")
    nulls = {"lognormal": lognormal_pair}
    for folder in args.runs:
        for name, regrets in run_regrets(folder).items():
            if regrets.max() > 0:
                nulls[name] = lambda rng, n, r=regrets: (rng.choice(r, n), rng.choice(r, n))
    se = 0.5 * np.sqrt(0.05 * 0.95 / args.repeats) * 2
    print(f"share of null samples whose 95 % interval excludes 1 ({args.repeats} repeats each; about +-{se:.3f} at 5 %); "
          f"readings need {MIN_TRIALS_FOR_READING} trials")
    print(f"{'null':58s} {'statistic':9s} " + " ".join(f"{'n=' + str(n):>7s}" for n in args.trials))
    for name, draw in nulls.items():
        for statistic in ("mean", "median"):
            rng = np.random.default_rng([args.seed, len(name), statistic == "mean"])
            rates = [false_resolution(draw, n, args.repeats, rng, statistic) for n in args.trials]
            print(f"{name[:58]:58s} {statistic:9s} " + " ".join(f"{r:7.3f}" for r in rates), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What a change of code did to a run: two run folders of the same config, trial by trial (a benchmark, not a test).

For every scenario and method (and ``@baseline-values`` block) that both folders hold, it
reads the trial files, counts the trials whose curves differ at all, and prints the mean
greedy-policy regret before and after, the mean of the per-trial change with a paired
bootstrap 95 % interval, and the share of trials whose final greedy policy is optimal. The
trials are paired by file name, so both folders must come from the same config and seeds
(``causalnav reproduce`` or ``causalnav run`` with the same ``--trials``).

Usage::

    python benchmarks/compare_runs.py BEFORE_FOLDER AFTER_FOLDER [--only-changed]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from causalnav.experiments.scoring import policy_is_optimal, trial_totals

CURVES = ("policy_values", "returns", "lengths")


def paired_interval(diff: np.ndarray, rng: np.random.Generator, draws: int = 4000) -> tuple[float, float]:
    """Bootstrap 95 % interval of the mean of the per-trial differences ``diff`` (n,)."""
    means = diff[rng.integers(0, len(diff), (draws, len(diff)))].mean(axis=1)
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def compare(before: Path, after: Path, *, only_changed: bool = False, seed: int = 0) -> list[str]:
    """The comparison table's rows (markdown), one per scenario and method block both folders hold."""
    summary = json.loads((after / "summary.json").read_text())
    rng = np.random.default_rng(seed)
    rows = []
    if "scenarios" in summary:  # reproduce: trials/<scenario>/<method>/
        places = [(k, float(v["V_star"]), Path(k)) for k, v in summary["scenarios"].items()]
    else:  # run: one scenario, trials/<method>/
        places = [(summary.get("config", after.name), float(summary["V_star"]), Path())]
    for scen, v, sub in places:
        scen_dir = after / "trials" / sub
        if not scen_dir.is_dir():
            continue
        for block in sorted(p for p in scen_dir.iterdir() if p.is_dir()):
            old_dir = before / "trials" / sub / block.name
            names = sorted(f.name for f in block.glob("trial-*.npz") if (old_dir / f.name).exists())
            if not names:
                continue
            old = [np.load(old_dir / n) for n in names]
            new = [np.load(block / n) for n in names]
            changed = sum(not all(np.array_equal(a[k], b[k]) for k in CURVES) for a, b in zip(old, new))
            if only_changed and not changed:
                continue
            curves = [np.stack([t["policy_values"] for t in run]) for run in (old, new)]
            r_old, r_new = (trial_totals({"policy_values": c}, v)["greedy_regret"] for c in curves)
            lo, hi = paired_interval(r_new - r_old, rng)
            opt_old, opt_new = (float(np.mean([policy_is_optimal(x, v) for x in c[:, -1]])) for c in curves)
            rows.append(f"| {scen} | {block.name} | {changed} of {len(names)} | {r_old.mean():,.1f} | {r_new.mean():,.1f} | "
                        f"{(r_new - r_old).mean():+,.1f} [{lo:+,.1f}, {hi:+,.1f}] | {opt_old:.0%} -> {opt_new:.0%} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    p.add_argument("--only-changed", action="store_true", help="leave out the blocks whose trials are all unchanged")
    args = p.parse_args(argv)
    for folder in (args.before, args.after):
        if not (folder / "summary.json").is_file() or not (folder / "trials").is_dir():
            p.error(f"{folder} is not a finished run folder (no summary.json or trials/); give the --out of a reproduce or run")
    rows = compare(args.before, args.after, only_changed=args.only_changed)
    if not rows:
        p.error("the two folders share no trial files: were they run from the same config and --trials?")
    print("| scenario | learner | trials changed | greedy regret before | after | change, paired 95 % interval | final optimal |")
    print("| --- | --- | ---: | ---: | ---: | --- | --- |")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where each learner's greedy-policy regret accrues, from the trial files of ``causalnav reproduce`` or ``causalnav run``.

Per scenario and learner (each with its own tuned values): the mean greedy-policy regret, the
part in the first ``--early`` episodes, the part before the greedy policy is first optimal and
the part after it (a greedy policy that was optimal and turned suboptimal again), and how many
trials relapse. Per causal learner and its baseline: the ratio of mean regrets and the floor the
early part alone puts under it (``early(causal) / total(baseline)``): a ratio target below that
floor cannot be met without changing what the learner does in its first episodes.

Reads each folder's ``summary.json`` (V*, the trial count, the pairs) and its trial files;
nothing is recomputed (see :func:`causalnav.experiments.scoring.regret_anatomy`).

Usage::

    python benchmarks/regret_anatomy.py runs/out/r50 runs/out/w50 [--early 10] [--plot anatomy.png]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from regret_table import scenarios, summary_problem  # the sibling script: run from benchmarks/ or as a path

from causalnav.experiments.plots import plot_regret_anatomy
from causalnav.experiments.scoring import format_fixed, regret_anatomy


def _trial_root(summary: dict[str, Any], folder: Path, key: str) -> Path:
    """Where a scenario's trial files are: reproduce nests them per scenario key, run does not."""
    return folder / "trials" / key if "scenarios" in summary else folder / "trials"


def _policy_values(trial_dir: Path, trials: int) -> np.ndarray:
    files = [trial_dir / f"trial-{k:03d}.npz" for k in range(trials)]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise SystemExit(f"error: {trial_dir} lacks {len(missing)} of its {trials} trial files (first: {missing[0]}); "
                         "run the job to the end first")
    return np.array([np.load(f)["policy_values"] for f in files])


def report(folder: Path, early: int, panels: dict[str, dict[str, dict]] | None = None) -> list[str]:
    """The tables of one run folder; each scenario's anatomies also go into ``panels`` (for the plot)."""
    summary = json.loads((folder / "summary.json").read_text())
    out: list[str] = []
    for key, S in scenarios(summary, folder).items():
        v_star, trials = float(S["V_star"]), int(S["trials"])
        root = _trial_root(summary, folder, key)
        anat = {m: regret_anatomy(_policy_values(root / m, trials), v_star, early=early) for m in S["methods"]}
        if panels is not None:
            panels[key] = anat
        out += [f"### {key}: V*(s0) = {v_star:.4f}, {trials} trials x {S['episodes']} episodes", "",
                f"| learner | greedy regret (mean) | first {early} episodes | before first optimal | after first optimal "
                "| trials relapsing | first optimal (median) |",
                "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for m, A in anat.items():
            med = A["first_optimal"]["median"]
            out.append(f"| {m} | {format_fixed(A['total'], 1)} | {format_fixed(A['early'], 1)} | "
                       f"{format_fixed(A['before_first_optimal'], 1)} | {format_fixed(A['after_first_optimal'], 1)} | "
                       f"{A['trials_after_first_optimal']} / {trials} | {'never' if med is None else format_fixed(med, 0)} |")
        pairs = [(c["method"], c["baseline"]) for c in S.get("comparisons", [])
                 if c["kind"] == "causal_vs_baseline" and c["metric"] == "greedy_regret" and c["ratio_of"] == "mean"]
        if pairs:
            out += ["", f"| causal / baseline | ratio of means | floor from the causal learner's first {early} episodes |",
                    "| --- | ---: | ---: |"]
            for m, b in pairs:
                tb = anat[b]["total"]
                out.append(f"| {m} / {b} | {format_fixed(anat[m]['total'] / tb, 3)} | {format_fixed(anat[m]['early'] / tb, 3)} |")
        out.append("")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folders", nargs="+", type=Path, help="run folders holding a summary.json and their trials/")
    p.add_argument("--early", type=int, default=10, help="how many first episodes make up the early part (default 10)")
    p.add_argument("--plot", type=Path, default=None, help="also draw a stacked bar per learner and scenario into this PNG")
    args = p.parse_args(argv)
    if args.early < 1:
        p.error("--early must be at least 1")
    problem = summary_problem(args.folders)
    if problem:
        p.error(problem)
    panels: dict[str, dict[str, dict]] = {}
    print("\n".join(line for f in args.folders for line in report(f, args.early, panels)))
    if args.plot is not None:
        ucb = {k: rows["ucb_q"]["total"] for k, rows in panels.items() if "ucb_q" in rows}
        print(f"wrote {plot_regret_anatomy(args.plot, panels, early=args.early, baselines=ucb)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

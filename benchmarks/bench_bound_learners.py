"""Greedy-policy regret of every learner in a ``causalnav reproduce`` run folder (a benchmark, not a test).

Greedy-policy regret of a trial: ``sum_k (V*(s0) - V^{pi_k}(s0))`` over its episodes, ``pi_k``
the greedy policy after episode ``k`` (the trial files' ``policy_values``). Per scenario and
learner: mean, median and quartiles over trials, the ratio of medians to the learner's
baseline, how many trials end with an optimal greedy policy, the last episode whose
greedy policy is not optimal (median over trials), and how many trials reported a
contradicted bound.

Run (the shipped hyperparameters of each family, learning.q and learning.ucb)::

    python -m causalnav reproduce --config paper-reward-bound-learners \\
        --config paper-transition-bound-learners --trials 10 --out runs/out/bound-learners
    python benchmarks/bench_bound_learners.py runs/out/bound-learners
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from causalnav.agents import LEARNERS


def trial_stats(path: Path, v_star: float) -> dict:
    """Regret, final optimality, the episode after which the greedy policy stays optimal, and contradictions of one trial file."""
    with np.load(path) as z:
        pv = z["policy_values"]
        found = z["contradictions"] if "contradictions" in z.files else np.zeros((0, 4))
    gap = v_star - pv
    bad = np.flatnonzero(gap > 1e-6)
    return {"regret": float(gap.sum()), "final_optimal": bool(gap[-1] <= 1e-6),
            "optimal_from": 1 if bad.size == 0 else (None if bad[-1] == len(pv) - 1 else int(bad[-1]) + 2),
            "contradicted": int(len(found))}


def table(run: Path) -> str:
    summary = json.loads((run / "summary.json").read_text())
    lines = []
    for key, S in summary["scenarios"].items():
        v_star = S["V_star"]
        rows = {}
        for method in S["methods"]:
            files = sorted((run / "trials" / key / method).glob("trial-*.npz"))
            rows[method] = [trial_stats(f, v_star) for f in files]
        lines.append(f"\n{key}: V*(s0) = {v_star:.4f}, {S['trials']} trials x {S['episodes']} episodes")
        lines.append("| learner | family | regret mean | median | q25 | q75 | median / baseline's | final optimal | "
                     "optimal from (median) | trials with a contradiction |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for method, stats in rows.items():
            reg = np.array([s["regret"] for s in stats])
            spec = LEARNERS[method]
            base = spec.baseline
            ratio = (f"{np.median(reg) / np.median([s['regret'] for s in rows[base]]):.2f}" if base in rows else "")
            starts = [np.inf if s["optimal_from"] is None else s["optimal_from"] for s in stats]
            med_from = np.median(starts)
            lines.append(f"| {method} | {spec.hyper_field} | {reg.mean():,.0f} | {np.median(reg):,.0f} | {np.quantile(reg, 0.25):,.0f} | "
                         f"{np.quantile(reg, 0.75):,.0f} | {ratio} | {sum(s['final_optimal'] for s in stats)}/{len(stats)} | "
                         f"{'never' if np.isinf(med_from) else f'{med_from:.0f}'} | {sum(s['contradicted'] > 0 for s in stats)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python benchmarks/bench_bound_learners.py RUN_FOLDER (from causalnav reproduce)")
    print(table(Path(sys.argv[1])))

"""Markdown tables of greedy-policy regret from run folders of ``causalnav reproduce`` or ``causalnav run``.

Reads only each folder's ``summary.json`` (nothing is recomputed), so the figures quoted in the
README and in closing notes come from the runs themselves. Per scenario and hyperparameter
setting (each learner with its own tuned values; each causal learner with its baseline's):
every learner's greedy-policy regret (mean, median, quartiles), online regret (mean), the
episodes until its greedy policy is optimal for good (median) and the share of trials that end
optimal; then every comparison with its paired bootstrap 95% interval and reading.

Usage::

    causalnav reproduce --trials 50 --out runs/out/r50
    causalnav run mujoco-wind --trials 50 --out runs/out/w50
    python benchmarks/regret_table.py runs/out/r50 runs/out/w50 [--metric greedy_regret]
    python benchmarks/regret_table.py --compact runs/out/r50 runs/out/w50   # one row per scenario and setting
    python benchmarks/regret_table.py --wide runs/out/r50 runs/out/w50      # one row per learner
    python benchmarks/regret_table.py --plot docs/regret-ratios.png runs/out/r50 runs/out/w50   # the ratios, one panel per scenario
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from causalnav.experiments.scoring import baseline_block, format_fixed


def scenarios(summary: dict[str, Any], folder: Path) -> dict[str, dict[str, Any]]:
    """``{scenario: block}``: reproduce writes ``scenarios``; run writes one block at the top level (shared with regret_anatomy.py)."""
    if "scenarios" in summary:
        return summary["scenarios"]
    return {summary.get("config", folder.name): summary}


def _num(x: float, digits: int) -> str:
    return format_fixed(x, digits, thousands=True)  # a round-off regret (-1e-14) prints as 0, not -0


def _fmt(x: Any, digits: int = 0) -> str:
    if x is None or (isinstance(x, str) and x == "never"):
        return "never"
    if isinstance(x, str):
        return x
    return _num(x, digits)


def method_rows(methods: dict[str, Any]) -> list[str]:
    rows = ["| learner | greedy regret mean | median [q25, q75] | online regret mean | optimal from (median) | final optimal [exact 95 % interval] |",
            "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, m in methods.items():
        g, o, t = m["regret"]["greedy"], m["regret"]["online"], m["episodes_to_optimal_policy"]
        rows.append(f"| {name} | {_fmt(g['mean'])} | {_fmt(g['median'])} [{_fmt(g['q25'])}, {_fmt(g['q75'])}] | {_fmt(o['mean'])} "
                    f"| {_fmt(t['median'])} | {_share(m)} |")
    return rows


def _share(m: dict[str, Any]) -> str:
    """A method's share of trials ending optimal, with its exact 95 % interval where the summary has one."""
    text = f"{100 * m['final_policy_optimal']:.0f}%"
    ci = m.get("final_policy_optimal_ci95")
    return text if ci is None else f"{text} [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"


def comparison_rows(rows_in: list[dict[str, Any]], metric: str) -> list[str]:
    rows = ["| comparison | ratio of | ratio | paired 95% interval | reading |", "| --- | --- | ---: | --- | --- |"]
    for c in rows_in:
        if c["metric"] != metric:
            continue
        label = f"{c['method']} / {c['baseline']}" + (" (best causal / best blind)" if c["kind"] != "causal_vs_baseline" else "")
        lo, hi = c["ci95"]
        rows.append(f"| {label} | {c['ratio_of']}s | {_num(c['ratio'], 2)} | [{_num(lo, 2)}, {_num(hi, 2)}] | {c['reading']} |")
    return rows


def report(folder: Path, metric: str) -> list[str]:
    summary = json.loads((folder / "summary.json").read_text())  # checked by summary_problem
    out: list[str] = []
    for key, S in scenarios(summary, folder).items():
        out += [f"### {key}: V*(s0) = {S['V_star']:.4f}, {S['trials']} trials x {S['episodes']} episodes", "",
                "Each learner with its own tuned values:", ""]
        out += method_rows(S["methods"]) + [""] + comparison_rows(S.get("comparisons", []), metric) + [""]
        B = baseline_block(S)
        if B:
            same = B.get("same_values_as_each_tuned", [])
            out += ["Each causal learner with its baseline's values" + (f" ({', '.join(same)} already had them):" if same else ":"), ""]
            out += method_rows(B["methods"]) + [""] + comparison_rows(B.get("comparisons", []), metric) + [""]
        contradicted = S.get("contradicted_bounds")
        if contradicted:
            out += [f"Contradicted bounds: {json.dumps(contradicted)[:300]}", ""]
    return out


def _ratio_cell(rows: list[dict[str, Any]], method: str | None, baseline: str | None, kind: str, ratio_of: str) -> str:
    for c in rows:
        if (c["kind"] == kind and c["metric"] == "greedy_regret" and c["ratio_of"] == ratio_of
                and (method is None or (c["method"], c["baseline"]) == (method, baseline))):
            if c["ci95"] is None:
                return f"{_num(c['ratio'], 2)} (no interval)"
            lo, hi = c["ci95"]
            mark = "" if hi < 1 or lo > 1 else " n.r."
            who = f"{c['method']} / {c['baseline']}: " if method is None else ""
            return f"{who}{_num(c['ratio'], 2)} [{_num(lo, 2)}, {_num(hi, 2)}]{mark}"
    return ""


def compact(folders: list[Path], ratio_of: str) -> list[str]:
    """One row per scenario and setting: the greedy-policy regret ratios of the paper's pairs and of best causal / best blind."""
    out = ["| run folder: scenario | setting | trials | CBC-Q / Q | CB-UCB-Q / UCB-Q | best causal / best blind | lowest final-optimal share [exact 95 % interval] |",
           "| --- | --- | ---: | --- | --- | --- | ---: |"]
    for folder in folders:
        summary = json.loads((folder / "summary.json").read_text())
        for key, S in scenarios(summary, folder).items():
            blocks = [("each tuned", S["methods"], S.get("comparisons", []))]
            B = baseline_block(S)
            if B:
                blocks.append(("baseline's values", {**S["methods"], **B["methods"]}, B.get("comparisons", [])))
            for setting, methods, rows in blocks:
                worst = min(methods.values(), key=lambda m: m["final_policy_optimal"])
                out.append(f"| {folder.name}: {key} | {setting} | {S['trials']} | {_ratio_cell(rows, 'cbc_q', 'q', 'causal_vs_baseline', ratio_of)} "
                           f"| {_ratio_cell(rows, 'cb_ucb_q', 'ucb_q', 'causal_vs_baseline', ratio_of)} "
                           f"| {_ratio_cell(rows, None, None, 'best_causal_vs_best_blind', ratio_of)} | {_share(worst)} |")
    return out + ["", f"(ratios of {ratio_of}s of greedy-policy regret, paired bootstrap 95% intervals over trials; n.r.: not resolved, the interval contains 1)"]


def wide(folders: list[Path]) -> list[str]:
    """One row per learner, one column per scenario and setting: mean / median greedy-policy regret (share of trials ending optimal)."""
    columns: list[tuple[str, dict[str, Any]]] = []
    for folder in folders:
        summary = json.loads((folder / "summary.json").read_text())
        for key, S in scenarios(summary, folder).items():
            columns.append((f"{key}, each tuned", S["methods"]))
            B = baseline_block(S)
            if B:
                columns.append((f"{key}, baseline's values", {**S["methods"], **B["methods"]}))
    learners = list(dict.fromkeys(m for _, methods in columns for m in methods))
    out = ["| learner | " + " | ".join(c for c, _ in columns) + " |", "| --- |" + " ---: |" * len(columns)]
    for name in learners:
        cells = []
        for _, methods in columns:
            m = methods.get(name)
            if m is None:
                cells.append("")
                continue
            g = m["regret"]["greedy"]
            share = "" if m["final_policy_optimal"] == 1.0 else f" ({_share(m)} optimal)"
            cells.append(f"{_fmt(g['mean'])} / {_fmt(g['median'])}{share}")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return out + ["", "(greedy-policy regret, mean / median over trials; every trial's final greedy policy optimal unless a share is given)"]


def summary_problem(folders: list[Path]) -> str | None:
    """What makes a folder unreadable, in one line (its summary.json is missing, not JSON, or not a run's summary); None if none."""
    for folder in folders:
        path = folder / "summary.json"
        if not path.is_file():
            return f"{folder} has no summary.json; give the folder of a finished reproduce or run"
        try:
            for S in scenarios(json.loads(path.read_text()), folder).values():
                for key in ("V_star", "trials", "episodes", "methods"):
                    S[key]
        except json.JSONDecodeError as exc:
            return f"{path} is not JSON ({exc.msg} at line {exc.lineno}); is the run finished?"
        except (KeyError, TypeError, AttributeError) as exc:
            return f"{path} is not the summary of a reproduce or run (no {exc}); rerun it with this causalnav"
    return None


METRIC_NAMES = {"greedy_regret": "greedy-policy regret", "online_regret": "online regret"}


def plot(folders: list[Path], path: Path, *, metric: str, ratio_of: str) -> Path:
    """Every scenario's comparisons of ``folders`` as one forest plot (:func:`causalnav.experiments.plots.plot_regret_ratios`)."""
    from causalnav.agents import LEARNERS
    from causalnav.experiments.plots import plot_regret_ratios
    from causalnav.experiments.scoring import ratio_rows

    panels = {}
    for folder in folders:
        for key, S in scenarios(json.loads((folder / "summary.json").read_text()), folder).items():
            panels[f"{key}, {S['trials']} trials"] = ratio_rows(S, metric=metric, ratio_of=ratio_of)
    what = "mean" if ratio_of == "mean" else "median"
    return plot_regret_ratios(path, panels, labels={m: s.label for m, s in LEARNERS.items()},
                              targets={"1/5 (CB-UCB-Q / UCB-Q target)": 0.2, "1/3 (best causal / best blind target)": 1 / 3},
                              xlabel=f"ratio of {what} {METRIC_NAMES[metric]} (95 % paired interval)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folders", nargs="+", type=Path, help="run folders holding a summary.json")
    p.add_argument("--metric", default="greedy_regret", choices=["greedy_regret", "online_regret"], help="the comparisons' metric")
    p.add_argument("--compact", action="store_true", help="one row per scenario and setting instead of the full tables")
    p.add_argument("--wide", action="store_true", help="one row per learner, one column per scenario and setting")
    p.add_argument("--ratio-of", default="mean", choices=["mean", "median"], help="with --compact or --plot: which ratio to show")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw every comparison as a forest plot, one panel per scenario, "
                   "with the issue's targets (1/5: CB-UCB-Q against UCB-Q; 1/3: best causal against best blind)")
    args = p.parse_args(argv)
    if args.plot is not None and (args.plot.is_dir() or args.plot.suffix.lower() != ".png"):
        p.error(f"--plot {args.plot}: give the path of a .png file to write, such as docs/regret-ratios.png")
    problem = summary_problem(args.folders)
    if problem:
        raise SystemExit(f"regret_table: {problem}")
    if args.plot:
        print(f"wrote {plot(args.folders, args.plot, metric=args.metric, ratio_of=args.ratio_of)}")
    if args.wide:
        print("\n".join(wide(args.folders)))
        return 0
    if args.compact:
        print("\n".join(compact(args.folders, args.ratio_of)))
        return 0
    for folder in args.folders:
        print("\n".join(report(folder, args.metric)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

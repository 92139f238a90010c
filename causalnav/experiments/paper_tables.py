"""The paper's Tables 1 and 2 recomputed from the scenario configs, beside the printed numbers (``causalnav tables``, ``reproduce``'s ``tables.json``).

Two readings of the paper ship side by side: ``paper-reward`` / ``paper-transition`` keep
the demonstrator policy as printed (5 of the 8 printed rows follow from it), and the
``*-as-published`` configs swap its contexts at the second critical state, which gives
every printed number.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from causalnav.experiments.bounds_stage import BoundsResult, compute_bounds
from causalnav.experiments.config import RunConfig
from causalnav.tabular.demonstrator import with_contexts_swapped

#: Tolerance for agreeing with a printed number (the paper prints 2-4 decimals).
MATCH_TOL = 6e-3


def _row_values(result: BoundsResult, quantity: str, state: int, action: int, next_state: int | None) -> dict[str, float]:
    model = result.scenario.model
    P_bar, r_bar = model.marginal()
    iv = result.intervals
    from causalnav.bounds import naive_model

    P_hat, r_hat = naive_model(result.data)
    if quantity == "reward":
        return {"true": r_bar[state, action], "naive": r_hat[state, action], "lower": iv.r_lo[state, action], "upper": iv.r_hi[state, action]}
    k = next_state
    return {"true": P_bar[state, action, k], "naive": P_hat[state, action, k], "lower": iv.p_lo[state, action, k], "upper": iv.p_hi[state, action, k]}


def _matches(ours: dict[str, float], paper: dict[str, float]) -> bool:
    return all(abs(ours[k] - paper[k]) <= MATCH_TOL for k in ("true", "naive", "lower", "upper"))


def _swapped_rule_explains(config: RunConfig, quantity: str, cell, action: int, next_cell, paper: dict[str, float]) -> bool:
    """Whether the printed row is reproduced when the demonstrator's per-context actions at ``cell`` are reversed."""
    swapped = with_contexts_swapped(config.demonstrator, cell)
    if swapped is None:
        return False
    alt = dataclasses.replace(config, demonstrator=swapped)
    res = compute_bounds(alt)
    s = res.scenario.state(cell)
    k = res.scenario.state(next_cell) if next_cell is not None else None
    return _matches(_row_values(res, quantity, s, action - 1, k), paper)


def scenario_values(result: BoundsResult, config: RunConfig) -> dict[str, Any]:
    """Value bounds at the start state: exact, the paper's Theorem 1, ``V*``, the naive model and its policy."""
    s0 = result.scenario.start_state
    return {
        "scenario": config.scenario.name,
        "start_state": result.scenario.cell(s0),
        "V_star": float(result.optimum.V[s0]),
        "value_bounds": [float(result.values.V_lo[s0]), float(result.values.V_hi[s0])],
        "theorem1_bounds": [float(result.paper_values.V_lo[s0]), float(result.paper_values.V_hi[s0])],
        "theorem1_target_weight": config.bounds.theorem1_target_weight,
        "naive_value": float(result.naive.V[s0]),
        "naive_policy_return": float(result.naive_policy_return[s0]),
        "context_timing": result.scenario.model.timing,
        "bounds_method": config.bounds.method,
        "bounds_support": config.bounds.support,
        "bounds_behaviour_floor": config.bounds.behaviour_floor,
    }


def build_tables(configs: list[RunConfig], results: list[BoundsResult] | None = None,
                 names: list[str] | None = None) -> dict[str, Any]:
    """The ``--json`` object: ``table1`` / ``table2`` rows and per-config value bounds.

    ``names`` label the configs (``causalnav tables`` passes the names it was given, so that two
    configs of one scenario, say with and without a floor, each keep their rows); by default
    each config is labelled by its scenario's name.

    Each row: ``scenario`` and ``reading`` (the config's label and its
    ``paper.reading``: which reading of the paper the row comes from), ``state`` [x, y],
    ``action`` 1-4, ``next_state`` (table2 only), ``true``,
    ``naive``, ``lower``, ``upper``, ``paper`` (the printed four), ``matches_paper`` (all
    four within 6e-3) and ``explanation`` (why a row disagrees, when that is found by
    recomputation, else null).
    """
    out: dict[str, Any] = {"table1": [], "table2": [], "values": {}}
    results = results or [compute_bounds(c) for c in configs]
    labels = names or [c.scenario.name for c in configs]
    if len(set(labels)) < len(labels):
        raise ValueError(f"two configs share the label {next(x for x in labels if labels.count(x) > 1)!r}; give each once")
    for label, config, result in zip(labels, configs, results):
        out["values"][label] = scenario_values(result, config)
        table = config.paper
        if table is None:
            continue
        for row in table.rows:
            s = result.scenario.state(row.state)
            k = result.scenario.state(row.next_state) if row.next_state is not None else None
            ours = {key: float(v) for key, v in _row_values(result, table.quantity, s, row.action - 1, k).items()}
            paper = {"true": row.true, "naive": row.naive, "lower": row.lower, "upper": row.upper}
            entry: dict[str, Any] = {"scenario": label, "reading": table.reading,
                                     "state": list(row.state), "action": row.action}
            if table.quantity == "transition":
                entry["next_state"] = list(row.next_state)
            entry.update(ours)
            entry["paper"] = paper
            entry["matches_paper"] = _matches(ours, paper)
            entry["explanation"] = None
            if not entry["matches_paper"] and _swapped_rule_explains(config, table.quantity, row.state, row.action, row.next_state, paper):
                entry["explanation"] = (
                    f"the printed numbers follow from a demonstrator whose actions at {list(row.state)} are those of the "
                    "printed policy with the contexts swapped; with the policy as printed (which per-context value "
                    "iteration confirms) the row is the computed one"
                )
            out[table.name].append(entry)
    return out


def _fmt(x: float) -> str:
    return f"{x:8.4f}"


def render_text(tables: dict[str, Any]) -> str:
    """The tables as text: one block per table and config, headed by the config's reading of the paper."""
    lines = []
    for name, title in (("table1", "Table 1: E[r | s, do(a)]"), ("table2", "Table 2: P(s' | s, do(a))")):
        rows = tables[name]
        # One block per config, in the order given, so each reading is labelled where it is read.
        for scenario in dict.fromkeys(r["scenario"] for r in rows):
            block = [r for r in rows if r["scenario"] == scenario]
            n_match = sum(r["matches_paper"] for r in block)
            lines.append(f"{title} from {scenario}   (ours / paper; {n_match} of {len(block)} rows match)")
            if block[0]["reading"]:
                lines.append(f"  reading: {block[0]['reading']}")
            head = f"{'(s, a' + (', s′)' if name == 'table2' else ')'):<24} {'true':>17} {'naive':>17} {'lower':>17} {'upper':>17}  match"
            lines.append(head)
            for r in block:
                key = f"({r['state']}, {r['action']}" + (f", {r['next_state']})" if name == "table2" else ")")
                cells = " ".join(f"{_fmt(r[k])}/{r['paper'][k]:<8.4g}" for k in ("true", "naive", "lower", "upper"))
                lines.append(f"{key:<24} {cells}  {'yes' if r['matches_paper'] else 'NO'}")
                if r["explanation"]:
                    lines.append(f"{'':<24} -> {r['explanation']}")
            lines.append("")
    lines.append("Value bounds at the start state")
    for name, v in tables["values"].items():
        lines.append(
            f"  {name} (start {v['start_state']}, {v['context_timing']}): V* = {v['V_star']:.4f}; "
            f"exact bounds [{v['value_bounds'][0]:.4f}, {v['value_bounds'][1]:.4f}]; "
            f"Theorem 1 (c = {v['theorem1_target_weight']:g}) [{v['theorem1_bounds'][0]:.4f}, {v['theorem1_bounds'][1]:.4f}]; "
            f"naive model {v['naive_value']:.4f}, naive policy's true return {v['naive_policy_return']:.4f}"
        )
    return "\n".join(lines)

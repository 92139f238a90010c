"""``causalnav bounds``: causal bounds on rewards, transitions and values from a dataset of your own (CSV or Minari)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import warnings
from typing import Any

import numpy as np

from causalnav import argcheck
from causalnav.atomicio import atomic_write_json
from causalnav.bounds import unobserved_pairs
from causalnav.configio import ConfigError, to_dict
from causalnav.errors import InputWarning, UserError
from causalnav.experiments import dataset_io
from causalnav.experiments.arguments import (
    add_config_argument,
    add_dataset_reading_arguments,
    behaviour_floor_override,
    configs_of,
    dataset_reading,
)
from causalnav.experiments.bounds_stage import bounds_from_data, records_data
from causalnav.experiments.config import load_run_config
from causalnav.tabular.arena import ACTION_NAMES
from causalnav.tabular.demonstrator import demonstrator_policy
from causalnav.tabular.scenario import build_model

MAX_TABLE_ROWS = 400
"""Above this many (state, action) rows, the printed table of ``causalnav bounds`` shows only the states with records."""


#: Above this many allowed next states a pair's transition intervals are left out of the report (counted instead).
MAX_LISTED_SUCCESSORS = 64


def bounds_report(config, result, counts: np.ndarray, pair_counts: np.ndarray) -> dict[str, Any]:
    """Per-(s, a) intervals, naive estimates and value bounds, as plain data.

    Args:
        counts: records per state, shape (S,).
        pair_counts: records per (state, action), shape (S, A).
    """
    sc = result.scenario
    iv = result.intervals
    from causalnav.bounds import naive_model

    P_hat, r_hat = naive_model(result.data, sc.model.absorbing)
    unseen = unobserved_pairs(result.data, sc.model.absorbing)
    pairs = []
    listed = not isinstance(iv.p_hi, np.ndarray)  # successor lists (a large arena)
    for s in range(sc.model.n_states):
        if sc.model.absorbing[s]:
            continue
        for a in range(sc.model.n_actions):
            if listed:
                on = iv.p_hi.hi[s, a] > 0
                succ, lo_k, hi_k = iv.p_hi.succ[s, a][on], iv.p_hi.lo[s, a][on], iv.p_hi.hi[s, a][on]
            else:
                succ = np.flatnonzero(iv.p_hi[s, a] > 0)
                lo_k, hi_k = iv.p_lo[s, a, succ], iv.p_hi[s, a, succ]
            row = {
                "state": sc.cell(s),
                "action": a + 1,
                "records_at_state": int(counts[s]),
                "reward": [float(iv.r_lo[s, a]), float(iv.r_hi[s, a])],
                # A pair without records has no estimate (the naive model's self-loop there is a placeholder).
                "naive_reward": None if unseen[s, a] else float(r_hat[s, a]),
                "Q": [float(result.values.Q_lo[s, a]), float(result.values.Q_hi[s, a])],
                "transitions": [
                    {"next_state": sc.cell(k), "bounds": [float(lo), float(hi)], "naive": None if unseen[s, a] else _naive_p(P_hat, s, a, k)}
                    for k, lo, hi in zip(succ, lo_k, hi_k)
                ]
                if len(succ) <= MAX_LISTED_SUCCESSORS
                else [],
                "records": int(pair_counts[s, a]),
            }
            if len(succ) > MAX_LISTED_SUCCESSORS:
                row["transitions_left_out"] = int(len(succ))  # allowed next states, each with its interval, too many to list
            pairs.append(row)
    s0 = sc.start_state
    return {
        "config": config.scenario.name,
        # The bounds' own settings; the config's data-collection keys (data, collection, episodes, episode_length)
        # describe its demonstrator, not the dataset bounded here.
        "bounds": {k: v for k, v in to_dict(config.bounds).items() if k not in ("data", "collection", "episodes", "episode_length")},
        "start_state": sc.cell(s0),
        "value_bounds": [float(result.values.V_lo[s0]), float(result.values.V_hi[s0])],
        "naive_value": float(result.naive.V[s0]),
        # Ground truth: the naive plan evaluated in the config's model (meaningful when the data come
        # from that model, as with `causalnav collect`). A MuJoCo config's tabular model is its [scenario]
        # slips, kept for comparison only, not the simulator's dynamics: no number rather than a wrong one.
        "naive_policy_return_in_config_model": None if config.mujoco is not None else float(result.naive_policy_return[s0]),
        "unobserved_pairs": [[*sc.cell(int(s)), int(a) + 1] for s, a in np.argwhere(unseen)],
        "pairs": pairs,
    }


def _naive_p(P_hat, s: int, a: int, k: int) -> float:
    """``P_hat(k | s, a)`` from a dense (S, A, S) or sparse (S * A, S) naive kernel."""
    if isinstance(P_hat, np.ndarray):
        return float(P_hat[s, a, k])
    n_actions = P_hat.shape[0] // P_hat.shape[1]
    return float(P_hat[s * n_actions + a, k])


def bounds_overrides(config, *, delta, method, support, behaviour_floor=None, couple_outcomes=False, reward_by_entered_cell=False,
                     reward_concentration=None):
    """The config with ``bounds`` set from the command line, or a :class:`UserError` naming the flags that conflict."""
    if behaviour_floor is not None:
        config = behaviour_floor_override(config, behaviour_floor)
    b = config.bounds
    method = method or b.method
    d = b.delta if delta is None else (None if delta == "none" else delta)
    if method == "lp" and d is not None:
        given = f"--delta {delta}" if delta not in (None, "none") else f"the config's bounds.delta = {b.delta}"
        raise UserError(f"--method lp gives plug-in bounds only, but {given} asks for finite-sample ones: use --method closed_form, or --delta none")
    try:
        nb = dataclasses.replace(b, data="sampled", delta=d, method=method, support=support or b.support,
                                 couple_outcomes=b.couple_outcomes or couple_outcomes,
                                 reward_by_entered_cell=b.reward_by_entered_cell or reward_by_entered_cell,
                                 reward_concentration=reward_concentration or b.reward_concentration)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return dataclasses.replace(config, bounds=nb)


#: Below this many records at a pair, the observed-support warning of `causalnav bounds` is given.
THIN_RECORDS = 30


def thinly_observed(pairs: list[dict[str, Any]], fewer_than: int = THIN_RECORDS) -> list[dict[str, Any]]:
    """The report's observed pairs (:func:`bounds_report` rows) with fewer than ``fewer_than`` records, fewest first."""
    return sorted((p for p in pairs if 0 < p["records"] < fewer_than), key=lambda p: p["records"])


def dataset_warnings(config, scenario, recs, report: dict[str, Any]) -> list[str]:
    """What the loader let through but a user should know before trusting the bounds, one sentence each.

    The unrecorded pairs (natural intervals there), thinly observed pairs under the observed
    support, trajectories under a per-episode context (the bounds' assumption fails), action
    labels that do not fit the moves, and records the config's model never produces
    (:func:`causalnav.experiments.dataset_io.plausibility_warnings`).
    """
    found = []
    unseen = report["unobserved_pairs"]
    if unseen:
        cells = sorted({(x, y) for x, y, _ in unseen})
        shown = ", ".join(f"[{x}, {y}]" for x, y in cells[:12]) + (" ..." if len(cells) > 12 else "")
        pairs = "1 (state, action) pair has" if len(unseen) == 1 else f"{len(unseen)} (state, action) pairs have"
        where = "1 cell" if len(cells) == 1 else f"{len(cells)} cells"
        found.append(f"{pairs} no record, at {where} ({shown}); "
                     "their bounds are the natural intervals over the support (rewards over the whole alphabet, any allowed next state)")
    thin = thinly_observed(report["pairs"]) if config.bounds.delta is not None and config.bounds.support == "observed" else []
    if thin:
        fewest = thin[0]
        x, y = fewest["state"]
        found.append(f"support 'observed' assumes that every outcome a (state, action) pair can have "
                     f"was seen, and the finite-sample bounds hold only under it; {len(thin)} observed pair(s) have fewer than "
                     f"{THIN_RECORDS} records (fewest: {fewest['records']} at [{x}, {y}], action {fewest['action']}), where an outcome of "
                     f"probability 0.1 goes "
                     f"unseen with probability {0.9 ** THIN_RECORDS:.3f} or more; --support global drops the assumption")
    found += dataset_io.plausibility_warnings(config, scenario, recs)
    return found


def uses_reward_concentration(b) -> bool:
    """Whether ``bounds.reward_concentration`` shapes these bounds: finite-sample closed forms without a floor (whose box is Clopper-Pearson's)."""
    return b.delta is not None and b.method == "closed_form" and not b.behaviour_floor


def _start_interval_without(config, scenario, policy, data, **bounds_changes) -> list[float]:
    """``[V_lo(s0), V_hi(s0)]`` from one more pass of the bounds stage on the same data, with ``bounds_changes`` applied."""
    changed = dataclasses.replace(config, bounds=dataclasses.replace(config.bounds, **bounds_changes))
    v = bounds_from_data(changed, scenario, policy, data).values
    s0 = scenario.start_state
    return [float(v.V_lo[s0]), float(v.V_hi[s0])]


def _beside(without: str, other: list[float], interval: tuple[float, float], narrows: str, widens: str | None) -> str:
    """The report's line on the same data's start interval ``other`` without one piece of knowledge, and what it changes.

    Args:
        widens: a format string for the widening in percent, where a widening is possible (else it reads as the same).
    """
    (lo0, hi0), (lo, hi) = other, interval
    change = 100 * (1 - (hi - lo) / (hi0 - lo0)) if hi0 > lo0 else 0.0
    if change >= 0.05:
        effect = f": {narrows} by {change:.1f} %"
    elif widens is not None and change <= -0.05:
        effect = ": " + widens.format(-change)
    else:
        effect = ": the same interval"
    return f"{without} the same data give [{lo0:.4f}, {hi0:.4f}]{effect}"


def run_bounds(args: argparse.Namespace) -> int:
    delta = argcheck.delta(args.delta)
    out = argcheck.report_file(args.out, inputs=[args.dataset], key="value_bounds", example="bounds.json")
    (name,) = configs_of(args)
    config = bounds_overrides(load_run_config(name), delta=delta, method=args.method, support=args.support,
                              behaviour_floor=args.behaviour_floor, couple_outcomes=args.couple_outcomes,
                              reward_by_entered_cell=args.reward_by_entered_cell, reward_concentration=args.reward_concentration)
    reading = dataset_reading(args)
    if args.reward_concentration is not None and not uses_reward_concentration(config.bounds):
        why = ("the bounds are plug-in (add --delta)" if config.bounds.delta is None else
               "a behaviour floor bounds the rewards by its own Clopper-Pearson box" if config.bounds.behaviour_floor else
               "the LP gives plug-in bounds")
        print(f"causalnav bounds: warning: --reward-concentration changes nothing here: {why}", file=sys.stderr)
    scenario = build_model(config.scenario)
    read_warnings: list[str] = []  # what the reader found odd: shown at once (the read may still fail), and in the report
    with warnings.catch_warnings():
        warnings.simplefilter("always", InputWarning)
        show = warnings.showwarning

        def keep(message, category, *rest):
            if issubclass(category, InputWarning):
                read_warnings.append(str(message))
            show(message, category, *rest)

        warnings.showwarning = keep
        loaded = dataset_io.load_records(args.dataset, config, scenario, with_context=args.compare_context, **reading)
    recs = loaded.records
    m = scenario.model
    data = records_data(recs, m, outcomes=config.bounds.couple_outcomes)
    policy = demonstrator_policy(scenario, config.demonstrator)
    try:
        result = bounds_from_data(config, scenario, policy, data)
    except ConfigError as exc:
        if "bounds.behaviour_floor" in str(exc) and (args.behaviour_floor is not None or args.delta is not None):
            # The message names the config keys; this user set them on the command line.
            raise UserError(f"{exc} (on the command line: --behaviour-floor and --delta)") from None
        raise
    pair_counts = np.bincount(recs.state * m.n_actions + recs.action, minlength=m.n_states * m.n_actions).reshape(m.n_states, m.n_actions)
    report = bounds_report(config, result, data.counts, pair_counts)
    # What each optional piece of knowledge buys: the same data's start-state interval without it.
    if config.bounds.behaviour_floor:
        report["value_bounds_without_floor"] = _start_interval_without(config, scenario, policy, data, behaviour_floor=0.0)
    if config.bounds.couple_outcomes:  # reward and next state bounded apart
        report["value_bounds_uncoupled"] = _start_interval_without(config, scenario, policy, data, couple_outcomes=False)
    if config.bounds.reward_by_entered_cell:  # every pair with its own reward interval
        report["value_bounds_unpooled"] = _start_interval_without(config, scenario, policy, data, reward_by_entered_cell=False)
    if uses_reward_concentration(config.bounds) and config.bounds.reward_concentration != "hoeffding":
        report["value_bounds_hoeffding"] = _start_interval_without(config, scenario, policy, data, reward_concentration="hoeffding")
    report["dataset"] = {"source": loaded.source, "name": loaded.name, "records": len(recs)}
    found = dataset_warnings(config, scenario, recs, report)
    report["warnings"] = read_warnings + found
    for text in found:
        print(f"causalnav bounds: warning: {text}", file=sys.stderr)
    if args.compare_context:
        report["context_check"] = dataset_io.context_check(recs, loaded.contexts, scenario, result.intervals)
    if out:
        atomic_write_json(out, report)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        lo, hi = report["value_bounds"]
        floor = f", behaviour floor = {config.bounds.behaviour_floor}" if config.bounds.behaviour_floor else ""
        floor += ", reward and next state coupled" if config.bounds.couple_outcomes else ""
        floor += ", rewards pooled by entered cell" if config.bounds.reward_by_entered_cell else ""
        if uses_reward_concentration(config.bounds) and config.bounds.reward_concentration == "hoeffding":
            floor += ", Hoeffding's radius on the rewards"  # the default (Clopper-Pearson / Chernoff) goes unsaid
        level = "plug-in bounds (no delta)" if config.bounds.delta is None else f"delta = {config.bounds.delta}"
        print(f"{len(recs)} records over {int((data.counts > 0).sum())} states; {level}, support = {config.bounds.support}{floor}")
        truth = report["naive_policy_return_in_config_model"]
        truth = ("; a MuJoCo config has no tabular model of the simulator to evaluate its policy in" if truth is None
                 else f" (its policy's true return in the config's model: {truth:.4f})")
        print(f"V*({report['start_state']}) in [{lo:.4f}, {hi:.4f}]; naive model value {report['naive_value']:.4f}{truth}")
        if "value_bounds_without_floor" in report:
            lo0, hi0 = report["value_bounds_without_floor"]
            print(f"without the behaviour floor the same data give [{lo0:.4f}, {hi0:.4f}]"
                  + (f": the floor narrows the interval by {100 * (1 - (hi - lo) / (hi0 - lo0)):.1f} %" if hi0 > lo0 else ""))
        for key, without, narrows, widens in (
            ("value_bounds_uncoupled", "with reward and next state bounded apart", "coupling narrows the interval",
             # only with finite samples, whose level the joint then shares
             "coupling widens it by {:.1f} % (the joint takes a third of delta, which cost more here than coupling gained)"),
            ("value_bounds_unpooled", "with every move's reward bounded apart", "pooling narrows the interval", None),
            ("value_bounds_hoeffding", "with Hoeffding's radius on the rewards", "the exact binomial and Chernoff bounds narrow it", None),
        ):
            if key in report:
                print(_beside(without, report[key], (lo, hi), narrows, widens))
        if "context_check" in report:
            c = report["context_check"]
            print(f"hidden context (ground truth from the dataset's infos): frequencies {[round(f, 4) for f in c['context_frequencies']]} "
                  f"(prior {c['prior']}); the context-aware plug-in estimate lies inside the bounds at {c['pairs_inside']} of {c['pairs_checked']} pairs")
            if c["outside"]:
                shown = ", ".join(f"[{x}, {y}] {ACTION_NAMES[a]}" for x, y, a in c["outside"][:8]) + (" ..." if len(c["outside"]) > 8 else "")
                print(f"outside the bounds: {shown}. There the bounds likely miss the truth, unless the estimate's own sampling "
                      "error explains it; the usual cause is trajectories under one context per episode, where the bounds' assumption fails")
        rows = report["pairs"]
        if len(rows) > MAX_TABLE_ROWS:
            # A large arena: every pair of a state without records has the same natural interval; they stay in the JSON.
            rows = [p for p in rows if p["records_at_state"] > 0]
        # n: the records of the pair; naive: '-' where the pair has none (no estimate).
        print(f"{'state':<9}{'action':<8}{'n':>7}  {'E[r | do(a)]':<22}{'naive':>8}  {'Q*':<22}")
        for p in rows:
            reward = f"[{p['reward'][0]:7.3f}, {p['reward'][1]:7.3f}]"
            q = f"[{p['Q'][0]:8.3f}, {p['Q'][1]:8.3f}]"
            naive = "-" if p["naive_reward"] is None else f"{p['naive_reward']:8.3f}"
            print(f"{str(p['state']):<9}{ACTION_NAMES[p['action']]:<8}{p['records']:>7}  {reward}    {naive:>8}  {q}")
        if len(rows) < len(report["pairs"]):
            print(f"({len(report['pairs']) - len(rows)} more pairs, at the {int((data.counts[~scenario.model.absorbing] == 0).sum())} states "
                  "without records, are not shown; --json or --out gives every pair)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("bounds", help="causal bounds on rewards, transitions and values from a dataset file")
    add_config_argument(q, multiple=False)
    q.add_argument("--dataset", required=True, help="a CSV of x,y,action,next_x,next_y,reward records (see causalnav/tabular/dataset.py), "
                   "a Minari dataset folder, or a local Minari dataset id")
    q.add_argument("--delta", default=None, help="all bounds hold together with probability >= 1 - delta, in (0, 1); 'none' for plug-in bounds (default: the config's)")
    q.add_argument("--support", choices=("observed", "global"), default=None,
                   help="outcomes allowed under do(a): those seen at (s, a), or every value (default: the config's bounds.support)")
    q.add_argument("--method", choices=("closed_form", "lp"), default=None,
                   help="the closed form (Manski bounds, finite-sample with --delta) or the paper's LP (plug-in only) (default: the config's)")
    q.add_argument("--behaviour-floor", default=None, metavar="F",
                   help="known least probability of every action under every context (an epsilon-greedy demonstrator "
                        "over 4 actions: epsilon / 3); tighter, still valid bounds (default: the config's bounds.behaviour_floor)")
    q.add_argument("--couple-outcomes", action="store_true",
                   help="bound the next state and the reward as one outcome (bounds.couple_outcomes): never looser, tighter where "
                        "a reward depends on the next state and both are uncertain; the report also gives the bounds without it")
    q.add_argument("--reward-by-entered-cell", action="store_true",
                   help="a move that leaves its cell is paid by the cell it enters and the context only (bounds.reward_by_entered_cell): "
                        "the moves certain to enter a cell share one reward interval; the report also gives the bounds without it")
    q.add_argument("--reward-concentration", choices=("chernoff", "hoeffding"), default=None,
                   help="with --delta and no floor, how each reward endpoint is bounded: exact binomial / Chernoff (never looser) or "
                        "Hoeffding's radius, as earlier versions did (default: the config's bounds.reward_concentration); "
                        "with chernoff the report also gives the Hoeffding interval")
    add_dataset_reading_arguments(q, with_dataset=False)
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.add_argument("--out", default=None, help="also write the JSON report to this file (an earlier report there is replaced; "
                   "the dataset or any other file is not)")
    q.add_argument("--compare-context", action="store_true", help="(Minari datasets) compare the bounds with the hidden context recorded in infos, ground truth for evaluation")
    q.set_defaults(func=run_bounds)

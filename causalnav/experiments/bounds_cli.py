"""``causalnav collect`` and ``causalnav bounds``: write a demonstrator dataset, or bound a dataset of your own."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.config import load_run_config
from causalnav.configio import to_dict
from causalnav.experiments.pipeline import bounds_from_data
from causalnav.runio import atomic_write_json
from causalnav.tabular.arena import ACTION_NAMES
from causalnav.tabular.dataset import load_dataset, write_dataset
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.observational import empirical_joints
from causalnav.tabular.scenario import build_model


def run_collect(args: argparse.Namespace) -> int:
    config = load_run_config(args.config)
    scenario = build_model(config.scenario)
    policy = demonstrator_policy(scenario, config.demonstrator)
    rng = np.random.default_rng([args.seed if args.seed is not None else config.seed, 2])
    recs = collect(scenario, policy, episodes=args.episodes, episode_length=args.episode_length, rng=rng, mode=args.mode)
    path = write_dataset(args.out, recs, scenario.arena)
    print(f"wrote {len(recs)} records from {args.episodes} demonstrator {'episodes' if args.mode == 'trajectories' else 'batches'} to {path}", file=sys.stderr)
    return 0


def bounds_report(config, result, counts: np.ndarray) -> dict[str, Any]:
    """Per-(s, a) intervals, naive estimates and value bounds, as plain data."""
    sc = result.scenario
    iv = result.intervals
    from causalnav.bounds import naive_model

    P_hat, r_hat = naive_model(result.data)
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
            pairs.append(
                {
                    "state": sc.cell(s),
                    "action": a + 1,
                    "records_at_state": int(counts[s]),
                    "reward": [float(iv.r_lo[s, a]), float(iv.r_hi[s, a])],
                    "naive_reward": float(r_hat[s, a]),
                    "Q": [float(result.values.Q_lo[s, a]), float(result.values.Q_hi[s, a])],
                    "transitions": [
                        {"next_state": sc.cell(k), "bounds": [float(lo), float(hi)], "naive": _naive_p(P_hat, s, a, k)}
                        for k, lo, hi in zip(succ, lo_k, hi_k)
                    ]
                    if len(succ) <= 8
                    else "vacuous (no data at this state)",
                }
            )
    s0 = sc.start_state
    return {
        "config": config.scenario.name,
        "bounds": to_dict(config.bounds),
        "start_state": sc.cell(s0),
        "value_bounds": [float(result.values.V_lo[s0]), float(result.values.V_hi[s0])],
        "naive_value": float(result.naive.V[s0]),
        "pairs": pairs,
    }


def _naive_p(P_hat, s: int, a: int, k: int) -> float:
    """``P_hat(k | s, a)`` from a dense (S, A, S) or sparse (S * A, S) naive kernel."""
    if isinstance(P_hat, np.ndarray):
        return float(P_hat[s, a, k])
    n_actions = P_hat.shape[0] // P_hat.shape[1]
    return float(P_hat[s * n_actions + a, k])


def run_bounds(args: argparse.Namespace) -> int:
    config = load_run_config(args.config)
    b = config.bounds
    overrides = {k: v for k, v in (("delta", args.delta), ("support", args.support), ("method", args.method)) if v is not None}
    config = dataclasses.replace(config, bounds=dataclasses.replace(b, data="sampled", **overrides))
    scenario = build_model(config.scenario)
    recs = load_dataset(args.dataset, scenario.arena)
    m = scenario.model
    values = np.union1d(m.reward_values, np.unique(recs.reward))
    data = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions, reward_values=values)
    policy = demonstrator_policy(scenario, config.demonstrator)
    result = bounds_from_data(config, scenario, policy, data)
    report = bounds_report(config, result, data.counts)
    if args.out:
        atomic_write_json(Path(args.out), report)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        lo, hi = report["value_bounds"]
        print(f"{len(recs)} records over {int((data.counts > 0).sum())} states; delta = {config.bounds.delta}, support = {config.bounds.support}")
        print(f"V*({report['start_state']}) in [{lo:.4f}, {hi:.4f}]; naive model value {report['naive_value']:.4f}")
        print(f"{'state':<9}{'action':<8}{'n':>7}  {'E[r | do(a)]':<22}{'naive':>8}  {'Q*':<22}")
        for p in report["pairs"]:
            print(f"{str(p['state']):<9}{ACTION_NAMES[p['action']]:<8}{p['records_at_state']:>7}  [{p['reward'][0]:7.3f}, {p['reward'][1]:7.3f}]    {p['naive_reward']:8.3f}  [{p['Q'][0]:8.3f}, {p['Q'][1]:8.3f}]")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="run a config's demonstrator in the tabular model and write a dataset file")
    p.add_argument("config", help="run config name or path")
    p.add_argument("--out", required=True, help="dataset CSV to write")
    p.add_argument("--episodes", type=int, default=500, help="demonstrator episodes (default 500)")
    p.add_argument("--episode-length", type=int, default=50, help="steps per episode (default 50)")
    p.add_argument("--mode", choices=("trajectories", "independent"), default="trajectories", help="episodes from the start, or independent (state, context) draws")
    p.add_argument("--seed", type=int, default=None)
    p.set_defaults(func=run_collect)

    q = sub.add_parser("bounds", help="causal bounds on rewards, transitions and values from a dataset file")
    q.add_argument("config", help="run config name or path: the arena and reward alphabet the dataset refers to")
    q.add_argument("--dataset", required=True, help="CSV of x,y,action,next_x,next_y,reward records (see causalnav/tabular/dataset.py)")
    q.add_argument("--delta", type=float, default=None, help="all bounds hold together with probability >= 1 - delta (default: the config's)")
    q.add_argument("--support", choices=("observed", "global"), default=None)
    q.add_argument("--method", choices=("closed_form", "lp"), default=None)
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.add_argument("--out", default=None, help="also write the JSON report to this file")
    q.set_defaults(func=run_bounds)

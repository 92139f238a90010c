"""``causalnav collect`` and ``causalnav bounds``: write a demonstrator dataset, or bound a dataset of your own."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.atomicio import atomic_write_json
from causalnav.bounds import unobserved_pairs
from causalnav.configio import to_dict
from causalnav.errors import UserError
from causalnav.experiments.arguments import add_config_argument, configs_of
from causalnav.experiments.bounds_stage import bounds_from_data
from causalnav.experiments.config import load_run_config
from causalnav.tabular.arena import ACTION_NAMES
from causalnav.tabular.dataset import load_dataset, write_dataset
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.observational import empirical_joints
from causalnav.tabular.scenario import build_model


def run_collect(args: argparse.Namespace) -> int:
    (name,) = configs_of(args)
    config = load_run_config(name)
    b = config.bounds
    episodes = b.episodes if args.episodes is None else args.episodes
    length = b.episode_length if args.episode_length is None else args.episode_length
    mode = b.collection if args.mode is None else args.mode
    if episodes < 1 or length < 1:
        raise UserError(f"--episodes and --episode-length must be positive whole numbers, got {episodes} and {length}")
    if args.seed is not None and args.seed < 0:
        raise UserError(f"--seed must be a whole number >= 0, got {args.seed}")
    scenario = build_model(config.scenario)
    policy = demonstrator_policy(scenario, config.demonstrator)
    rng = np.random.default_rng([args.seed if args.seed is not None else config.seed, 2])
    recs = collect(scenario, policy, episodes=episodes, episode_length=length, rng=rng, mode=mode)
    path = write_dataset(args.out, recs, scenario.arena)
    print(f"wrote {len(recs)} records from {episodes} demonstrator {'episodes' if mode == 'trajectories' else 'batches'} to {path}", file=sys.stderr)
    return 0


def bounds_report(config, result, counts: np.ndarray) -> dict[str, Any]:
    """Per-(s, a) intervals, naive estimates and value bounds, as plain data."""
    sc = result.scenario
    iv = result.intervals
    from causalnav.bounds import naive_model

    P_hat, r_hat = naive_model(result.data, sc.model.absorbing)
    pairs = []
    for s in range(sc.model.n_states):
        if sc.model.absorbing[s]:
            continue
        for a in range(sc.model.n_actions):
            succ = np.flatnonzero(iv.p_hi[s, a] > 0)
            pairs.append(
                {
                    "state": sc.cell(s),
                    "action": a + 1,
                    "records_at_state": int(counts[s]),
                    "reward": [float(iv.r_lo[s, a]), float(iv.r_hi[s, a])],
                    "naive_reward": float(r_hat[s, a]),
                    "Q": [float(result.values.Q_lo[s, a]), float(result.values.Q_hi[s, a])],
                    "transitions": [
                        {"next_state": sc.cell(k), "bounds": [float(iv.p_lo[s, a, k]), float(iv.p_hi[s, a, k])], "naive": float(P_hat[s, a, k])}
                        for k in succ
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
        # Ground truth: the naive plan evaluated in the config's model (meaningful when the
        # data come from that model, as with `causalnav collect` or the simulator).
        "naive_policy_return_in_config_model": float(result.naive_policy_return[s0]),
        "unobserved_pairs": [[*sc.cell(int(s)), int(a) + 1] for s, a in np.argwhere(unobserved_pairs(result.data, sc.model.absorbing))],
        "pairs": pairs,
    }


def run_bounds(args: argparse.Namespace) -> int:
    (name,) = configs_of(args)
    config = load_run_config(name)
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
    unseen = report["unobserved_pairs"]
    if unseen:
        cells = sorted({(x, y) for x, y, _ in unseen})
        shown = ", ".join(f"[{x}, {y}]" for x, y in cells[:12]) + (" ..." if len(cells) > 12 else "")
        print(f"causalnav bounds: warning: {len(unseen)} (state, action) pairs have no record, at {len(cells)} cells ({shown}); "
              "their bounds are the natural intervals over the support (rewards over the whole alphabet, any allowed next state)",
              file=sys.stderr)
    if args.out:
        atomic_write_json(Path(args.out), report)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        lo, hi = report["value_bounds"]
        print(f"{len(recs)} records over {int((data.counts > 0).sum())} states; delta = {config.bounds.delta}, support = {config.bounds.support}")
        print(f"V*({report['start_state']}) in [{lo:.4f}, {hi:.4f}]; naive model value {report['naive_value']:.4f} "
              f"(its policy's true return in the config's model: {report['naive_policy_return_in_config_model']:.4f})")
        print(f"{'state':<9}{'action':<8}{'n':>7}  {'E[r | do(a)]':<22}{'naive':>8}  {'Q*':<22}")
        for p in report["pairs"]:
            print(f"{str(p['state']):<9}{ACTION_NAMES[p['action']]:<8}{p['records_at_state']:>7}  [{p['reward'][0]:7.3f}, {p['reward'][1]:7.3f}]    {p['naive_reward']:8.3f}  [{p['Q'][0]:8.3f}, {p['Q'][1]:8.3f}]")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="run a config's demonstrator in the tabular model and write a dataset file")
    add_config_argument(p, multiple=False)
    p.add_argument("--out", required=True, help="dataset CSV to write")
    p.add_argument("--episodes", type=int, default=None, help="demonstrator episodes (default: the config's bounds.episodes)")
    p.add_argument("--episode-length", type=int, default=None, help="steps per episode (default: the config's bounds.episode_length)")
    p.add_argument("--mode", choices=("trajectories", "independent"), default=None,
                   help="episodes from the start, or independent (state, context) draws (default: the config's bounds.collection)")
    p.add_argument("--seed", type=int, default=None, help="root seed of the demonstrator's draws, >= 0 (default: the config's seed)")
    p.set_defaults(func=run_collect)

    q = sub.add_parser("bounds", help="causal bounds on rewards, transitions and values from a dataset file")
    add_config_argument(q, multiple=False)
    q.add_argument("--dataset", required=True, help="CSV of x,y,action,next_x,next_y,reward records (see causalnav/tabular/dataset.py)")
    q.add_argument("--delta", type=float, default=None, help="all bounds hold together with probability >= 1 - delta, in (0, 1) (default: the config's)")
    q.add_argument("--support", choices=("observed", "global"), default=None,
                   help="outcomes allowed under do(a): those seen at (s, a), or every value (default: the config's bounds.support)")
    q.add_argument("--method", choices=("closed_form", "lp"), default=None,
                   help="the closed form (Manski bounds, finite-sample with --delta) or the paper's LP (plug-in only) (default: the config's)")
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.add_argument("--out", default=None, help="also write the JSON report to this file")
    q.set_defaults(func=run_bounds)

"""``causalnav collect``: run a config's demonstrator (tabular model or MuJoCo simulator) and write a dataset (CSV or Minari)."""

from __future__ import annotations

import argparse
import sys

from causalnav import argcheck
from causalnav.bounds.config import MAX_RECORDS
from causalnav.errors import UserError
from causalnav.experiments import dataset_io
from causalnav.experiments.arguments import add_config_argument, configs_of
from causalnav.experiments.config import load_run_config
from causalnav.tabular.scenario import build_model


def run_collect(args: argparse.Namespace) -> int:
    # Every flag is checked before any record is drawn; budgets default to the config's data settings.
    (name,) = configs_of(args)
    argcheck.positive(args.episodes, "--episodes")
    argcheck.positive(args.episode_length, "--episode-length")
    argcheck.seed(args.seed)
    if args.format == "csv":
        if args.out is None:
            raise UserError("--out is required for --format csv (the dataset file to write)")
        out = argcheck.new_dataset_file(args.out)
    config = load_run_config(name)
    b = config.bounds
    args.episodes = b.episodes if args.episodes is None else args.episodes
    args.episode_length = b.episode_length if args.episode_length is None else args.episode_length
    args.mode = b.collection if args.mode is None else args.mode
    if args.episodes * args.episode_length > MAX_RECORDS:
        raise UserError(f"--episodes x --episode-length = {args.episodes * args.episode_length:.3g} records, over the limit {MAX_RECORDS:.0e}")
    if args.format == "minari":
        from causalnav.sim.minari_io import check_dataset_id, minari_root

        dataset_id = args.dataset_id or f"causalnav/{config.scenario.name}-{args.source}-v0"
        check_dataset_id(dataset_id)
        out = argcheck.new_dir(args.out if args.out is not None else minari_root() / dataset_id)
    elif args.dataset_id is not None:
        raise UserError("--dataset-id names a Minari dataset; add --format minari")
    scenario = build_model(config.scenario)
    if args.source == "tabular" and config.mujoco is not None:
        # The default source is documented as the tabular model; a simulator config's user may expect the simulator.
        print(f"causalnav collect: note: {name} has a [mujoco] table, but these records come from its tabular model (the "
              "default --source tabular: the [scenario] slips, not the simulator's dynamics); add --source mujoco for the "
              "simulator's", file=sys.stderr)
    seed = args.seed if args.seed is not None else config.seed
    col = dataset_io.collect_demonstrator(config, scenario, source=args.source, episodes=args.episodes, episode_length=args.episode_length, mode=args.mode, seed=seed)
    try:
        path = dataset_io.write_collection(out, col, config, scenario, fmt=args.format, dataset_id=dataset_id if args.format == "minari" else "")
    except (FileExistsError, ValueError) as exc:
        raise UserError(str(exc)) from None
    what = "episodes" if args.mode == "trajectories" else "batches"
    print(f"wrote {len(col.records)} records from {args.episodes} demonstrator {what} ({args.source}) to {path}"
          + (f" (Minari dataset {dataset_id}; the hidden context is only in infos['context'], ground truth for evaluation)" if args.format == "minari" else ""),
          file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="run a config's demonstrator (tabular model or MuJoCo simulator) and write a dataset (CSV or Minari)")
    add_config_argument(p, multiple=False)
    p.add_argument("--out", default=None, help="the dataset CSV to write, or the Minari dataset folder (default for minari: <Minari root>/<dataset id>)")
    p.add_argument("--format", choices=("csv", "minari"), default="csv",
                   help="csv: context-free records; minari: a Minari dataset, the hidden context only in infos['context'] (ground truth, for evaluation)")
    p.add_argument("--source", choices=("tabular", "mujoco"), default="tabular",
                   help="the tabular model (the config's [scenario]; the default, also for a config with a [mujoco] table), "
                        "or the MuJoCo simulator (configs with a [mujoco] table)")
    p.add_argument("--dataset-id", default=None, help="Minari dataset id (default causalnav/<scenario>-<source>-v0)")
    p.add_argument("--episodes", type=int, default=None, help="demonstrator episodes (default: the config's bounds.episodes)")
    p.add_argument("--episode-length", type=int, default=None, help="steps per episode (default: the config's bounds.episode_length)")
    p.add_argument("--mode", choices=("trajectories", "independent"), default=None,
                   help="episodes from the start, or independent (state, context) draws (default: the config's bounds.collection)")
    p.add_argument("--seed", type=int, default=None, help="root seed of the demonstrator's draws, >= 0 (default: the config's seed)")
    p.set_defaults(func=run_collect)

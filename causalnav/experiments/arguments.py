"""Command-line pieces every job shares: how a config is named, the learning flags, the run folder and the progress bar.

Each job module (``tables``, ``collect``, ``bound_dataset``, ``reproduce``, ``simulate``, ...) registers its own
subcommand with these, so every subcommand takes its config the same way: as
positional names or paths, or with ``--config`` (repeatable), never both.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

from causalnav.errors import UserError
from causalnav.resources import default_output_root


def add_config_argument(p: argparse.ArgumentParser, *, multiple: bool, default: tuple[str, ...] = (),
                        example: str = "paper-reward") -> None:
    """The config(s) of a subcommand: ``CONFIG ...`` positionally or ``--config CONFIG`` (repeatable where ``multiple``).

    Args:
        example: a shipped config the subcommand accepts, named in its help (``run`` needs one with a ``[mujoco]`` table).
    """
    shown = " and ".join(default) if default else None
    what = "run config(s)" if multiple else "one run config"
    tail = f" (default: {shown})" if shown else ""
    p.add_argument("configs", nargs="*" if multiple else "?", metavar="CONFIG", help=f"{what}: a shipped name such as {example}, or a TOML path{tail}")
    p.add_argument("--config", action="append", dest="config_flags", metavar="CONFIG", default=[],
                   help="the same as a positional CONFIG" + ("; repeat for several" if multiple else ""))
    p.set_defaults(_config_multiple=multiple, _config_default=tuple(default))


def configs_of(args: argparse.Namespace) -> list[str]:
    """The configs the user named (positional or ``--config``), or the subcommand's default.

    Raises:
        UserError: none given where one is needed, or several where one is allowed.
    """
    given = args.configs if isinstance(args.configs, list) else [] if args.configs is None else [args.configs]  # nargs "*" or "?"
    names = [*given, *args.config_flags]
    if not names:
        names = list(args._config_default)
    if not names:
        raise UserError("name a config (a shipped name such as mujoco-wind, or a TOML path)")
    if not args._config_multiple and len(names) > 1:
        raise UserError(f"this command takes one config, got {len(names)}: {names}")
    return names


def add_learning_arguments(p: argparse.ArgumentParser, *, out_default: str) -> None:
    """The flags ``reproduce`` and ``run`` share: budgets, backend and workers, output folder, seed, rerun, progress."""
    p.add_argument("--trials", type=int, help="trials per method (default: the config's learning.trials)")
    p.add_argument("--episodes", type=int, help="episodes per trial (default: the config's learning.episodes)")
    add_backend_arguments(p)
    # A plain string, not a Path: Path("") silently becomes the working directory.
    p.add_argument("--out", help=f"run folder (default: {out_default}); rerunning with the same folder resumes; with other inputs it first keeps the folder's files in superseded/<time>/")
    p.add_argument("--seed", type=int, help="root seed, a whole number >= 0 (default: the config's seed)")
    p.add_argument("--rerun", choices=("on", "off"), default="on", help="write a Rerun recording into the run folder (default on)")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--rerun-serve", action="store_true",
                      help="also serve to a web viewer on this machine (prints the address to open): each trial's progress "
                           "as it finishes, then the recording")
    live.add_argument("--rerun-connect", metavar="ADDR",
                      help="also stream to a running viewer (its proxy URL rerun+http://HOST:PORT/proxy, or a local port): "
                           "each trial's progress as it finishes, then the recording")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--hyper", choices=("each-tuned", "baseline", "both"), type=str,
                   help="the causal learners' hyperparameters: each its own tuned values, its baseline's, or both "
                        "(two summary blocks) (default: the config's learning.hyper)")


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    """Where the trials run: ``--backend``, ``--address``, ``--workers``."""
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="parallel processes of the local backend, or CPUs of a local Ray instance (default: all cores)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: spawned processes on this machine (default); ray: Ray tasks (pip install 'causalnav[ray]'). "
                        "Results are identical either way")
    p.add_argument("--address", metavar="ADDR",
                   help="with --backend ray: join a running cluster: auto (this machine joined it with `ray start`), its "
                        "HOST:PORT, or ray://HOST:10001 from a machine outside it; absent: start a local Ray with --workers CPUs")


def backend_of(args: argparse.Namespace):
    """The :class:`~causalnav.experiments.backends.Backend` the flags name.

    Raises:
        UserError: ``--address`` without ``--backend ray``, or a bad ``--workers``.
    """
    from causalnav.experiments.backends import Backend

    return Backend(args.backend, workers=args.workers, address=args.address)


def check_learning_arguments(args: argparse.Namespace) -> None:
    """Reject non-positive budgets, a negative seed, an unusable ``--out`` and an inconsistent backend with a one-line error, before any work."""
    from causalnav import argcheck
    from causalnav.experiments.config import MAX_TRIALS

    for flag, cap in (("trials", MAX_TRIALS), ("episodes", None), ("workers", 1024)):
        argcheck.positive(getattr(args, flag), f"--{flag}", cap)
    argcheck.seed(args.seed)
    argcheck.out_dir(args.out)
    backend_of(args)
    from causalnav.experiments.backends import check_reachable

    check_reachable(args.address)  # before any run folder: Ray itself retries an unreachable cluster for minutes
    if getattr(args, "hyper", None) is not None:
        args.hyper = args.hyper.replace("-", "_")  # the flag's spelling -> the config's


def run_dir(config_name: str, out: str | Path | None = None) -> Path:
    """``out`` if given (created if needed), else ``runs/out/<config>-<timestamp>/`` under the working directory.

    Raises:
        UserError: ``out`` exists and is not a folder, or cannot be created or written.
    """
    path = Path(out) if out is not None else default_output_root() / f"{config_name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {path}: exists and is not a folder; give a folder (new or from an earlier run to resume)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {path}: cannot create the folder ({exc.strerror}); give a writable folder") from None
    if not os.access(path, os.W_OK):
        raise UserError(f"--out {path}: the folder is not writable; give a writable folder")
    return path


def behaviour_floor_override(config, text: str):
    """The config with ``bounds.behaviour_floor`` from ``--behaviour-floor``, or a :class:`UserError` saying what it must be."""
    try:
        floor = float(text)
    except ValueError:
        raise UserError(f"--behaviour-floor must be a number in [0, 0.25] (every action's least probability under every "
                        f"context), got {text!r}") from None
    try:
        return dataclasses.replace(config, bounds=dataclasses.replace(config.bounds, behaviour_floor=floor))
    except ValueError as exc:
        raise UserError(f"--behaviour-floor {text}: {exc}") from None


def add_dataset_reading_arguments(p: argparse.ArgumentParser, *, with_dataset: bool) -> None:
    """``--ignore-columns`` and ``--cell-size``: how a user's own log is read (``bounds``, ``datasize``, ``floor-sensitivity``).

    Args:
        with_dataset: the command reads a dataset only with ``--dataset`` (the help says so).
    """
    scope = "with --dataset, " if with_dataset else ""
    p.add_argument("--ignore-columns", default=None, action="append", metavar="NAME,...",
                   help=f"({scope}a CSV) columns of your log that are no part of a record, left unread (a timestamp, an index column); "
                        "a comma-separated list, and the flag may be repeated; --ignore-columns '' leaves the column with an empty "
                        "name unread (the index column pandas writes by default)")
    p.add_argument("--cell-size", type=float, default=None, metavar="M",
                   help=f"({scope}positions in metres) metres per arena cell, to lift positions to cells round(position / M): "
                        "a CSV's x, y, next_x, next_y are then positions (without it, cells); a Minari dataset of positions "
                        "defaults to the config's mujoco.cell_size, else 1")


def dataset_reading(args: argparse.Namespace) -> dict:
    """The flags of :func:`add_dataset_reading_arguments`, checked, as the keywords of
    :func:`causalnav.experiments.dataset_io.load_records` (``ignore_columns``, ``cell_size``).

    Raises:
        UserError: the flags without a ``--dataset`` to read, or a cell size that is not a positive number.
    """
    if args.dataset is None and (args.ignore_columns is not None or args.cell_size is not None):
        raise UserError("--ignore-columns and --cell-size read a dataset of your own: add --dataset FILE")
    if args.cell_size is not None and not (args.cell_size > 0 and args.cell_size != float("inf")):
        raise UserError(f"--cell-size must be a positive number of metres, got {args.cell_size}")
    # Every --ignore-columns adds up. An empty item of a list (a trailing comma) names nothing, but a whole argument
    # that is empty ('') names the column with an empty name: the index column of pandas' to_csv.
    names: list[str] = []
    for given in args.ignore_columns or []:
        names += [""] if not given.strip() else [c for c in given.split(",") if c.strip()]
    return {"ignore_columns": names, "cell_size": args.cell_size}


def progress_bar(desc: str, total: int, *, show: bool, unit: str = "it", initial: int = 0):
    """The jobs' progress bar: a tqdm bar on stderr (stdout stays for results), as wide as the terminal, hidden unless ``show``."""
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit=unit, disable=not show, file=sys.stderr, dynamic_ncols=True)

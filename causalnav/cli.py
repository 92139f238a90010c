"""The ``causalnav`` command line: one subcommand per job, each defined in its own module."""

from __future__ import annotations

import argparse
import importlib
import sys

# Subcommand name -> module exposing ``register(subparsers)``; each module keeps heavy
# imports (MuJoCo, cvxpy, matplotlib, rerun) inside its entry function.
SUBCOMMANDS = {
    "tables": "causalnav.experiments.tables",
    "bounds": "causalnav.experiments.bounds_cli",  # also registers `collect`
    "reproduce": "causalnav.experiments.reproduce",
    "run": "causalnav.sim.run",
}


class UserError(Exception):
    """An error caused by the user's input, reported without a traceback."""


def add_learning_arguments(p: argparse.ArgumentParser, *, out_default: str) -> None:
    """The flags ``reproduce`` and ``run`` share: budgets, workers, output folder, seed, rerun, progress."""
    import os
    from pathlib import Path

    p.add_argument("--trials", type=int, help="trials per method (default: the config's learning.trials)")
    p.add_argument("--episodes", type=int, help="episodes per trial (default: the config's learning.episodes)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel processes (default: all cores)")
    p.add_argument("--out", type=Path, help=f"run folder (default: {out_default}); rerunning with the same folder resumes")
    p.add_argument("--seed", type=int, help="root seed (default: the config's seed)")
    p.add_argument("--rerun", choices=("on", "off"), default="on", help="write a Rerun recording into the run folder (default on)")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--rerun-serve", action="store_true",
                      help="also serve the recording to a web viewer on this machine while it is written (prints the address to open)")
    live.add_argument("--rerun-connect", metavar="ADDR",
                      help="also stream the recording to a running viewer: its proxy URL (rerun+http://HOST:PORT/proxy) or a local port")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def check_learning_arguments(args: argparse.Namespace) -> None:
    """Reject non-positive budgets with a one-line error."""
    for flag in ("trials", "episodes", "workers"):
        v = getattr(args, flag)
        if v is not None and v < 1:
            raise UserError(f"--{flag} must be a positive whole number, got {v}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="causalnav",
        description="Transfer reinforcement learning under hidden context: causal bounds, bound-constrained learners, and a MuJoCo testbed.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in SUBCOMMANDS.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:
                continue  # not built yet
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from causalnav.configio import ConfigError
    from causalnav.sim.gl import RenderingUnavailable  # no MuJoCo import
    from causalnav.tabular.dataset import DatasetError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, DatasetError, UserError, RenderingUnavailable) as exc:
        print(f"causalnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # Output piped into `head` and the like: not an error of ours.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"causalnav {args.command}: interrupted; finished results are kept, rerun with the same --out to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # Run through the imported module, so that its exception classes are the ones the
    # subcommands raise (under `python -m`, this file is also loaded as `__main__`).
    from causalnav import cli as _cli

    sys.exit(_cli.main())

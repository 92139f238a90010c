"""The ``causalnav`` command line: one subcommand per job, each defined in its own module."""

from __future__ import annotations

import argparse
import importlib
import sys

from causalnav.errors import UserError  # re-exported: subcommands raise cli.UserError

# Subcommand name -> module exposing ``register(subparsers)``; each module keeps heavy
# imports (MuJoCo, cvxpy, matplotlib, rerun) inside its entry function.
SUBCOMMANDS = {
    "tables": "causalnav.experiments.tables",
    "bounds": "causalnav.experiments.bounds_cli",  # also registers `collect`
    "reproduce": "causalnav.experiments.reproduce",
    "run": "causalnav.sim.run",
}


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (what is wrong, and where to look), exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_learning_arguments(p: argparse.ArgumentParser, *, out_default: str) -> None:
    """The flags ``reproduce`` and ``run`` share: budgets, workers, output folder, seed, rerun, progress."""
    import os

    p.add_argument("--trials", type=int, help="trials per method (default: the config's learning.trials)")
    p.add_argument("--episodes", type=int, help="episodes per trial (default: the config's learning.episodes)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel processes (default: all cores)")
    p.add_argument("--out", help=f"run folder (default: {out_default}); rerunning with the same folder resumes")
    p.add_argument("--seed", type=int, help="root seed (default: the config's seed)")
    p.add_argument("--rerun", choices=("on", "off"), default="on", help="write a Rerun recording into the run folder (default on)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def check_learning_arguments(args: argparse.Namespace) -> None:
    """Reject non-positive budgets, a negative seed and an unusable ``--out`` with a one-line error, before any work."""
    from causalnav import argcheck

    from causalnav.agents.config import MAX_TRIALS

    for flag, cap in (("trials", MAX_TRIALS), ("episodes", None), ("workers", 1024)):
        argcheck.positive(getattr(args, flag), f"--{flag}", cap)
    argcheck.seed(args.seed)
    argcheck.out_dir(args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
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
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a one-line usage error: a return code, so that main() can be called in-process
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args) or 0)
    except (ConfigError, DatasetError, UserError, RenderingUnavailable) as exc:
        print(f"causalnav {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # Output piped into `head` and the like: not an error of ours.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        # A file the user named could not be read or written (permissions, a full disk, a
        # folder where a file was expected): theirs to fix, so one line, not a traceback.
        where = f" {exc.filename}" if exc.filename else ""
        print(f"causalnav {args.command}: error: cannot use{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"causalnav {args.command}: interrupted; finished results are kept, rerun with the same --out to resume", file=sys.stderr)
        return 130


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    # Run through the imported module, so that its exception classes are the ones the
    # subcommands raise (under `python -m`, this file is also loaded as `__main__`).
    from causalnav import cli as _cli

    sys.exit(_cli.main())

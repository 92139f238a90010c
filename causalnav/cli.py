"""The ``causalnav`` command line: one subcommand per job, each defined in its own module of :mod:`causalnav.experiments`.

Every error a user can fix (a bad config, dataset, flag or rendering setup) is printed as
one line naming what is wrong, with exit code 2 and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import warnings

from causalnav.errors import InputWarning, UserError  # re-exported: subcommands raise cli.UserError

# Subcommand name -> module exposing ``register(subparsers)``; each module keeps heavy
# imports (MuJoCo, cvxpy, matplotlib, rerun) inside its entry function.
SUBCOMMANDS = {
    "tables": "causalnav.experiments.tables",
    "collect": "causalnav.experiments.collect",
    "bounds": "causalnav.experiments.bound_dataset",
    "reproduce": "causalnav.experiments.reproduce",
    "run": "causalnav.experiments.simulate",
    "datasize": "causalnav.experiments.datasize",
    "sweep": "causalnav.experiments.sweep",
    "floor-sensitivity": "causalnav.experiments.floor_sensitivity",
}


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C, so that the run stops its workers and releases its folder."""


_terminated = threading.Event()  # set on SIGTERM: some libraries (Ray) re-raise a plain KeyboardInterrupt


def _on_sigterm(signum, frame) -> None:
    # A second SIGTERM during the clean-up ends the process at once (the workers then
    # notice their parent is gone and exit by themselves).
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _terminated.set()
    _stop_requested().set()
    raise Terminated()


def _on_sigint(signum, frame) -> None:
    # Python's own Ctrl-C, plus a flag that the waits on workers look at: the exception alone
    # is lost if it is raised inside a finaliser, and the run would then finish every trial.
    _stop_requested().set()
    raise KeyboardInterrupt


def _stop_requested() -> threading.Event:
    from causalnav.experiments.backends import stop_requested

    return stop_requested


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (what is wrong, and where to look), exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="causalnav",
        description="Transfer reinforcement learning under hidden context: causal bounds, bound-constrained learners, and a MuJoCo testbed.",
    )
    from causalnav import __version__

    parser.add_argument("--version", action="version", version=f"causalnav {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in SUBCOMMANDS.values():
        importlib.import_module(module).register(sub)
    return parser


def user_errors() -> tuple[type[BaseException], ...]:
    """The exception classes reported as one line (exit code 2) rather than a traceback."""
    from causalnav.configio import ConfigError
    from causalnav.sim.gl import RenderingUnavailable  # no MuJoCo import
    from causalnav.tabular.dataset import DatasetError

    return (ConfigError, DatasetError, UserError, RenderingUnavailable)


def main(argv: list[str] | None = None) -> int:
    errors = user_errors()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a one-line usage error: a return code, so that main() can be called in-process
        return exc.code if isinstance(exc.code, int) else 2
    _terminated.clear()
    _stop_requested().clear()
    previous, previous_int = None, None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        # Only in place of Python's default: a shell's background job ignores Ctrl-C, and so must we.
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            previous_int = signal.signal(signal.SIGINT, _on_sigint)
    try:
        return _run(args, errors)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)
        _stop_requested().clear()  # a later call in this process (a notebook's, a test's) starts unstopped


def _run(args: argparse.Namespace, errors: tuple[type[BaseException], ...]) -> int:
    try:
        with warnings.catch_warnings():  # restores the caller's showwarning, for main() called in-process
            warnings.showwarning = _one_line_input_warnings(args.command, warnings.showwarning)
            return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:
        return _stopped(args, exc)
    except Exception as exc:
        # An error raised while the run was stopping after Ctrl-C or SIGTERM (a pool's pipe closing
        # under it, say) is the interrupt's consequence: report the interrupt, not the error. A
        # BrokenPipeError taken for `| head` closing stdout made such a run exit 0, silently.
        interrupt = _interrupt_behind(exc)
        if interrupt is not None:
            return _stopped(args, interrupt)
        return _report(args, exc, errors)


def _one_line_input_warnings(command: str, show):
    """A ``warnings.showwarning`` that prints an :class:`InputWarning` as one line naming the command, and leaves the
    rest to ``show`` (a library's own warnings keep their file and line, which its maintainers need)."""

    def showwarning(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, InputWarning):
            print(f"causalnav {command}: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    return showwarning


def _interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt (Ctrl-C, or :class:`Terminated`) that ``exc`` was raised while handling, if any."""
    seen: set[int] = set()
    e = exc.__context__
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__context__
    return None


def _stopped(args: argparse.Namespace, exc: KeyboardInterrupt) -> int:
    term = isinstance(exc, Terminated) or _terminated.is_set()
    print(f"causalnav {args.command}: {'terminated' if term else 'interrupted'}; finished results are kept, rerun with the same "
          "--out to resume", file=sys.stderr)
    return 128 + int(signal.SIGTERM if term else signal.SIGINT)


def _report(args: argparse.Namespace, exc: Exception, errors: tuple[type[BaseException], ...]) -> int:
    """A user's error as one line (exit 2); output piped into a reader that closed, exit 0; anything else re-raised."""
    if isinstance(exc, errors):
        print(f"causalnav {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    if isinstance(exc, BrokenPipeError):
        # Output piped into `head` and the like: not an error of ours.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    if isinstance(exc, OSError):
        # A file the user named could not be read or written (permissions, a full disk, a
        # folder where a file was expected): theirs to fix, so one line, not a traceback.
        where = f" {exc.filename}" if exc.filename else ""
        print(f"causalnav {args.command}: error: cannot use{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    raise exc


def entry() -> None:
    """The ``causalnav`` program (console script and ``python -m causalnav``): :func:`main`, then exit.

    After Ctrl-C or SIGTERM the run has already stopped its workers and kept its finished
    results; the interpreter's own shutdown can then still block on a process pool's feeder
    thread writing to a worker that is gone (seen once, in a fresh-clone CI run under load), so
    an interrupted run leaves at once, its output flushed.
    """
    code = main()
    if code in (128 + int(signal.SIGINT), 128 + int(signal.SIGTERM)):
        from causalnav.experiments.backends import release_before_exit

        release_before_exit()  # the worker pool's semaphores, which os._exit would leave to the resource tracker
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe or stream: nothing left to say
                pass
        os._exit(code)
    sys.exit(code)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    # Run through the imported module, so that its exception classes are the ones the
    # subcommands raise (under `python -m`, this file is also loaded as `__main__`).
    from causalnav import cli as _cli

    sys.exit(_cli.main())

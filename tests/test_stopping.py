"""Runs that stop cleanly: SIGTERM leaves no process behind, Ctrl-C stops at once, one run per --out, broken trial files are recomputed.

The signal tests start ``python -m causalnav reproduce`` in its own session with a budget of
about 40 s, wait until its pool of workers is up, signal it and then look in /proc for
any process it started. They assert what happened (no survivor, the run ended before its
trials did), never a wall-clock time; the measured exit times are printed (``pytest -s``).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.runlock import FolderInUse, run_lock
from causalnav.experiments.trials import MEASURE, load_finished, run_trials

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc (Linux)")

#: 6 trials of 4 learners plus the noise floor, 60,000 episodes each: long enough that a signal sent once the first trial is
#: written finds most of them unfinished, even on a quiet machine (4,000 episodes let all 30 finish first). Each learner
#: with its own values only (--hyper each-tuned): the shipped "both" would add 2 x 6 trials that TOTAL_TRIALS does not count.
LONG = ["reproduce", "paper-transition", "--trials", "6", "--episodes", "60000", "--workers", "2", "--rerun", "off", "--no-progress",
        "--hyper", "each-tuned"]
TOTAL_TRIALS = 6 * 5


def _processes() -> dict[int, tuple[str, int, str]]:
    """pid -> (state, parent pid, command line) of every process."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # the command name may contain spaces
        out[int(d)] = (fields[0], int(fields[1]), cmd)
    return out


def _descendants(pid: int) -> list[int]:
    procs = _processes()
    found, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [q for q, (_, ppid, _) in procs.items() if ppid == p]
        found += kids
        frontier += kids
    return found


def _alive(pids: list[int]) -> list[int]:
    """The pids still running (a zombie has exited: only its parent's bookkeeping is left)."""
    procs = _processes()
    return [p for p in pids if p in procs and procs[p][0] != "Z"]


def _as_from_a_terminal() -> None:
    """Give the child Ctrl-C's default disposition, as a job started from an interactive shell has.

    A test run started in the background of a non-interactive shell (``pytest ... &``, ``nohup``) has
    SIGINT ignored, and its children inherit that; Python then installs no KeyboardInterrupt handler,
    and the command line deliberately keeps an inherited ignore (a background job keeps ignoring Ctrl-C,
    see test_the_command_line_takes_ctrl_c_only_where_python_would_and_gives_it_back). That was the
    "run that ignored Ctrl-C" of earlier full-suite runs: every thread's SigIgn mask had SIGINT set.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(out: Path) -> tuple[subprocess.Popen, list[int]]:
    """The long run, in its own session (its own process group, as a shell job is), once its two workers are up."""
    proc = subprocess.Popen([sys.executable, "-m", "causalnav", *LONG, "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_as_from_a_terminal)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        procs = _processes()
        workers = [q for q in _descendants(proc.pid) if "spawn_main" in procs.get(q, ("", 0, ""))[2]]
        if len(workers) >= 2:
            time.sleep(2.0)  # let the workers import and start their first trials
            return proc, _descendants(proc.pid)
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before its pool started: {proc.communicate()[1]}")
        time.sleep(0.2)
    proc.kill()
    raise AssertionError("the pool did not start within 180 s")


def _finished_trials(out: Path) -> int:
    return len(list((out / "trials").rglob("trial-*.npz")))


def _signal_state(pid: int) -> str:
    """Each thread's blocked, ignored and caught signal masks (hex, from /proc), for a failure message."""
    rows = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("*")):
        try:
            lines = (task / "status").read_text().splitlines()
        except OSError:
            continue
        keep = {k: v.strip() for k, v in (ln.split(":", 1) for ln in lines if ln.startswith(("Name", "SigBlk", "SigIgn", "SigCgt")))}
        rows.append(f"{task.name} {keep}")
    return "; ".join(rows)


def _reap(proc: subprocess.Popen, children: list[int]) -> None:
    # Only if a test failed: never leave our own processes running.
    for p in _alive([proc.pid, *children]):
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_sigterm_stops_every_worker_and_releases_the_folder(tmp_path):
    out = tmp_path / "run"
    proc, children = _start(out)
    try:
        assert len(children) >= 3  # two workers and the resource tracker
        # A second run on the same folder refuses, naming the first's process.
        second = subprocess.run([sys.executable, "-m", "causalnav", *LONG, "--out", str(out)], capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stderr
        assert "Traceback" not in second.stderr and len(second.stderr.strip().splitlines()) == 1
        assert f"pid {proc.pid}" in second.stderr and "in use by another run" in second.stderr

        # Signal the run in its steady state (waiting on its workers' results), as a user's kill would find it.
        steady = time.monotonic() + 60
        while _finished_trials(out) < 1 and time.monotonic() < steady:
            time.sleep(0.05)
        t = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)  # the pipes close only when every process holding them has exited
        took = time.monotonic() - t
        assert proc.returncode == 128 + signal.SIGTERM, err
        assert "terminated" in err and "Traceback" not in err
        assert "leaked semaphore" not in err, err  # the pool's semaphores are freed, not left to the resource tracker
        deadline = time.monotonic() + 10
        while _alive(children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _alive(children) == [], f"processes left behind: {[(p, _processes().get(p)) for p in _alive(children)]}"
        print(f"\nSIGTERM: exit after {took:.2f} s, {_finished_trials(out)} of {TOTAL_TRIALS} trials written, no process left")
        assert _finished_trials(out) < TOTAL_TRIALS

        with (out / ".lock").open("a") as fh:  # released: this process can take it
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        _reap(proc, children)


def test_a_run_that_leaves_by_os_exit_frees_its_pools_semaphores():
    """After 'causalnav run: terminated' the resource tracker said 'There appear to be 5 leaked semaphore objects':
    an interrupted run leaves by os._exit (cli.entry), which skips the finalisers that unlink a pool's semaphores.
    A pool stopped as the run stops it, then os._exit as entry() does: nothing left for the tracker."""
    code = (
        "import os, time\n"
        "from causalnav.experiments import backends\n"
        "from causalnav.experiments.backends import Backend, run_tasks, stop_requested\n"
        "import threading\n"
        "threading.Timer(3.0, stop_requested.set).start()\n"
        "try:\n"
        "    run_tasks(time.sleep, [30, 30, 30], backend=Backend('local', workers=2))\n"
        "except KeyboardInterrupt:\n"
        "    print('stopped', flush=True)\n"
        "backends.release_before_exit()\n"
        "os._exit(143)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 143 and proc.stdout.strip() == "stopped", proc.stderr
    assert "leaked" not in proc.stderr, proc.stderr


def test_ctrl_c_stops_the_run_before_its_submitted_trials_finish(tmp_path):
    out = tmp_path / "run"
    proc, children = _start(out)
    try:
        masks = _signal_state(proc.pid)
        t = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends on Ctrl-C: the whole process group
        out_text, err = proc.communicate(timeout=60)
        took = time.monotonic() - t
        # Exit 0 here means the run ignored the signal and finished: say how far it got and how its threads took
        # signals (a SigIgn mask with bit 2 set, SIGINT, is an inherited ignore; see _as_from_a_terminal).
        assert proc.returncode == 128 + signal.SIGINT, (f"exit {proc.returncode} {took:.1f} s after SIGINT, "
                                                         f"{_finished_trials(out)} trial files; stderr {err!r}; "
                                                         f"stdout tail {out_text[-300:]!r}; signal masks {masks}")
        assert "interrupted" in err and "Traceback" not in err  # the workers ignore Ctrl-C: no traceback from them either
        written = _finished_trials(out)
        print(f"\nCtrl-C: exit after {took:.2f} s, {written} of {TOTAL_TRIALS} trials written")
        assert written < TOTAL_TRIALS  # stopped, not drained
        deadline = time.monotonic() + 10
        while _alive(children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _alive(children) == []
    finally:
        _reap(proc, children)


def test_the_lock_names_its_holder_and_is_released_on_exit(tmp_path):
    with run_lock(tmp_path) as path:
        assert f"pid {os.getpid()}" in path.read_text()
        # Another process (flock locks belong to open files, so a child is another holder).
        code = ("import sys; from causalnav.experiments.runlock import run_lock\n"
                f"try:\n    run_lock({str(tmp_path)!r}).__enter__()\nexcept Exception as e:\n    print(type(e).__name__, e); sys.exit(3)\n")
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 3 and "FolderInUse" in proc.stdout and f"pid {os.getpid()}" in proc.stdout
    with run_lock(tmp_path):  # released on exit of the block: taken again
        pass
    assert (tmp_path / ".lock").read_text() == ""


def test_the_lock_refuses_a_second_holder_in_one_process(tmp_path):
    with run_lock(tmp_path):
        with pytest.raises(FolderInUse, match="in use by another run"):
            with run_lock(tmp_path):
                pass


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage"])
def test_a_broken_trial_file_is_recomputed(tmp_path, damage):
    (run,) = prepare(["paper-reward"], trials=1, episodes=15, seed=None)
    (spec,) = make_specs(run, ["cbc_q"], trials=1, purpose=MEASURE, out=tmp_path)
    (first,) = run_trials([spec], workers=1, desc="", show_progress=False)
    path = Path(spec.path)
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "empty": b"", "garbage": b"not a zip file"}[damage])
    assert load_finished(path, spec.fingerprint()) is None
    (again,) = run_trials([spec], workers=1, desc="", show_progress=False)
    for k in first:
        np.testing.assert_array_equal(first[k], again[k])
    assert load_finished(path, spec.fingerprint()) is not None  # rewritten whole


def _raise_while_stopping(interrupt: KeyboardInterrupt, error: Exception):
    def run(args):
        try:
            raise interrupt
        except KeyboardInterrupt:
            raise error  # noqa: B904  (implicit chaining, as a pool's closed pipe raises while the run stops its workers)

    return run


@pytest.mark.parametrize("interrupt,code,word", [(KeyboardInterrupt(), 130, "interrupted"), (None, 143, "terminated")])
@pytest.mark.parametrize("error", [BrokenPipeError(32, "Broken pipe"), OSError(9, "Bad file descriptor"), RuntimeError("queue closed")])
def test_an_error_raised_while_a_run_stops_reports_the_interrupt_not_success(capsys, interrupt, code, word, error):
    # Seen once in a fresh-clone CI run: Ctrl-C, then a BrokenPipeError from the pool during the stop, which the
    # command line took for `| head` closing stdout, so the interrupted run exited 0 and said nothing.
    import argparse

    from causalnav.cli import Terminated, _run, user_errors

    args = argparse.Namespace(command="reproduce", func=_raise_while_stopping(interrupt or Terminated(), error))
    assert _run(args, user_errors()) == code
    assert word in capsys.readouterr().err


def test_a_closed_stdout_without_an_interrupt_is_still_not_an_error(tmp_path, monkeypatch, capsys):
    import argparse

    from causalnav.cli import _run, user_errors

    def run(args):
        raise BrokenPipeError(32, "Broken pipe")

    with open(tmp_path / "stdout", "w") as out:  # _run points the stdout's descriptor at /dev/null, as after `| head`
        with monkeypatch.context() as m:  # restored before the file closes (pytest -s writes to sys.stdout)
            m.setattr(sys, "stdout", out)
            assert _run(argparse.Namespace(command="tables", func=run), user_errors()) == 0
    assert capsys.readouterr().err == ""


def test_a_stop_request_whose_exception_was_lost_still_stops_the_pool():
    # A Ctrl-C handler that ran, but whose KeyboardInterrupt Python dropped (raised inside a finaliser, say):
    # the flag it set must still stop the pool, not let it drain tasks that would take a minute.
    import multiprocessing

    from causalnav.experiments.backends import Backend, run_tasks, stop_requested

    finished = []
    timer = threading.Timer(1.0, stop_requested.set)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_tasks(time.sleep, [30.0, 30.0, 30.0, 0.0], backend=Backend("local", workers=2),
                      on_result=lambda i, r: finished.append(i))
    finally:
        timer.cancel()
        stop_requested.clear()
    assert 0 not in finished and 1 not in finished  # the two long tasks were stopped, not awaited
    # From the process table: multiprocessing's own bookkeeping can call a process that the pool reaped alive.
    assert _alive([p.pid for p in multiprocessing.active_children()]) == []


@pytest.mark.parametrize("before", ["default", "ignored"])
def test_the_command_line_takes_ctrl_c_only_where_python_would_and_gives_it_back(monkeypatch, before):
    # A shell starts a background job with Ctrl-C ignored: the run must not take it back.
    import argparse

    from causalnav import cli
    from causalnav.experiments.backends import stop_requested

    seen = {}

    def job(args):
        seen["handler"] = signal.getsignal(signal.SIGINT)
        stop_requested.set()  # as a Ctrl-C in the job would leave it
        return 0

    parser = argparse.ArgumentParser()
    parser.set_defaults(func=job, command="job")
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    start = signal.default_int_handler if before == "default" else signal.SIG_IGN
    old = signal.signal(signal.SIGINT, start)
    try:
        assert cli.main([]) == 0
        assert signal.getsignal(signal.SIGINT) is start  # given back
    finally:
        signal.signal(signal.SIGINT, old)
    assert seen["handler"] is (cli._on_sigint if before == "default" else signal.SIG_IGN)
    assert not stop_requested.is_set()  # a later call in this process starts unstopped

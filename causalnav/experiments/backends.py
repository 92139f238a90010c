"""Where tasks run: this process, spawned processes on this machine (``local``), or Ray (``ray``: a local instance or a cluster).

:func:`run_tasks` maps a picklable top-level function over items and hands each result
to a callback in this process as soon as it arrives (the trial runner writes its files
there, so a result lives only in the process that owns the output folder, whichever
machine computed it). Which backend ran a task changes nothing in its result: every
task carries its own seeds.

Stopping: on Ctrl-C, SIGTERM (turned into an exception by the command line, which also
sets :data:`stop_requested`, looked at between results) or any error, the tasks not yet
started are cancelled and the running ones are stopped at once (the pool's processes are terminated, Ray tasks cancelled and a Ray instance
started here shut down), so nothing outlives the command. Pool workers ignore Ctrl-C
(the main process decides) and exit by themselves if the main process disappears
without cleaning up (``kill -9``).
"""

from __future__ import annotations

import copy
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal

from causalnav.errors import UserError

BACKENDS = ("local", "ray")

#: How often a pool worker checks that its parent process is still there (seconds).
PARENT_POLL_SECONDS = 0.5
#: How long stopped workers get to exit before they are killed (seconds).
STOP_GRACE_SECONDS = 2.0
#: How often a wait on workers' results looks at :data:`stop_requested` (seconds).
STOP_POLL_SECONDS = 0.25

stop_requested = threading.Event()
"""Set by the command line's Ctrl-C and SIGTERM handlers before they raise.

The waits on workers' results look at it between results, so an interrupt whose exception
Python could not deliver (raised inside a finaliser, say, where it is printed and dropped)
still stops the run instead of letting it drain every submitted task.
"""


def _check_stop() -> None:
    if stop_requested.is_set():
        raise KeyboardInterrupt("stop requested (Ctrl-C or SIGTERM)")


@dataclass(frozen=True)
class Backend:
    """Where tasks run.

    Attributes:
        kind: ``local`` (this process for one worker, else a pool of spawned processes) or ``ray``.
        workers: processes of the local pool, or CPUs of a Ray instance started here.
        address: for ``ray``: ``auto`` (the cluster this machine joined with ``ray start``),
            ``HOST:PORT`` (a cluster's GCS address, from a machine that is one of its nodes) or
            ``ray://HOST:PORT`` (Ray Client, from any machine); None starts a local Ray with ``workers`` CPUs.
    """

    kind: Literal["local", "ray"] = "local"
    workers: int = 1
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise UserError(f"--backend {self.kind!r}: choose one of {', '.join(BACKENDS)}")
        if self.workers < 1:
            raise UserError(f"--workers must be a positive whole number, got {self.workers}")
        if self.address is not None and self.kind != "ray":
            raise UserError("--address joins a Ray cluster; give it with --backend ray")

    def describe(self) -> str:
        """A short description for logs, e.g. ``ray (local instance, 2 CPUs)``."""
        if self.kind == "local":
            return f"local ({self.workers} process{'es' if self.workers > 1 else ''})"
        return f"ray ({'local instance, ' + str(self.workers) + ' CPUs' if self.address is None else self.address})"


@contextmanager
def session(backend: Backend) -> Iterator[None]:
    """Keep one Ray connection (or local instance) open over several :func:`run_tasks` calls; nothing for ``local``.

    A job with several stages (a sweep's points, then its trials) then starts or joins Ray once.
    """
    if backend.kind != "ray":
        yield
        return
    ray = _import_ray()
    if ray.is_initialized():
        yield
        return
    _ray_init(ray, backend)
    try:
        yield
    finally:
        ray.shutdown()


def run_tasks(fn: Callable[[Any], Any], items: Sequence[Any], *, backend: Backend,
              on_result: Callable[[int, Any], None] | None = None, progress: Callable[[], None] | None = None) -> list[Any]:
    """``[fn(x) for x in items]``, computed where ``backend`` says; results in the order of ``items``.

    Args:
        fn: a picklable top-level function (it runs in other processes or on other machines).
        items: its arguments, each picklable.
        backend: where to run.
        on_result: called in this process with ``(index, result)`` as each task finishes.
        progress: called once per finished task (a progress bar's update).

    Raises:
        UserError: ``ray`` is not installed, or the cluster cannot be reached.
    """
    results: list[Any] = [None] * len(items)

    def done(i: int, r: Any) -> None:
        results[i] = r
        if on_result is not None:
            on_result(i, r)
        if progress is not None:
            progress()

    if not items:
        return results
    if backend.kind == "ray":
        _ray_map(fn, items, backend, done)
    elif backend.workers <= 1 or len(items) <= 1:
        for i, x in enumerate(items):
            done(i, fn(x))
            _check_stop()
    else:
        _pool_map(fn, items, min(backend.workers, len(items)), done)
    return results


# ---------------------------------------------------------------------------- local pool


def _worker_init(parent_pid: int) -> None:
    """Pool worker set-up: leave Ctrl-C to the main process, and exit if it is gone."""
    # Ctrl-C reaches the whole process group; the main process then stops the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_without_parent, args=(parent_pid,), daemon=True, name="causalnav-parent-watch").start()


def _exit_without_parent(parent_pid: int) -> None:
    # A main process killed without cleanup (SIGKILL, a crash) leaves its workers to init;
    # they notice the new parent and exit instead of computing for nobody.
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_SECONDS)
    os._exit(1)


def _pool_map(fn: Callable[[Any], Any], items: Sequence[Any], workers: int, done: Callable[[int, Any], None]) -> None:
    import multiprocessing
    import queue
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")  # fork is unsafe with threads and absent on some platforms
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),))
    try:
        # Results in the order they finish, through a queue that the pool's callbacks fill: the wait on it
        # wakes every STOP_POLL_SECONDS to look at stop_requested, at a cost per result, not per pending task.
        finished: queue.SimpleQueue = queue.SimpleQueue()
        futures = {}
        for i, x in enumerate(items):
            fut = pool.submit(fn, x)
            futures[fut] = i
            fut.add_done_callback(finished.put)
        for _ in range(len(futures)):
            while True:
                _check_stop()
                try:
                    fut = finished.get(timeout=STOP_POLL_SECONDS)
                    break
                except queue.Empty:
                    continue
            done(futures[fut], fut.result())
        _check_stop()
    except BaseException:
        try:
            _stop_pool(pool)
        except Exception:  # noqa: BLE001  (the pool's own pipes may close under the stop: the first error is the one to report)
            pass
        raise
    pool.shutdown(wait=True)


def _stop_pool(pool: Any) -> None:
    """Cancel what has not started and stop the running workers now, not after every submitted task."""
    # ProcessPoolExecutor.shutdown(cancel_futures=True) still waits for the running tasks
    # and cannot stop them; Python 3.14 adds terminate_workers(). Until then, terminate
    # the processes it holds (taken before shutdown, which forgets them).
    procs = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    try:
        pool.shutdown(wait=False, cancel_futures=True)
    except (OSError, ValueError):
        pass  # its manager thread already closed its wake-up pipe; the processes are stopped below all the same
    for p in procs:
        if _running(p):
            p.terminate()
    deadline = time.monotonic() + STOP_GRACE_SECONDS
    for p in procs:
        while _running(p) and time.monotonic() < deadline:
            p.join(0.05)
        if _running(p):
            p.kill()
            p.join(1.0)
    # shutdown(wait=False) left the queues to the pool's manager thread, which ends once it sees the workers gone. Wait
    # for it (bounded): its queues are then freed in this thread, not in that one while this process leaves by
    # os._exit, which cut a semaphore's unlinking short and left it to the resource tracker ("leaked semaphore").
    if manager is not None and manager.is_alive():
        manager.join(STOP_GRACE_SECONDS)


def release_before_exit() -> None:
    """Free the named semaphores of the pools this process made, for a process that leaves by ``os._exit``.

    A spawn-context pool's queues hold five named POSIX semaphores, unlinked by finalisers that run when they
    are collected or at the interpreter's exit. An interrupted run leaves by ``os._exit`` (:func:`causalnav.cli.entry`
    says why), which runs neither: the semaphores stayed until the resource tracker removed them, with "There appear to
    be 5 leaked semaphore objects" on stderr. This runs the finalisers the interpreter's exit would run first (those
    with an exit priority of 0 or more: the semaphores' unlinking, a queue's closing), none of which waits on a
    worker or a feeder thread; the ones that join threads (negative priority) stay unrun.
    """
    if "multiprocessing.util" not in sys.modules:
        return  # no pool was made
    from multiprocessing import util

    run = getattr(util, "_run_finalizers", None)  # the stdlib's own exit step (multiprocessing.util._exit_function)
    if run is not None:
        try:
            run(0)
        except Exception:  # noqa: BLE001  (a process on its way out: a finaliser that fails leaves what the tracker cleans)
            pass


def _running(p: Any) -> bool:
    """Whether a pool process still runs.

    ``Process.is_alive()`` alone can say yes for ever about a process that has exited: the
    pool's own manager thread may reap it first, and the second reaper's ``waitpid`` then
    fails, which ``multiprocessing`` reads as "not started yet" (measured: 3 of 8 stops).
    """
    if not p.is_alive():
        return False
    try:
        os.kill(p.pid, 0)  # reaped: no such process
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ---------------------------------------------------------------------------- Ray


def _import_ray():
    try:
        import ray
    except ImportError:
        raise UserError("--backend ray needs the ray package: pip install 'causalnav[ray]'") from None
    return ray


def _ray_map(fn: Callable[[Any], Any], items: Sequence[Any], backend: Backend, done: Callable[[int, Any], None]) -> None:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        _ray_init(ray, backend)
        started = True
    pending: dict[Any, int] = {}
    try:
        remote = ray.remote(num_cpus=1)(fn)
        pending = {remote.remote(x): i for i, x in enumerate(items)}
        while pending:
            # A short timeout keeps Ctrl-C responsive and takes every result that is ready.
            ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0.2, fetch_local=True)
            for ref in ready:
                i = pending.pop(ref)
                try:
                    # A copy: ray.get's arrays may be views of the object store's shared memory,
                    # which is reused once this driver lets go of the object (or shuts Ray down).
                    value = copy.deepcopy(ray.get(ref))
                except ray.exceptions.RayTaskError as exc:
                    raise exc.as_instanceof_cause() from None  # the task's own error, not Ray's wrapper
                done(i, value)
            _check_stop()
    except BaseException:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001  (a task finishing meanwhile cannot be cancelled; nothing to do)
                pass
        raise
    finally:
        if started:
            ray.shutdown()


def check_reachable(address: str | None, *, timeout: float = 5.0) -> None:
    """Fail fast when nothing answers at a ``HOST:PORT`` or ``ray://HOST:PORT`` address (``auto`` and a local
    instance are not probed): Ray itself retries an unreachable cluster for minutes before it gives up.

    Raises:
        UserError: the address has no port, or a TCP connection to it is refused or times out.
    """
    import socket

    if address is None or address == "auto":
        return
    hostport = address.removeprefix("ray://")
    if address.startswith("ray://") and not hostport.rpartition(":")[2].isdigit():
        hostport += ":10001"  # the Ray Client's default port
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise UserError(f"--address {address}: expected auto, HOST:PORT (the head's GCS address, usually port 6379) or "
                        "ray://HOST:10001")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or type(exc).__name__).lower()
        raise UserError(f"--address {address}: nothing answers at {host}:{port} ({why}); start the cluster with "
                        "`ray start --head` and give its address, `auto` on one of its nodes, or ray://HOST:10001 "
                        "from another machine") from None


def _token_hint(address: str | None) -> str:
    """What to add to a failed Ray Client connection when this side sends no token.

    A Ray Client that sends no token to a cluster that wants one only times out (measured
    with Ray 2.60, whose ``ray start`` turns token authentication on): ``RAY_AUTH_TOKEN``
    alone is not sent; the client also needs ``RAY_AUTH_MODE=token``.
    """
    if not (address or "").startswith("ray://") or os.environ.get("RAY_AUTH_MODE") == "token":
        return ""
    return ("; if the cluster uses token authentication (Ray 2.59 and later turn it on), set RAY_AUTH_MODE=token and "
            "RAY_AUTH_TOKEN (`ray get-auth-token` on the head) before the command")


def _ray_init(ray: Any, backend: Backend) -> None:
    import logging

    kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING, "log_to_driver": True}
    if backend.address is None:
        # A local instance of our own: no usage-statistics upload from a machine that may have no network.
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        kwargs.update(address="local", num_cpus=backend.workers)  # "local": a new instance even if `ray start` runs here
    else:
        kwargs["address"] = backend.address
    handler = signal.getsignal(signal.SIGTERM)
    try:
        ray.init(**kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise UserError(f"--address {backend.address}: cannot join the Ray cluster ({str(exc).splitlines()[0]}); "
                        "start it with `ray start --head` and give its address, `auto` on one of its nodes, "
                        "or ray://HOST:10001 from another machine" + _token_hint(backend.address)) from None
    finally:
        # ray.init replaces the driver's SIGTERM handler; keep ours (it stops the run cleanly).
        if threading.current_thread() is threading.main_thread() and handler is not None:
            signal.signal(signal.SIGTERM, handler)
    print(f"ray: {'started a local instance with ' + str(backend.workers) + ' CPUs' if backend.address is None else 'joined ' + backend.address}",
          file=sys.stderr)

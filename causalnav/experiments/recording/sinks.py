"""Where a recording goes: its ``.rrd``, written atomically (:func:`open_recording`), and while it is written a live viewer, served here or connected to (:class:`LiveViewing`)."""

from __future__ import annotations

import atexit
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from causalnav.experiments.recording.layout import Split, blueprint

_VIEWER_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")  # what rerun's GrpcSink accepts


@dataclass(frozen=True)
class LiveViewing:
    """Where a recording goes while it is written, besides its file.

    Attributes:
        serve: host a web viewer on this machine (rerun's ``--serve-web`` proxy, started once
            per process and stopped when it exits); open the printed address in a browser.
        connect: the address of a running viewer's proxy, e.g. ``rerun+http://127.0.0.1:9876/proxy``
            (what ``rerun`` prints when started with no arguments), or a bare port.
        web_port: the web viewer's HTTP port (serve mode).
        grpc_port: the proxy's gRPC port (serve mode).
        bind: the address the served viewer listens on (serve mode; 127.0.0.1: this machine only).
    """

    serve: bool = False
    connect: str | None = None
    web_port: int = 9090
    grpc_port: int = 9876
    bind: str = "127.0.0.1"

    def __post_init__(self) -> None:
        if self.serve and self.connect:
            raise ValueError("serve and connect are exclusive: serve starts a viewer, connect streams to a running one")
        c = None if self.connect is None else str(self.connect)
        if c is not None and not (c.isdigit() and 0 < int(c) < 65536) and not c.startswith(_VIEWER_SCHEMES):
            raise _bad_address(c)
        if c is not None and not c.isdigit():
            _host_and_port(c)  # a URL whose port is no port (99999, abc): the same one line, not urllib's ValueError

    @classmethod
    def from_flags(cls, serve: bool = False, connect: str | None = None) -> LiveViewing | None:
        """From the ``--rerun-serve`` / ``--rerun-connect ADDR`` flags; None when neither is given.

        Raises:
            UserError: ``ADDR`` is not a viewer address, or nothing listens there (checked
                before the job starts, not after its last trial).
        """
        if not serve and not connect:
            return None
        live = cls(serve=serve, connect=connect)
        if connect:
            live.check_listening()
        elif (live.grpc_port, live.web_port) not in _SERVED:
            live.check_ports_free()
        return live

    def check_ports_free(self) -> None:
        """Raise a :class:`UserError` if the served viewer's gRPC or web port is taken (a viewer already running, say)."""
        from causalnav.errors import UserError

        for port, what in ((self.grpc_port, "gRPC"), (self.web_port, "web viewer")):
            with socket.socket() as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a server binds: a closed port in TIME_WAIT is free
                try:
                    s.bind((self.bind, port))
                except OSError as exc:
                    raise UserError(f"--rerun-serve: port {port} ({what}) on {self.bind} is in use ({exc.strerror or exc}); if a "
                                    f"rerun viewer runs there, stream to it with --rerun-connect {self.grpc_port}, else free the "
                                    "port") from None

    def check_listening(self, timeout: float = 3.0) -> None:
        """Raise a :class:`UserError` if nothing accepts a connection at the viewer's host and port."""
        from causalnav.errors import UserError

        host, port = _host_and_port(self.url())
        try:
            socket.create_connection((host, port), timeout=timeout).close()
        except OSError as exc:
            raise UserError(f"--rerun-connect {self.connect}: no rerun viewer listens at {host}:{port} ({exc.strerror or exc}); "
                            "start one with `rerun` (it prints its address), or use --rerun-serve, or drop the flag") from None

    def url(self) -> str:
        """The gRPC URL the recording streams to."""
        if self.serve:
            return f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"
        c = str(self.connect)
        return f"rerun+http://127.0.0.1:{int(c)}/proxy" if c.isdigit() else c


def _bad_address(given: str, why: str = ""):
    """The one-line refusal of a ``--rerun-connect`` value that is no viewer address (a :class:`UserError`)."""
    from causalnav.errors import UserError

    return UserError(f"--rerun-connect {given!r}{': ' + why if why else ''}: give a running viewer's proxy URL, e.g. "
                     "rerun+http://127.0.0.1:9876/proxy (what `rerun` prints when it starts), or its local port, e.g. 9876")


def _host_and_port(url: str) -> tuple[str, int]:
    """The host and port of a viewer URL (``rerun+http://HOST:PORT/proxy`` or ``rerun://HOST:PORT``; defaults 127.0.0.1, 9876).

    Raises:
        UserError: the port is not a whole number from 1 to 65535.
    """
    from urllib.parse import urlsplit

    where = urlsplit(url.removeprefix("rerun+"))
    try:
        port = where.port  # urllib checks the port only when it is read
    except ValueError:
        port = 0
    if port == 0 or (port is None and where.netloc.endswith(":")):
        given = where.netloc.rpartition(":")[2]
        raise _bad_address(url, f"its port {given!r} is not a whole number from 1 to 65535" if given else "its port is empty")
    return where.hostname or "127.0.0.1", port or 9876


_SERVED: dict[tuple[int, int], subprocess.Popen] = {}


def rerun_cli() -> str:
    """The ``rerun`` executable of the installed rerun-sdk, else the ``rerun`` beside this Python or on PATH.

    The package's own binary comes first: the ``rerun`` script in a virtual environment is a Python
    wrapper whose child outlives it when the wrapper alone is stopped.
    """
    try:
        import rerun_cli as _cli

        binary = Path(_cli.__file__).with_name("rerun")
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    here = Path(sys.executable).with_name("rerun")
    found = str(here) if here.is_file() else shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the `rerun` command of rerun-sdk was not found beside this Python nor on PATH; pip install rerun-sdk")
    return found


def _wait_for_port(port: int, timeout: float, proc: subprocess.Popen | None = None) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"the rerun viewer server exited with code {proc.returncode}; is port {port} already in use?")
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout:.0f} s")


def serve_web_viewer(live: LiveViewing, log: Callable[[str], None] = print) -> str:
    """Start (once per process and ports) rerun's web-viewer proxy; returns the address to open in a browser."""
    key = (live.grpc_port, live.web_port)
    web = f"http://127.0.0.1:{live.web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{live.grpc_port}%2Fproxy"
    if key not in _SERVED or _SERVED[key].poll() is not None:
        cmd = [rerun_cli(), "--serve-web", "--bind", live.bind, "--port", str(live.grpc_port), "--web-viewer-port", str(live.web_port)]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _SERVED[key] = proc
        atexit.register(_stop, proc)
        _wait_for_port(live.grpc_port, 20.0, proc)
        _wait_for_port(live.web_port, 20.0, proc)
        log(f"rerun: web viewer at {web} (served until this command ends)")
    return web


def stop_serving() -> None:
    """Stop the web viewers :func:`serve_web_viewer` started (otherwise they stop when this process exits)."""
    while _SERVED:
        _stop(_SERVED.popitem()[1])


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


@contextmanager
def open_recording(path: str | Path, *, recording_id: str, layout: Split, live: LiveViewing | None = None,
                   application_id: str = "causalnav", log: Callable[[str], None] = print) -> Iterator[Any]:
    """A rerun ``RecordingStream`` to ``path`` (and to a viewer, per ``live``), with the layout's blueprint.

    The file is written to a temporary name beside ``path`` and moved into place when the
    block ends without an error (an interrupted run leaves no half-written ``.rrd``).

    Yields:
        The ``rerun.RecordingStream``.
    """
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    sinks: list[Any] = [rr.FileSink(tmp)]
    if live is not None:
        if live.serve:
            serve_web_viewer(live, log)
        sinks.append(rr.GrpcSink(live.url()))
    rec.set_sinks(*sinks, default_blueprint=blueprint(layout))
    ok = False
    try:
        yield rec
        ok = True
    finally:
        try:
            rec.flush(timeout_sec=30.0)
        except RuntimeError as exc:  # a viewer that went away: the file sink has its data all the same
            log(f"rerun: could not stream to {live.url() if live else 'the viewer'} ({exc}); {path.name} is written")
        rec.disconnect()
        if ok:
            tmp.replace(path)
        else:
            tmp.unlink(missing_ok=True)

"""Rerun recordings (``.rrd``) of runs, laid out so that a reviewer can read them the moment they open.

rerun is imported inside the functions only. The default blueprint opens on the
``episode`` timeline (the learners' episodes), at its end; every panel has content there
(rerun queries every view on the one active timeline, so what is not on ``episode`` is
static or sits under a static still):

- *Demonstrator's paths*: the arena and a few of the demonstrator's episodes (static),
  each step coloured by the hidden context it was taken under, so that the confounding
  shows: the route depends on a context the data do not hold. In a simulator run the
  robot also moves along those paths on the ``sim_time`` timeline (simulated seconds, the
  episodes one after another, each chosen so that every context appears).
- *Top-down camera* (simulator runs): MuJoCo frames of those episodes at
  :data:`CAMERA_FPS` frames per simulated second on ``sim_time`` (JPEG), over a static
  still of the first episode's last frame.
- *The hidden context*: a text panel: the contexts, their prior and colour, what they
  change, where the drawn episodes ended under each; ``context/u`` and ``context/log``
  hold it per macro-step on ``sim_time``.
- *Causal bounds*: per cell ``V_hi`` over ``V_lo`` as labels, coloured by the width, with
  a colour bar; per cell and action the width of ``[Q_lo, Q_hi]``, actions the bounds rule
  out (``Q_hi(s, a) < max_b Q_lo(s, b)``) dark, vacuous intervals (a cell the data never
  reached) pink, off the colour scale.
- *Greedy policies*: per learner, the majority greedy action over trials in every cell as
  arrows on ``episode`` (snapshots kept by ``train(policy_every=...)``); coloured: an
  optimal action under ``Q*``, grey: not; longer: more trials agree.
- *Curves*: mean ``V_hat(s0)`` over trials per episode for each pair of learners, with
  ``V*(s0)`` and the value bounds at ``s0``, and the greedy policies' true values. Each
  panel's y-range holds the reference lines and the curves' settled parts (see
  :func:`readable_range`), so an optimistic start (UCB-Q's is about ``r_max / (1 - gamma)``)
  does not flatten the rest; a clipped curve says so in the panel title and its legend.

Entities: ``arena/floor`` (image), ``arena/goals/<name>``, ``arena/start``, ``arena/wind``,
``demonstrator/<context>``, ``legend/context/**``, ``bounds/value/**``, ``bounds/q/**``,
``context/about`` (all static); ``policy/<method>``, ``curves/<pair>/<line>``,
``policy_value/<line>`` (``episode``); in simulator runs ``arena/robot``, ``camera/replay``,
``context/u``, ``context/log`` (``sim_time``) and ``camera/still`` (static).

Live viewing: :class:`LiveViewing` makes a recording also go to a running viewer
(connect mode) or to a web viewer this process serves (serve mode) while it is written;
the file is always written (atomically, when the recording closes).
"""

from __future__ import annotations

import atexit
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

METHOD_COLOURS = {"q": (31, 119, 180), "cbc_q": (191, 0, 191), "ucb_q": (44, 160, 44), "cb_ucb_q": (214, 39, 40)}
METHOD_NAMES = {"q": "Q-learning", "cbc_q": "CBC-Q", "ucb_q": "UCB-Q", "cb_ucb_q": "CB-UCB-Q"}
#: Pairs of learners drawn in one curve panel: (baseline, causal variant).
PAIRS = (("q", "cbc_q"), ("ucb_q", "cb_ucb_q"))
#: Colours of the hidden contexts u = 0, 1, ... (orange, blue, green, pink; colour-blind safe).
CONTEXT_COLOURS = ((230, 120, 0), (0, 110, 200), (0, 158, 115), (204, 80, 167))
#: Camera frames per simulated second in the replay of the demonstrator's episodes.
CAMERA_FPS = 10.0
#: Demonstrator episodes shown in a tabular recording.
TABULAR_DEMO_EPISODES = 24
_GREY = (160, 160, 160)
_REF_COLOURS = {"V_star": (0, 0, 0), "V_lo": (120, 120, 120), "V_hi": (120, 120, 120)}


def context_colour(u: int) -> tuple[int, int, int]:
    return CONTEXT_COLOURS[u % len(CONTEXT_COLOURS)]


def _map_xy(arena, xy: np.ndarray) -> np.ndarray:
    """World cells ``(x, y)`` -> view coordinates ``(x + 1.5, height - y + 0.5)``; shape (..., 2).

    rerun's 2D views point y down, so this draws the arena as its ASCII map reads; cell
    ``(x, y)`` covers the unit square of pixel ``(x + 1, height - y)`` of :func:`_grid_image`,
    whose outer ring is the border wall.
    """
    xy = np.asarray(xy, dtype=float)
    return np.stack([xy[..., 0] + 1.5, arena.height - xy[..., 1] + 0.5], axis=-1)


_WALL, _FLOOR = (77, 82, 92), (232, 232, 226)


def _grid_image(arena, cell_colours: np.ndarray | None = None, *, wind: Sequence[tuple[int, int]] = ()) -> np.ndarray:
    """The arena as an RGB image of shape (height + 2, width + 2, 3), uint8: walls and border dark,
    free cells ``cell_colours`` (S, 3) or the floor colour, wind cells light blue."""
    img = np.empty((arena.height + 2, arena.width + 2, 3), dtype=np.uint8)
    img[:] = _WALL
    for s, (x, y) in enumerate(arena.cells):
        img[arena.height - y, x + 1] = _FLOOR if cell_colours is None else cell_colours[s]
    for x, y in wind:
        img[arena.height - y, x + 1] = (170, 205, 255)
    return img


# ---------------------------------------------------------------------------- layout


@dataclass(frozen=True)
class Panel:
    """One view of the default blueprint.

    Attributes:
        name: its title, for a reader.
        kind: ``"spatial2d"``, ``"timeseries"``, ``"text"`` (a document) or ``"textlog"`` (log lines).
        origin: the view's origin entity.
        contents: entity queries (None: everything under ``origin``).
        options: extra keyword arguments of the rerun view (``visual_bounds``, ``axis_y``).
    """

    name: str
    kind: str
    origin: str
    contents: tuple[str, ...] | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Split:
    """A container of the default blueprint: ``"h"`` (side by side) or ``"v"`` (stacked), with shares."""

    direction: str
    children: tuple[Split | Panel, ...]
    shares: tuple[float, ...]


def panel_rects(layout: Split | Panel, rect: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)) -> dict[str, tuple[float, float, float, float]]:
    """Each panel's rectangle ``(x0, y0, x1, y1)`` as fractions of the viewport, from the shares.

    The viewer keeps the shares up to its separators and title bars, which a caller cropping
    a screenshot should leave a margin for.
    """
    if isinstance(layout, Panel):
        return {layout.name: rect}
    x0, y0, x1, y1 = rect
    total = float(sum(layout.shares))
    out: dict[str, tuple[float, float, float, float]] = {}
    pos = 0.0
    for child, share in zip(layout.children, layout.shares):
        a, b = pos / total, (pos + share) / total
        pos += share
        sub = (x0 + a * (x1 - x0), y0, x0 + b * (x1 - x0), y1) if layout.direction == "h" else (x0, y0 + a * (y1 - y0), x1, y0 + b * (y1 - y0))
        out.update(panel_rects(child, sub))
    return out


def panels(layout: Split | Panel) -> list[Panel]:
    if isinstance(layout, Panel):
        return [layout]
    return [p for c in layout.children for p in panels(c)]


def _rr_view(p: Panel):
    import rerun.blueprint as rrb

    kw = dict(origin=p.origin, name=p.name, **p.options)
    if p.contents is not None:
        kw["contents"] = list(p.contents)
    return {"spatial2d": rrb.Spatial2DView, "timeseries": rrb.TimeSeriesView, "text": rrb.TextDocumentView,
            "textlog": rrb.TextLogView}[p.kind](**kw)


def _rr_container(node: Split | Panel):
    import rerun.blueprint as rrb

    if isinstance(node, Panel):
        return _rr_view(node)
    kids = [_rr_container(c) for c in node.children]
    if node.direction == "h":
        return rrb.Horizontal(*kids, column_shares=list(node.shares))
    return rrb.Vertical(*kids, row_shares=list(node.shares))


def blueprint(layout: Split):
    """The rerun blueprint of a layout: on the ``episode`` timeline, side panels collapsed."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(_rr_container(layout), rrb.TimePanel(timeline="episode", state="collapsed"), collapse_panels=True)


def _image_bounds(size: int):
    import rerun.blueprint as rrb

    return rrb.VisualBounds2D(x_range=(0.0, float(size)), y_range=(0.0, float(size)))


def _arena_bounds(width: int, height: int, *, right: float = 0.0, below: float = 0.0):
    import rerun.blueprint as rrb

    return rrb.VisualBounds2D(x_range=(-0.1, width + 2.1 + right), y_range=(-0.1, height + 2.1 + below))


def recording_layout(*, methods: Sequence[str], width: int, height: int, camera: bool, curve_titles: dict[str, str],
                     policy_title: str = "True value of each greedy policy (mean over trials)",
                     curve_axes: dict[str, Any] | None = None, policy_axis: Any = None, camera_size: int = 256) -> Split:
    """The default blueprint's layout (shared by the tabular and the simulator recordings).

    Args:
        methods: the learners, in order (one greedy-policy panel each).
        width, height: the arena's size in cells.
        camera: a top-down camera panel (simulator runs), of ``camera_size`` pixel frames.
        curve_titles: pair key (``"q_vs_cbc_q"``) -> its panel title; a panel per entry.
        curve_axes, policy_axis: ``rerun.blueprint.ScalarAxis`` y-ranges of those panels and of the
            greedy policies' values (None: rerun's automatic range).
    """
    arena = ("/arena/floor", "/arena/goals/**", "/arena/wind", "/arena/start")
    demo = Panel("Demonstrator's paths, by hidden context u", "spatial2d", "/",
                 contents=arena + ("/demonstrator/**", "/legend/context/**", "/arena/robot"),
                 options={"visual_bounds": _arena_bounds(width, height, right=3.2)})
    about = Panel("The hidden context u (never shown to a learner)", "text", "/context/about")
    col1: list[Split | Panel] = [demo]
    shares1 = [0.5]
    if camera:
        col1.append(Panel("Top-down camera (replay: timeline sim_time)", "spatial2d", "/camera",
                          options={"visual_bounds": _image_bounds(camera_size)}))
        shares1 = [0.36, 0.3]
    col1.append(about)
    shares1.append(1.0 - sum(shares1))
    vbounds = Panel("Causal value bounds per cell", "spatial2d", "/bounds/value",
                    options={"visual_bounds": _arena_bounds(width, height, below=1.8)})
    qbounds = Panel("Causal Q bounds per action", "spatial2d", "/bounds/q",
                    options={"visual_bounds": _arena_bounds(width, height, below=1.8)})
    col2 = Split("v", (vbounds, qbounds), (0.5, 0.5))
    pol = [Panel(f"{METHOD_NAMES.get(m, m)}: greedy policy", "spatial2d", "/", contents=arena + (f"/policy/{m}/**",),
                 options={"visual_bounds": _arena_bounds(width, height)}) for m in methods]
    col3 = Split("v", tuple(pol), (1.0,) * len(pol)) if len(pol) > 1 else pol[0]
    def ts_options(axis) -> dict[str, Any]:
        import rerun as rr
        import rerun.blueprint as rrb

        # Every episode in view: rerun's default x-range follows the time cursor over a window,
        # which at the end of a long run shows only the last episodes.
        whole = rrb.TimeAxis(view_range=rr.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()))
        return {"plot_legend": rrb.PlotLegend(corner="RightBottom", visible=True), "axis_x": whole,
                **({"axis_y": axis} if axis is not None else {})}

    curve_panels = [Panel(title, "timeseries", f"/curves/{key}", options=ts_options((curve_axes or {}).get(key)))
                    for key, title in curve_titles.items()]
    curve_panels.append(Panel(policy_title, "timeseries", "/policy_value", options=ts_options(policy_axis)))
    col4 = Split("v", tuple(curve_panels), (1.0,) * len(curve_panels))
    return Split("h", (Split("v", tuple(col1), tuple(shares1)), col2, col3, col4), (0.26, 0.22, 0.22, 0.30))


# ---------------------------------------------------------------------------- live viewing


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
            from causalnav.errors import UserError

            raise UserError(f"--rerun-connect {c!r}: give a running viewer's proxy URL, e.g. rerun+http://127.0.0.1:9876/proxy "
                            "(what `rerun` prints when it starts), or its local port, e.g. 9876")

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
        from urllib.parse import urlsplit

        from causalnav.errors import UserError

        where = urlsplit(self.url().removeprefix("rerun+"))  # rerun+http://HOST:PORT/proxy or rerun://HOST:PORT
        host, port = where.hostname or "127.0.0.1", where.port or 9876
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


# ---------------------------------------------------------------------------- progress while a job runs


class LiveProgress:
    """A running job's trials, streamed to a viewer as each finishes (``--rerun-serve`` / ``--rerun-connect``).

    The job's recording is made at its end, from every trial. Until then a reviewer watching
    live sees this second recording, ``progress-<key>``: the arena, the causal value bounds,
    and each finished trial's cumulative greedy-policy regret ``sum_k (V*(s0) - V^{pi_k}(s0))``
    (one thin line per trial, on the ``episode`` timeline), with a log line per trial (its
    total and whether its final greedy policy is optimal). A resumed job streams the trials
    it found finished first. Nothing of it goes into the run folder.

    Args:
        live: where to stream (a served viewer is started here if asked).
        key: the scenario's key (the recording's name).
        arena, goal_cells, wind_cells: as drawn in the job's recording.
        bounds: a :class:`causalnav.experiments.bounds_stage.BoundsResult`.
        v_star: ``V*(s0)``.
        sink: a file to write instead of streaming (tests).
    """

    def __init__(self, live: LiveViewing | None, *, key: str, arena: Any, goal_cells: dict[str, list[tuple[int, int]]],
                 wind_cells: Sequence[tuple[int, int]], bounds: Any, v_star: float, sink: str | Path | None = None,
                 log: Callable[[str], None] = print) -> None:
        import rerun as rr

        self._v_star, self._log, self._key = float(v_star), log, key
        arena_only = ("/arena/floor", "/arena/goals/**", "/arena/wind", "/arena/start")
        layout = Split("h", (
            Split("v", (Panel("Causal value bounds per cell", "spatial2d", "/", contents=arena_only + ("/bounds/value/**",),
                              options={"visual_bounds": _arena_bounds(arena.width, arena.height, below=1.8)}),
                        Panel("Finished trials", "textlog", "/progress/log")), (0.6, 0.4)),
            Panel("Cumulative greedy-policy regret of each finished trial", "timeseries", "/progress/regret")), (0.4, 0.6))
        self._rec = rr.RecordingStream("causalnav", recording_id=f"progress-{key}")
        if sink is not None:
            sinks: list[Any] = [rr.FileSink(Path(sink))]
        else:
            if live is None:
                raise ValueError("LiveProgress needs a LiveViewing or a sink file")
            if live.serve:
                serve_web_viewer(live, log)
            sinks = [rr.GrpcSink(live.url())]
        self._rec.set_sinks(*sinks, default_blueprint=blueprint(layout))
        _log_arena(self._rec, arena, goal_cells, list(wind_cells))
        _log_start(self._rec, arena)
        _log_bounds(self._rec, arena, bounds)
        self._text(f"{key}: bounds ready, V*(s0) = {self._v_star:.4g}; each trial appears here when it finishes")

    def _text(self, line: str) -> None:
        import rerun as rr

        self._rec.log("progress/log", rr.TextLog(line))

    def trial(self, label: str, trial: int, policy_values: np.ndarray) -> None:
        """Stream one finished trial: ``label`` names its learner (and setting), ``policy_values`` shape (E,)."""
        from causalnav.experiments.scoring import policy_is_optimal

        pv = np.asarray(policy_values, dtype=float)
        regret = np.cumsum(self._v_star - pv)
        method = label.split("@")[0]
        name = METHOD_NAMES.get(method, method) + label[len(method):]
        _send_series(self._rec, f"progress/regret/{_slug(label)}/trial_{trial:03d}", regret, np.arange(1, len(pv) + 1),
                     f"{name}, trial {trial}", METHOD_COLOURS.get(method, (90, 90, 90)), width=1.0)
        ok = bool(policy_is_optimal(pv[-1], self._v_star))  # a trial has at least one episode (the config checks it)
        self._text(f"{name}, trial {trial}: greedy-policy regret {regret[-1]:.1f} over {len(pv)} episodes; "
                   f"final greedy policy {'optimal' if ok else 'NOT optimal'}")

    def close(self) -> None:
        try:
            self._rec.flush(timeout_sec=10.0)
        except RuntimeError as exc:  # a viewer that went away costs its stream, never the job
            self._log(f"rerun: live progress of {self._key} could not be delivered ({exc})")
        self._rec.disconnect()


def tabular_progress(live: LiveViewing | None, scenario: Any, bounds: Any, *, key: str, sink: str | Path | None = None,
                     log: Callable[[str], None] = print) -> LiveProgress:
    """A :class:`LiveProgress` for a tabular scenario, drawn as :func:`record_tabular_run` draws it."""
    arena, cfg = scenario.arena, scenario.config
    goals = {(g.name or g.label): list(arena.labelled(g.label)) for g in cfg.goals}
    return LiveProgress(live, key=key, arena=arena, goal_cells=goals, wind_cells=[tuple(sl.state) for sl in cfg.slips],
                        bounds=bounds, v_star=float(bounds.optimum.V[scenario.start_state]), sink=sink, log=log)


def sim_progress(live: LiveViewing | None, task: Any, bounds: Any, *, key: str, sink: str | Path | None = None,
                 log: Callable[[str], None] = print) -> LiveProgress:
    """A :class:`LiveProgress` for a simulator run, drawn as :func:`record_sim_run` draws its arena."""
    arena = task.arena
    return LiveProgress(live, key=key, arena=arena, goal_cells=task.goals_by_name(), wind_cells=list(task.wind_of), bounds=bounds,
                        v_star=float(bounds.optimum.V[arena.state_index(arena.start)]), sink=sink, log=log)


@contextmanager
def streamed_trials(live: LiveViewing | None, make_streams: Callable[[], dict[str, LiveProgress]],
                    log: Callable[[str], None] = print) -> Iterator[Callable[[Any, dict[str, np.ndarray]], None] | None]:
    """``run_trials``'s ``on_trial`` that streams each finished trial to ``live`` (None without a viewer).

    ``make_streams()`` opens one :class:`LiveProgress` per scenario key; every one is closed
    when the block ends, a stream that failed on the way too.
    """
    if live is None:
        yield None
        return
    streams = make_streams()
    opened = list(streams.values())
    try:
        yield progress_hook(streams, log)
    finally:
        for stream in opened:
            stream.close()


def progress_hook(streams: dict[str, LiveProgress], log: Callable[[str], None] = print) -> Callable[[Any, dict[str, np.ndarray]], None]:
    """``run_trials``'s ``on_trial`` for live streams keyed by scenario; a stream that fails is dropped, never the run."""

    def hook(spec: Any, result: dict[str, np.ndarray]) -> None:
        stream = streams.get(spec.key)
        if stream is None:
            return
        label = Path(spec.path).parent.name if spec.path else spec.method  # e.g. cbc_q@baseline-values
        try:
            stream.trial(label, spec.trial, result["policy_values"])
        except Exception as exc:  # noqa: BLE001  (a viewer gone away must not stop the trials)
            log(f"rerun: live progress of {spec.key} stopped ({exc}); the recording is still written at the end")
            streams.pop(spec.key, None)

    return hook


# ---------------------------------------------------------------------------- what gets logged


@dataclass(frozen=True)
class Demonstrations:
    """Demonstrator episodes with their hidden contexts, for display only.

    Attributes:
        segments: per episode, per step, the positions the step went through in world cell
            units ``(x, y)``, shape (n, 2) with n >= 2 (a tabular step: its two cell centres).
        contexts: per episode, the context of each step, shape (steps,).
    """

    segments: tuple[tuple[np.ndarray, ...], ...]
    contexts: tuple[np.ndarray, ...]


def tabular_demonstrations(scenario: Any, policy: np.ndarray, *, episode_length: int, rng: np.random.Generator,
                           episodes: int = TABULAR_DEMO_EPISODES) -> Demonstrations:
    """A few demonstrator episodes in the tabular model, with the context of every step.

    Args:
        scenario: a :class:`causalnav.tabular.scenario.Scenario`.
        policy: the demonstrator's ``pi(a | s, u)``, shape (U, S, A).
        rng: a generator of its own (these episodes are shown, never learnt from).
    """
    from causalnav.tabular.demonstrator import collect_with_contexts

    recs, ctx = collect_with_contexts(scenario, policy, episodes=episodes, episode_length=episode_length, rng=rng)
    cells = np.array(scenario.arena.cells, dtype=float)
    segs, ctxs = [], []
    for k in range(episodes):
        idx = np.flatnonzero(recs.episode == k)
        segs.append(tuple(np.stack([cells[recs.state[i]], cells[recs.next_state[i]]]) for i in idx))
        ctxs.append(ctx[idx])
    return Demonstrations(segments=tuple(segs), contexts=tuple(ctxs))


def _log_arena(rec, arena, goal_cells: dict[str, list[tuple[int, int]]], wind_cells: list[tuple[int, int]]) -> None:
    import rerun as rr

    rec.log("arena/floor", rr.Image(_grid_image(arena, wind=wind_cells), draw_order=-20.0), static=True)
    palette = {"red": (217, 38, 38), "green": (38, 178, 51)}
    for name, cs in goal_cells.items():
        pts = _map_xy(arena, np.array(cs, dtype=float))
        rec.log(f"arena/goals/{name}", rr.Points2D(pts, radii=0.38, colors=palette.get(name.lower(), (230, 180, 25)), labels=[name] * len(cs),
                                                   draw_order=1.0), static=True)
    if wind_cells:
        w = _map_xy(arena, np.array(wind_cells, dtype=float))
        rec.log("arena/wind", rr.Points2D(w, radii=0.01, colors=(40, 90, 200), labels=["wind"] * len(w), draw_order=1.0), static=True)


def _log_start(rec, arena) -> None:
    import rerun as rr

    start = _map_xy(arena, np.array([arena.start], dtype=float))
    rec.log("arena/start", rr.Points2D(start, radii=0.14, colors=(40, 40, 40), labels=["start"], draw_order=1.0), static=True)


def _log_demonstrations(rec, arena, demos: Demonstrations, names: Sequence[str], *, jitter: bool) -> None:
    """Each step as a line strip coloured by its context, one entity per context (static), and a legend."""
    import rerun as rr

    strips: dict[int, list[np.ndarray]] = {}
    for k, (segs, ctx) in enumerate(zip(demos.segments, demos.contexts)):
        # Tabular episodes overlap cell centre to cell centre; a small offset per episode keeps them apart.
        off = ((k % 7) - 3) * 0.06 if jitter else 0.0
        for seg, u in zip(segs, ctx):
            strips.setdefault(int(u), []).append(_map_xy(arena, seg + off))
    # The rarer context on top, so that the common one does not hide it.
    rank = {u: i for i, u in enumerate(sorted(strips, key=lambda u: -len(strips[u])))}
    for u, ss in sorted(strips.items()):
        rec.log(f"demonstrator/{_slug(names[u])}", rr.LineStrips2D(ss, radii=0.04, colors=context_colour(u), draw_order=2.0 + rank[u]),
                static=True)
    x = arena.width + 2.6
    for u, name in enumerate(names):
        n = len(strips.get(u, []))
        rec.log(f"legend/context/{_slug(name)}/dot", rr.Points2D([[x, 1.0 + 0.9 * u]], radii=0.2, colors=context_colour(u), draw_order=5.0), static=True)
        rec.log(f"legend/context/{_slug(name)}/label", rr.Points2D([[x + 1.4, 1.0 + 0.9 * u]], radii=0.01, colors=context_colour(u),
                                                                  labels=[f"{name}: {n} steps"], draw_order=5.0), static=True)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "u"


#: matplotlib's viridis (its 256 entries) as 8-bit RGB, ``(matplotlib.colormaps["viridis"](i)[:3] * 255).astype(uint8)``
#: for i = 0..255: the recordings' colour scale without importing matplotlib for one lookup.
_VIRIDIS = np.frombuffer(bytes.fromhex(
    "44015444025544035745055845065a45085b46095c460b5e460c5f460e61470f62471163471265471466471567471669"
    "47186a48196b481a6c481c6e481d6f481e70482071482172482273482374472575472676472777472878472a79472b7a"
    "472c7b462d7c462f7c46307d46317e45327f45347f453580453681443781443982433a83433b83433c84423d84423e85"
    "4240854141864142864043874044873f45873f47883e48883e49893d4a893d4b893d4c893c4d8a3c4e8a3b508a3b518a"
    "3a528b3a538b39548b39558b38568b38578c37588c37598c365a8c365b8c355c8c355d8c345e8d345f8d33608d33618d"
    "32628d32638d31648d31658d31668d30678d30688d2f698d2f6a8d2e6b8e2e6c8e2e6d8e2d6e8e2d6f8e2c708e2c718e"
    "2c728e2b738e2b748e2a758e2a768e2a778e29788e29798e287a8e287a8e287b8e277c8e277d8e277e8e267f8e26808e"
    "26818e25828e25838d24848d24858d24868d23878d23888d23898d22898d228a8d228b8d218c8d218d8c218e8c208f8c"
    "20908c20918c1f928c1f938b1f948b1f958b1f968b1e978a1e988a1e998a1e998a1e9a891e9b891e9c891e9d881e9e88"
    "1e9f881ea0871fa1871fa2861fa38620a48520a58521a68521a78422a78423a88323a98224aa8225ab8126ac8127ad80"
    "28ae7f29af7f2ab07e2bb17d2cb17d2eb27c2fb37b30b47a32b57a33b67935b77836b87738b97639b9763bba753dbb74"
    "3ebc7340bd7242be7144be7045bf6f47c06e49c16d4bc26c4dc26b4fc36951c46853c56755c66657c66559c7645bc862"
    "5ec96160c96062ca5f64cb5d67cc5c69cc5b6bcd596dce5870ce5672cf5574d05477d05279d1517cd24f7ed24e81d34c"
    "83d34b86d44988d5478bd5468dd64490d64392d74195d73f97d83e9ad83c9dd93a9fd938a2da37a5da35a7db33aadb32"
    "addc30afdc2eb2dd2cb5dd2bb7dd29bade27bdde26bfdf24c2df22c5df21c7e01fcae01ecde01dcfe11cd2e11bd4e11a"
    "d7e219dae218dce218dfe318e1e318e4e318e7e419e9e419ece41aeee51bf1e51cf3e51ef6e61ff8e621fae622fde724"
), dtype=np.uint8).reshape(256, 3)


def _viridis(x: np.ndarray) -> np.ndarray:
    """Viridis colours of ``x`` clipped to [0, 1], shape ``x.shape + (3,)``, uint8; NaN is black.

    matplotlib's lookup exactly: entry ``floor(256 x)``, and 1 maps to the last entry.
    """
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    bad = np.isnan(x)
    out = np.take(_VIRIDIS, np.minimum((np.where(bad, 0.0, x) * 256).astype(int), 255), axis=0)  # a new array, never a view
    out[bad] = 0
    return out


def _colour_bar(rec, entity: str, arena, lo: float, hi: float, title: str) -> None:
    """A viridis colour bar under the arena, labelled with its two ends and what it measures."""
    import rerun as rr

    n = 32
    bar = np.repeat(_viridis(np.linspace(0.0, 1.0, n))[None], 2, axis=0)  # (2, n, 3): one row would be read as greyscale
    x0, x1, y = 1.0, arena.width + 1.0, arena.height + 2.3
    rec.log(f"{entity}/colour_bar", rr.Image(bar), static=True)
    rec.log(f"{entity}/colour_bar", rr.Transform3D(translation=[x0, y, 0.0], scale=[(x1 - x0) / n, 0.225, 1.0]), static=True)
    rec.log(f"{entity}/colour_bar_labels", rr.Points2D([[x0 - 0.45, y + 0.22], [x1 + 0.45, y + 0.22], [(x0 + x1) / 2, y + 1.0]], radii=0.01,
                                                      colors=(0, 0, 0), labels=[f"{lo:.1f}", f"{hi:.1f}", title], draw_order=5.0), static=True)


_VACUOUS = (240, 170, 200)


def _colour_top(width: np.ndarray, vacuous: float) -> float:
    informative = width[width < vacuous]
    return max(float(informative.max()) if informative.size else float(width.max()), 1e-9)


def _vacuous_note(width: np.ndarray, vacuous: float) -> str:
    return "; pink: vacuous" if np.any(width >= vacuous) else ""


def _log_bounds(rec, arena, bounds) -> None:
    """Value bounds per cell (labels and colour) and Q bounds per action (colour, ruled-out actions dark)."""
    import rerun as rr

    from causalnav.tabular.arena import ACTION_DELTAS

    vals = bounds.values
    V_lo, V_hi, Q_lo, Q_hi = (np.asarray(a, dtype=float) for a in (vals.V_lo, vals.V_hi, vals.Q_lo, vals.Q_hi))
    model = bounds.scenario.model
    r_min, r_max = model.reward_range
    # An interval as wide as the rewards allow says nothing (a cell the data never reached); colouring it
    # on the same scale would turn every informative cell dark.
    vacuous_width = 0.99 * (r_max - r_min) / (1.0 - model.gamma)
    width = V_hi - V_lo
    top = _colour_top(width, vacuous_width)
    colours = _viridis(width / top)
    colours[width >= vacuous_width] = _VACUOUS
    rec.log("bounds/value/cells", rr.Image(_grid_image(arena, colours), draw_order=-20.0), static=True)
    cells = _map_xy(arena, np.array(arena.cells, dtype=float))
    # Two labels per cell, V_hi above V_lo: rerun draws one line of a label only.
    for name, dy, v in (("hi", -0.22, V_hi), ("lo", 0.22, V_lo)):
        rec.log(f"bounds/value/{name}", rr.Points2D(cells + [0.0, dy], radii=0.01, colors=(0, 0, 0), labels=[f"{x:.1f}" for x in v],
                                                     show_labels=True, draw_order=5.0), static=True)
    _colour_bar(rec, "bounds/value", arena, 0.0, top, "width V_hi - V_lo; labels V_hi over V_lo" + _vacuous_note(width, vacuous_width))

    # Per action: a 3x3 block per cell, the action's square on the side it moves to.
    k = 3
    qw = Q_hi - Q_lo
    qtop = _colour_top(qw, vacuous_width)
    ruled_out = Q_hi < Q_lo.max(axis=1, keepdims=True) - 1e-9
    img = np.repeat(np.repeat(_grid_image(arena), k, axis=0), k, axis=1)
    colours = _viridis(qw / qtop)
    colours[qw >= vacuous_width] = _VACUOUS
    colours[ruled_out] = (35, 35, 35)
    for s, (x, y) in enumerate(arena.cells):
        r0, c0 = (arena.height - y) * k, (x + 1) * k
        for a in range(qw.shape[1]):
            dx, dy = ACTION_DELTAS[a + 1]
            img[r0 + 1 - dy, c0 + 1 + dx] = colours[s, a]
    rec.log("bounds/q/cells", rr.Image(img, draw_order=-20.0), static=True)
    rec.log("bounds/q/cells", rr.Transform3D(scale=[1.0 / k, 1.0 / k, 1.0]), static=True)
    _colour_bar(rec, "bounds/q", arena, 0.0, qtop, "width Q_hi - Q_lo; dark: ruled out" + _vacuous_note(qw, vacuous_width))


def _majority(policies: np.ndarray, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """Per snapshot and state, the most common action over trials and the share of trials choosing it.

    Args:
        policies: shape (trials, K, S).

    Returns:
        actions (K, S) and shares (K, S).
    """
    counts = np.stack([(policies == a).sum(axis=0) for a in range(n_actions)], axis=-1)  # (K, S, A)
    return counts.argmax(-1), counts.max(-1) / policies.shape[0]


def _log_policies(rec, arena, method: str, policies: np.ndarray | None, episodes: np.ndarray | None, q_star: np.ndarray,
                  skip: np.ndarray) -> None:
    """The majority greedy action per cell as arrows at each kept episode (``episode`` timeline)."""
    import rerun as rr

    from causalnav.tabular.arena import ACTION_DELTAS

    if policies is None or episodes is None:
        mid = np.array([[arena.width / 2 + 1.0, arena.height / 2 + 1.0]])
        rec.log(f"policy/{method}/missing", rr.Points2D(mid, radii=0.01, labels=["no greedy policies stored (trials from an older run)"]), static=True)
        return
    policies = np.asarray(policies)
    if policies.ndim == 2:
        policies = policies[None]
    A = q_star.shape[1]
    acts, share = _majority(policies, A)
    optimal = q_star >= q_star.max(axis=1, keepdims=True) - 1e-6
    cells = _map_xy(arena, np.array(arena.cells, dtype=float))
    dirs = np.array([(ACTION_DELTAS[a + 1][0], -ACTION_DELTAS[a + 1][1]) for a in range(A)], dtype=float)
    keep = np.flatnonzero(~skip)
    colour = np.array(METHOD_COLOURS.get(method, (90, 90, 90)), dtype=np.uint8)
    for k, ep in enumerate(episodes):
        a = acts[k, keep]
        length = 0.25 + 0.35 * share[k, keep]
        vec = dirs[a] * length[:, None]
        cols = np.where(optimal[keep, a][:, None], colour, np.array(_GREY, dtype=np.uint8))
        rec.set_time("episode", sequence=int(ep))
        rec.log(f"policy/{method}", rr.Arrows2D(origins=cells[keep] - vec / 2, vectors=vec, colors=cols, radii=0.06))
    rec.reset_time()


def readable_range(curves: dict[str, np.ndarray], refs: Sequence[float], *, pad: float = 0.12,
                   reach: float = 0.5) -> tuple[float, float, dict[str, tuple[float, float]]]:
    """A y-range in which the reference lines and the curves' settled parts can be read.

    The range holds ``refs``, and the second half of each curve where it lies within
    ``reach`` times the refs' span of them; a curve still far off (an optimistic start that
    has not come down) is clipped rather than flattening the others.

    Args:
        curves: name -> a curve, shape (E,).
        refs: values to keep in range (``V*``, the bounds at ``s0``).

    Returns:
        ``(lo, hi, clipped)``, with ``clipped`` the curves leaving the range: name -> (min, max).
    """
    r = np.asarray(refs, dtype=float)
    r = r[np.isfinite(r)]
    tails = [np.asarray(c, dtype=float)[len(c) // 2:] for c in curves.values()]
    tails = [t[np.isfinite(t)] for t in tails]
    if r.size:
        span = max(float(r.max() - r.min()), 0.25)
        near = [t[(t >= r.min() - reach * span) & (t <= r.max() + reach * span)] for t in tails]
        vals = np.concatenate([r, *near])
    else:
        vals = np.concatenate(tails)
    lo, hi = float(vals.min()), float(vals.max())
    span = max(hi - lo, 0.25)
    lo, hi = lo - pad * span, hi + pad * span
    clipped = {n: (float(np.min(c)), float(np.max(c))) for n, c in curves.items() if np.min(c) < lo or np.max(c) > hi}
    return lo, hi, clipped


def _clipped_name(name: str, lo: float, hi: float, clipped: dict[str, tuple[float, float]]) -> str:
    """A legend entry that says where its curve leaves the panel's range."""
    label = METHOD_NAMES.get(name, name)
    if name not in clipped:
        return label
    mn, mx = clipped[name]
    bits = ([f"up to {mx:.3g}"] if mx > hi else []) + ([f"down to {mn:.3g}"] if mn < lo else [])
    return f"{label} (clipped: {', '.join(bits)})"


def _send_series(rec, entity: str, values: np.ndarray, episodes: np.ndarray, name: str, colour, width: float = 2.0) -> None:
    import rerun as rr

    rec.log(entity, rr.SeriesLines(colors=colour, names=name, widths=width), static=True)
    rec.send_columns(entity, indexes=[rr.TimeColumn("episode", sequence=episodes)], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


@dataclass(frozen=True)
class _CurvePanel:
    key: str
    title: str
    lo: float
    hi: float
    clipped: dict[str, tuple[float, float]]
    means: dict[str, np.ndarray]


def _plan_curves(curves: dict[str, dict[str, np.ndarray]], v_star: float, v_lo: float, v_hi: float) -> list[_CurvePanel]:
    """The curve panels: one per pair of learners present (``V_hat(s0)``), then the greedy policies' true values."""
    out = []
    trials = np.atleast_2d(next(iter(curves.values()))["values"]).shape[0] if curves else 0
    for base, causal in PAIRS:
        ms = [m for m in (base, causal) if m in curves]
        if not ms:
            continue
        mean = {m: np.atleast_2d(np.asarray(curves[m]["values"], dtype=float)).mean(0) for m in ms}
        lo, hi, clipped = readable_range(mean, [v_star, v_lo, v_hi])
        title = f"V_hat(s0): {' vs '.join(METHOD_NAMES.get(m, m) for m in ms)}, mean of {trials}" + (" (y clipped)" if clipped else "")
        out.append(_CurvePanel(f"{base}_vs_{causal}", title, lo, hi, clipped, mean))
    pv = {m: np.atleast_2d(np.asarray(c["policy_values"], dtype=float)).mean(0) for m, c in curves.items() if c.get("policy_values") is not None}
    # No policy is worth more than V*; V_lo(s0) frames the low side (the value the bounds guarantee is reachable).
    lo, hi, clipped = readable_range(pv, [v_lo, v_star]) if pv else (v_lo, v_hi, {})
    title = f"True value of the greedy policies at s0, mean of {trials}" + (" (y clipped)" if clipped else "")
    out.append(_CurvePanel("policy_value", title, lo, hi, clipped, pv))
    return out


def _log_curves(rec, plan: list[_CurvePanel], v_star: float, v_lo: float, v_hi: float) -> None:
    for cp in plan:
        if not cp.means:
            continue
        E = len(next(iter(cp.means.values())))
        root = "policy_value" if cp.key == "policy_value" else f"curves/{cp.key}"
        for m, mean in cp.means.items():
            _send_series(rec, f"{root}/{m}", mean, np.arange(1, E + 1), _clipped_name(m, cp.lo, cp.hi, cp.clipped), METHOD_COLOURS.get(m, (90, 90, 90)))
        refs = [("V_star", v_star, "V*(s0)")] + ([] if cp.key == "policy_value" else [("V_lo", v_lo, "V_lo(s0)"), ("V_hi", v_hi, "V_hi(s0)")])
        for ref, val, label in refs:
            _send_series(rec, f"{root}/{ref}", np.full(2, val), np.array([1, E]), label, _REF_COLOURS[ref], width=1.0)


def _context_text(names: Sequence[str], prior: Sequence[float], timing: str, effects: list[str], demos: Demonstrations | None,
                  outcome: Callable[[np.ndarray], str] | None, v_star: float, v_lo: float, v_hi: float) -> str:
    """The hidden-context panel: a legend of the contexts, what they change, and what the demonstrator did under each."""
    colour_names = ("orange", "blue", "green", "pink")
    lines = [f"Drawn **{'once per episode' if timing == 'per_episode' else 'afresh at every step'}**; the demonstrator sees it, "
             "its data do not record it.", "",
             "| context | prior | colour |", "| --- | --- | --- |"]
    lines += [f"| {n} | {p:g} | {colour_names[u % len(colour_names)]} |" for u, (n, p) in enumerate(zip(names, prior))]
    if effects:
        lines += ["", "**What it changes**", ""] + [f"- {e}" for e in effects]
    if demos is not None and outcome is not None:
        lines += ["", f"**The {len(demos.segments)} demonstrator episodes drawn** (context at the episode's last step: where it ended)", ""]
        by_u: dict[int, list[str]] = {}
        for segs, ctx in zip(demos.segments, demos.contexts):
            if len(ctx):
                by_u.setdefault(int(ctx[-1]), []).append(outcome(segs[-1][-1]))
        for u in sorted(by_u):
            ends = by_u[u]
            counts = {e: ends.count(e) for e in sorted(set(ends))}
            lines.append(f"- {names[u]}: " + ", ".join(f"{n} {e}" for e, n in counts.items()))
    lines += ["", f"**Causal bounds** at s0: [{v_lo:.3f}, {v_hi:.3f}] contain V*(s0) = {v_star:.3f} (the optimum without u). "
              "CBC-Q and CB-UCB-Q keep their Q-tables inside them; Q-learning and UCB-Q do not use them.", "",
              "**Greedy policies**: per cell the most common greedy action over trials, on the `episode` timeline (scrub it); "
              "coloured: optimal under Q*, grey: not; longer: more trials agree."]
    return "\n".join(lines)


def _goal_outcome(arena, goal_cells: dict[str, list[tuple[int, int]]]) -> Callable[[np.ndarray], str]:
    where = {tuple(c): name for name, cs in goal_cells.items() for c in cs}

    def outcome(xy: np.ndarray) -> str:
        cell = (int(round(float(xy[0]))), int(round(float(xy[1]))))
        return f"at {where[cell]}" if cell in where else "at no goal"

    return outcome


def _tabular_effects(cfg) -> list[str]:
    out = []
    for g in cfg.goals:
        hp = ", ".join(f"{n}: {p:g}" for n, p in zip(_names(cfg), g.hit_probability))
        out.append(f"goal {g.name or g.label} pays {g.reward:g} with probability ({hp}), else {g.miss_reward:g}")
    for sl in cfg.slips:
        sp = ", ".join(f"{n}: {p:g}" for n, p in zip(_names(cfg), sl.success_probability))
        out.append(f"at {list(sl.state)} action {sl.action} succeeds with probability ({sp}), else action {sl.failure_action}")
    return out


def _names(cfg) -> tuple[str, ...]:
    return tuple(cfg.context_names) if cfg.context_names else tuple(f"u={u}" for u in range(cfg.n_contexts))


def _curves_from(values, policy_values, curves) -> dict[str, dict[str, np.ndarray]]:
    if curves is not None:
        return curves
    out: dict[str, dict[str, np.ndarray]] = {}
    for m, v in (values or {}).items():
        out[m] = {"values": np.atleast_2d(np.asarray(v, dtype=float))}
        if policy_values is not None and m in policy_values:
            out[m]["policy_values"] = np.atleast_2d(np.asarray(policy_values[m], dtype=float))
    return out


def _log_learners(rec, arena, bounds, curves, plan: list[_CurvePanel], v_star: float, s0: int, skip: np.ndarray) -> None:
    _log_curves(rec, plan, v_star, float(bounds.values.V_lo[s0]), float(bounds.values.V_hi[s0]))
    q_star = np.asarray(bounds.optimum.Q, dtype=float)
    for m, c in curves.items():
        _log_policies(rec, arena, m, c.get("policies"), c.get("policy_episodes"), q_star, skip)


def layout_for(arena, curves: dict[str, dict[str, np.ndarray]], bounds, v_star: float, s0: int, *, camera: bool) -> Split:
    """The default blueprint's layout of a recording of these curves and bounds (for screenshots and tests)."""
    return _layout_for(arena, curves, bounds, v_star, s0, camera=camera)[0]


def _layout_for(arena, curves, bounds, v_star: float, s0: int, *, camera: bool, camera_size: int = 256) -> tuple[Split, list[_CurvePanel]]:
    """The default layout and the curve panels' plan (titles, y-ranges, clipped curves)."""
    import rerun.blueprint as rrb

    plan = _plan_curves(curves, v_star, float(bounds.values.V_lo[s0]), float(bounds.values.V_hi[s0]))
    pairs = [cp for cp in plan if cp.key != "policy_value"]
    pv = plan[-1]
    layout = recording_layout(methods=list(curves), width=arena.width, height=arena.height, camera=camera,
                              curve_titles={cp.key: cp.title for cp in pairs}, policy_title=pv.title,
                              curve_axes={cp.key: rrb.ScalarAxis(range=(cp.lo, cp.hi)) for cp in pairs},
                              policy_axis=rrb.ScalarAxis(range=(pv.lo, pv.hi)), camera_size=camera_size)
    return layout, plan


def record_tabular_run(
    path: str | Path,
    *,
    scenario: Any,
    bounds: Any,
    values: dict[str, np.ndarray] | None = None,
    policy_values: dict[str, np.ndarray] | None = None,
    v_star: float | None = None,
    curves: dict[str, dict[str, np.ndarray]] | None = None,
    demonstrations: Demonstrations | None = None,
    live: LiveViewing | None = None,
    application_id: str = "causalnav",
) -> Path:
    """A tabular run (``causalnav reproduce``) as an ``.rrd`` (see the module docstring).

    Args:
        path: the ``.rrd`` to write.
        scenario: a :class:`causalnav.tabular.scenario.Scenario` (its arena, goals, contexts).
        bounds: a :class:`causalnav.experiments.bounds_stage.BoundsResult` (value and Q bounds, ``Q*``).
        values: method -> ``V_hat(s0)`` per trial and episode, shape (trials, E).
        policy_values: method -> the greedy policy's true value, shape (trials, E).
        v_star: ``V*(s0)``; default: ``bounds.optimum.V[s0]``.
        curves: instead of ``values``/``policy_values``: method -> ``{"values", "policy_values",
            "policies" (trials, K, S), "policy_episodes" (K,)}``.
        demonstrations: demonstrator episodes to draw (:func:`tabular_demonstrations`).
        live: also stream to a viewer while writing.
    """
    arena = scenario.arena
    cfg = scenario.config
    s0 = scenario.start_state
    v_star = float(bounds.optimum.V[s0]) if v_star is None else float(v_star)
    curves = _curves_from(values, policy_values, curves)
    layout, plan = _layout_for(arena, curves, bounds, v_star, s0, camera=False)
    goals = {(g.name or g.label): list(arena.labelled(g.label)) for g in cfg.goals}
    names = _names(cfg)
    with open_recording(path, recording_id=f"tabular-{cfg.name}", layout=layout, live=live, application_id=application_id) as rec:
        _log_arena(rec, arena, goals, [tuple(sl.state) for sl in cfg.slips])
        _log_start(rec, arena)
        if demonstrations is not None:
            _log_demonstrations(rec, arena, demonstrations, names, jitter=True)
        _log_bounds(rec, arena, bounds)
        _log_learners(rec, arena, bounds, curves, plan, v_star, s0, np.asarray(scenario.model.absorbing))
        _log_about(rec, names, cfg.context_prior, cfg.context_timing, _tabular_effects(cfg), demonstrations, _goal_outcome(arena, goals),
                   v_star, bounds, s0)
    return Path(path)


def _log_about(rec, names, prior, timing, effects, demos, outcome, v_star, bounds, s0) -> None:
    import rerun as rr

    text = _context_text(names, prior, timing, effects, demos, outcome, v_star, float(bounds.values.V_lo[s0]), float(bounds.values.V_hi[s0]))
    rec.log("context/about", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def _pick_episodes(collected: Any, n: int) -> list[int]:
    """``n`` recorded episodes (more if needed), chosen first to show every context the recorded ones hold."""
    eps = sorted(collected.paths)
    seen = {ep: {int(collected.contexts[k]) for k, _ in collected.paths[ep]} for ep in eps}
    chosen: list[int] = []
    covered: set[int] = set()
    while True:  # greedy set cover of the contexts
        best = max((ep for ep in eps if ep not in chosen), key=lambda ep: len(seen[ep] - covered), default=None)
        if best is None or not seen[best] - covered:
            break
        chosen.append(best)
        covered |= seen[best]
    chosen += [ep for ep in eps if ep not in chosen][: max(0, n - len(chosen))]
    return sorted(chosen)


def record_sim_run(
    path: str | Path,
    *,
    task: Any,
    physics: Any,
    collected: Any,
    bounds: Any,
    curves: dict[str, dict[str, np.ndarray]],
    v_star: float,
    frame_every: int = 2,
    episodes_shown: int = 3,
    log: Callable[[str], None] = print,
    live: LiveViewing | None = None,
) -> Path:
    """A MuJoCo run as an ``.rrd`` (see the module docstring): the demonstrator's recorded episodes physics step
    by physics step with the camera, the hidden context, the bounds, and the learners.

    Args:
        task: :class:`causalnav.sim.task.ArenaTask`. physics: the run's :class:`causalnav.sim.physics.Physics`
            (used to render frames; its state is overwritten).
        collected: :class:`causalnav.sim.collect.Collected` with ``paths`` of recorded episodes; the
            ``episodes_shown`` (``simulate.rerun_episodes``) shown are chosen to include every context.
        frame_every: 0 records no camera (``simulate.rerun_frame_every``); else the camera at ``CAMERA_FPS``.
        curves: method -> ``{"values", "policy_values", "policies", "policy_episodes"}`` as in
            :func:`record_tabular_run`.
        live: also stream to a viewer while writing.
    """
    import rerun as rr

    from causalnav.sim.gl import RenderingUnavailable

    cfg = task.config
    arena = task.arena
    sc = task.scenario
    s0 = arena.state_index(arena.start)
    names = _names(sc)
    renderer = None
    if frame_every > 0:
        try:
            from causalnav.sim.render import make_renderer

            renderer = make_renderer(physics, cfg.render_size)
        except RenderingUnavailable as exc:
            log(f"rerun: no camera frames ({exc})")
    layout, plan = _layout_for(arena, curves, bounds, v_star, s0, camera=renderer is not None, camera_size=cfg.render_size)
    shown = _pick_episodes(collected, episodes_shown)
    dt = float(physics.model.opt.timestep)
    stride = max(1, int(round(1.0 / (CAMERA_FPS * dt))))
    demos = Demonstrations(
        segments=tuple(tuple(np.vstack([collected.start[k][None], p]) / cfg.cell_size for k, p in collected.paths[ep]) for ep in shown),
        contexts=tuple(np.array([int(collected.contexts[k]) for k, _ in collected.paths[ep]]) for ep in shown))
    goals = task.goals_by_name()
    try:
        with open_recording(path, recording_id=f"sim-{sc.name}", layout=layout, live=live) as rec:
            _log_arena(rec, arena, goals, list(task.wind_of))
            _log_start(rec, arena)
            _log_demonstrations(rec, arena, demos, names, jitter=False)
            _log_bounds(rec, arena, bounds)
            _log_learners(rec, arena, bounds, curves, plan, v_star, s0, np.array([task.is_goal(s) for s in range(arena.n_states)]))
            _log_about(rec, names, sc.context_prior, sc.context_timing, _sim_effects(task), demos, _goal_outcome(arena, goals), v_star, bounds, s0)
            t_off = 0.0
            still = None
            for j, ep in enumerate(shown):
                for i, (k, p) in enumerate(collected.paths[ep]):
                    u = int(collected.contexts[k])
                    traj = np.vstack([collected.start[k][None], p])  # metres, (n, 2)
                    times = t_off + dt * np.arange(len(traj))
                    rec.send_columns("arena/robot", indexes=[rr.TimeColumn("sim_time", duration=times)],
                                     columns=rr.Points2D.columns(positions=_map_xy(arena, traj / cfg.cell_size),
                                                                 colors=np.tile(np.array(context_colour(u), dtype=np.uint8), (len(traj), 1)),
                                                                 radii=np.full(len(traj), 0.2)))
                    rec.set_time("sim_time", duration=float(times[0]))
                    rec.log("context/u", rr.Scalars(float(u)))
                    rec.log("context/log", rr.TextLog(f"demonstrator episode {ep}, macro-step {i}: {names[u]}; action "
                                                      f"{int(collected.records.action[k]) + 1}, reward {float(collected.records.reward[k]):g}"))
                    if renderer is not None:
                        physics.set_light(task.light(u))
                        for f in range(0, len(traj), stride):
                            physics.reset_to(traj[f])
                            frame = renderer.render(physics)
                            rec.set_time("sim_time", duration=float(times[f]))
                            rec.log("camera/replay", _jpeg(frame, draw_order=0.0))
                            if j == 0:
                                still = frame
                    t_off = float(times[-1]) + dt
                t_off += 1.0  # a visible gap between episodes
            rec.reset_time()
            if still is not None:
                rec.log("camera/still", _jpeg(still, draw_order=-20.0), static=True)  # under the replay's frames
    finally:
        if renderer is not None:
            renderer.close()
    return Path(path)


def _jpeg(frame: np.ndarray, *, draw_order: float, quality: int = 75):
    """An RGB frame (H, W, 3) as a JPEG ``rerun.EncodedImage`` with an explicit draw order (images share one by default)."""
    import io

    import rerun as rr
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(frame)).save(buf, format="JPEG", quality=quality)
    return rr.EncodedImage(contents=buf.getvalue(), media_type="image/jpeg", draw_order=draw_order)


def _sim_effects(task) -> list[str]:
    names = _names(task.scenario)
    out = _tabular_effects(task.scenario)
    out = [e for e in out if e.startswith("goal")]  # the simulator ignores the tabular slips
    for w in task.config.wind:
        sp = ", ".join(f"{n}: {p:g}" for n, p in zip(names, w.storm_probability))
        way = {(0.0, -1.0): "down", (0.0, 1.0): "up", (1.0, 0.0): "right", (-1.0, 0.0): "left"}.get(tuple(map(float, w.direction)), str(tuple(w.direction)))
        out.append(f"wind at {list(w.cell)}: storm probability ({sp}); a storm blows the robot {way} a cell")
    if task.config.light_diffuse:
        out.append("room light per context: " + ", ".join(f"{n}: {tuple(c)}" for n, c in zip(names, task.config.light_diffuse)))
    return out

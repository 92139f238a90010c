"""Rerun recordings (``.rrd``) of runs: the arena, the robot, the hidden context, camera frames, value curves and bounds.

rerun is imported inside the functions only. Entities:

- ``arena/walls``, ``arena/goals``, ``arena/wind`` (static): the map's geometry, in 2D
  map coordinates ``(x, row)`` with ``row = height - 1 - y`` (rerun's 2D views point y
  down; this draws the arena as the ASCII map reads), one unit per cell;
- ``arena/robot``: the robot's position per physics step on the ``sim_time`` timeline
  (seconds) and per macro-step on the ``step`` timeline (simulator runs only);
- ``ground_truth/context``: the hidden context ``u`` per macro-step (ground truth, never
  given to a learner), with ``ground_truth/context_name`` as text;
- ``camera``: rendered top-down frames every ``simulate.rerun_frame_every`` macro-steps;
- ``curves/<method>``, ``curves/V_star``: mean ``V_hat(s0)`` over trials per episode (``episode`` timeline);
- ``bounds/V_lo``, ``bounds/V_hi``, ``bounds/width``: the value bounds as per-cell images (static).

A default blueprint shows the arena, the camera and the curves.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

METHOD_COLOURS = {"q": (31, 119, 180), "cbc_q": (191, 0, 191), "ucb_q": (44, 160, 44), "cb_ucb_q": (214, 39, 40)}


def _map_xy(arena, xy: np.ndarray) -> np.ndarray:
    """World cells ``(x, y)`` -> map coordinates ``(x, height - 1 - y)``; shape (..., 2)."""
    xy = np.asarray(xy, dtype=float)
    return np.stack([xy[..., 0], (arena.height - 1) - xy[..., 1]], axis=-1)


def _blueprint(with_camera: bool):
    import rerun.blueprint as rrb

    left = rrb.Spatial2DView(origin="/arena", name="arena", contents=["/arena/**"])
    right = [rrb.TimeSeriesView(origin="/curves", name="value curves V_hat(s0)")]
    if with_camera:
        right.insert(0, rrb.Spatial2DView(origin="/camera", name="top-down camera"))
    right.append(rrb.TimeSeriesView(origin="/ground_truth", name="hidden context (ground truth)"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(left, rrb.Spatial2DView(origin="/bounds", name="value bounds per cell")), rrb.Vertical(*right)), collapse_panels=True)


def _log_arena(rec, arena, goal_cells: dict[str, list[tuple[int, int]]], wind_cells: list[tuple[int, int]]) -> None:
    import rerun as rr

    walls = sorted(arena.walls)
    border = [(x, y) for x in range(-1, arena.width + 1) for y in (-1, arena.height)] + [(x, y) for x in (-1, arena.width) for y in range(arena.height)]
    cells = np.array(walls + border, dtype=float).reshape(-1, 2)
    rec.log("arena/walls", rr.Boxes2D(centers=_map_xy(arena, cells), half_sizes=np.full((len(cells), 2), 0.5), colors=(77, 82, 92)), static=True)
    free = np.array(arena.cells, dtype=float)
    rec.log("arena/floor", rr.Boxes2D(centers=_map_xy(arena, free), half_sizes=np.full((len(free), 2), 0.48), colors=(220, 220, 214)), static=True)
    palette = {"red": (217, 38, 38), "green": (38, 178, 51)}
    for name, cs in goal_cells.items():
        pts = _map_xy(arena, np.array(cs, dtype=float))
        rec.log(f"arena/goals/{name}", rr.Points2D(pts, radii=0.4, colors=palette.get(name.lower(), (230, 180, 25)), labels=[name] * len(cs)), static=True)
    if wind_cells:
        w = _map_xy(arena, np.array(wind_cells, dtype=float))
        rec.log("arena/wind", rr.Boxes2D(centers=w, half_sizes=np.full((len(w), 2), 0.45), colors=(77, 153, 255), labels=["wind"] * len(w)), static=True)


def _cell_image(arena, values: np.ndarray) -> np.ndarray:
    """Per-state values -> an RGB image (height, width, 3), rows as the map; walls dark grey."""
    import matplotlib

    v = np.asarray(values, dtype=float)
    lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
    norm = (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)
    cmap = matplotlib.colormaps["viridis"]
    img = np.full((arena.height, arena.width, 3), 60, dtype=np.uint8)
    for s, (x, y) in enumerate(arena.cells):
        img[arena.height - 1 - y, x] = (np.array(cmap(norm[s])[:3]) * 255).astype(np.uint8)
    return img


def _log_bounds(rec, arena, bounds) -> None:
    import rerun as rr

    V_lo, V_hi = bounds.values.V_lo, bounds.values.V_hi
    for name, v in (("V_lo", V_lo), ("V_hi", V_hi), ("width", V_hi - V_lo)):
        rec.log(f"bounds/{name}", rr.Image(_cell_image(arena, v)), static=True)
    txt = "\n".join(f"[{x}, {y}]: [{V_lo[s]:.3f}, {V_hi[s]:.3f}]" for s, (x, y) in enumerate(arena.cells))
    rec.log("bounds/values", rr.TextDocument(txt), static=True)


def _log_curves(rec, values: dict[str, np.ndarray], v_star: float | None) -> None:
    import rerun as rr

    for method, arr in values.items():
        arr = np.atleast_2d(np.asarray(arr, dtype=float))
        ep = np.arange(1, arr.shape[1] + 1)
        rec.log(f"curves/{method}", rr.SeriesLines(colors=METHOD_COLOURS.get(method, (128, 128, 128)), names=method), static=True)
        rec.send_columns(f"curves/{method}", indexes=[rr.TimeColumn("episode", sequence=ep)], columns=rr.Scalars.columns(scalars=arr.mean(0)))
        if v_star is not None:
            rec.send_columns("curves/V_star", indexes=[rr.TimeColumn("episode", sequence=ep)], columns=rr.Scalars.columns(scalars=np.full(len(ep), v_star)))
    if v_star is not None:
        rec.log("curves/V_star", rr.SeriesLines(colors=(0, 0, 0), names="V*"), static=True)


def record_tabular_run(
    path: str | Path,
    *,
    scenario: Any,
    bounds: Any,
    values: dict[str, np.ndarray] | None = None,
    policy_values: dict[str, np.ndarray] | None = None,
    v_star: float | None = None,
    curves: dict[str, dict[str, np.ndarray]] | None = None,
    application_id: str = "causalnav",
) -> Path:
    """A tabular run (``causalnav reproduce``) as an ``.rrd``: the arena (static), bounds images, value curves.

    Args:
        path: the ``.rrd`` to write.
        scenario: a :class:`causalnav.tabular.scenario.Scenario` (its arena and goals).
        bounds: a :class:`causalnav.experiments.bounds_stage.BoundsResult` (``values.V_lo``/``V_hi`` per state).
        values: method -> ``V_hat(s0)`` per trial and episode, shape (trials, E).
        policy_values: method -> the greedy policy's true value, shape (trials, E) (logged as ``policy_value/<method>``).
        v_star: ``V*(s0)``, drawn as a reference line.
        curves: alternatively, method -> ``{"values": ..., "policy_values": ...}``.
    """
    import rerun as rr

    if curves is not None:
        values = values or {m: c["values"] for m, c in curves.items()}
        policy_values = policy_values or {m: c["policy_values"] for m, c in curves.items() if c.get("policy_values") is not None}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id, recording_id=f"tabular-{scenario.config.name}")
    tmp = path.with_name(f".{path.name}.tmp")
    rec.save(tmp, default_blueprint=_blueprint(with_camera=False))
    arena = scenario.arena
    goals = {(g.name or g.label): list(arena.labelled(g.label)) for g in scenario.config.goals}
    _log_arena(rec, arena, goals, [tuple(sl.state) for sl in scenario.config.slips])
    start = _map_xy(arena, np.array([arena.start], dtype=float))
    rec.log("arena/start", rr.Points2D(start, radii=0.2, colors=(25, 115, 217), labels=["start"]), static=True)
    _log_bounds(rec, arena, bounds)
    _log_curves(rec, values or {}, v_star)
    for method, arr in (policy_values or {}).items():
        arr = np.atleast_2d(np.asarray(arr, dtype=float))
        ep = np.arange(1, arr.shape[1] + 1)
        rec.send_columns(f"policy_value/{method}", indexes=[rr.TimeColumn("episode", sequence=ep)], columns=rr.Scalars.columns(scalars=arr.mean(0)))
    rec.flush()
    rec.disconnect()
    tmp.replace(path)
    return path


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
    log: Callable[[str], None] = print,
) -> Path:
    """A MuJoCo run as an ``.rrd``: the arena, the demonstrator's recorded episodes physics step by physics step,
    the hidden context, camera frames, the learners' curves and the bounds (see the module docstring).

    Args:
        task: :class:`causalnav.sim.task.ArenaTask`. physics: the run's :class:`causalnav.sim.physics.Physics`
            (used to render frames; its state is overwritten).
        collected: :class:`causalnav.sim.collect.Collected` with ``paths`` of the recorded episodes.
        frame_every: a rendered camera frame every this many macro-steps (0: none).
    """
    import rerun as rr

    from causalnav.sim.gl import RenderingUnavailable

    cfg = task.config
    arena = task.arena
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = frame_every > 0
    renderer = None
    if frames:
        try:
            from causalnav.sim.render import make_renderer

            renderer = make_renderer(physics, cfg.render_size)
        except RenderingUnavailable as exc:
            log(f"rerun: no camera frames ({exc})")
    rec = rr.RecordingStream("causalnav", recording_id=f"sim-{task.scenario.name}")
    tmp = path.with_name(f".{path.name}.tmp")
    rec.save(tmp, default_blueprint=_blueprint(with_camera=renderer is not None))
    _log_arena(rec, arena, task.goals_by_name(), list(task.wind_of))
    _log_bounds(rec, arena, bounds)
    _log_curves(rec, {m: c["values"] for m, c in curves.items()}, v_star)
    names = task.scenario.context_names or tuple(f"u={u}" for u in range(task.n_contexts))
    dt = physics.model.opt.timestep
    t_off = 0.0
    step = 0
    rec_idx = collected.records
    for ep in sorted(collected.paths):
        for i, (k, p) in enumerate(collected.paths[ep]):
            u = int(collected.contexts[k])
            start = collected.start[k] / cfg.cell_size
            traj = np.vstack([start[None], p / cfg.cell_size])
            times = t_off + dt * np.arange(len(traj))
            rec.send_columns("arena/robot", indexes=[rr.TimeColumn("sim_time", duration=times)],
                             columns=rr.Points2D.columns(positions=_map_xy(arena, traj)))
            rec.set_time("step", sequence=step)
            rec.set_time("sim_time", duration=float(times[0]))
            rec.log("arena/robot", rr.Points2D(_map_xy(arena, start[None]), radii=0.2, colors=(25, 115, 217)))
            rec.log("ground_truth/context", rr.Scalars(float(u)))
            rec.log("ground_truth/context_name", rr.TextLog(f"episode {ep}, macro-step {i}: {names[u]}; action {int(rec_idx.action[k]) + 1}, reward {float(rec_idx.reward[k]):g}"))
            if renderer is not None and step % frame_every == 0:
                physics.reset_to(p[-1])
                physics.set_light(task.light(u))
                rec.log("camera", rr.Image(renderer.render(physics)).compress(jpeg_quality=80))
            t_off = float(times[-1]) + dt
            step += 1
        t_off += 1.0  # a visible gap between episodes
    rec.reset_time()
    if renderer is not None:
        renderer.close()
    rec.flush()
    rec.disconnect()
    tmp.replace(path)
    return path

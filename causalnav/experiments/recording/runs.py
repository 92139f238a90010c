"""A run's recording: :func:`record_tabular_run` (``causalnav reproduce``) and :func:`record_sim_run` (``causalnav run``, with the demonstrator's episodes replayed on ``sim_time`` and the camera)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.experiments.recording.context_panel import _goal_outcome, _log_about, _names, _sim_effects, _tabular_effects
from causalnav.experiments.recording.layout import Split, recording_layout
from causalnav.experiments.recording.learners import _CurvePanel, _curves_from, _log_learners, _plan_curves
from causalnav.experiments.recording.scene import Demonstrations, _log_arena, _log_bounds, _log_demonstrations, _log_start
from causalnav.experiments.recording.sinks import LiveViewing, open_recording
from causalnav.experiments.recording.style import _map_xy, context_colour

#: Camera frames per simulated second in the replay of the demonstrator's episodes.
CAMERA_FPS = 10.0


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
                                                                 radii=np.full(len(traj), cfg.robot_radius / cfg.cell_size)))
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

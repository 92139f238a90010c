"""Progress while a job runs: each finished trial streamed to a viewer as a second recording, ``progress-<key>``."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.experiments.recording.layout import Panel, Split, _arena_bounds, blueprint
from causalnav.experiments.recording.learners import _send_series
from causalnav.experiments.recording.scene import _log_arena, _log_bounds, _log_start
from causalnav.experiments.recording.sinks import LiveViewing, serve_web_viewer
from causalnav.experiments.recording.style import METHOD_COLOURS, METHOD_NAMES, _slug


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

"""The default blueprint: panels and splits as data (:class:`Panel`, :class:`Split`), their rectangles, and the rerun blueprint built from them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from causalnav.experiments.recording.style import METHOD_NAMES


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

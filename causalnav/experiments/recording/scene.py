"""The static scene of every recording: the arena, the start, the demonstrator's paths by hidden context, the causal value and Q bounds."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from causalnav.experiments.recording.style import _grid_image, _map_xy, _slug, _viridis, context_colour

#: Demonstrator episodes shown in a tabular recording.
TABULAR_DEMO_EPISODES = 24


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

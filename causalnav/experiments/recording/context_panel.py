"""The hidden-context panel (``context/about``): the contexts, their prior and colour, what they change, where the drawn episodes ended."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from causalnav.experiments.recording.scene import Demonstrations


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


def _log_about(rec, names, prior, timing, effects, demos, outcome, v_star, bounds, s0) -> None:
    import rerun as rr

    text = _context_text(names, prior, timing, effects, demos, outcome, v_star, float(bounds.values.V_lo[s0]), float(bounds.values.V_hi[s0]))
    rec.log("context/about", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def _sim_effects(task) -> list[str]:
    names = _names(task.scenario)
    out = _tabular_effects(task.scenario)
    out = [e for e in out if e.startswith("goal")]  # the simulator ignores the tabular slips
    for w in task.config.wind:
        sp = ", ".join(f"{n}: {p:g}" for n, p in zip(names, w.storm_probability))
        d = tuple(map(float, w.direction))
        way = {(0.0, -1.0): "down", (0.0, 1.0): "up", (1.0, 0.0): "right", (-1.0, 0.0): "left"}.get(d, f"along ({d[0]:g}, {d[1]:g})")
        # Not "a cell": how far a storm carries the robot depends on the move (a move down is carried two cells).
        out.append(f"wind at {list(w.cell)}: storm probability ({sp}); a storm overpowers the servo and blows the robot {way}")
    if task.config.light_diffuse:
        out.append("room light per context: " + ", ".join(f"{n}: {tuple(c)}" for n, c in zip(names, task.config.light_diffuse)))
    return out

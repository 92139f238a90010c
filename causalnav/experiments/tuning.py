"""Hyperparameter screening shared by ``causalnav reproduce --tune`` and ``causalnav run --tune``.

Every learner of ``learning.methods`` is run on its family's grid
(:class:`~causalnav.experiments.config.GridConfig`: the ``q`` axes for Q-learning and
its causal variants, the ``ucb`` axes for UCB-Q and its), with the same grid, trials
and episodes for a baseline and its causal variants, on tuning seeds
(:data:`~causalnav.experiments.seeds.TUNE`) that the measurement never uses. A grid
point's score is the learner's mean greedy-policy regret over the tuning trials, the
metric the comparisons report; the smallest wins. Where the winner sits on an edge of
an axis, the axis is extended by one value past that edge (:func:`extend_axis`) and the
new points are run, until the winner is interior, the edge is the hyperparameter's
admissible bound, or ``grid.max_extensions`` is reached; ``tuning.json`` says which.

All grid points of a learner share the tuning seeds (common random numbers), so the
ranking compares points on the same environment streams.

With ``grid.confirm_trials`` set, a confirmation stage follows (:func:`confirm`): every
winner is run on that many tuning trials, and one whose final greedy policy is optimal in
fewer than ``grid.confirm_min_final_optimal`` of them (a stall too rare for the screening's
trials to show) is replaced by the best of the points the screening could not tell from it
that meets the share. ``tuning.json`` keeps both stages.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np

from causalnav.agents import learner
from causalnav.atomicio import atomic_save_npz, atomic_write_json, atomic_write_text
from causalnav.configio import ConfigError
from causalnav.experiments.config import GridConfig, LearningConfig
from causalnav.experiments.scoring import episodes_to_optimal_policy, policy_is_optimal, quartiles, share_interval
from causalnav.experiments.seeds import TUNE
from causalnav.experiments.trials import EnvFactory, TrialSpec, identity_arrays, run_trial, run_trials

#: An edge this close to an open bound (as a fraction of the admissible range's width) counts as at the bound.
OPEN_BOUND_RESOLUTION = 0.025

#: What a tuning trial keeps (scalars; a grid has hundreds of trials, their curves are not kept).
TUNING_KEYS = ("greedy_regret", "online_regret", "episodes_to_optimal", "final_optimal", "final_value_error")


@dataclass(frozen=True)
class Axis:
    """One tuned hyperparameter: its field in the hyperparameter dataclass and in the grid, its scale and admissible range."""

    name: str
    grid_field: str
    scale: Literal["log", "linear"]
    lo: float
    hi: float
    lo_closed: bool
    hi_closed: bool

    def admissible(self, x: float) -> bool:
        """Whether ``x`` lies in the admissible range."""
        above = x >= self.lo if self.lo_closed else x > self.lo
        below = x <= self.hi if self.hi_closed else x < self.hi
        return above and below


#: The tuned axes of each hyperparameter family (a registry row's ``hyper_field``).
FAMILY_AXES: dict[str, tuple[Axis, ...]] = {
    # q_init's admissible range is the a-priori range of values, [r_min, r_max] / (1 - gamma), set per
    # scenario by grid_builders; an empty grid.q_q_init leaves it untuned (each learner's own q_init).
    "q": (Axis("epsilon", "q_epsilon", "log", 0.0, 1.0, False, True),
          Axis("lr_exponent", "q_lr_exponent", "linear", 0.5, 1.0, False, True),
          Axis("q_init", "q_q_init", "linear", -math.inf, math.inf, True, True)),
    "ucb": (Axis("bonus_scale", "ucb_bonus_scale", "log", 0.0, math.inf, True, False),
            Axis("horizon", "ucb_horizon", "log", 1.0, math.inf, True, False)),
}


def family_axes(family: str) -> tuple[Axis, ...]:
    """The axes of ``family``.

    Raises:
        ValueError: a family without a grid (a new hyperparameter type: add its axes here and in GridConfig).
    """
    try:
        return FAMILY_AXES[family]
    except KeyError:
        raise ValueError(f"no tuning grid for the hyperparameter family {family!r}; add its axes to "
                         "causalnav.experiments.tuning.FAMILY_AXES and its values to GridConfig") from None


def _tidy(x: float) -> float:
    return float(f"{x:.6g}")


def extend_axis(axis: Axis, values: Sequence[float], side: Literal["low", "high"]) -> float | None:
    """The next value past an edge of ``values``, or None when the edge cannot move.

    A log axis continues the ratio of its two outermost values, a linear one their step.
    A candidate outside the admissible range is replaced by the bound itself when the
    bound is closed, or by the midpoint between the edge and an open bound. None: fewer
    than two values (the axis is fixed, not tuned), the edge is already the closed bound,
    or it lies within ``OPEN_BOUND_RESOLUTION`` of the range's width from an open bound.
    """
    v = sorted(values)
    if len(v) < 2:
        return None
    e, n = (v[0], v[1]) if side == "low" else (v[-1], v[-2])
    if axis.scale == "log" and e > 0 and n > 0:
        cand = e * (e / n)
    else:
        cand = e - (n - e)
    cand = _tidy(cand)  # before the range check: 0.55 - 0.05 is 0.5000000000000001, inside (0.5, 1] by round-off only
    bound, closed = (axis.lo, axis.lo_closed) if side == "low" else (axis.hi, axis.hi_closed)
    if not axis.admissible(cand):
        if e == bound or not math.isfinite(bound):
            return None
        if not closed and abs(e - bound) <= OPEN_BOUND_RESOLUTION * (axis.hi - axis.lo):
            return None  # as close to an open bound as is worth resolving: halving the gap forever would not end
        cand = bound if closed else (e + bound) / 2
    cand = _tidy(cand)
    if cand in v or not axis.admissible(cand):
        return None
    return cand


@dataclass(frozen=True)
class TuneTarget:
    """One scenario to tune on: its learners' config, the model the greedy policies are scored in, the bounds, the environment.

    Attributes:
        key: the scenario's seed key (tuning seeds derive from it with the TUNE tag).
        seed: root seed.
        learning: the config's ``[learning]`` (methods, family tables, grid, budgets).
        model: the contextual MDP (ground truth of the greedy policies' values).
        start_state: s0. v_star: ``V*(s0)``.
        q_lo, q_hi: causal Q bounds, shape (S, A).
        env: the environment factory the tuning trials run in.
        max_steps: the episode length bound.
        env_note: what ``env`` is, for ``tuning.json`` (e.g. a tabular stand-in for the simulator).
    """

    key: str
    seed: int
    learning: LearningConfig
    model: Any
    start_state: int
    v_star: float
    q_lo: np.ndarray
    q_hi: np.ndarray
    env: EnvFactory
    max_steps: int
    env_note: str


def tuning_trial(spec: TrialSpec, *, v_star: float) -> dict[str, np.ndarray]:
    """Run one tuning trial and keep its scalars (:data:`TUNING_KEYS`), written atomically if ``spec.path`` is set."""
    res = run_trial(dataclasses.replace(spec, path=None))
    p, g = res["policy_values"], res["returns"]
    eto = episodes_to_optimal_policy(p, v_star)
    out = {
        "greedy_regret": np.array(float(np.sum(v_star - p))),
        "online_regret": np.array(float(np.sum(v_star - g))),
        "episodes_to_optimal": np.array(-1 if eto is None else eto),
        "final_optimal": np.array(bool(policy_is_optimal(p[-1], v_star))),
        "final_value_error": np.array(float(abs(res["values"][-1] - v_star))),
    }
    if spec.path is not None:
        atomic_save_npz(spec.path, **identity_arrays(spec), **out)
    return out


def _hyper_id(hyper: Any) -> str:
    return hashlib.sha256(json.dumps(dataclasses.asdict(hyper), sort_keys=True).encode()).hexdigest()[:12]


def score_point(results: list[dict[str, np.ndarray]]) -> dict[str, Any]:
    """A grid point's scores over its tuning trials: the mean greedy-policy regret (the score) with its standard error, and the rest."""
    greedy = np.array([float(r["greedy_regret"]) for r in results])
    online = np.array([float(r["online_regret"]) for r in results])
    eto = [None if int(r["episodes_to_optimal"]) < 0 else int(r["episodes_to_optimal"]) for r in results]
    se = float(greedy.std(ddof=1) / math.sqrt(len(greedy))) if len(greedy) > 1 else None
    return {
        "score": float(greedy.mean()),
        "score_stderr": se,
        "greedy_regret": quartiles(greedy.tolist()),
        "online_regret": quartiles(online.tolist()),
        "episodes_to_optimal_policy": quartiles(eto),
        "final_policy_optimal": float(np.mean([bool(r["final_optimal"]) for r in results])),
        "final_abs_error": float(np.mean([float(r["final_value_error"]) for r in results])),
    }


def pick_winner(points: list[dict[str, Any]], axes: dict[str, list[float]]) -> dict[str, Any]:
    """The smallest-score point and where it sits on each axis.

    Args:
        points: ``{"values": {axis: value}, "score": float, ...}``.
        axes: every axis's current values.

    Returns:
        ``{"point", "edges": {axis: "low" | "high"}}`` (an axis with one value has no edge).
    """
    best = min(points, key=lambda p: (p["score"], p.get("greedy_regret", {}).get("median") or 0.0))
    edges = {}
    for name, vals in axes.items():
        if len(vals) < 2:
            continue
        x = best["values"][name]
        if x == min(vals):
            edges[name] = "low"
        elif x == max(vals):
            edges[name] = "high"
    return {"point": best, "edges": edges}


def edge_status(axes: Sequence[Axis], axis_values: dict[str, list[float]], edges: dict[str, str]) -> tuple[list[str], list[str]]:
    """Of a winner's ``edges``, those that cannot move (the hyperparameter's admissible bound) and those that could
    but ran out of extensions, each in axis order."""
    stuck = [a.name for a in axes if a.name in edges and extend_axis(a, axis_values[a.name], edges[a.name]) is None]
    return stuck, [a.name for a in axes if a.name in edges and a.name not in stuck]


def screen(evaluate: Callable[[dict[str, list[tuple[dict[str, float], Any]]]], dict[str, list[dict[str, Any]]]],
           grids: dict[str, tuple[tuple[Axis, ...], dict[str, list[float]], Callable[[dict[str, float]], Any]]], *,
           max_extensions: int, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Screen several learners' grids in rounds, extending every edge winner's axis, all learners of a round run together.

    Args:
        evaluate: maps ``{method: [(axis values, hyper), ...]}`` to ``{method: [scores, ...]}``
            (:func:`score_point` dicts, in the same order).
        grids: per method, its axes, their starting values and a builder ``axis values -> hyper``.
        max_extensions: how many times one axis of one method may be extended.

    Returns:
        per method: ``axes`` (final values), ``points`` (every point's values, hyper and
        scores, best first), ``winner`` (its hyper), ``edges``, ``winner_on_edge``,
        ``at_admissible_bound`` (edges that cannot move), ``extensions`` per axis.
    """
    state = {m: {"axes": {a.name: sorted(vals[a.name]) for a in axes}, "points": [], "ext": {a.name: 0 for a in axes}}
             for m, (axes, vals, _) in grids.items()}
    todo = {m: [dict(zip(st["axes"], combo)) for combo in itertools.product(*st["axes"].values())] for m, st in state.items()}
    while any(todo.values()):
        batch = {m: [(v, grids[m][2](v)) for v in vs] for m, vs in todo.items() if vs}
        scores = evaluate(batch)
        for m, items in batch.items():
            for (v, hyper), sc in zip(items, scores[m]):
                state[m]["points"].append({"values": v, "hyper": dataclasses.asdict(hyper), **sc})
        todo = {}
        for m in batch:
            st, axes = state[m], grids[m][0]
            win = pick_winner(st["points"], st["axes"])
            new = []
            for a in axes:
                side = win["edges"].get(a.name)
                if side is None or st["ext"][a.name] >= max_extensions:
                    continue
                x = extend_axis(a, st["axes"][a.name], side)
                if x is None:
                    continue
                st["axes"][a.name] = sorted([*st["axes"][a.name], x])
                st["ext"][a.name] += 1
                others = [[x] if b.name == a.name else st["axes"][b.name] for b in axes]
                new += [dict(zip([b.name for b in axes], combo)) for combo in itertools.product(*others)]
                log(f"  {m}: winner at the {side} edge of {a.name}; extending to {x}")
            seen = {json.dumps(p["values"], sort_keys=True) for p in st["points"]}
            todo[m] = [v for v in new if json.dumps(v, sort_keys=True) not in seen]
    report = {}
    for m, st in state.items():
        axes = grids[m][0]
        win = pick_winner(st["points"], st["axes"])
        stuck, exhausted = edge_status(axes, st["axes"], win["edges"])
        best = win["point"]
        se = best.get("score_stderr")
        near = [p for p in st["points"] if p is not best and se is not None and p["score"] <= best["score"] + 2 * se]
        report[m] = {
            "axes": st["axes"],
            "winner": best["hyper"],
            "winner_values": best["values"],
            "winner_score": best["score"],
            "winner_score_stderr": se,
            "edges": win["edges"],
            "winner_on_edge": bool(win["edges"]),
            # An edge that cannot move (the hyperparameter's admissible bound), and one that could but ran out of extensions.
            "at_admissible_bound": stuck,
            "extensions_exhausted": exhausted,
            "extensions": st["ext"],
            # Points the tuning trials cannot tell from the winner (within two standard errors of its mean).
            "within_2se_of_winner": [p["values"] for p in near],
            # Among the points the tuning cannot tell apart, the one that costs least while learning (for the
            # reader: the winner is chosen on greedy-policy regret alone, the metric reported).
            "least_online_regret_within_2se": min([best, *near], key=lambda p: p.get("online_regret", {}).get("mean") or 0.0)["values"],
            "points": sorted(st["points"], key=lambda p: p["score"]),
        }
    return report


def finalists(report: dict[str, Any], within_se: float) -> list[dict[str, float]]:
    """The screening's winner and every point within ``within_se`` of its standard errors, winner first, best first.

    Args:
        report: one method's entry of :func:`screen` (``winner_values``, ``winner_score``,
            ``winner_score_stderr``, ``points`` best first).
        within_se: how many standard errors of the winner's score a point may lie above it.

    Returns:
        the finalists' axis values (just the winner's when its standard error is unknown: one tuning trial).
    """
    se = report["winner_score_stderr"]
    out = [report["winner_values"]]
    if se is None:
        return out
    for p in report["points"]:
        if p["values"] != report["winner_values"] and p["score"] <= report["winner_score"] + within_se * se:
            out.append(p["values"])
    return out


def confirm_pick(scored: list[dict[str, Any]], min_final_optimal: float) -> dict[str, Any]:
    """The confirmed winner among finalists scored on the confirmation trials, the screening's winner first.

    The screening's winner stands when its final greedy policy is optimal in at least
    ``min_final_optimal`` of the confirmation trials: the confirmation tests the issue's
    constraint, it does not re-rank on the metric. A winner that fails it is replaced by the
    finalist of least mean greedy-policy regret among those that meet it; when none does, by the
    one with the largest such share, and the least regret among those.

    Args:
        scored: ``{"values", "score", "final_policy_optimal", ...}`` per finalist (:func:`score_point`),
            the screening's winner first (when it meets the share, the others need not be scored).

    Returns:
        ``{"point": the chosen entry, "feasible": whether it meets the share}``.
    """
    if not scored:
        raise ValueError("confirm_pick needs at least one finalist")
    if scored[0]["final_policy_optimal"] >= min_final_optimal:
        return {"point": scored[0], "feasible": True}
    feasible = [p for p in scored if p["final_policy_optimal"] >= min_final_optimal]
    if feasible:
        return {"point": min(feasible, key=lambda p: p["score"]), "feasible": True}
    return {"point": min(scored, key=lambda p: (-p["final_policy_optimal"], p["score"])), "feasible": False}


def _with_values(base: Any, values: dict[str, float]) -> Any:
    return dataclasses.replace(base, **values)


def grid_builders(learning: LearningConfig, methods: Sequence[str], *,
                  value_range: tuple[float, float] | None = None) -> dict[str, tuple[tuple[Axis, ...], dict[str, list[float]], Callable]]:
    """Per method: its family's axes, the grid's starting values, and a builder from axis values to hyperparameters.

    Every key the grid does not vary is the learner's own configured value (``hyper_for``: e.g.
    ``q_init`` when ``grid.q_q_init`` is empty, ``delta``, ``running_minimum``), so a causal
    learner and its baseline differ only where their shipped values do outside the grid.

    Args:
        value_range: ``(r_min, r_max) / (1 - gamma)``, the a-priori range of values: the
            admissible range of the ``q_init`` axis (a start outside it is no more pessimistic
            or optimistic than its end). None: the axis is unbounded.
    """
    G: GridConfig = learning.grid
    out = {}
    for m in methods:
        spec = learner(m)
        axes = tuple(a for a in family_axes(spec.hyper_field) if getattr(G, a.grid_field))
        if value_range is not None:
            axes = tuple(dataclasses.replace(a, lo=float(value_range[0]), hi=float(value_range[1])) if a.name == "q_init" else a
                         for a in axes)
        base = learning.hyper_for(m)
        vals = {a.name: list(getattr(G, a.grid_field)) for a in axes}
        for a in axes:
            for x in vals[a.name]:
                if not a.admissible(x):
                    span = f"{'[' if a.lo_closed else '('}{a.lo:g}, {a.hi:g}{']' if a.hi_closed else ')'}"
                    raise ValueError(f"grid.{a.grid_field}: {x} is outside the admissible range of {a.name}, {span}")
        out[m] = (axes, vals, partial(_with_values, base))
    return out


def confirm(methods: dict[str, Any], evaluate: Callable[..., dict[str, list[dict[str, Any]]]],
            grids: dict[str, tuple[tuple[Axis, ...], dict[str, list[float]], Callable]], G: GridConfig, *,
            log: Callable[[str], None] = print) -> None:
    """The confirmation stage: check every learner's winner on ``G.confirm_trials`` tuning trials, replace the ones that stall.

    Twelve trials rarely show a stall that one trial in twenty suffers (``0.95 ** 12 = 0.54``) and
    hardly move a mean for it. Each winner is run on the confirmation trials (the screening's are
    its first ones); one whose final greedy policy is optimal in fewer than
    ``G.confirm_min_final_optimal`` of them is replaced as :func:`confirm_pick` says, from the
    points the screening could not tell from it (:func:`finalists`), each run on the same trials.
    Every learner gets the same rule and the same trials per point.

    Updates each method's entry of ``methods`` in place: ``winner``, ``winner_values``,
    ``winner_score`` and its standard error, ``edges`` and ``winner_on_edge`` become the confirmed
    winner's (its score over the confirmation trials), the screening's are kept as
    ``screening_winner_values`` and ``screening_winner_score``, and ``confirmation`` holds every
    finalist scored on the confirmation trials.
    """
    def run(todo: dict[str, list[dict[str, float]]]) -> dict[str, list[dict[str, Any]]]:
        batch = {m: [(v, grids[m][2](v)) for v in vs] for m, vs in todo.items() if vs}
        if not batch:
            return {}
        scores = evaluate(batch, trials=G.confirm_trials, desc="confirm winners")
        out = {}
        for m, items in batch.items():
            out[m] = []
            for (v, hyper), sc in zip(items, scores[m]):
                n_opt = round(sc["final_policy_optimal"] * G.confirm_trials)
                out[m].append({"values": v, "hyper": dataclasses.asdict(hyper), **sc,
                               "final_policy_optimal_ci95": share_interval(n_opt, G.confirm_trials)})
        return out

    first = run({m: [R["winner_values"]] for m, R in methods.items()})
    failed = {m for m, rows in first.items() if rows[0]["final_policy_optimal"] < G.confirm_min_final_optimal}
    rest = run({m: finalists(methods[m], G.confirm_within_se)[1:] for m in sorted(failed)})
    for m, R in methods.items():
        scored = first[m] + rest.get(m, [])
        pick = confirm_pick(scored, G.confirm_min_final_optimal)
        best = pick["point"]
        R["screening_winner_values"], R["screening_winner_score"] = R["winner_values"], R["winner_score"]
        moved = best["values"] != R["winner_values"]
        R.update(winner=best["hyper"], winner_values=best["values"], winner_score=best["score"],
                 winner_score_stderr=best["score_stderr"])
        # The confirmed winner's own edges (a finalist may sit on an edge the screening's winner did not).
        edges = pick_winner([best], R["axes"])["edges"]
        stuck, exhausted = edge_status(grids[m][0], R["axes"], edges)
        R.update(edges=edges, winner_on_edge=bool(edges), at_admissible_bound=stuck, extensions_exhausted=exhausted)
        R["confirmation"] = {
            "trials": G.confirm_trials,
            "min_final_optimal": G.confirm_min_final_optimal,
            "within_se": G.confirm_within_se,
            "screening_winner_meets_share": m not in failed,
            "winner_meets_share": pick["feasible"],
            "winner_moved": moved,
            "finalists": scored,
        }
        sc0 = scored[0]
        what = (f"{sc0['final_policy_optimal']:.1%} of {G.confirm_trials} trials end optimal: stands" if not moved and pick["feasible"]
                else f"{sc0['final_policy_optimal']:.1%} end optimal; {len(scored)} finalists; {best['values']} chosen, "
                     f"{best['final_policy_optimal']:.1%}, mean greedy-policy regret {best['score']:.1f}"
                     + ("" if pick["feasible"] else " (NO FINALIST MEETS THE SHARE)"))
        log(f"  {m}: screening winner {R['screening_winner_values']}: {what}")


def tune_target(target: TuneTarget, *, out: Path, workers: int, episodes: int | None = None, show_progress: bool = True,
                log: Callable[[str], None] = print) -> dict[str, Any]:
    """Screen every learner of ``target`` (resumable: tuning trials are written under ``out/tune-trials/<key>/``).

    Returns:
        ``tuning.json``'s entry for the scenario (see :func:`screen`), with the budget and what was measured.
    """
    L, G = target.learning, target.learning.grid
    E = episodes or G.episodes or L.episodes
    r_min, r_max = target.model.reward_range
    try:
        grids = grid_builders(L, L.methods, value_range=(r_min / (1.0 - target.model.gamma), r_max / (1.0 - target.model.gamma)))
    except ValueError as exc:  # a grid value outside its axis's range: the config's fault, said in one line
        raise ConfigError(f"{target.key}: learning.{exc}") from None

    def evaluate(batch: dict[str, list[tuple[dict[str, float], Any]]], trials: int = G.trials,
                 desc: str = f"tune {target.key}") -> dict[str, list[dict[str, Any]]]:
        specs, index = [], []
        for m, items in batch.items():
            for j, (_, hyper) in enumerate(items):
                for k in range(trials):
                    path = out / "tune-trials" / target.key / m / _hyper_id(hyper) / f"trial-{k:03d}.npz"
                    specs.append(TrialSpec(key=target.key, method=m, trial=k, seed=target.seed, purpose=TUNE, episodes=E,
                                           max_steps=target.max_steps, hyper=hyper, model=target.model, env=target.env,
                                           q_lo=target.q_lo, q_hi=target.q_hi, start_state=target.start_state, path=str(path)))
                    index.append((m, j))
        results = run_trials(specs, workers=workers, desc=desc, show_progress=show_progress,
                             trial_fn=partial(tuning_trial, v_star=target.v_star), keys=TUNING_KEYS)
        grouped: dict[tuple[str, int], list[dict[str, np.ndarray]]] = {}
        for ij, res in zip(index, results):
            grouped.setdefault(ij, []).append(res)
        return {m: [score_point(grouped[(m, j)]) for j in range(len(items))] for m, items in batch.items()}

    methods = screen(evaluate, grids, max_extensions=G.max_extensions, log=log)
    if G.confirm_trials:
        confirm(methods, evaluate, grids, G, log=log)
    for m, R in methods.items():
        why = [f"{a}: the admissible bound" for a in R["at_admissible_bound"]] + \
              [f"{a}: out of extensions (grid.max_extensions)" for a in R["extensions_exhausted"]]
        flag = f"ON AN EDGE ({R['edges']}; {'; '.join(why)})" if R["winner_on_edge"] else "interior"
        se = R["winner_score_stderr"]
        log(f"{target.key} {m}: winner {R['winner_values']} -> mean greedy-policy regret {R['winner_score']:.1f}"
            f"{f' (se {se:.1f})' if se is not None else ''}, {flag}; {len(R['within_2se_of_winner'])} other points within 2 se")
    return {
        "env": target.env_note,
        "episodes": E,
        "trials": G.trials,
        "confirm_trials": G.confirm_trials,
        "max_steps": target.max_steps,
        "V_star": target.v_star,
        "metric": "mean greedy-policy regret sum_k (V*(s0) - V^{pi_k}(s0)) over the tuning trials (smallest wins)"
                  + (f"; confirmed on {G.confirm_trials} trials: a winner whose final greedy policy is optimal in fewer than "
                     f"{G.confirm_min_final_optimal:.0%} of them is replaced by the least-regret point within "
                     f"{G.confirm_within_se:g} standard errors that meets the share" if G.confirm_trials else ""),
        "seeds": "tuning seeds: SeedSequence([seed, crc32(key), ..., trial, TUNE]), disjoint from the measured trials'; "
                 "every grid point of a learner on the same seeds",
        "methods": methods,
    }


def tuned_tables(entry: dict[str, Any], learning: LearningConfig) -> str:
    """The winners as TOML tables to paste into a config: each family's baseline into ``[learning.q]`` / ``[learning.ucb]``,
    every other learner into ``[learning.tuned.<name>]`` (only the tuned axes)."""
    lines = []
    fam_done = set()
    methods = entry["methods"]
    for m, R in methods.items():
        spec = learner(m)
        vals = {k: v for k, v in R["winner_values"].items()}
        if spec.baseline is None and spec.hyper_field not in fam_done:
            fam_done.add(spec.hyper_field)
            lines.append(f"[learning.{spec.hyper_field}]  # {m}'s winner (mean greedy-policy regret {R['winner_score']:.1f})")
        else:
            lines.append(f"[learning.tuned.{m}]  # mean greedy-policy regret {R['winner_score']:.1f}")
        lines += [f"{k} = {v!r}" for k, v in vals.items()]
        lines.append("")
    return "\n".join(lines)


def write_tuning(out: Path, report: dict[str, Any], learnings: dict[str, LearningConfig], log: Callable[[str], None] = print) -> None:
    """``tuning.json`` (every point's scores and the winners) and ``tuning-<key>.toml`` (the winners as config tables)."""
    atomic_write_json(out / "tuning.json", report)
    for key, entry in report.items():
        atomic_write_text(out / f"tuning-{key}.toml", tuned_tables(entry, learnings[key]))
    log(f"wrote {out / 'tuning.json'} and the winners as config tables (tuning-<scenario>.toml)")

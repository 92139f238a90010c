"""The rules of the game on top of the physics: hidden contexts, gusts, lighting, payouts, termination.

- The hidden context ``u`` is drawn from the scenario's prior once per episode or afresh
  at every macro-step (``scenario.context_timing``).
- Wind: a macro-action *started* in a wind cell meets one gust, a constant force along the
  cell's direction during the move phase; its magnitude is drawn from a calm range with
  probability ``1 - storm_probability[u]`` and from a storm range otherwise. Whether the
  move then succeeds, stalls or is blown back is decided by the physics alone (the storm
  range lies above the servo's force limit, the calm range below it).
- Breeze: every macro-action gets a small constant random force in every cell.
- Lighting: the room light's colour is ``light_diffuse[u]``; entering a goal pays the goal's
  ``reward`` with its per-context ``hit_probability[u]`` (else ``miss_reward``), any other
  move costs ``step_reward``; goals end the episode.

Random draws per macro-step, in this order, from the caller's generator: the context
(per-step timing), the breeze (2 normals), the gust (1 uniform for storm-or-calm, 1 for
the magnitude) if the step starts in a wind cell, the payout (1 uniform) if it enters a goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.sim.config import MujocoConfig, WindCell, check_against_scenario
from causalnav.tabular.arena import ACTION_DELTAS, Arena
from causalnav.tabular.scenario import GoalSpec, ScenarioConfig


@dataclass(frozen=True)
class ArenaTask:
    """Scenario rules resolved against the arena (no MuJoCo here)."""

    scenario: ScenarioConfig
    config: MujocoConfig
    arena: Arena
    goal_of: dict[int, GoalSpec]
    wind_of: dict[tuple[int, int], WindCell]
    cum_prior: tuple[float, ...] = ()

    @classmethod
    def build(cls, scenario: ScenarioConfig, config: MujocoConfig) -> ArenaTask:
        arena = scenario.arena()
        check_against_scenario(config, scenario.n_contexts, set(arena.cells))
        goal_of = {arena.state_index(c): g for g in scenario.goals for c in arena.labelled(g.label)}
        return cls(scenario=scenario, config=config, arena=arena, goal_of=goal_of, wind_of={tuple(w.cell): w for w in config.wind},
                   cum_prior=tuple(np.cumsum(scenario.context_prior)[:-1].tolist()))

    @property
    def n_contexts(self) -> int:
        return self.scenario.n_contexts

    @property
    def per_step(self) -> bool:
        return self.scenario.context_timing == "per_step"

    def goals_by_name(self) -> dict[str, list[tuple[int, int]]]:
        return {(g.name or g.label): list(self.arena.labelled(g.label)) for g in self.scenario.goals}

    def draw_context(self, rng: np.random.Generator) -> int:
        """One context from the prior (one uniform draw, inverted through the prior's CDF)."""
        x = rng.random()
        u = 0
        for c in self.cum_prior:
            if x >= c:
                u += 1
        return u

    def is_goal(self, state: int) -> bool:
        return int(state) in self.goal_of

    def target(self, cell: tuple[int, int], action: int) -> np.ndarray:
        """Servo target of paper action ``action`` (1-4) from ``cell``: the neighbouring cell's
        centre, even behind a wall (the wall, not the controller, stops the robot)."""
        dx, dy = ACTION_DELTAS[action]
        return np.array([cell[0] + dx, cell[1] + dy], dtype=float) * self.config.cell_size

    def forces(self, rng: np.random.Generator, u: int, cell: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """``(breeze, gust)`` of one macro-step started in ``cell`` under context ``u``, newtons, shape (2,) each."""
        breeze = rng.normal(0.0, self.config.breeze_std, size=2) if self.config.breeze_std > 0 else np.zeros(2)
        w = self.wind_of.get((int(cell[0]), int(cell[1])))
        if w is None:
            return breeze, np.zeros(2)
        storm = rng.random() < w.storm_probability[u]
        lo, hi = w.storm_force if storm else w.calm_force
        mag = lo + (hi - lo) * rng.random()
        d = np.asarray(w.direction, dtype=float)
        return breeze, mag * d / np.linalg.norm(d)

    def forces_batch(self, rng: np.random.Generator, u: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`forces` for ``B`` macro-steps at once (batched collection), shape (B, 2) each.

        Draw order: all breezes (B x 2 normals), then per wind cell (in config order) the
        storm uniforms and the magnitude uniforms of the rows that start there.
        """
        B = len(u)
        breeze = rng.normal(0.0, self.config.breeze_std, size=(B, 2)) if self.config.breeze_std > 0 else np.zeros((B, 2))
        gust = np.zeros((B, 2))
        cells = np.asarray(cells, dtype=int).reshape(B, 2)
        for w in self.config.wind:
            rows = np.flatnonzero((cells[:, 0] == w.cell[0]) & (cells[:, 1] == w.cell[1]))
            if rows.size == 0:
                continue
            storm = rng.random(rows.size) < np.asarray(w.storm_probability)[u[rows]]
            lo = np.where(storm, w.storm_force[0], w.calm_force[0])
            hi = np.where(storm, w.storm_force[1], w.calm_force[1])
            mag = lo + (hi - lo) * rng.random(rows.size)
            d = np.asarray(w.direction, dtype=float)
            gust[rows] = mag[:, None] * (d / np.linalg.norm(d))[None, :]
        return breeze, gust

    def payout_batch(self, rng: np.random.Generator, u: np.ndarray, next_state: np.ndarray) -> np.ndarray:
        """:meth:`payout` for ``B`` macro-steps at once: one uniform per row, shape (B,)."""
        x = rng.random(len(u))
        r = np.full(len(u), float(self.scenario.step_reward))
        for s, g in self.goal_of.items():
            rows = np.flatnonzero(next_state == s)
            if rows.size:
                hit = x[rows] < np.asarray(g.hit_probability)[u[rows]]
                r[rows] = np.where(hit, g.reward, g.miss_reward)
        return r

    def payout(self, rng: np.random.Generator, u: int, next_state: int) -> float:
        g = self.goal_of.get(int(next_state))
        if g is None:
            return float(self.scenario.step_reward)
        return float(g.reward if rng.random() < g.hit_probability[u] else g.miss_reward)

    def reward_law(self, u: int, next_state: int) -> dict[float, float]:
        """The exact payout law given the lifted next state (what :meth:`payout` samples)."""
        g = self.goal_of.get(int(next_state))
        if g is None:
            return {float(self.scenario.step_reward): 1.0}
        p = g.hit_probability[u]
        law: dict[float, float] = {}
        law[float(g.reward)] = law.get(float(g.reward), 0.0) + p
        law[float(g.miss_reward)] = law.get(float(g.miss_reward), 0.0) + 1.0 - p
        return law

    def light(self, u: int) -> tuple[float, float, float]:
        if not self.config.light_diffuse:
            return (0.8, 0.8, 0.8)
        return tuple(self.config.light_diffuse[u])

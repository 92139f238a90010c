"""Gymnasium environments of the MuJoCo testbed: ``causalnav/PointArena-v1`` (continuous) and ``causalnav/PointArenaGrid-v1`` (lifted).

Both draw the hidden context from the scenario's prior (per episode, or per step per
``scenario.context_timing``) with ``self.np_random`` and never put it in the
observation or ``info``; the context-aware demonstrator reads it only through the
explicit accessor :meth:`~_ArenaBase.hidden_context` (or the older property ``context``) of
the unwrapped environment: the context the next step uses, as on the tabular environment. Seeded through
``reset(seed=...)``: two environments with one seed give the same episodes.

Each environment is built from the parts it needs: the scenario (map, goals, context
prior and timing) and the ``[mujoco]`` table (physics, wind, lighting). The registered
ids resolve a config name into those parts (:mod:`causalnav.registration`)::

    env = gymnasium.make("causalnav/PointArenaGrid-v1", config="mujoco-wind")
    env = PointArenaGridEnv(run_config.scenario, run_config.mujoco)
"""

from __future__ import annotations

import sys
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from causalnav.sim.config import MujocoConfig
from causalnav.sim.task import ArenaTask
from causalnav.tabular.env import JsonableSpec, context_option, discrete_action, not_ready_error
from causalnav.tabular.scenario import ScenarioConfig

#: ``max_episode_steps="config"``: the limit the ``[mujoco]`` table sets (``max_steps`` macro-steps' worth).
FROM_CONFIG = "config"


def _episode_limit(limit: int | Literal["config"] | None, from_config: int) -> int:
    """The step count an episode is truncated at (``sys.maxsize``: never), with a ValueError for a bad ``limit``."""
    if limit is None:
        return sys.maxsize
    if limit == FROM_CONFIG:
        return from_config
    if isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit < 1:
        raise ValueError(f"max_episode_steps must be a positive int, 'config' or None (no limit of the environment's own), got {limit!r}")
    return int(limit)


class _ArenaBase(JsonableSpec, gym.Env):
    # render_fps is set per instance from the config's simulated time per step (so a video plays in real time).
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: ScenarioConfig, mujoco: MujocoConfig, render_mode: str | None, actuation: str) -> None:
        from causalnav.sim.physics import Physics

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.scenario = scenario
        self.task = ArenaTask.build(scenario, mujoco)
        self.cfg: MujocoConfig = mujoco
        self.arena = self.task.arena
        self.physics = Physics.build(self.arena, self.cfg, goals=self.task.goals_by_name(), wind_cells=list(self.task.wind_of), actuation=actuation)
        self.render_mode = render_mode
        self._renderer = None
        self._u = 0
        self._fixed = False  # reset(options={"context": u}) fixed the context for this episode
        self._t = 0
        self._ready = False  # an episode is running
        self._started = False  # reset() was called once

    def _begin(self) -> None:
        """Mark an episode as running (end of ``reset``)."""
        self._ready = self._started = True

    def _check_ready(self) -> None:
        """Refuse a step with no episode running (before ``reset``, or after it ended): the grid env would pay a goal again."""
        if not self._ready:
            raise not_ready_error(self._started)

    def _finish(self, ended: bool) -> None:
        """After a step: an ended episode needs a ``reset``; per-step timing draws the next context (see :meth:`_redraw_after`)."""
        if ended:
            self._ready = False
        self._redraw_after(ended)

    # The demonstrator's accessor; never part of an observation or info.
    def hidden_context(self) -> int:
        """The context that governs the next step. Ground truth for a context-aware demonstrator or oracle only; a learner must not call it.

        Under per-step timing the next context is drawn at the end of each step (not at the
        start of the next), so what a policy reads before acting is what the step uses.
        """
        return self._u

    @property
    def context(self) -> int:
        """:meth:`hidden_context`, as a property (the name this accessor had first)."""
        return self._u

    def _redraw_after(self, ended: bool) -> None:
        """Per-step timing: draw the next step's context now, unless the episode ended (``reset`` draws then).

        The draws stay in the order ctx_0 | forces_0 payout_0 | ctx_1 forces_1 payout_1 ...,
        the order of a redraw at the start of every step but the first, so seeded episodes
        are the same as before the redraw moved here.
        """
        if self.task.per_step and not ended and not self._fixed:
            self._draw_context()

    def _draw_context(self) -> None:
        self._u = self.task.draw_context(self.np_random)
        self.physics.set_light(self.task.light(self._u))

    def _start_context(self, fixed: int | None) -> None:
        """The episode's first context: drawn from the prior, or the one ``reset(options={"context": u})`` fixes
        for the whole episode (evaluation only: :func:`causalnav.tabular.env.context_option`)."""
        self._fixed = fixed is not None
        if fixed is None:
            self._draw_context()
        else:
            self._u = fixed
            self.physics.set_light(self.task.light(fixed))

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gymnasium.make")
            return None
        if self._renderer is None:
            from causalnav.sim.render import make_renderer

            self._renderer = make_renderer(self.physics, self.cfg.render_size)
        return self._renderer.render(self.physics)

    def __getstate__(self) -> dict:
        """Pickle and deepcopy without the renderer (a GL context, neither picklable nor shareable); a copy makes its own on ``render()``."""
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class PointArenaGridEnv(_ArenaBase):
    """The lifted task: ``Discrete(4)`` macro-actions, the cell index as observation, the paper's rewards.

    Action ``a`` (0-based; paper action ``a + 1``: 1 up, 2 right, 3 down, 4 left) drives
    the robot to the neighbouring cell's centre for ``move_time`` simulated seconds, then
    settles on the centre of the cell it is in (:mod:`causalnav.sim.macro`). The reward is
    ``step_reward``, or the goal's payout when the move ends in a goal, which terminates
    the episode; the episode is truncated after ``max_episode_steps`` macro-steps
    (by default ``mujoco.max_steps``).

    ``info``: ``cell`` (``[x, y]``, an int64 array: a vector env stacks it into shape (n, 2)), ``sim_time`` (s), ``off_centre`` (the end lies further than
    ``centre_tolerance`` from the cell's centre). Nothing about the context.

    Args:
        scenario: the scenario table of a run config (map, goals, context prior and timing).
        mujoco: the ``[mujoco]`` table (physics, wind, lighting).
        render_mode: ``None`` or ``"rgb_array"``.
        on_physics_step: optional ``callback(physics)`` after every physics step (recording).
        max_episode_steps: the truncation limit in macro-steps; ``"config"``: ``mujoco.max_steps``;
            ``None``: none of the environment's own (``gymnasium.make`` builds it so, and
            Gymnasium's ``TimeLimit`` truncates at the spec's ``max_episode_steps``).
    """

    def __init__(self, scenario: ScenarioConfig, mujoco: MujocoConfig, render_mode: str | None = None, on_physics_step=None,
                 max_episode_steps: int | Literal["config"] | None = FROM_CONFIG) -> None:
        super().__init__(scenario, mujoco, render_mode, actuation="servo")
        self._limit = _episode_limit(max_episode_steps, self.cfg.max_steps)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / ((self.cfg.move_steps + self.cfg.settle_steps) * self.cfg.timestep)}
        S = self.arena.n_states
        self.observation_space = spaces.Discrete(S)
        self.action_space = spaces.Discrete(4)
        self.on_physics_step = on_physics_step
        self._state = self.arena.state_index(self.arena.start)
        self._index = {c: i for i, c in enumerate(self.arena.cells)}

    @property
    def state(self) -> int:
        return self._state

    def _info(self, off_centre: bool = False) -> dict[str, Any]:
        c = self.arena.cells[self._state]
        return {"cell": np.array([c[0], c[1]], dtype=np.int64), "sim_time": float(self.physics.data.time), "off_centre": bool(off_centre)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        fixed = context_option(options, self.task.n_contexts)  # checked before anything is reset
        super().reset(seed=seed)
        self.physics.reset_to(self.physics.cell_centre(self.arena.start))
        self._state = self.arena.state_index(self.arena.start)
        self._t = 0
        self._start_context(fixed)
        self._begin()
        return self._state, self._info()

    def step(self, action):
        from causalnav.sim.macro import macro_step

        self._check_ready()
        a = discrete_action(action, 4)  # 0-3 = the paper's actions 1-4
        rng = self.np_random
        cell = self.arena.cell_of(self._state)
        breeze, gust = self.task.forces(rng, self._u, cell)
        macro_step(self.physics, self.task.target(cell, a + 1), breeze, gust, on_step=self.on_physics_step)
        # The lifting rule of causalnav.sim.discretise, inlined on scalars (the hot path).
        cs = self.cfg.cell_size
        x, y = float(self.physics.data.qpos[0]) / cs, float(self.physics.data.qpos[1]) / cs
        cx, cy = round(x), round(y)
        s2 = self._index.get((cx, cy))
        if s2 is None:
            from causalnav.sim.physics import passed_through_wall

            raise passed_through_wall([x * cs, y * cs])
        r = self.task.payout(rng, self._u, s2)
        self._state = s2
        self._t += 1
        terminated = self.task.is_goal(s2)
        truncated = (not terminated) and self._t >= self._limit
        off = ((x - cx) ** 2 + (y - cy) ** 2) ** 0.5 * cs > self.cfg.centre_tolerance
        self._finish(terminated or truncated)
        return s2, r, terminated, truncated, self._info(off)


class PointArenaEnv(_ArenaBase):
    """Continuous control of the point robot: action ``Box(-1, 1, (2,))`` the planar motor force
    as a fraction of ``max_force``, observation ``[x, y, vx, vy]`` (metres, m/s; velocity
    clipped to ``max_speed``).

    Each step holds the action for ``control_time`` simulated seconds. Wind: a step that
    starts in a wind cell meets one gust drawn as in the grid task. The reward is
    ``step_reward * control_time / (move_time + settle_time)`` per step (the grid's cost per
    unit of time), or the goal's payout on entering a goal, which terminates the episode;
    truncated after ``max_episode_steps`` steps (by default ``max_steps`` macro-steps' worth of time). A step that
    ends with the robot in no free cell (a time step too coarse for its speed lets it pass through a wall) raises
    :class:`~causalnav.sim.physics.SimulationError` rather than clip the observation to the box.

    Args:
        scenario, mujoco, render_mode: as for :class:`PointArenaGridEnv`.
        max_episode_steps: the truncation limit in control steps; ``"config"``:
            ``round(max_steps * (move_time + settle_time) / control_time)``; ``None``: none of the
            environment's own (as ``gymnasium.make`` builds it; its ``TimeLimit`` truncates).
    """

    def __init__(self, scenario: ScenarioConfig, mujoco: MujocoConfig, render_mode: str | None = None,
                 max_episode_steps: int | Literal["config"] | None = FROM_CONFIG) -> None:
        super().__init__(scenario, mujoco, render_mode, actuation="motor")
        cs, W, H, v = self.cfg.cell_size, self.arena.width, self.arena.height, self.cfg.max_speed
        lo = np.array([-0.5 * cs, -0.5 * cs, -v, -v], dtype=np.float32)
        hi = np.array([(W - 0.5) * cs, (H - 0.5) * cs, v, v], dtype=np.float32)
        self.observation_space = spaces.Box(lo, hi, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        macro = self.cfg.move_time + self.cfg.settle_time
        self._step_cost = float(scenario.step_reward) * self.cfg.control_time / macro
        self._limit = _episode_limit(max_episode_steps, max(1, round(self.cfg.max_steps * macro / self.cfg.control_time)))
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / (self.cfg.control_steps * self.cfg.timestep)}

    def _obs(self) -> np.ndarray:
        p, v = self.physics.position(), np.clip(self.physics.velocity(), -self.cfg.max_speed, self.cfg.max_speed)
        obs = np.concatenate([p, v]).astype(np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        fixed = context_option(options, self.task.n_contexts)  # checked before anything is reset
        super().reset(seed=seed)
        self.physics.reset_to(self.physics.cell_centre(self.arena.start))
        self._t = 0
        self._start_context(fixed)
        self._begin()
        return self._obs(), {}

    def step(self, action):
        from causalnav.sim.discretise import cells_of

        self._check_ready()
        a = np.asarray(action, dtype=float)
        if a.size != 2:
            raise ValueError(f"action must be 2 numbers (the planar force as a fraction of max_force), got shape {a.shape}")
        a = a.reshape(2)
        if not np.isfinite(a).all():
            # MuJoCo would zero a non-finite control and only print a warning: the step would silently be another one.
            raise ValueError(f"action must be finite, got {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)
        rng = self.np_random
        cell = tuple(cells_of(self.physics.position(), self.cfg.cell_size))
        breeze, gust = self.task.forces(rng, self._u, cell)
        self.physics.set_control(a)
        self.physics.set_force(breeze + gust)
        self.physics.step(self.cfg.control_steps)
        c2 = tuple(int(v) for v in cells_of(self.physics.position(), self.cfg.cell_size))
        if not self.arena.is_free(c2):
            # Outside every free cell the observation (clipped to the box) would no longer say where the robot is.
            from causalnav.sim.physics import passed_through_wall

            raise passed_through_wall(self.physics.position())
        self._t += 1
        terminated = False
        r = self._step_cost
        if c2 != cell and self.task.is_goal(self.arena.state_index(c2)):
            r = self.task.payout(rng, self._u, self.arena.state_index(c2))
            terminated = True
        truncated = (not terminated) and self._t >= self._limit
        self._finish(terminated or truncated)
        return self._obs(), float(r), terminated, truncated, {}

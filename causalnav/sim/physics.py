"""The arena's physics: the MJCF robot plus walls and markers built from the ASCII map, and named accessors.

Physics apart from task (as dm_control's ``Physics`` / ``Task``): this module knows
bodies, joints, forces and lights; the rules of the game (contexts, gusts, payouts,
termination) live in :mod:`causalnav.sim.task`. Every process compiles its own model
in memory from ``assets/mjcf/point_robot.xml`` and the map; nothing is written to disk.

Frames: cell ``[x, y]`` has its centre at world ``(x, y) * cell_size``; the robot's
joint positions are its world ``x, y``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from causalnav.resources import mjcf_asset
from causalnav.sim.config import MujocoConfig
from causalnav.sim.gl import import_mujoco
from causalnav.tabular.arena import Arena

mujoco = import_mujoco()

_MAXVAL = float(mujoco.mjMAXVAL)
"""MuJoCo zeroes a control (with a printed warning) at or above this magnitude, as it does a NaN."""

#: The robot's MJCF, shipped in ``assets/mjcf/`` (found in a checkout and in an installed wheel alike).
ROBOT_MJCF = "point_robot.xml"

BORDER = 0.25
"""Thickness of the border walls, metres."""

GOAL_COLOURS = {"red": (0.85, 0.15, 0.15, 0.9), "green": (0.15, 0.7, 0.2, 0.9)}
OTHER_GOAL_COLOURS = ((0.9, 0.7, 0.1, 0.9), (0.6, 0.2, 0.8, 0.9), (0.1, 0.6, 0.8, 0.9))


class SimulationError(RuntimeError):
    """The simulation diverged (non-finite state or MuJoCo's bad-acceleration warning)."""


def passed_through_wall(position) -> SimulationError:
    """The error for a robot whose centre ended in no free cell: MuJoCo checks contacts once per time step, so a step too
    coarse for the robot's speed carries it through a wall (the arena's walls are boxes, not barriers)."""
    where = [round(float(v), 4) for v in position]
    return SimulationError(
        f"the robot passed through a wall: position {where} lies in no free cell, because the time step is too coarse for "
        "the robot's speed: reduce mujoco.timestep (or mujoco.max_force, mujoco.servo_kp or the wind forces)"
    )


def _finite_pair(name: str, value) -> tuple[float, float]:
    """``value`` as 2 floats, or a ValueError naming ``name``: MuJoCo itself only warns about a non-finite input.

    Python scalars, not a numpy check: this runs at every step of the continuous environment (twice), where numpy's
    calls cost 8 us against 1.5 us.
    """
    try:
        x, y = value
        x, y = float(x), float(y)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 2 numbers (x, y), got {value!r}") from None
    if not (abs(x) < _MAXVAL and abs(y) < _MAXVAL):  # False for NaN too
        raise ValueError(f"{name} must be finite numbers below {_MAXVAL:g} in magnitude (MuJoCo's limit), got {[x, y]}")
    return x, y


def merged_wall_boxes(arena: Arena) -> list[tuple[int, int, int, int]]:
    """Wall cells merged into rectangles ``(x0, y0, x1, y1)`` (inclusive cell ranges).

    Greedy: runs of wall cells along each row, then identical runs on consecutive rows
    merged upwards. Every wall cell is covered by exactly one rectangle.
    """
    runs: dict[int, list[tuple[int, int]]] = {}
    for y in range(arena.height):
        x = 0
        while x < arena.width:
            if (x, y) in arena.walls:
                x0 = x
                while x + 1 < arena.width and (x + 1, y) in arena.walls:
                    x += 1
                runs.setdefault(y, []).append((x0, x))
            x += 1
    boxes: list[tuple[int, int, int, int]] = []
    open_: dict[tuple[int, int], int] = {}  # run -> start row, still growing
    for y in range(arena.height + 1):
        row = set(runs.get(y, []))
        for run in list(open_):
            if run not in row:
                boxes.append((run[0], open_.pop(run), run[1], y - 1))
        for run in sorted(row):
            open_.setdefault(run, y)
    return sorted(boxes, key=lambda b: (b[1], b[0]))


def _goal_colour(name: str, k: int) -> tuple[float, float, float, float]:
    return GOAL_COLOURS.get(name.lower(), OTHER_GOAL_COLOURS[k % len(OTHER_GOAL_COLOURS)])


def build_spec(
    arena: Arena,
    config: MujocoConfig,
    *,
    goals: dict[str, list[tuple[int, int]]] | None = None,
    wind_cells: list[tuple[int, int]] | None = None,
    actuation: str = "servo",
):
    """The arena's ``mujoco.MjSpec``: the robot MJCF plus walls, border, markers and camera framing.

    Args:
        arena: the map's geometry.
        config: robot, controller and rendering parameters.
        goals: goal name -> its cells, drawn as coloured discs (visual only).
        wind_cells: cells drawn as translucent blue tiles (visual only).
        actuation: ``"servo"`` (position servos, ctrl = target position, for macro-actions)
            or ``"motor"`` (ctrl in [-1, 1] times ``max_force``, for continuous control).
    """
    spec = mujoco.MjSpec.from_string(mjcf_asset(ROBOT_MJCF).read_text(encoding="utf-8"))
    cs, h = config.cell_size, config.wall_height
    spec.option.timestep = config.timestep
    W, H = arena.width, arena.height
    off = max(W, H) * cs + 2 * BORDER + 0.4
    spec.visual.global_.offwidth = max(640, config.render_size)
    spec.visual.global_.offheight = max(640, config.render_size)
    world = spec.worldbody
    floor = spec.geom("floor")
    floor.size = [W * cs / 2 + BORDER + 1, H * cs / 2 + BORDER + 1, 0.05]
    floor.pos = [(W - 1) * cs / 2, (H - 1) * cs / 2, 0]
    for k, (x0, y0, x1, y1) in enumerate(merged_wall_boxes(arena)):
        world.add_geom(
            name=f"wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[(x1 - x0 + 1) * cs / 2, (y1 - y0 + 1) * cs / 2, h / 2],
            pos=[(x0 + x1) * cs / 2, (y0 + y1) * cs / 2, h / 2], material="wall",
        )
    # The border: four boxes just outside the cells.
    lo_x, hi_x, lo_y, hi_y = -cs / 2, (W - 0.5) * cs, -cs / 2, (H - 0.5) * cs
    cx, cy = (lo_x + hi_x) / 2, (lo_y + hi_y) / 2
    for name, pos, size in (
        ("border_s", [cx, lo_y - BORDER / 2, h / 2], [(hi_x - lo_x) / 2 + BORDER, BORDER / 2, h / 2]),
        ("border_n", [cx, hi_y + BORDER / 2, h / 2], [(hi_x - lo_x) / 2 + BORDER, BORDER / 2, h / 2]),
        ("border_w", [lo_x - BORDER / 2, cy, h / 2], [BORDER / 2, (hi_y - lo_y) / 2, h / 2]),
        ("border_e", [hi_x + BORDER / 2, cy, h / 2], [BORDER / 2, (hi_y - lo_y) / 2, h / 2]),
    ):
        world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, material="wall")
    for k, (name, cells) in enumerate((goals or {}).items()):
        for j, (x, y) in enumerate(cells):
            world.add_geom(
                name=f"goal_{name}_{j}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.4 * cs, 0.005, 0],
                pos=[x * cs, y * cs, 0.006], rgba=list(_goal_colour(name, k)), contype=0, conaffinity=0,
            )
    for j, (x, y) in enumerate(wind_cells or []):
        world.add_geom(
            name=f"wind_{j}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.48 * cs, 0.48 * cs, 0.004],
            pos=[x * cs, y * cs, 0.005], rgba=[0.3, 0.6, 1.0, 0.45], contype=0, conaffinity=0,
        )
    robot = spec.geom("robot")
    robot.size = [config.robot_radius, 0, 0]
    robot.mass = config.robot_mass
    spec.body("robot").pos = [0, 0, config.robot_radius]
    for j in ("x", "y"):
        spec.joint(j).damping = [config.damping, 0.0, 0.0]
    for name in ("servo_x", "servo_y"):
        act = spec.actuator(name)
        if actuation == "servo":
            act.set_to_position(kp=config.servo_kp, kv=config.servo_kv)
            act.forcerange = [-config.max_force, config.max_force]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        elif actuation == "motor":
            act.set_to_motor()
            act.gear = [config.max_force, 0, 0, 0, 0, 0]
            act.ctrlrange = [-1.0, 1.0]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            raise ValueError(f"actuation must be 'servo' or 'motor', got {actuation!r}")
    cam = spec.camera("top")
    cam.pos = [cx, cy, 10.0]
    cam.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    cam.fovy = off
    light = spec.light("room")
    light.pos = [cx, cy, 6.0]
    return spec


@dataclass
class Physics:
    """A compiled arena model and its data, with named accessors.

    Attributes:
        model, data: ``mujoco.MjModel`` / ``mujoco.MjData`` (this object's own).
        config: the MuJoCo config the model was built from.
    """

    model: object
    data: object
    config: MujocoConfig
    arena: Arena

    def __post_init__(self) -> None:
        W = mujoco.mjtWarning
        # Views on the data's warning counters and state, read after every step (cheaper than indexing anew).
        self._warnings = [self.data.warning[w] for w in (W.mjWARN_BADQACC, W.mjWARN_BADQVEL, W.mjWARN_BADQPOS)]
        if self.model.nq != 2 or self.model.nv != 2:
            raise ValueError(f"the robot must have the 2 slide joints x, y of {ROBOT_MJCF}, got nq = {self.model.nq}, nv = {self.model.nv}")
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        # The inner faces of the border walls, (x_lo, x_hi, y_lo, y_hi): a robot whose centre is beyond one has passed
        # through it (MuJoCo would carry on, 1e9 N sent it to x = 1.6e8 m without a word). Plain floats: read every step.
        cs = self.config.cell_size
        self._box = (-cs / 2, (self.arena.width - 0.5) * cs, -cs / 2, (self.arena.height - 0.5) * cs)

    # Pickle and deepcopy: the cached views neither pickle nor copy as views (a deep copy would hold free-standing
    # structs and arrays, and its check() would never see its own data's warnings or position), so they are rebuilt
    # on the new data.
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for k in ("_warnings", "_qpos", "_qvel"):
            state.pop(k, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__post_init__()

    @classmethod
    def build(cls, arena: Arena, config: MujocoConfig, **kwargs) -> Physics:
        spec = build_spec(arena, config, **kwargs)
        model = spec.compile()
        return cls(model=model, data=mujoco.MjData(model), config=config, arena=arena)

    # --- state -------------------------------------------------------------------
    def position(self) -> np.ndarray:
        """World ``(x, y)`` of the robot, shape (2,)."""
        return self.data.qpos[:2].copy()

    def velocity(self) -> np.ndarray:
        return self.data.qvel[:2].copy()

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset_to(self, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """The robot at ``position`` with ``velocity`` (default at rest), servos holding the position, time 0.

        Raises:
            ValueError: a position or velocity that is not 2 finite numbers.
        """
        position = _finite_pair("position", position)
        velocity = None if velocity is None else _finite_pair("velocity", velocity)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:2] = position
        self.data.qvel[:2] = 0.0 if velocity is None else velocity
        self.data.ctrl[:] = 0.0
        if self.model.actuator_biastype[0] != mujoco.mjtBias.mjBIAS_NONE:
            self.data.ctrl[:2] = position  # servos hold the start position
        mujoco.mj_forward(self.model, self.data)

    def cell_centre(self, cell: tuple[int, int]) -> np.ndarray:
        return np.asarray(cell, dtype=float) * self.config.cell_size

    # --- inputs ------------------------------------------------------------------
    def set_control(self, ctrl: np.ndarray) -> None:
        """Servo targets (world metres) or motor commands in [-1, 1], shape (2,).

        Raises:
            ValueError: not 2 finite numbers of magnitude below ``mujoco.mjMAXVAL`` (MuJoCo would zero such a
                control, print a warning and step on: the step would silently be another one).
        """
        self.data.ctrl[:2] = _finite_pair("control", ctrl)

    def set_force(self, force: np.ndarray) -> None:
        """External planar force on the robot (wind), newtons, shape (2,).

        Raises:
            ValueError: not 2 finite numbers of magnitude below ``mujoco.mjMAXVAL``.
        """
        self.data.qfrc_applied[:2] = _finite_pair("force", force)

    def set_light(self, diffuse: tuple[float, float, float]) -> None:
        lid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_LIGHT, "room")
        self.model.light_diffuse[lid] = diffuse

    # --- stepping ----------------------------------------------------------------
    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps, then :meth:`check` the state (once, after the last of them).

        Raises:
            SimulationError: the state diverged (non-finite, or MuJoCo's bad-state warning), or the robot's centre
                left the box inside the border walls (:func:`passed_through_wall`).
        """
        mujoco.mj_step(self.model, self.data, nstep=nstep)
        self.check()

    def check(self) -> None:
        """Raise :class:`SimulationError` for a diverged state or a robot outside the border walls (see :meth:`step`)."""
        # MuJoCo resets a diverged state itself and only counts a warning: check the counters.
        # Scalars of the cached views and math.isfinite: a numpy call per step cost more than the whole check does now.
        w, q, v = self._warnings, self._qpos, self._qvel
        x, y = q[0], q[1]
        if w[0].number or w[1].number or w[2].number or not (math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(x) and math.isfinite(y)):
            raise SimulationError(
                f"the simulation diverged at t = {self.data.time:.3f} s (position {self.data.qpos[:2].tolist()}): "
                "reduce mujoco.timestep, mujoco.servo_kp or the wind forces"
            )
        x0, x1, y0, y1 = self._box
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise passed_through_wall(q[:2])


def default_threads() -> int:
    return max(1, min(os.cpu_count() or 1, 8))

"""MuJoCo testbed configuration (the ``[mujoco]`` table of a run config); importable without MuJoCo.

The scenario's map builds the arena; these fields set the robot, its macro-action
controller, the environments' episodes and frames, and the hidden wind and lighting (the
task rules' parameters). What the bounds may assume about the motion (``support_radius``)
is in ``[bounds]``; the simulator run's budgets are in ``[simulate]``.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, fields

from causalnav.errors import InputWarning


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _is_whole(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _check_entries(where: str, value, n: int | None, *, whole: bool = False) -> None:
    """The TOML loader's checks of a list of numbers, for a dataclass built in Python: ``n`` entries (any number
    for ``None``), each a number (a whole number with ``whole``); the messages are the loader's.

    Raises:
        ValueError: naming ``where``.
    """
    if isinstance(value, str) or not hasattr(value, "__len__") or not hasattr(value, "__iter__"):
        raise ValueError(f"{where}: expected a list of {'whole numbers' if whole else 'numbers'}, got {value!r}")
    if n is not None and len(value) != n:
        raise ValueError(f"{where}: expected {n} entries, got {len(value)}")
    for i, v in enumerate(value):
        if not (_is_whole(v) if whole else _is_number(v)):
            raise ValueError(f"{where}[{i}]: expected {'a whole number' if whole else 'a number'}, got {v!r}")


@dataclass(frozen=True)
class WindCell:
    cell: tuple[int, int] | str
    """The cell ``[x, y]`` where gusts blow, or the map label of that one cell (``"1"``: a generated
    maze's first hidden-context cell; resolved against the scenario's map on load)."""
    direction: tuple[float, float] = (0.0, -1.0)
    """Direction of the gust force in the plane (normalised on use); ``[0, -1]`` blows down."""
    storm_probability: tuple[float, ...] = (0.5, 0.5)
    """Per context ``u``, the probability that a macro-action started here meets a storm gust
    (else a calm one)."""
    calm_force: tuple[float, float] = (0.0, 4.0)
    """Newtons: a calm gust's magnitude is uniform in this range (below the servo's force limit)."""
    storm_force: tuple[float, float] = (15.0, 17.5)
    """Newtons: a storm gust's magnitude is uniform in this range (above the servo's force limit)."""

    def __post_init__(self) -> None:
        if not isinstance(self.cell, str):
            _check_entries("mujoco.wind: cell", self.cell, 2, whole=True)
        at = repr(self.cell) if isinstance(self.cell, str) else list(self.cell)
        # The loader's checks (entry counts, numbers), for a cell built in Python: a 3-entry direction was accepted,
        # and a 3-entry force range failed with a bare unpacking error.
        for name, n in (("direction", 2), ("storm_probability", None), ("calm_force", 2), ("storm_force", 2)):
            _check_entries(f"mujoco.wind at {at}: {name}", getattr(self, name), n)
        for name in ("direction", "calm_force", "storm_force"):
            # A NaN or infinite gust would surface only as a diverged simulation, blamed on the time step.
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ValueError(f"mujoco.wind at {at}: {name} must be finite numbers, got {list(getattr(self, name))}")
        if not all(0.0 <= p <= 1.0 for p in self.storm_probability):
            raise ValueError(f"mujoco.wind at {at}: storm_probability entries must lie in [0, 1]")
        for name, (lo, hi) in (("calm_force", self.calm_force), ("storm_force", self.storm_force)):
            if not 0.0 <= lo <= hi:
                raise ValueError(f"mujoco.wind at {at}: {name} must be [lo, hi] with 0 <= lo <= hi")
        if self.calm_force[1] > self.storm_force[0]:
            # Valid physics, but the labels would lie: a "calm" gust stronger than a "storm" one turns the
            # context's storm_probability into noise, and the run would still read as a wind study.
            raise ValueError(f"mujoco.wind at {at}: calm_force {list(self.calm_force)} reaches above storm_force's lower end "
                             f"{self.storm_force[0]:g} N, so a calm gust could be stronger than a storm; make calm_force's upper "
                             "end at most storm_force's lower end")
        if self.direction[0] == 0.0 and self.direction[1] == 0.0:
            raise ValueError(f"mujoco.wind at {at}: direction must not be zero")


@dataclass(frozen=True)
class MujocoConfig:
    cell_size: float = 1.0
    """Edge of one arena cell, metres; cell ``[x, y]`` has its centre at ``(x, y) * cell_size``."""
    wall_height: float = 0.5
    """Height of the wall boxes, metres."""
    timestep: float = 0.02
    """Physics time step, seconds."""
    robot_radius: float = 0.2
    """Radius of the spherical robot, metres."""
    robot_mass: float = 1.0
    """Mass of the robot, kilograms."""
    damping: float = 5.0
    """Viscous drag on each slide joint, N s / m (the floor's rolling resistance)."""
    servo_kp: float = 60.0
    """Position servo stiffness, N / m."""
    servo_kv: float = 10.0
    """Position servo damping, N s / m."""
    max_force: float = 10.0
    """The servo's force limit per axis, newtons; a gust stronger than this pushes the robot back."""
    move_time: float = 1.0
    """Simulated seconds of a macro-action's move phase (servo target: the neighbouring cell's centre); a whole number of time steps."""
    settle_time: float = 0.5
    """Simulated seconds of the settle phase (servo target: the centre of the cell the robot is in); a whole number of time steps."""
    breeze_std: float = 0.5
    """Newtons: every macro-action, in every cell, a constant random force ``N(0, breeze_std^2)`` per
    axis (calm conditions are not perfectly calm)."""
    wind: tuple[WindCell, ...] = ()
    """Cells where gusts blow (the wind context); empty for no wind."""
    light_diffuse: tuple[tuple[float, float, float], ...] = ()
    """Per context ``u``, the room light's diffuse colour (the lighting context); empty: one white light."""
    max_speed: float = 10.0
    """Bound of the continuous environment's velocity observation, m / s (the velocity is clipped)."""
    control_time: float = 0.1
    """Simulated seconds per action of the continuous environment ``causalnav/PointArena-v1``; a whole number of time steps."""
    centre_tolerance: float = 0.05
    """Metres: a macro-step whose end lies further than this from its cell's centre counts as off-centre."""
    max_steps: int = 50
    """Macro-steps per learner episode in the simulator (truncation)."""
    render_size: int = 256
    """Width and height of rendered frames, pixels."""

    def __post_init__(self) -> None:
        # The loader's type checks, for a config built in Python (dataclasses.replace, a test): max_steps = 2.5 was
        # accepted, and a 2-entry light colour failed only at env construction, as a numpy broadcast error.
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type == "int" and not _is_whole(v):
                raise ValueError(f"mujoco.{f.name}: expected a whole number, got {v!r}")
            if f.type == "float" and not _is_number(v):
                raise ValueError(f"mujoco.{f.name}: expected a number, got {v!r}")
        for i, w in enumerate(self.wind):
            if not isinstance(w, WindCell):
                raise ValueError(f"mujoco.wind[{i}]: expected a WindCell, got {w!r}")
        for i, c in enumerate(self.light_diffuse):
            _check_entries(f"mujoco.light_diffuse[{i}]", c, 3)
        positive = ("cell_size", "wall_height", "timestep", "robot_radius", "robot_mass", "servo_kp", "max_force", "move_time", "control_time", "max_speed", "centre_tolerance")
        for name in positive:
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"mujoco.{name} must be a finite positive number, got {v}")
        for name in ("damping", "servo_kv", "settle_time", "breeze_std"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"mujoco.{name} must be a finite number >= 0, got {v}")
        for name in ("move_time", "settle_time", "control_time"):
            # The simulator runs whole time steps: another value would silently become the nearest multiple, while the
            # step cost, the episode limit and render_fps of the environments read the stated time.
            v = getattr(self, name)
            n = v / self.timestep
            if abs(n - round(n)) > 1e-6 * max(1.0, n) or (name != "settle_time" and round(n) < 1):
                near = sorted({max(1, math.floor(n)), max(1, math.ceil(n))})
                raise ValueError(f"mujoco.{name} = {v} s is not a whole number of time steps (mujoco.timestep = {self.timestep} s); "
                                 f"use {' or '.join(f'{k * self.timestep:.6g}' for k in near)}, or another time step")
        if self.max_steps > 100_000 or self.render_size > 4096:
            raise ValueError("mujoco.max_steps is capped at 100000 and render_size at 4096 (memory grows with each)")
        if self.robot_radius >= self.cell_size / 2:
            raise ValueError("mujoco.robot_radius must be less than half of mujoco.cell_size")
        if self.centre_tolerance >= self.cell_size / 2:
            # Half a cell from the centre is the border with the next cell: a tolerance there or beyond counts
            # a macro-step ending on (or past) the border as centred, and the off-centre rate reads 0 whatever happened.
            raise ValueError(f"mujoco.centre_tolerance = {self.centre_tolerance} m must be less than half of mujoco.cell_size "
                             f"({self.cell_size / 2:g} m): a macro-step ending that far from its cell's centre is on the next cell's border")
        if self.max_steps < 1 or self.render_size < 16:
            raise ValueError("mujoco.max_steps must be >= 1 and mujoco.render_size >= 16")
        for c in self.light_diffuse:
            if not all(0.0 <= v <= 1.0 for v in c):
                raise ValueError(f"mujoco.light_diffuse entries are RGB in [0, 1], got {list(c)}")
        for w in self.wind:
            self._check_storm_exceeds_servo(w)

    def _check_storm_exceeds_servo(self, w: WindCell) -> None:
        """Warn (:class:`~causalnav.errors.InputWarning`) when no storm gust can beat the servo on either axis.

        Valid physics, and a sweep over the storm's strength may want it (``tests/test_sweep.py``
        sweeps down to a calm corridor), but a wind study with such a cell has no wind there: the
        servo holds against every "storm" and the context changes the moves little. The servo's
        limit is per axis, so a slanted gust is compared by its larger axis component. A storm of
        0 N (no wind at all, declared) is left alone.
        """
        at = repr(w.cell) if isinstance(w.cell, str) else list(w.cell)
        dx, dy = (abs(float(v)) for v in w.direction)
        share = max(dx, dy) / math.hypot(dx, dy)  # the strongest axis' share of the gust, 1 along an axis
        hi, mf = w.storm_force[1], self.max_force
        if 0.0 < hi * share <= mf:
            slant = "" if share == 1.0 else f" (along direction {list(w.direction)}: {hi * share:.4g} N on its stronger axis)"
            warnings.warn(f"mujoco.wind at {at}: storm_force's upper end {hi:g} N{slant} does not exceed mujoco.max_force = {mf:g} N, "
                          "the servo's force limit per axis, so no storm gust can blow the robot back and the cell has little "
                          f"wind; for a wind study make storm_force exceed {mf / share:.4g} N, or lower mujoco.max_force",
                          InputWarning, stacklevel=4)

    @property
    def move_steps(self) -> int:
        return max(1, round(self.move_time / self.timestep))

    @property
    def settle_steps(self) -> int:
        return round(self.settle_time / self.timestep)

    @property
    def control_steps(self) -> int:
        return max(1, round(self.control_time / self.timestep))


def check_against_scenario(config: MujocoConfig, n_contexts: int, free_cells: set[tuple[int, int]]) -> None:
    """Per-context lists must have one entry per context; wind cells must be free cells.

    Raises:
        ValueError: naming the offending field.
    """
    for w in config.wind:
        if len(w.storm_probability) != n_contexts:
            raise ValueError(f"mujoco.wind at {list(w.cell)}: storm_probability has {len(w.storm_probability)} entries but there are {n_contexts} contexts")
        if tuple(w.cell) not in free_cells:
            raise ValueError(f"mujoco.wind: cell {list(w.cell)} is not a free cell of the map")
    if config.light_diffuse and len(config.light_diffuse) != n_contexts:
        raise ValueError(f"mujoco.light_diffuse has {len(config.light_diffuse)} entries but there are {n_contexts} contexts")
    if len({tuple(w.cell) for w in config.wind}) != len(config.wind):
        raise ValueError("mujoco.wind lists a cell twice")


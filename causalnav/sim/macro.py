"""Macro-actions: drive the robot to a neighbouring cell's centre, one at a time or batched through ``mujoco.rollout``.

A macro-step has two phases, each with constant inputs (so it is an open-loop control
sequence that ``mujoco.rollout`` can batch):

1. move, ``move_steps`` physics steps: servo target the neighbouring cell's centre,
   external force breeze + gust;
2. settle, ``settle_steps`` physics steps: servo target the centre of the cell the robot
   is in at the end of the move (``round(position / cell_size)``), force breeze only.

The only feedback is the settle target, computed once between the phases.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.sim.physics import Physics, SimulationError, default_threads, mujoco


def _control_spec() -> int:
    return int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)


def nearest_centre(position: np.ndarray, cell_size: float) -> np.ndarray:
    """Centre of the cell containing each position, shape like ``position`` (..., 2)."""
    return np.round(np.asarray(position) / cell_size) * cell_size


def macro_step(physics: Physics, target: np.ndarray, breeze: np.ndarray, gust: np.ndarray, *, on_step=None) -> None:
    """One macro-step on ``physics`` in place (see the module docstring).

    Args:
        target: servo target of the move phase, world metres, shape (2,).
        breeze, gust: forces in newtons, shape (2,).
        on_step: optional ``callback(physics)`` after every physics step (for recording);
            without it the phases run as two ``mj_step(..., nstep=n)`` calls.
    """
    cfg = physics.config
    d = physics.data
    d.ctrl[:2] = target
    d.qfrc_applied[:2] = breeze + gust
    _run(physics, cfg.move_steps, on_step)
    cs = cfg.cell_size
    d.ctrl[0] = round(float(d.qpos[0]) / cs) * cs  # == nearest_centre, on scalars
    d.ctrl[1] = round(float(d.qpos[1]) / cs) * cs
    d.qfrc_applied[:2] = breeze
    if cfg.settle_steps:
        _run(physics, cfg.settle_steps, on_step)


def _run(physics: Physics, n: int, on_step) -> None:
    if on_step is None:
        physics.step(n)
        return
    for _ in range(n):
        physics.step(1)
        on_step(physics)


@dataclass
class BatchStepper:
    """Batched macro-steps through ``mujoco.rollout``, with one ``MjData`` per thread.

    Attributes:
        physics: supplies the model and config (its own data is not touched).
    """

    physics: Physics
    threads: int = 0

    def __post_init__(self) -> None:
        from mujoco import rollout  # noqa: F401  (fail early with MuJoCo's own error)

        m = self.physics.model
        n = self.threads or default_threads()
        self._datas = [mujoco.MjData(m) for _ in range(n)]
        d = mujoco.MjData(m)
        mujoco.mj_resetData(m, d)
        self._nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self._template = np.zeros(self._nstate)
        mujoco.mj_getState(m, d, self._template, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        # FULLPHYSICS = [time, qpos (nq), qvel (nv), act, history, plugin]; the robot has nq = nv = 2.
        self._qpos = slice(1, 1 + m.nq)
        self._qvel = slice(1 + m.nq, 1 + m.nq + m.nv)

    def close(self) -> None:
        self._datas = []

    def _rollout(self, state0: np.ndarray, control: np.ndarray, nstep: int) -> np.ndarray:
        from mujoco import rollout

        B = state0.shape[0]
        for d in self._datas:
            for w in range(len(d.warning)):
                d.warning[w].number = 0
        ctrl = np.ascontiguousarray(np.broadcast_to(control[:, None, :], (B, nstep, control.shape[1])))
        out, _ = rollout.rollout(self.physics.model, self._datas, state0, ctrl, control_spec=_control_spec(), nstep=nstep)
        W = mujoco.mjtWarning
        warned = sum(d.warning[w].number for d in self._datas for w in (W.mjWARN_BADQACC, W.mjWARN_BADQVEL, W.mjWARN_BADQPOS))
        if warned or not np.isfinite(out).all():
            raise SimulationError("the simulation diverged in a batched rollout (non-finite state or MuJoCo's bad-state warning): reduce mujoco.timestep, mujoco.servo_kp or the wind forces")
        return out

    def step(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        target: np.ndarray,
        breeze: np.ndarray,
        gust: np.ndarray,
        *,
        trajectory: bool = False,
        chunk: int = 4096,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``B`` independent macro-steps at once.

        Args:
            position, velocity, target, breeze, gust: shape (B, 2).
            trajectory: also return every physics step's position.
            chunk: rollouts per ``mujoco.rollout`` call (bounds memory).

        Returns:
            ``(position, velocity, path)`` at the end of the settle phase, shape (B, 2) each;
            ``path`` shape (B, move_steps + settle_steps, 2), or ``None``.
        """
        cfg = self.physics.config
        B = position.shape[0]
        out_p = np.empty((B, 2))
        out_v = np.empty((B, 2))
        path = np.empty((B, cfg.move_steps + cfg.settle_steps, 2)) if trajectory else None
        for lo in range(0, B, chunk):
            sl = slice(lo, min(B, lo + chunk))
            n = sl.stop - sl.start
            s0 = np.tile(self._template, (n, 1))
            s0[:, self._qpos] = position[sl]
            s0[:, self._qvel] = velocity[sl]
            ctrl = np.concatenate([target[sl], breeze[sl] + gust[sl]], axis=1)
            move = self._rollout(s0, ctrl, cfg.move_steps)
            end = move[:, -1, :]
            if trajectory:
                path[sl, : cfg.move_steps] = move[:, :, self._qpos]
            if cfg.settle_steps:
                settle_target = nearest_centre(end[:, self._qpos], cfg.cell_size)
                ctrl2 = np.concatenate([settle_target, breeze[sl]], axis=1)
                settle = self._rollout(end.copy(), ctrl2, cfg.settle_steps)
                end = settle[:, -1, :]
                if trajectory:
                    path[sl, cfg.move_steps :] = settle[:, :, self._qpos]
            out_p[sl] = end[:, self._qpos]
            out_v[sl] = end[:, self._qvel]
        return out_p, out_v, path

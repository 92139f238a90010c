"""Offscreen rendering from the arena's top-down camera, with one clear error when OpenGL is unavailable."""

from __future__ import annotations

import atexit
import weakref

import numpy as np

from causalnav.sim.gl import RenderingUnavailable, prepare_rendering
from causalnav.sim.physics import Physics, mujoco

_LIVE: weakref.WeakSet[TopDownRenderer] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    # Free GL contexts while the interpreter is still whole (OSMesa's finaliser fails during shutdown).
    for r in list(_LIVE):
        r.close()


class TopDownRenderer:
    """``rgb_array`` frames of shape (size, size, 3), uint8, from the camera ``top``."""

    def __init__(self, physics: Physics, size: int) -> None:
        prepare_rendering()  # probes the backend in a subprocess: a crashing driver cannot take us down
        try:
            self._r = mujoco.Renderer(physics.model, height=size, width=size)
        except Exception as exc:  # MuJoCo raises several types for GL failures
            raise RenderingUnavailable(
                f"could not create an OpenGL context for rendering ({type(exc).__name__}: {exc}); unset MUJOCO_GL to let "
                "causalnav pick EGL or OSMesa, or install one (apt-get install libegl1 libosmesa6)") from exc
        _LIVE.add(self)

    def render(self, physics: Physics) -> np.ndarray:
        self._r.update_scene(physics.data, camera="top")
        return self._r.render().copy()

    def close(self) -> None:
        if self._r is not None:
            self._r.close()
            self._r = None


def make_renderer(physics: Physics, size: int) -> TopDownRenderer:
    return TopDownRenderer(physics, size)

"""Headless OpenGL backend selection for MuJoCo, at the first render and never at import.

Physics needs no OpenGL, so importing MuJoCo (through :func:`import_mujoco`) probes
nothing. The first render calls :func:`prepare_rendering`: an explicit ``MUJOCO_GL`` is
checked; if it is unset, the headless backends are probed in order (EGL, then OSMesa),
each in a *subprocess*, so a backend that crashes (a segfault in a broken driver)
cannot take this process down, and the first that renders a frame is installed as
MuJoCo's GL context.
"""

from __future__ import annotations

import os
import subprocess
import sys

#: Tried in this order when ``MUJOCO_GL`` is unset.
HEADLESS_BACKENDS = ("egl", "osmesa")

INSTALL_HINT = (
    "no headless OpenGL backend works for MuJoCo rendering. Install one: "
    "EGL (Debian/Ubuntu: apt-get install libegl1 libgl1, with a GPU driver or Mesa: libegl-mesa0) or "
    "OSMesa (apt-get install libosmesa6), or set MUJOCO_GL to a backend that works here "
    "(MUJOCO_GL=glfw needs a display)"
)

_PROBE = r"""
import mujoco, numpy as np
m = mujoco.MjModel.from_xml_string('<mujoco><visual><global offwidth="32" offheight="32"/></visual><worldbody><light pos="0 0 3"/><geom type="sphere" size="1" rgba="1 0 0 1"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
with mujoco.Renderer(m, 32, 32) as r:
    r.update_scene(d)
    img = r.render()
assert img.shape == (32, 32, 3) and int(img.max()) > 0, "blank frame"
print("ok")
"""

_probed: dict[str, tuple[bool, str]] = {}

#: Values of MUJOCO_GL that MuJoCo's Python bindings accept.
_KNOWN_VALUES = {"egl", "osmesa", "glfw", "glx", "cgl", "wgl", "disable", "disabled", "off", "false", "0", "enable", "enabled", "on", "true", "1"}


class RenderingUnavailable(RuntimeError):
    """No OpenGL backend can render here; the message says what to install."""


def probe_backend(backend: str, *, timeout: float = 60.0) -> tuple[bool, str]:
    """Render one tiny frame with ``MUJOCO_GL=backend`` in a subprocess.

    Returns:
        ``(works, detail)``: detail is the subprocess's last error line when it fails
        (a crash shows as its signal or exit status, a hang as a timeout).
    """
    if backend in _probed:
        return _probed[backend]
    env = dict(os.environ, MUJOCO_GL=backend)
    if backend in ("egl", "osmesa"):
        # The backend's own platform, whatever this process set: after an EGL render here PYOPENGL_PLATFORM is "egl",
        # and an OSMesa probe that inherited it would fail on a machine where OSMesa works.
        env["PYOPENGL_PLATFORM"] = backend
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        result = (False, f"timed out after {timeout:.0f} s")
    else:
        if proc.returncode == 0 and proc.stdout.strip().endswith("ok"):
            result = (True, "")
        else:
            lines = [ln for ln in (proc.stderr or "").strip().splitlines() if ln.strip()]
            status = f"exit status {proc.returncode}" if proc.returncode >= 0 else f"killed by signal {-proc.returncode}"
            result = (False, f"{status}: {lines[-1] if lines else 'no error message'}")
    _probed[backend] = result
    return result


def _platform_conflict(backend: str) -> str | None:
    """Why this process cannot render with ``backend`` although the machine can, or None.

    PyOpenGL takes ``PYOPENGL_PLATFORM`` once, and MuJoCo's EGL and OSMesa contexts refuse another platform; the
    probe (a fresh subprocess with the backend's own platform) cannot see a conflicting value set in this process.
    """
    current = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if backend in ("egl", "osmesa") and current and current != backend:
        return (f"PYOPENGL_PLATFORM={current} is set in this process, but rendering with {backend} needs it to be {backend} "
                f"or unset: unset PYOPENGL_PLATFORM, or set MUJOCO_GL={current}")
    return None


def _check_explicit_value() -> str:
    """The explicit ``MUJOCO_GL`` (lower case, maybe empty); an unknown value is a clear error before MuJoCo sees it."""
    current = os.environ.get("MUJOCO_GL", "").strip()
    if current and current.lower() not in _KNOWN_VALUES:
        # MuJoCo would fail at import with a bare RuntimeError; say what is accepted instead.
        raise RenderingUnavailable(
            f"MUJOCO_GL={current} is not a MuJoCo backend; use egl or osmesa (headless), glfw (needs a display), "
            "or unset it to let causalnav pick one"
        )
    return current.lower()


def _install_gl_context(backend: str) -> None:
    """Point MuJoCo's renderer at ``backend``'s GL context, whatever ``MUJOCO_GL`` was when MuJoCo was imported.

    MuJoCo picks its ``GLContext`` class once, when its GL module is imported; the backend is
    chosen later, at the first render, so the class is set here. PyOpenGL reads
    ``PYOPENGL_PLATFORM`` when first imported, which the backend's module does.
    """
    import importlib

    os.environ["MUJOCO_GL"] = backend
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    context_cls = importlib.import_module(f"mujoco.{backend}").GLContext
    gl_context = importlib.import_module("mujoco.rendering.classic.gl_context")
    gl_context.GLContext = context_cls
    sys.modules["mujoco"].GLContext = context_cls


#: Values of MUJOCO_GL whose GL context is a module of MuJoCo's (``mujoco.egl``, ...).
_CONTEXT_MODULES = (*HEADLESS_BACKENDS, "glfw")


def _gl_context_installed() -> bool:
    """Whether MuJoCo's renderer has a GL context class (none when MuJoCo was imported with ``MUJOCO_GL=disable``)."""
    import importlib

    return hasattr(importlib.import_module("mujoco.rendering.classic.gl_context"), "GLContext")


_selected: str | None = None


def prepare_rendering() -> str:
    """Choose and check the OpenGL backend at the first render (probed in a subprocess); returns it.

    An explicit ``MUJOCO_GL`` is kept and checked. If unset, the first headless backend of
    :data:`HEADLESS_BACKENDS` that renders a frame is chosen. Nothing here runs at import
    time: physics never needs OpenGL.

    Raises:
        RenderingUnavailable: what failed and what to install.
    """
    global _selected
    if _selected is not None:
        return _selected
    explicit = _check_explicit_value()
    if explicit:
        check_rendering()
        if explicit in _CONTEXT_MODULES and not _gl_context_installed():
            # MUJOCO_GL was set in this process after causalnav imported MuJoCo with OpenGL off (import_mujoco):
            # MuJoCo chose no GL context then, so install the one named now.
            _install_gl_context(explicit)
        _selected = explicit
        return explicit
    for backend in HEADLESS_BACKENDS:
        ok, _ = probe_backend(backend)
        if ok and _platform_conflict(backend) is None:
            _install_gl_context(backend)
            _selected = backend
            return backend
    raise _none_renders()


def _none_renders() -> RenderingUnavailable:
    """The error when ``MUJOCO_GL`` is unset and no headless backend can render in this process."""
    details = "; ".join(f"{b}: {_probed[b][1] or _platform_conflict(b)}" for b in HEADLESS_BACKENDS if b in _probed)
    return RenderingUnavailable(f"{INSTALL_HINT} (probes: {details})")


#: Values of MUJOCO_GL that turn rendering off on purpose.
DISABLED_VALUES = ("disable", "disabled", "off", "false", "0")


class RenderingDisabled(RenderingUnavailable):
    """``MUJOCO_GL`` turns rendering off: no frame is made, by the user's choice."""


def rendering_problem() -> tuple[str, RenderingUnavailable] | None:
    """Whether a first render would work, found out before any long work (probes in subprocesses, installs nothing).

    Returns:
        None if it would, else ``(kind, error)``: ``kind`` is ``"disabled"`` (``MUJOCO_GL`` turns rendering off),
        ``"explicit"`` (the backend ``MUJOCO_GL`` names cannot render here) or ``"none"`` (unset, and neither
        headless backend renders).

    Raises:
        RenderingUnavailable: ``MUJOCO_GL`` holds a value MuJoCo does not know.
    """
    explicit = _check_explicit_value()
    if explicit:
        try:
            check_rendering()
        except RenderingDisabled as exc:
            return "disabled", exc
        except RenderingUnavailable as exc:
            return "explicit", exc
        return None
    if any(probe_backend(b)[0] and _platform_conflict(b) is None for b in HEADLESS_BACKENDS):
        return None
    return "none", _none_renders()


def check_rendering() -> None:
    """Raise one clear error if the explicit ``MUJOCO_GL`` backend cannot render here (probed in a subprocess).

    Raises:
        RenderingDisabled: ``MUJOCO_GL`` turns rendering off.
        RenderingUnavailable: what failed and what to install.
    """
    backend = _check_explicit_value()
    if backend in DISABLED_VALUES:
        raise RenderingDisabled(f"rendering is disabled by MUJOCO_GL={backend}; unset it (causalnav then picks EGL or OSMesa) "
                                "or set MUJOCO_GL=egl or osmesa to render")
    if backend in ("glfw", "glx", "enable", "enabled", "on", "true", "1") and not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
        # Not INSTALL_HINT: that is for a machine where no headless backend works, which nothing here has found.
        raise RenderingUnavailable(f"MUJOCO_GL={backend} needs a display but DISPLAY is not set: unset MUJOCO_GL (causalnav then "
                                   "picks EGL or OSMesa) or set MUJOCO_GL=egl or osmesa to render without a display")
    conflict = _platform_conflict(backend)
    if conflict:
        raise RenderingUnavailable(f"MUJOCO_GL={backend}: {conflict}")
    ok, detail = probe_backend(backend)
    if not ok:
        raise RenderingUnavailable(f"MUJOCO_GL={backend} cannot render here ({detail}): {INSTALL_HINT}")


def import_mujoco():
    """``import mujoco`` without choosing a GL backend (that waits for the first render); the one way causalnav imports MuJoCo.

    Raises:
        RenderingUnavailable: ``MUJOCO_GL`` holds a value MuJoCo does not know.
    """
    if "mujoco" in sys.modules or _check_explicit_value():
        import mujoco

        return mujoco
    # With MUJOCO_GL unset, MuJoCo would load its GLFW context at import, and the glfw
    # package starts a subprocess to read its library's version. "disable" loads no GL at
    # all; the backend is installed at the first render (prepare_rendering).
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco
    finally:
        del os.environ["MUJOCO_GL"]
    return mujoco

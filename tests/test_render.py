"""Headless rendering: a non-blank top-down frame through each backend (one subprocess per backend), and clear errors."""

from __future__ import annotations

import os
import subprocess
import sys

import mujoco  # noqa: F401  (a hard dependency: a broken install must fail, not skip)
import pytest

FRAME = r"""
import json, sys, numpy as np, gymnasium as gym, causalnav
env = gym.make("causalnav/PointArenaGrid-v1", config="mujoco-lighting", render_mode="rgb_array")
frames = []
for u in (0, 1):
    env.reset(seed=0)
    env.unwrapped._u = u                      # test only: force the lighting context
    env.unwrapped.physics.set_light(env.unwrapped.task.light(u))
    frames.append(env.render())
env.close()
f = frames[0]
print(json.dumps({"backend": __import__("os").environ.get("MUJOCO_GL"), "shape": list(f.shape), "dtype": str(f.dtype),
                  "std": float(f.std()), "diff": float(np.abs(frames[0].astype(int) - frames[1].astype(int)).mean())}))
"""


def _run(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)


def _env(**kw: str | None) -> dict[str, str]:
    e = dict(os.environ)
    for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM"):
        e.pop(k, None)
    for k, v in kw.items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = v
    return e


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_non_blank_frame_through_each_backend(backend):
    from causalnav.sim.gl import probe_backend

    ok, detail = probe_backend(backend)
    if not ok:
        # scripts/bootstrap.sh installs both backends, so under CI a missing one is a failure.
        if os.environ.get("CI"):
            pytest.fail(f"{backend} does not render under CI ({detail}); scripts/bootstrap.sh should have installed it")
        pytest.skip(f"{backend} is not available here ({detail}); scripts/bootstrap.sh installs it")
    proc = _run(FRAME, _env(MUJOCO_GL=backend))
    assert proc.returncode == 0, proc.stderr
    import json

    out = json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])
    assert out["backend"] == backend
    assert out["shape"] == [256, 256, 3] and out["dtype"] == "uint8"
    assert out["std"] > 5.0  # not blank
    assert out["diff"] > 5.0  # the lighting context visibly changes the scene


def test_a_probe_uses_its_own_backends_platform_whatever_this_process_set():
    """After an EGL render a process holds PYOPENGL_PLATFORM=egl; a later OSMesa probe must not inherit it (it did, and
    then reported OSMesa missing where it works: the render test above was skipped when another test rendered first)."""
    code = ("import os; os.environ['PYOPENGL_PLATFORM'] = 'egl'\n"
            "from causalnav.sim.gl import probe_backend\nprint(probe_backend('osmesa')[0])")
    fresh = _run("from causalnav.sim.gl import probe_backend\nprint(probe_backend('osmesa')[0])", _env())
    if fresh.stdout.strip() != "True":
        if os.environ.get("CI"):
            pytest.fail(f"osmesa does not render under CI: {fresh.stderr}")
        pytest.skip("osmesa is not available here")
    proc = _run(code, _env())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True"


def test_a_platform_this_process_set_against_the_backend_is_one_clear_error_or_steers_the_choice():
    """PyOpenGL takes PYOPENGL_PLATFORM once: MUJOCO_GL=osmesa beside PYOPENGL_PLATFORM=egl cannot render in this
    process although the machine can (the probe, a fresh subprocess, would pass); the check says so before any work.
    With MUJOCO_GL unset the choice skips the backend the platform rules out."""
    code = ("from causalnav.sim.gl import rendering_problem, prepare_rendering\n"
            "found = rendering_problem()\nprint(found[0] if found else None, '|', found[1] if found else '')\n"
            "try:\n    print('chose', prepare_rendering())\nexcept Exception as e:\n    print('error', type(e).__name__)")
    proc = _run(code, _env(MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="egl"))
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.strip().splitlines()[-2:]
    assert first.startswith("explicit |") and "PYOPENGL_PLATFORM=egl is set in this process" in first
    assert second == "error RenderingUnavailable"
    fresh = _run("from causalnav.sim.gl import probe_backend\nprint(probe_backend('osmesa')[0])", _env())
    if fresh.stdout.strip() != "True":
        pytest.skip("osmesa is not available here")
    proc = _run(code, _env(PYOPENGL_PLATFORM="osmesa"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "chose osmesa"


def test_backend_is_chosen_at_the_first_render():
    proc = _run(FRAME, _env())
    if proc.returncode != 0 and "no headless OpenGL backend" in proc.stderr:
        pytest.skip("no headless backend here")
    assert proc.returncode == 0, proc.stderr
    import json

    assert json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])["backend"] in ("egl", "osmesa")


def test_missing_display_is_a_clear_error_not_a_crash():
    code = (
        "import gymnasium as gym, causalnav\n"
        "from causalnav.sim.gl import RenderingUnavailable\n"
        "env = gym.make('causalnav/PointArenaGrid-v1', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "try:\n    env.render()\nexcept RenderingUnavailable as e:\n    print('CLEAR:', e)\n"
    )
    proc = _run(code, _env(MUJOCO_GL="glfw", DISPLAY=None))
    assert proc.returncode == 0, proc.stderr
    assert "CLEAR:" in proc.stdout and "needs a display" in proc.stdout


@pytest.mark.parametrize("backend", ["glfw", "glx"])
def test_a_display_backend_without_a_display_is_one_message_naming_the_headless_choices(monkeypatch, backend):
    """MUJOCO_GL=glfw without DISPLAY gave two messages spliced: '... unset MUJOCO_GL to let causalnav pick EGL or
    OSMesa, or no headless OpenGL backend works for MuJoCo rendering. Install one: ... (MUJOCO_GL=glfw needs a
    display)', the second false where EGL works (nothing had probed it). Now one message: what is wrong, what to do."""
    from causalnav.sim.gl import RenderingUnavailable, check_rendering

    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("MUJOCO_GL", backend)
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RenderingUnavailable) as caught:
        check_rendering()
    assert str(caught.value) == (f"MUJOCO_GL={backend} needs a display but DISPLAY is not set: unset MUJOCO_GL (causalnav "
                                 "then picks EGL or OSMesa) or set MUJOCO_GL=egl or osmesa to render without a display")


def test_disabled_rendering_says_how_to_turn_it_on():
    code = (
        "import gymnasium as gym, causalnav\n"
        "from causalnav.sim.gl import RenderingUnavailable\n"
        "env = gym.make('causalnav/PointArenaGrid-v1', render_mode='rgb_array')\n"
        "env.reset(seed=0); env.step(0)\n"  # physics still runs
        "try:\n    env.render()\nexcept RenderingUnavailable as e:\n    print('CLEAR:', e)\n"
    )
    proc = _run(code, _env(MUJOCO_GL="disable"))
    assert proc.returncode == 0, proc.stderr
    assert "CLEAR: rendering is disabled by MUJOCO_GL=disable; unset it" in proc.stdout and "MUJOCO_GL=egl or osmesa" in proc.stdout


def test_a_run_whose_recording_cannot_render_says_so_before_any_work(tmp_path):
    """`causalnav run` with a recording: a MUJOCO_GL that cannot render is an error before any run folder is made;
    rendering turned off on purpose is said at the start, and the run goes on without camera frames."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "causalnav.cli", "run", "mujoco-wind", "--trials", "1", "--episodes", "1", "--no-progress",
            "--out", str(out)]
    proc = subprocess.run(argv, capture_output=True, text=True, env=_env(MUJOCO_GL="glfw", DISPLAY=None), timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("causalnav run: error: MUJOCO_GL=glfw needs a display but DISPLAY is not set")
    assert "no headless OpenGL backend works" not in proc.stderr and "MUJOCO_GL=egl or osmesa" in proc.stderr
    assert not out.exists()
    code = ("import os\nos.environ['MUJOCO_GL'] = 'disable'\n"
            "from causalnav.experiments.simulate import _check_camera_before_work\n"
            "_check_camera_before_work(print)\n")
    proc = _run(code, _env())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("rerun: the recording will have no camera frames (rendering is disabled by MUJOCO_GL=disable")


def test_unknown_backend_name_is_a_clear_error():
    code = "import gymnasium as gym, causalnav\ngym.make('causalnav/PointArenaGrid-v1', render_mode='rgb_array')\n"
    proc = _run(code, _env(MUJOCO_GL="vulkan-please"))
    assert proc.returncode != 0
    assert "MUJOCO_GL=vulkan-please is not a MuJoCo backend" in proc.stderr and "Segmentation" not in proc.stderr


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_a_backend_named_after_the_simulator_was_imported_renders(backend):
    """causalnav imports MuJoCo with OpenGL off (MUJOCO_GL unset); a user who then sets MUJOCO_GL in the process (a
    notebook's os.environ) got 'could not create an OpenGL context ... install one' from a machine where it works."""
    from causalnav.sim.gl import probe_backend

    if not probe_backend(backend)[0]:
        if os.environ.get("CI"):
            pytest.fail(f"{backend} does not render under CI")
        pytest.skip(f"{backend} is not available here")
    code = ("import os, gymnasium as gym, causalnav\n"
            "env = gym.make('causalnav/PointArenaGrid-v1', render_mode='rgb_array'); env.reset(seed=0)\n"
            f"os.environ['MUJOCO_GL'] = '{backend}'\n"
            "f = env.render(); print('frame', f.shape, f.dtype, bool(f.std() > 5))\n")
    proc = _run(code, _env())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "frame (256, 256, 3) uint8 True"

"""The command line through a subprocess, and imports that must stay light."""

from __future__ import annotations

import json
import subprocess
import sys


def _run(*args, check=True):
    return subprocess.run([sys.executable, "-m", "causalnav.cli", *args], capture_output=True, text=True, check=check)


def test_collect_then_bounds_round_trip(tmp_path):
    data = tmp_path / "demo.csv"
    _run("collect", "paper-transition", "--out", str(data), "--episodes", "200", "--mode", "independent", "--seed", "3")
    out = _run("bounds", "paper-transition", "--dataset", str(data), "--delta", "0.05", "--json")
    report = json.loads(out.stdout)
    # The truths, computed from the scenario itself: V*(s0) of the context-marginal MDP, P(. | [0, 2], do(up)).
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.model import learner_optimum
    from causalnav.tabular.scenario import build_model

    sc = build_model(load_run_config("paper-transition").scenario)
    v_star = learner_optimum(sc.model).V[sc.start_state]
    P_bar, _ = sc.model.marginal()
    lo, hi = report["value_bounds"]
    assert lo <= v_star <= hi
    pair = next(p for p in report["pairs"] if p["state"] == [0, 2] and p["action"] == 1)
    up = next(t for t in pair["transitions"] if t["next_state"] == [0, 3])
    truth = P_bar[sc.state((0, 2)), 0, sc.state((0, 3))]  # the report's action 1 (up) is index 0
    assert 0 < truth < 1 and up["bounds"][0] <= truth <= up["bounds"][1]


def test_bad_input_gives_a_one_line_error_and_exit_code_2(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,action,next_x,next_y,reward\n0,0,9,0,1,-1\n")
    out = _run("bounds", "paper-reward", "--dataset", str(bad), check=False)
    assert out.returncode == 2
    assert "line 2: field 'action' is 9" in out.stderr and "Traceback" not in out.stderr
    out = _run("tables", "--config", "no-such-config", check=False)
    assert out.returncode == 2 and "shipped configs" in out.stderr


def test_version_is_the_installed_distributions():
    """``causalnav --version`` prints the version the package metadata (pyproject.toml) carries."""
    from importlib.metadata import version

    out = _run("--version")
    assert out.stdout.strip() == f"causalnav {version('causalnav')}"


# ---------------------------------------------------------------------------- Gymnasium registration


def _python(code: str, *, without_pth: bool = False) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter; ``without_pth``: as an install whose ``.pth`` hook never ran.

    ``-S`` skips site-packages and so every ``.pth`` (the hook's and the editable install's); the
    site-packages folder and this checkout are then put on ``sys.path`` by hand, ``.pth`` files unread.
    """
    if not without_pth:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    import sysconfig
    from pathlib import Path

    import causalnav

    paths = [str(Path(causalnav.__file__).resolve().parent.parent), sysconfig.get_paths()["purelib"]]
    prelude = (f"import sys\nsys.path[:0] = {paths!r}\n"
               "assert 'causalnav' not in sys.modules and not any(type(f).__name__ == '_RegisterAfterGymnasium' for f in sys.meta_path)\n")
    return subprocess.run([sys.executable, "-S", "-c", prelude + code], capture_output=True, text=True)


_IDS = "[k for k in gym.registry if k.startswith('causalnav/')]"


def test_gym_make_works_after_an_optional_dependency_probe_of_gymnasium():
    """``importlib.util.find_spec("gymnasium")`` runs the hook's finder without importing: the later import must still register."""
    code = ("import importlib.util, sys\n"
            "assert importlib.util.find_spec('gymnasium') is not None and 'gymnasium' not in sys.modules\n"
            "import gymnasium as gym\n"
            f"print(len({_IDS}))\n"
            "env = gym.make('causalnav/TabularArena-v0')\n"
            "print(type(env.reset(seed=0)[0]).__name__)\n")
    out = _python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["3", "int"]


def test_import_causalnav_registers_where_the_pth_hook_did_not_run():
    # Gymnasium first, then causalnav (registers at once), and causalnav first, then Gymnasium (the finder registers).
    for order in ("import gymnasium as gym\nimport causalnav\n", "import causalnav\nimport gymnasium as gym\n"):
        code = order + f"print(len({_IDS}))\nprint(type(gym.make('causalnav/TabularArena-v0').reset(seed=0)[0]).__name__)\n"
        out = _python(code, without_pth=True)
        assert out.returncode == 0, out.stderr
        assert out.stdout.split() == ["3", "int"], order
    # The control: without the hook and without importing causalnav, nothing is registered.
    out = _python(f"import gymnasium as gym\nprint(len({_IDS}))\n", without_pth=True)
    assert out.returncode == 0 and out.stdout.split() == ["0"], out.stderr


def test_gymnasiums_module_colon_id_form_registers():
    code = ("import gymnasium as gym\n"
            "env = gym.make('causalnav.registration:causalnav/TabularArena-v0', config='paper-transition')\n"
            "print(type(env.reset(seed=0)[0]).__name__)\n"
            "env = gym.make('causalnav:causalnav/TabularArena-v0')\n"
            "print(env.spec.id)\n")
    out = _python(code, without_pth=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["int", "causalnav/TabularArena-v0"]


def test_a_registration_error_is_a_warning_not_silence():
    # A registration module whose register_envs fails: importing Gymnasium must still work, and say so.
    code = ("import types, warnings\n"
            "fake = types.ModuleType('causalnav.registration')\n"
            "def register_envs():\n    raise RuntimeError('broken entry point table')\n"
            "fake.register_envs = register_envs\n"
            "import causalnav\n"
            "sys.modules['causalnav.registration'] = fake\n"
            "with warnings.catch_warnings(record=True) as caught:\n"
            "    warnings.simplefilter('always')\n"
            "    import gymnasium\n"
            "print([str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)])\n")
    out = _python(code, without_pth=True)
    assert out.returncode == 0, out.stderr
    assert "could not register its Gymnasium environments (RuntimeError: broken entry point table)" in out.stdout
    assert "register_envs()" in out.stdout  # says what to do


def test_run_help_asks_for_one_simulator_config(capsys):
    """`run --help` said '--config ... repeat for several' (run takes one) and gave paper-reward, which run refuses
    (it needs a [mujoco] table), as its example."""
    from causalnav.cli import main

    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "repeat for several" not in text and "paper-reward" not in text
    assert "CONFIG one run config: a shipped name such as mujoco-wind" in text and "[CONFIG]" in text
    assert main(["reproduce", "--help"]) == 0  # several configs: the flag repeats
    assert "repeat for several" in " ".join(capsys.readouterr().out.split())
    assert main(["run", "mujoco-wind", "mujoco-lighting"]) == 2  # still refused in one line
    assert main(["run", "mujoco-wind", "--config", "mujoco-lighting"]) == 2
    assert "takes one config, got 2" in capsys.readouterr().err


def test_collect_says_when_a_simulator_config_is_drawn_from_its_tabular_model(tmp_path, capsys):
    """`collect mujoco-wind` wrote '(tabular)' records without a word: --source defaults to the tabular model (the
    README's `[--source mujoco]`), and --help did not say so. The default stays; --help names it, and a config with a
    [mujoco] table collected from its tabular model gets a one-line note naming --source mujoco."""
    from causalnav.cli import main

    assert main(["collect", "--help"]) == 0
    assert "the default, also for a config with a [mujoco] table" in " ".join(capsys.readouterr().out.split())
    assert main(["collect", "mujoco-wind", "--out", str(tmp_path / "a.csv"), "--episodes", "2", "--episode-length", "5"]) == 0
    err = capsys.readouterr().err.splitlines()
    (note,) = [ln for ln in err if "note:" in ln]
    assert note.startswith("causalnav collect: note: mujoco-wind has a [mujoco] table") and "add --source mujoco" in note
    assert "(tabular)" in err[-1]
    assert main(["collect", "paper-reward", "--out", str(tmp_path / "b.csv"), "--episodes", "2", "--episode-length", "5"]) == 0
    assert "note:" not in capsys.readouterr().err  # a tabular config: nothing to say

"""The house reads one way down: imports only go down the layers, imports stay light, the package finds its own files, the CLI is uniform."""

from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "causalnav"

# Layer of each part of the package, bottom (0) to top; a module may import its own layer and below.
# Small helpers import nothing of causalnav above them; the worlds import helpers; and so on.
LAYERS = {
    "causalnav": 0,  # the package's __init__: a docstring, the version and the Gymnasium hook's install()
    "causalnav.errors": 0,
    "causalnav.atomicio": 0,
    "causalnav.configio": 0,
    "causalnav.resources": 0,
    "causalnav.argcheck": 0,
    "causalnav._shipped": 0,
    "causalnav.tabular": 1,
    "causalnav.sim": 1,
    "causalnav.bounds": 2,
    "causalnav.agents": 2,
    "causalnav.experiments": 3,
    "causalnav.registration": 4,
    "causalnav._gymnasium_hook": 4,
    "causalnav.cli": 5,
    "causalnav.__main__": 5,
}
# The worlds know each other in one direction only: the simulator lifts to the tabular MDP.
FORBIDDEN_SIDEWAYS = {("causalnav.tabular", "causalnav.sim"), ("causalnav.bounds", "causalnav.agents"), ("causalnav.agents", "causalnav.bounds")}
# The one import up the house: the package's __init__ installs the Gymnasium hook, so that `import causalnav`
# registers the environments where the .pth did not run. The hook imports only sys and warnings at import time
# (causalnav.registration only once Gymnasium itself is imported); the import-cost tests below hold it to that.
ALLOWED_UPWARD = {("causalnav", "causalnav._gymnasium_hook")}


def _part(module: str) -> str:
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        cand = ".".join(parts[:n])
        if cand in LAYERS and (n > 1 or len(parts) == 1):
            return cand
    raise AssertionError(f"module {module} belongs to no layer of tests/test_architecture.py: add it to LAYERS")


def _is_module(name: str) -> bool:
    where = PACKAGE.parent / name.replace(".", "/")
    return where.with_suffix(".py").is_file() or (where / "__init__.py").is_file()


def _imports(path: Path, module: str) -> list[tuple[str, int]]:
    """Every causalnav module imported by the file, top-level and inside functions, with its line."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.startswith("causalnav")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: resolve against the module's package
                base = module.split(".")[: -node.level] if not path.name == "__init__.py" else module.split(".")[: len(module.split(".")) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            if target.startswith("causalnav"):
                out.append((target, node.lineno))
                # `from causalnav import cli` imports the submodule cli (a module, or a package such as experiments.recording)
                out += [(f"{target}.{a.name}", node.lineno) for a in node.names if _is_module(f"{target}.{a.name}")]
    return out


def _modules() -> list[tuple[str, Path]]:
    mods = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods.append((".".join(parts), path))
    return mods


def test_imports_only_go_down_the_layers():
    violations = []
    for module, path in _modules():
        mine = _part(module)
        for target, line in _imports(path, module):
            theirs = _part(target)
            if (LAYERS[theirs] > LAYERS[mine] and (mine, theirs) not in ALLOWED_UPWARD) or (mine, theirs) in FORBIDDEN_SIDEWAYS:
                violations.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {module} imports {target} (layer {theirs} sits above {mine})")
    assert not violations, "imports that run up the house:\n" + "\n".join(violations)


def test_the_layer_check_catches_an_upward_import(tmp_path):
    # The check itself must be able to fail: an import of experiments from the worlds is flagged.
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from causalnav.experiments.trials import run_trial\n")
    found = _imports(bad, "causalnav.sim.bad")
    assert ("causalnav.experiments.trials", 2) in found
    assert LAYERS[_part("causalnav.experiments.trials")] > LAYERS[_part("causalnav.sim.bad")]


# Jobs: the modules behind the subcommands, plus studies run from scripts/. They share code through the
# experiments' shared modules (trials, scoring, plots, sim_stages, paper_tables, ...), never through each other;
# and a shared module, which sits below the jobs, imports none of them. Only the command line imports jobs.
JOB_IMPORTERS = {"causalnav.cli"}
EXTRA_JOBS: set[str] = set()  # studies run from scripts/ only; none now (floor_sensitivity has its subcommand)


def _jobs() -> set[str]:
    from causalnav.cli import SUBCOMMANDS

    return set(SUBCOMMANDS.values()) | EXTRA_JOBS


def _job_imports(jobs: set[str], modules: list[tuple[str, Path]]) -> list[str]:
    found = []
    for module, path in modules:
        if module in JOB_IMPORTERS:
            continue
        for target, line in _imports(path, module):
            if target in jobs and target != module:
                where = path.relative_to(PACKAGE.parent) if path.is_relative_to(PACKAGE.parent) else path
                found.append(f"{where}:{line}: {'job' if module in jobs else 'shared module'} {module} imports job {target}")
    return found


def test_job_modules_never_import_each_other_and_no_shared_module_imports_a_job():
    jobs = _jobs()
    assert all((PACKAGE.parent / m.replace(".", "/")).with_suffix(".py").is_file() for m in jobs), jobs
    violations = _job_imports(jobs, _modules())
    assert not violations, "jobs that import another job (move the shared piece to a shared module):\n" + "\n".join(violations)


def test_the_job_check_catches_a_job_importing_another(tmp_path):
    bad = tmp_path / "sweep.py"
    bad.write_text("def f():\n    from causalnav.experiments import simulate\n    from causalnav.experiments.reproduce import make_specs\n")
    found = _job_imports(_jobs(), [("causalnav.experiments.sweep", bad), ("causalnav.experiments.sim_stages", bad)])
    assert len(found) == 4 and "job causalnav.experiments.sweep imports job causalnav.experiments.simulate" in found[0]
    assert "reproduce" in found[1] and all("shared module causalnav.experiments.sim_stages" in f for f in found[2:])


# The recordings are one package of experiments/, a module per part of a recording, which reads one way down too:
# each module imports only those before it here, and the rest of causalnav imports the package (its __init__, the
# public names), never a module inside it, so that the parts can move without touching their users.
RECORDING = "causalnav.experiments.recording"
RECORDING_ORDER = ("style", "layout", "sinks", "scene", "learners", "context_panel", "progress", "runs")


def _recording_violations(modules: list[tuple[str, Path]]) -> list[str]:
    rank = {f"{RECORDING}.{m}": i for i, m in enumerate(RECORDING_ORDER)}
    found = []
    for module, path in modules:
        where = path.relative_to(PACKAGE.parent) if path.is_relative_to(PACKAGE.parent) else path
        for target, line in _imports(path, module):
            if not target.startswith(f"{RECORDING}."):
                continue
            part = ".".join(target.split(".")[:4])
            if module == RECORDING:
                continue  # the __init__ gathers the public names
            if not module.startswith(f"{RECORDING}."):
                found.append(f"{where}:{line}: {module} imports {target}: import {RECORDING} instead")
            elif part not in rank:
                found.append(f"{where}:{line}: {module} imports {target}, which is not in RECORDING_ORDER")
            elif module in rank and rank[part] >= rank[module]:
                found.append(f"{where}:{line}: {module} imports {target}, which comes after it in RECORDING_ORDER")
    return found


def test_the_recording_modules_import_one_way_and_the_rest_imports_the_package():
    modules = _modules()
    inside = {m for m, _ in modules if m.startswith(f"{RECORDING}.")}
    assert inside == {f"{RECORDING}.{m}" for m in RECORDING_ORDER}, "list every module of experiments/recording/ in RECORDING_ORDER"
    violations = _recording_violations(modules)
    assert not violations, "recording imports out of order:\n" + "\n".join(violations)


def test_the_recording_check_catches_an_import_back_up_and_one_from_outside(tmp_path):
    bad = tmp_path / "style.py"
    bad.write_text("from causalnav.experiments.recording.runs import record_tabular_run\n"
                   "from causalnav.experiments.recording import sinks\n")
    found = _recording_violations([(f"{RECORDING}.style", bad), ("causalnav.experiments.reproduce", bad)])
    assert len(found) == 4, found
    assert "recording.style imports causalnav.experiments.recording.runs, which comes after it" in found[0]
    assert "recording.style imports causalnav.experiments.recording.sinks, which comes after it" in found[1]
    assert all(f"import {RECORDING} instead" in f for f in found[2:])


def test_matplotlib_is_imported_in_plots_only():
    # experiments/plots.py says so in its first line; every figure goes through it (and its atomic _save).
    found = []
    for module, path in _modules():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            found += [f"{path.relative_to(PACKAGE.parent)}:{node.lineno}" for n in names if n.split(".")[0] == "matplotlib"]
    assert found and all(f.startswith("causalnav/experiments/plots.py:") for f in found), found


def test_every_package_is_listed_for_the_wheel():
    import tomllib

    listed = set(tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(PACKAGE.parent).parts) for p in PACKAGE.rglob("__init__.py")}
    assert found <= listed, f"packages missing from pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"


def _light(code: str) -> list[str]:
    heavy = ("mujoco", "cvxpy", "gymnasium", "rerun", "matplotlib", "scipy.stats", "tqdm", "ray", "scipy.optimize", "OpenGL",
             "minari", "pyarrow")
    probe = f"import sys\n{code}\nprint(' '.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_import_causalnav_and_the_bounds_load_nothing_heavy():
    assert _light("import causalnav") == []
    assert _light("import causalnav.bounds") == []
    assert _light("import causalnav.agents") == []
    assert _light("import causalnav.bounds, scipy.optimize") == ["scipy.optimize"]  # the probe sees a heavy import


def test_importing_the_simulator_starts_no_subprocess_and_no_gl_probe():
    code = (
        "import subprocess, sys\n"
        "calls = []\n"
        "orig = subprocess.Popen.__init__\n"
        "def spy(self, *a, **k):\n    calls.append(a[0] if a else k.get('args'))\n    orig(self, *a, **k)\n"
        "subprocess.Popen.__init__ = spy\n"
        "import causalnav.sim.physics, causalnav.sim.envs, causalnav.sim.render, causalnav.experiments.simulate\n"
        "import os\n"
        "print(len(calls), os.environ.get('MUJOCO_GL', ''))\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.split() == ["0"], out.stdout


def test_gym_make_works_without_importing_causalnav(tmp_path):
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('causalnav/TabularArena-v0', config='paper-transition')\n"
        "obs, info = env.reset(seed=0)\n"
        "obs, r, term, trunc, info = env.step(0)\n"
        "print(type(obs).__name__, 'mujoco' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["int", "False"]


def _subcommand_parsers() -> dict[str, argparse.ArgumentParser]:
    from causalnav.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_every_flag_of_every_subcommand_has_help_text():
    missing = [f"{name} {'/'.join(a.option_strings) or a.dest}" for name, p in _subcommand_parsers().items()
               for a in p._actions if not isinstance(a, argparse._HelpAction) and not a.help]
    assert not missing, f"flags without help: {missing}"


@pytest.mark.parametrize("command", ["tables", "collect", "bounds", "reproduce", "run"])
def test_every_subcommand_takes_the_config_the_same_way(command):
    from causalnav.experiments.arguments import configs_of

    p = _subcommand_parsers()[command]
    extra = {"collect": ["--out", "x.csv"], "bounds": ["--dataset", "x.csv"]}.get(command, [])
    positional = p.parse_args(["paper-reward", *extra])
    flagged = p.parse_args(["--config", "paper-reward", *extra])
    assert configs_of(positional) == configs_of(flagged) == ["paper-reward"]


def test_shipped_configs_and_mjcf_are_read_through_the_package():
    from causalnav.experiments.config import load_run_config
    from causalnav.resources import mjcf_asset, shipped_config_names

    names = shipped_config_names()
    assert {"paper-reward", "paper-transition", "mujoco-wind", "mujoco-lighting"} <= set(names)
    for name in names:
        load_run_config(name)  # every shipped config loads
    assert "<mujoco" in mjcf_asset().read_text()

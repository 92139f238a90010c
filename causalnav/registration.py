"""Gymnasium registration: environment ids and the factories that resolve a config name into an environment.

:func:`register_envs` runs when Gymnasium is imported (:mod:`causalnav._gymnasium_hook`,
installed by the package's ``.pth`` file and by ``import causalnav``), so
``gymnasium.make("causalnav/PointArena-v1")`` needs no ``import causalnav`` first. It also
runs when this module is imported, so Gymnasium's ``"module:id"`` form works wherever the
hook did not: ``gymnasium.make("causalnav.registration:causalnav/PointArena-v1")``. Entry
points are strings: registering imports neither the environments nor MuJoCo.

The factories sit above the worlds: they read a run config (:mod:`causalnav.experiments.config`)
and hand each environment only the parts it needs (a :class:`~causalnav.tabular.model.ContextualMDP`,
or the scenario and MuJoCo tables), as dm_control's suite resolves a task name.

    env = gymnasium.make("causalnav/PointArenaGrid-v1", config="mujoco-wind")
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: Environment id -> (factory entry point, default config, the default config's episode limit in steps).
#: The limit is the spec's ``max_episode_steps``: Gymnasium's ``TimeLimit`` truncates there, and
#: ``gymnasium.make(id, max_episode_steps=N)`` replaces it, since the factories build the
#: environments without a limit of their own. Written out rather than read from the config, so
#: that registering (at ``import gymnasium``) parses no TOML; tests/test_env_tabular.py checks the values.
ENVIRONMENTS = {
    "causalnav/TabularArena-v0": ("causalnav.registration:make_tabular_arena", "paper-reward", 100),  # learning.max_steps
    "causalnav/PointArena-v1": ("causalnav.registration:make_point_arena", "mujoco-wind", 750),  # 50 macro-steps of 1.5 s in 0.1 s steps
    "causalnav/PointArenaGrid-v1": ("causalnav.registration:make_point_arena_grid", "mujoco-wind", 50),  # mujoco.max_steps
}


def register_envs() -> None:
    """Register every causalnav environment id with Gymnasium (idempotent)."""
    import gymnasium

    for env_id, (entry_point, config, limit) in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, kwargs={"config": config}, max_episode_steps=limit)


def make_tabular_arena(config: str | Path = "paper-reward", *, timing: str | None = None, render_mode: str | None = None):
    """``causalnav/TabularArena-v0``: the config's scenario as a tabular environment, with no time limit of its own.

    ``gymnasium.make`` wraps it in Gymnasium's ``TimeLimit`` at the spec's ``max_episode_steps``
    (registered: 100, ``learning.max_steps`` of the default config), or at ``N`` with
    ``gymnasium.make(..., max_episode_steps=N)``: episodes of exactly ``N`` steps, and
    ``env.spec.max_episode_steps`` says so. The limit does not follow ``config``: for another
    config's own ``learning.max_steps``, pass it as ``max_episode_steps``.

    Args:
        config: a shipped config name, a path, or a loaded run config.
        timing: override of the context timing (``"per_episode"`` or ``"per_step"``).
        render_mode: ``None`` or ``"ansi"``.
    """
    from causalnav.tabular.env import TabularArenaEnv
    from causalnav.tabular.scenario import build_model

    cfg = _load(config)
    model = build_model(cfg.scenario, timing=timing).model
    return TabularArenaEnv(model, max_episode_steps=None, render_mode=render_mode)


def _load(config: Any):
    """A run config given by name, path, or as a loaded ``RunConfig``."""
    from causalnav.experiments.config import RunConfig, load_run_config

    return config if isinstance(config, RunConfig) else load_run_config(config)


def _mujoco_parts(config: Any) -> tuple[Any, Any]:
    from causalnav.configio import ConfigError

    cfg = _load(config)
    if cfg.mujoco is None:
        raise ConfigError(f"config {cfg.scenario.name!r} has no [mujoco] table; the MuJoCo environments need one (see runs/mujoco-wind.toml)")
    return cfg.scenario, cfg.mujoco


def make_point_arena(config: str | Path = "mujoco-wind", **kwargs: Any):
    """``causalnav/PointArena-v1``: the continuous point robot of the config's arena, with no time limit of its own.

    As for :func:`make_tabular_arena`, Gymnasium's ``TimeLimit`` truncates: at the registered 750
    steps (50 macro-steps' worth of the default config) or at ``make``'s ``max_episode_steps``.
    """
    from causalnav.sim.envs import PointArenaEnv

    return PointArenaEnv(*_mujoco_parts(config), max_episode_steps=None, **kwargs)


def make_point_arena_grid(config: str | Path = "mujoco-wind", **kwargs: Any):
    """``causalnav/PointArenaGrid-v1``: the config's arena with macro-actions between cells, with no time limit of its own.

    As for :func:`make_tabular_arena`, Gymnasium's ``TimeLimit`` truncates: at the registered 50
    macro-steps (``mujoco.max_steps`` of the default config) or at ``make``'s ``max_episode_steps``.
    """
    from causalnav.sim.envs import PointArenaGridEnv

    return PointArenaGridEnv(*_mujoco_parts(config), max_episode_steps=None, **kwargs)


# Gymnasium's "module:id" form imports the module and expects it to register its ids.
register_envs()

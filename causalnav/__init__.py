"""causalnav: a testbed for reinforcement learning under hidden context."""

__version__ = "0.1.0"


def _register_envs() -> None:
    # Entry points are strings, so registering imports neither the environments nor MuJoCo.
    import gymnasium

    if "causalnav/TabularArena-v0" not in gymnasium.registry:
        gymnasium.register(
            id="causalnav/TabularArena-v0",
            entry_point="causalnav.tabular.env:TabularArenaEnv",
            kwargs={"config": "paper-reward"},
        )
    # The MuJoCo testbed (causalnav.sim.envs imports MuJoCo only when an env is made).
    if "causalnav/PointArena-v0" not in gymnasium.registry:
        gymnasium.register(id="causalnav/PointArena-v0", entry_point="causalnav.sim.envs:PointArenaEnv", kwargs={"config": "mujoco-wind"})
    if "causalnav/PointArenaGrid-v0" not in gymnasium.registry:
        gymnasium.register(id="causalnav/PointArenaGrid-v0", entry_point="causalnav.sim.envs:PointArenaGridEnv", kwargs={"config": "mujoco-wind"})


_register_envs()

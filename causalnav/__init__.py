"""causalnav: a testbed for reinforcement learning under hidden context.

Importing the package loads nothing heavy. The environments are registered with
Gymnasium when Gymnasium is imported (Gymnasium 1.x has no plugin entry points; see
:mod:`causalnav._gymnasium_hook`), so ``gymnasium.make("causalnav/...")`` works without
importing causalnav first; :func:`causalnav.registration.register_envs` does it by hand.
"""

__version__ = "0.2.0"

"""Registers causalnav's environments with Gymnasium the moment Gymnasium is imported, without importing either now.

Gymnasium 1.x dropped the ``gymnasium.envs`` plugin entry points, so a package's
environment ids exist only after the package is imported. The installed package ships a
one-line ``causalnav_gymnasium.pth`` that imports this module at interpreter start-up
(it imports nothing else); it waits on the import
system for ``gymnasium`` and, once Gymnasium's own module has run, calls
:func:`causalnav.registration.register_envs`, which stores string entry points only.
So ``gymnasium.make("causalnav/PointArenaGrid-v0")`` works in a fresh interpreter.
"""

from __future__ import annotations

import sys


class _RegisterAfterGymnasium:
    """A one-shot meta path finder: finds ``gymnasium`` through the other finders and runs the registration after it loads.

    (No ``importlib.abc`` base class: importing it would cost every interpreter start-up.)
    """

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)
        import importlib.util

        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        loader = spec.loader
        exec_module = loader.exec_module

        def exec_then_register(module):
            exec_module(module)
            try:
                from causalnav.registration import register_envs

                register_envs()
            except Exception:  # never break `import gymnasium` for an unrelated program
                pass

        loader.exec_module = exec_then_register
        return spec


def install() -> None:
    """Install the finder (or register at once if Gymnasium is already imported)."""
    if "gymnasium" in sys.modules:
        from causalnav.registration import register_envs

        register_envs()
    elif not any(isinstance(f, _RegisterAfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegisterAfterGymnasium())

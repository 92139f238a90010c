"""Registers causalnav's environments with Gymnasium the moment Gymnasium is imported, without importing either now.

Gymnasium 1.x dropped the ``gymnasium.envs`` plugin entry points, so a package's
environment ids exist only after the package is imported. Three routes lead here:

- the installed package ships a one-line ``causalnav_gymnasium.pth`` that calls
  :func:`install` at interpreter start-up, so ``gymnasium.make("causalnav/...")`` works in
  a fresh interpreter without importing causalnav;
- ``import causalnav`` calls :func:`install` too, for an install without the ``.pth``
  (``pip install -e .`` does not copy it into site-packages);
- ``gymnasium.make("causalnav.registration:causalnav/...")`` imports
  :mod:`causalnav.registration`, which registers when imported.

:func:`install` registers at once if Gymnasium is already imported; otherwise it puts a
finder on ``sys.meta_path`` that waits for ``gymnasium``'s own module to run and then calls
:func:`causalnav.registration.register_envs` (string entry points only: neither the
environments nor MuJoCo are imported). This module imports only ``sys`` and ``warnings``.
"""

from __future__ import annotations

import sys
import warnings


def _register() -> None:
    """Register the ids; a failure is reported as a warning, never raised, so an unrelated ``import gymnasium`` still works."""
    try:
        from causalnav.registration import register_envs

        register_envs()
    except Exception as exc:  # any failure must reach the user, as a warning
        warnings.warn(
            f"causalnav could not register its Gymnasium environments ({type(exc).__name__}: {exc}); "
            "gymnasium.make('causalnav/...') will fail. Call causalnav.registration.register_envs() to see the full error.",
            RuntimeWarning,
            stacklevel=2,
        )


class _RegisterAfterGymnasium:
    """A meta path finder: finds ``gymnasium`` through the other finders and runs the registration after it loads.

    It stays on ``sys.meta_path`` until the registration has run: a spec asked for without
    an import (``importlib.util.find_spec("gymnasium")``, as optional-dependency probes
    do) is never executed, so leaving at the first lookup would miss the real import.
    (No ``importlib.abc`` base class: importing it would cost every interpreter start-up.)
    """

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium":
            return None
        spec = None
        for finder in list(sys.meta_path):  # the other finders, asked directly: no recursion into this one
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                break
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        loader = spec.loader
        exec_module = loader.exec_module  # the spec's own loader object: a later lookup gets a fresh one
        finder = self

        def exec_then_register(module):
            exec_module(module)
            if finder in sys.meta_path:
                sys.meta_path.remove(finder)
            _register()

        loader.exec_module = exec_then_register
        return spec


def install() -> None:
    """Register now if Gymnasium is already imported, else install the finder (once); cheap, imports nothing."""
    if "gymnasium" in sys.modules:
        _register()
    elif not any(isinstance(f, _RegisterAfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegisterAfterGymnasium())

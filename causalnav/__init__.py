"""causalnav: a testbed for reinforcement learning under hidden context.

Importing the package loads nothing heavy. It installs the Gymnasium registration hook
(:mod:`causalnav._gymnasium_hook`, which imports only ``sys`` and ``warnings``): the
environment ids are registered when Gymnasium is imported, or at once if it already is.
Gymnasium 1.x has no plugin entry points, so the installed package's ``.pth`` file
installs the same hook at interpreter start-up and ``gymnasium.make("causalnav/...")``
works without importing causalnav first; ``import causalnav`` covers an install without
the ``.pth`` (``pip install -e .``), and :func:`causalnav.registration.register_envs`
registers by hand.
"""

from causalnav import _gymnasium_hook

__version__ = "0.2.0"

_gymnasium_hook.install()

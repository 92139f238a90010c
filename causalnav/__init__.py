"""causalnav: a testbed for reinforcement learning under hidden context."""

__version__ = "0.1.0"

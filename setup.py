"""Packaging hook: every setting is in pyproject.toml; this only ships ``causalnav_gymnasium.pth``.

Gymnasium 1.x has no plugin entry points; the ``.pth`` file (site-packages root) lets
``gymnasium.make("causalnav/...")`` work without importing causalnav first (see
``causalnav/_gymnasium_hook.py``). setuptools has no declarative way to put a file at the
root of a wheel, hence this command.
"""

import os

from setuptools import setup
from setuptools.command.build_py import build_py

PTH = "causalnav_gymnasium.pth"


class BuildPyWithPth(build_py):
    def run(self):
        super().run()
        self.copy_file(PTH, os.path.join(self.build_lib, PTH), preserve_mode=False)

    def get_outputs(self, include_bytecode=True):
        return [*super().get_outputs(include_bytecode), os.path.join(self.build_lib, PTH)]


setup(cmdclass={"build_py": BuildPyWithPth})

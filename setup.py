"""Metadata lives in pyproject.toml; this file only adds registry.yaml and configs/ to the wheel.

They stay at the repository root (presets name ``configs/NAME.yaml`` relative to registry.yaml), so
``build_py`` copies them into the built package as ``hearshape/_data/registry.yaml`` and
``hearshape/_data/configs/*.yaml``, where ``hearshape.registry.registry_file()`` finds them. An
editable install copies nothing and keeps reading them from the checkout.
"""

import glob
import os
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.errors import FileError


class BuildPyWithRegistry(build_py):
    def _registry_data(self) -> list[tuple[str, str]]:
        """(source, target) pairs: registry.yaml and configs/*.yaml into ``build_lib/hearshape/_data``."""
        sources = ["registry.yaml", *sorted(glob.glob(os.path.join("configs", "*.yaml")))]
        return [(src, os.path.join(self.build_lib, "hearshape", "_data", src)) for src in sources]

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        # what an earlier build copied goes first: a config deleted since must not ship from build/
        shutil.rmtree(os.path.join(self.build_lib, "hearshape", "_data"), ignore_errors=True)
        for src, dst in self._registry_data():
            if not os.path.isfile(src):
                raise FileError(f"{os.path.abspath(src)}: expected the registry file at the project root, found nothing")
            self.mkpath(os.path.dirname(dst))
            self.copy_file(src, dst)

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        extra = [] if self.editable_mode else [dst for _, dst in self._registry_data()]
        return super().get_outputs(include_bytecode) + extra


setup(cmdclass={"build_py": BuildPyWithRegistry})

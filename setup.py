"""Package list for setuptools: the gustctrl packages plus the shipped-controller tree.

The shipped controllers live at the top of the repository (controllers/, exported/), where
an editable install reads them; pyproject.toml maps them to ``gustctrl._shipped`` so that
a wheel carries the same tree. Everything else is in pyproject.toml.
"""

import shutil
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py


class BuildPy(build_py):
    """build_py that first empties the shipped tree of an earlier build.

    setuptools reuses build/lib between builds and a wheel takes all of it, so a
    controller folder that was moved or removed since the last build would still ship.
    """

    def run(self) -> None:
        shutil.rmtree(Path(self.build_lib) / "gustctrl" / "_shipped", ignore_errors=True)
        super().run()


setup(packages=[*find_packages(include=["gustctrl*"]),
                "gustctrl._shipped.controllers", "gustctrl._shipped.exported",
                "gustctrl._shipped.configs"],
      cmdclass={"build_py": BuildPy})

"""Package list for setuptools: the gustctrl packages plus the shipped-controller tree.

The shipped controllers live at the top of the repository (controllers/, exported/), where
an editable install reads them; pyproject.toml maps them to ``gustctrl._shipped`` so that
a wheel carries the same tree. Everything else is in pyproject.toml.
"""

from setuptools import find_packages, setup

setup(packages=[*find_packages(include=["gustctrl*"]),
                "gustctrl._shipped.controllers", "gustctrl._shipped.exported"])

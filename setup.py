"""The package list, discovered (the rest of the build's configuration is in pyproject.toml).

Every package under ``ebvs_hybrid/``, and the model files' folder ``models/`` with its
sub-folders, shipped as ``ebvs_hybrid.models`` (``[tool.setuptools.package-dir]``). It is
here because pyproject.toml's ``packages.find`` names a package by its folder, so it cannot
find ``models/`` under the name it ships as, and a hand-written list misses a new package.
"""

from setuptools import find_namespace_packages, setup

MODELS = "ebvs_hybrid.models"
setup(
    packages=find_namespace_packages(include=["ebvs_hybrid", "ebvs_hybrid.*"])
    + [MODELS]
    + [f"{MODELS}.{p}" for p in find_namespace_packages("models")],
)

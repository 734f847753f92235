"""Packaging beyond pyproject.toml's tables: the bundled scenarios.

The scenario files stay in the repository's top-level ``diagrams/`` folder
(the product's layout) and are installed inside the package as
``cmd_drake/diagrams`` (package data of ``cmd_drake.diagrams``), so a wheel
carries them; ``cmd_drake.scenarios_index.diagrams_dir`` finds them there, or
in ``diagrams/`` next to the package in a checkout.  Everything else is in
pyproject.toml.
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["cmd_drake", "cmd_drake.*"]) + ["cmd_drake.diagrams"],
    package_dir={"cmd_drake.diagrams": "diagrams"},
    # Every YAML (scenarios, campaigns/, maps/, design/, ...), the committed graphs
    # and data files a scenario may name next to it.
    package_data={"cmd_drake.diagrams": ["*.yaml", "*.svg", "**/*.yaml", "**/*.yml",
                                         "**/*.csv", "**/*.json", "**/*.trj", "**/*.npz",
                                         "**/*.pgm", "**/*.png",
                                         "**/*.py"],  # maps/make_maps.py, the maps' generator
                  # the co-design's motor table
                  "cmd_drake.design": ["*.yaml"],
                  # the Foxglove layout of a run's topics
                  "cmd_drake.rosbridge": ["*.json"]},
    include_package_data=False,
)

"""Sphinx configuration of the cmd_drake API reference.

Build (from the repository root; ``pip install -e ".[docs]"`` first)::

    python -m sphinx -W --keep-going -E -b html docs/api out/docs

The user guide is Markdown (``guide/*.md``, read by MyST); the README is its
first page.  ``_ext/cmd_drake_docs.py`` generates the scenario reference, the
README's page and one page per room into ``_generated/`` when the build starts.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))          # document this checkout's cmd_drake
sys.path.insert(0, str(HERE / "_ext"))

import cmd_drake  # noqa: E402

project = "cmd_drake"
author = "the cmd_drake authors"
copyright = "the cmd_drake authors (BSD-3-Clause)"
version = release = cmd_drake.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx.ext.napoleon",
    "myst_parser",
    "cmd_drake_docs",
]

# The user guide and the README are Markdown (MyST).  A link to a page, or to a
# heading of one (its GitHub-style anchor, down to ###), is resolved and a broken
# one is a warning, so a -W build fails on it.
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
myst_heading_anchors = 3

# `name` in a docstring is a cross-reference where one resolves, plain code otherwise
# (unresolved references are not warnings: nitpicky stays off).
default_role = "py:obj"
# A short name that several classes define (an attribute ``K``, a re-exported class)
# links to the first; which one is not worth a failed build.
suppress_warnings = ["ref.python"]
autodoc_member_order = "bysource"
# A package documents what it defines; its __all__ re-exports are documented
# where they are defined (one target per name).
autodoc_default_options = {"members": True, "show-inheritance": True,
                           "ignore-module-all": True}
autodoc_typehints = "none"            # the numpydoc sections give the types
# The docstrings are numpydoc; napoleon renders them (and, unlike the numpydoc
# extension, keeps sections of their own such as the systems' "Ports").
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_custom_sections = ["Ports", "Inputs", "Outputs", "State", "Units", "Thesis",
                            "Measured", "Fields", "Outputs and logs"]

exclude_patterns = ["_build"]
templates_path = []
html_theme = "alabaster"
html_static_path = []
html_title = f"cmd_drake {release}"

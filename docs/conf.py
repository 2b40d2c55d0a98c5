"""Sphinx configuration of the testbed's documentation site (Sphinx + MyST, furo theme).

``make docs`` builds it with warnings as errors (``-W --keep-going``) and nitpicky
cross-references, so a broken link between pages, a missing page in a toctree or a
docstring that does not parse fails the build. The reference pages (CLI, exit status,
scenario schema, errata) are written from the code at build time by _ext/testbed_docs.py.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
os.environ.setdefault("MUJOCO_GL", "egl")  # importing sim.render for autodoc: headless

project = "testbed"
author = "the testbed's authors"
copyright = "the testbed's authors"  # noqa: A001 (Sphinx's name for it)

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "testbed_docs",
]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "_generated", "README.md"]  # _generated: included by the reference pages
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3  # [text](page.md#a-heading) links are checked too

# Google-style docstrings (ruff's D rules with the Google convention).
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # "Attributes:" as fields, not as entries that clash with properties
autodoc_typehints = "description"
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": False}
nitpicky = False  # type annotations name numpy and MuJoCo types Sphinx cannot link

html_theme = "furo"
html_title = "testbed"
html_static_path = ["_static"]

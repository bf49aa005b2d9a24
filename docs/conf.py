"""Sphinx configuration of the servoreduce documentation.

Build (from the repository root, with the ``docs`` extra installed)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The gallery (``docs/examples/plot_*.py``) runs every example on each build; its
output goes to ``docs/auto_examples/`` (ignored by git).
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "servoreduce"
author = "the servoreduce authors"
copyright = "2026, the servoreduce authors"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "examples"]
templates_path = []

# MyST: the prose pages are the Markdown moved from the README; headings get anchors so that
# links like ``model.md#two-engines-the-compiled-loop-and-its-python-reference`` resolve.
myst_heading_anchors = 3

# autodoc / numpydoc: the reference is generated from the numpydoc docstrings.
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc Parameters sections give types and units
autosummary_generate = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "within_subsection_order": "FileNameSortKey",
    "reset_modules": ("matplotlib",),
}

try:  # a theme from PyPI when installed (the docs extra installs furo), else Sphinx's own
    import furo  # noqa: F401

    html_theme = "furo"
except ImportError:
    html_theme = "alabaster"
html_title = "servoreduce"

"""Sphinx configuration of nnbc's documentation site.

Build (from the repository root; the README says the same)::

    pip install '.[docs]' && python -m sphinx -W --keep-going -b html docs docs/_build/html

The guides are the markdown files of docs/ (myst-parser), the API reference is generated
from the numpydoc docstrings of ``nnbc.__all__`` (autodoc + autosummary + numpydoc), and
the tour (examples/tour.py) is rendered, not executed, from its ``# %%`` cells by
``_ext/nnbc_pages.py``.  Nothing heavy runs at build time: autodoc imports the modules (numba
compiles lazily, on first call, so no kernel is compiled).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
# the checkout's sources first (like pytest's pythonpath), whatever is installed
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(HERE / "_ext"))

import nnbc  # noqa: E402

project = "nnbc"
author = "nnbc developers"
copyright = "nnbc developers"
release = version = nnbc.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "nnbc_pages",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_generated_tour_src", "README.md"]
templates_path = ["_templates"]

# markdown: `$...$` maths, ``:::`` fences, heading anchors for `file.md#section` links
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# API reference: one page per public name of nnbc.__all__ (api.rst lists them)
autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"          # numpydoc's Parameters sections carry the types
autodoc_member_order = "bysource"
# classes with their public methods and attributes; the identify package with its functions
autodoc_default_options = {"members": True, "show-inheritance": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_title = f"nnbc {release}"
html_static_path: list[str] = []

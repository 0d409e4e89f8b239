"""Sphinx configuration of the isp_codegen documentation (`make docs`).

Sphinx, because the docstrings are numpydoc (numpydoc renders them, autodoc reads them)
and the pages are Markdown (MyST), as python-control and SymPy keep theirs. Three kinds of
page are written at build time by ``_ext/isp_docs.py`` into ``_generated/`` (never edited,
never committed): the command-line reference from the argparse parsers, the tutorial pages
from the tutorial scripts (run, with their output and figures), and nothing else; the
configuration reference is ``configuration.md``, written by ``isp config --reference`` and
kept fresh by the test suite.
"""
from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

project = "isp_codegen"
author = "the isp_codegen authors"
copyright = "the isp_codegen authors, MIT licence"
release = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "isp_docs",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "tutorials/*.py", "README.md"]
myst_heading_anchors = 4
myst_enable_extensions = ["dollarmath"]
# Flags stay as typed: no "--" turned into a dash, no quotes curled.
smartquotes = False

# The docstrings' own sections ("Parameters", "Returns") are numpydoc's; the class pages
# list their members without a table of their own (autodoc's member list is enough).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_default_options = {"members": True, "undoc-members": False}

# Nitpicky (-n): every page, section and document reference must resolve. The docstrings'
# Python cross-references name internals too (private helpers, modules the API pages do not
# render, other projects' types): those are words in the text, not links of the site, and
# are not held to it.
nitpick_ignore_regex = [(r"py:.*", r".*")]


def _escape_bars(app, what, name, obj, options, lines):
    """The docstrings write magnitudes as |x| (plain text, read in a terminal too): escape
    the bars, which reStructuredText would take for substitutions."""
    for i, line in enumerate(lines):
        if "|" in line and not line.lstrip().startswith("+"):
            lines[i] = line.replace("|", "\\|")


def setup(app):
    app.connect("autodoc-process-docstring", _escape_bars, priority=400)

html_theme = "alabaster"
html_title = "isp_codegen"
html_static_path = []
html_theme_options = {"description": "Line-of-sight stabilizers: derive, generate, fly, embed",
                      "fixed_sidebar": True, "page_width": "1100px", "body_max_width": "none"}

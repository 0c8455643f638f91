"""Sphinx configuration of the adaptive-of documentation.

Build (warnings are errors; the notebooks are executed)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

import sys
from pathlib import Path

import adaptive_of

sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

project = "adaptive-of"
author = "the adaptive-of authors"
copyright = "the adaptive-of authors, MIT licence"  # noqa: A001 - Sphinx's name
release = adaptive_of.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",  # MyST Markdown pages and notebooks (myst_parser comes with it)
    "sphinx-mathjax-offline",  # MathJax served from _static, never from a CDN
    "aof_api",  # the API reference from adaptive_of.__all__ (docs/_ext/aof_api.py)
    "aof_cli",  # the CLI page's commands from adaptive_of.cli.COMMANDS (docs/_ext/aof_cli.py)
]

exclude_patterns = ["_build", "**.ipynb_checkpoints", "Thumbs.db", ".DS_Store"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"

# MyST: $...$ and $$...$$ math, ::: fences, headings as link targets
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# Notebooks are executed at every build; an error in a cell fails the build.
nb_execution_mode = "force"
nb_execution_raise_on_error = True
nb_execution_timeout = 300
nb_execution_show_tb = True
nb_merge_streams = True
nb_render_markdown_format = "myst"  # a Derivation's Markdown (tables, $$ math) is rendered like the pages

# autodoc and numpydoc: the public names as the user imports them
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections say it; signatures stay readable
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "furo"
html_title = f"adaptive-of {release}"
html_static_path = []
html_theme_options = {"navigation_with_keys": True}
# Nothing loaded from the network: furo's fonts are the system's; MathJax is local (above).
# The home page's figure is the output of its example, executed at every build (never a stale committed PNG).

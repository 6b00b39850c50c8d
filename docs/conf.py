"""Sphinx configuration of the fuzzyhinf documentation site.

Build (after ``pip install -e '.[docs]'``), from the repository root::

    python -m sphinx -W -n -b html docs docs/_build/html

Everything is local: no intersphinx, no remote images, fonts or scripts
(``docs/check_site.py`` checks the built HTML).  The notebooks of
``notebooks/`` (reached through the link ``docs/notebooks``) are executed by
myst-nb at build time, with its cache in ``docs/_build/.jupyter_cache``; an
error in a cell fails the build.  The CLI reference, the design-file
reference and the error messages quoted on the "bring your own plant" page
are generated at build time by ``docs/_ext/fuzzyhinf_docs.py``.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
# as Jupyter starts a kernel: no MPLBACKEND (CI exports Agg), so the notebooks' kernels use their
# inline backend and every figure, pyplot's too, is shown
os.environ.pop("MPLBACKEND", None)

import fuzzyhinf  # noqa: E402

project = "fuzzyhinf"
author = "the fuzzyhinf developers"
copyright = "the fuzzyhinf developers"  # noqa: A001 -- Sphinx's name
version = release = fuzzyhinf.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_nb",  # brings myst_parser for the Markdown pages
    "fuzzyhinf_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}  # .rst first: autosummary writes its stubs in rst
root_doc = "index"
exclude_patterns = ["_build", "_templates", "**/.ipynb_checkpoints", "README.md"]
templates_path = ["_templates"]

# --- MyST ---------------------------------------------------------------------
myst_heading_anchors = 4            # GitHub-style #anchors, as the pages link them on GitHub
myst_enable_extensions = ["colon_fence", "deflist"]
suppress_warnings = ["myst.header"]  # the notebooks' markdown cells are headed "##" below a "#"

# --- notebooks (myst-nb) --------------------------------------------------------
nb_execution_mode = "cache"
nb_execution_cache_path = str(DOCS / "_build" / ".jupyter_cache")
nb_execution_raise_on_error = True   # a failing cell fails the build
nb_execution_show_tb = True
nb_execution_timeout = 900
nb_execution_in_temp = False         # run in notebooks/, where they find design/ by walking up
nb_merge_streams = True
nb_ipywidgets_js = {}                # no widget scripts from a CDN
# no text/latex (it would need MathJax from a CDN): sympy results show as text or PNG
nb_mime_priority_overrides = [("html", "text/latex", None)]

# --- API reference ------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"           # the numpydoc sections give the types
autodoc_default_options = {"members": False}
autodoc_member_order = "bysource"
numpydoc_show_class_members = False  # the class template lists the members
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks = set()   # tests/test_docs_site.py runs the validation (classes: Attributes count)

# --- HTML ---------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"fuzzyhinf {release}"
html_static_path = ["_static"]
html_css_files = ["fuzzyhinf.css"]
html_show_sourcelink = False
html_copy_source = False
html_last_updated_fmt = None
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 5,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
    "secondary_sidebar_items": ["page-toc"],
}
# the section navigation where a section has pages (the notebooks, the API); none on single pages
html_sidebars = {page: [] for page in ("index", "getting-started", "user-guide", "own-plant", "cli",
                                       "design-reference", "design-files", "equations", "checks",
                                       "simulation", "reproduction", "performance", "deployment")}
math_number_all = False
smartquotes = False                  # "--force" stays two hyphens in prose and tables

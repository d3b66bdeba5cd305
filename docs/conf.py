"""Sphinx configuration of navtrack's documentation site.

Build: ``python -m sphinx -W -b html docs docs/_build/html`` from the
repository's root, with the ``docs`` extra installed. The build needs no
network: Drake's documentation is linked by plain URLs, not intersphinx.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

project = "navtrack"
author = "navtrack"
copyright = "navtrack authors, BSD-3-Clause"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "navtrack_reference",
    "pydrake_system",
    "plain_docstrings",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "tutorial/out"]
myst_heading_anchors = 3
# "--flag" stays two hyphens (the pages quote command lines), and quotes
# stay straight
smartquotes = False
# napoleon reads the first line "W, rdot, ...: the rate terms" of a constant's
# or a property's docstring as "type: text", and the python domain then finds
# several attributes named W or r; the text is rendered, only the link is
# ambiguous
suppress_warnings = ["ref.python"]

html_theme = "alabaster"
html_static_path = []

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {
    "members": True,
    "undoc-members": False,
    # each object once, in the module that defines it, not where it is
    # re-exported
    "ignore-module-all": True,
}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# "Attributes:" as fields of the class: dataclass fields are not described
# twice
napoleon_use_ivar = True

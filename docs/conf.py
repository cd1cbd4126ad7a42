"""Sphinx configuration of diagbench's documentation site.

Build it with the project installed (``pip install -e ".[docs]"``)::

    sphinx-build -W -b html docs docs/_build/html

``tests/test_docs.py`` builds it the same way, warnings as errors.  The guides are the Markdown
pages beside this file (MyST); the API reference is generated from the numpydoc docstrings.
"""
project = "diagbench"
author = "the diagbench developers"
copyright = "2026, the diagbench developers"
release = "0.1.0"

extensions = [
    "myst_parser",             # the guides are Markdown
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",  # the API reference, one page per module, from the docstrings
    "numpydoc",                # numpydoc docstrings, as numpy, scipy and python-control write them
    "sphinx.ext.mathjax",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]
myst_heading_anchors = 3
autosummary_generate = True
autodoc_default_options = {"members": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"          # the numpydoc sections give the types
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
# docstrings write an absolute value as |x| (read as plain text in a terminal too)
rst_prolog = "\n".join(f".. |{name}| replace:: \\|{name}\\|" for name in
                       ("a_y", "correlation", "dt - median", "x - rolling median")) + "\n"
html_theme = "alabaster"
html_static_path = []

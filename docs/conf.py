"""Sphinx configuration of the documentation site: the guide, the results and the
benchmark pages (Markdown, through MyST) and the API reference from the docstrings.

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

project = "ase_sheet"
author = "the ase_sheet developers"
extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# README.md is the repository's index of the docs, shown inside index.md
exclude_patterns = ["_build", "README.md"]
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "signature"
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_ivar = True  # attribute sections as fields, not split across directives
# ASE, NumPy and SciPy are not documented here: their names in signatures stay text
nitpicky = False
# headings become link targets, so that a page's [text](page.md#heading) resolves
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]
# heading levels inside pasted script outputs (paper_study.md's #### per point) are the
# scripts' own: kept as written, not warned about
suppress_warnings = ["myst.header"]
html_theme = "pydata_sphinx_theme"  # SciPy's, NumPy's and matscipy's look
html_title = "ase_sheet"
html_theme_options = {
    "navigation_depth": 2,
    "show_toc_level": 2,
    "navbar_align": "left",
    "header_links_before_dropdown": 4,
    "secondary_sidebar_items": ["page-toc"],
}


def _plain_bars(app, what, name, obj, options, lines):
    """Docstrings write |x| for a norm or an absolute value, never a reST substitution:
    escape the bars outside inline literals."""
    import re

    for i, line in enumerate(lines):
        parts = re.split(r"(``[^`]*``|`[^`]*`)", line)
        lines[i] = "".join(p if p.startswith("`") else p.replace("|", r"\|") for p in parts)


def setup(app):
    app.connect("autodoc-process-docstring", _plain_bars)

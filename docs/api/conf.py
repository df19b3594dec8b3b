"""Sphinx configuration of the API reference (built from the docstrings).

    python -m sphinx -W --keep-going -b html docs/api docs/api/_build
"""

project = "ase_sheet"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "signature"
napoleon_numpy_docstring = True
napoleon_google_docstring = False
exclude_patterns = ["_build"]
html_theme = "alabaster"
# ASE, NumPy and SciPy are not documented here: their names in signatures stay text
nitpicky = False


def _plain_bars(app, what, name, obj, options, lines):
    """Docstrings write |x| for a norm or an absolute value, never a reST substitution:
    escape the bars outside inline literals."""
    import re

    for i, line in enumerate(lines):
        parts = re.split(r"(``[^`]*``|`[^`]*`)", line)
        lines[i] = "".join(p if p.startswith("`") else p.replace("|", r"\|") for p in parts)


def setup(app):
    app.connect("autodoc-process-docstring", _plain_bars)

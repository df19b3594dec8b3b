"""The docs hold together: every page is in the index, every relative link resolves, and
the API reference lists every module (a new one must be placed there)."""

import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
DOCS = ROOT / "docs"
INTERNAL = ("ase_sheet.kernels", "ase_sheet.cli", "ase_sheet._register", "ase_sheet.plugin")


def _modules() -> set[str]:
    out = set()
    for p in (ROOT / "ase_sheet").rglob("*.py"):
        name = ".".join(p.relative_to(ROOT).with_suffix("").parts)
        if p.name == "__init__.py" or name.startswith(INTERNAL):
            continue
        out.add(name)
    return out


def unlisted(modules: set[str], index: str) -> set[str]:
    listed = set(re.findall(r"^\.\. automodule:: (\S+)", index, flags=re.M))
    return modules - listed


def test_the_api_reference_lists_every_module():
    index = "\n".join(p.read_text() for p in sorted((DOCS / "api").glob("*.rst")))
    assert unlisted(_modules(), index) == set()
    # control: a module it does not list is found
    assert unlisted(_modules() | {"ase_sheet.scratch"}, index) == {"ase_sheet.scratch"}


def broken_links(pages) -> list[str]:
    bad = []
    for page in pages:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" not in target and not (page.parent / target).exists():
                bad.append(f"{page.relative_to(ROOT)}: {target}")
    return bad


def test_every_relative_link_in_the_docs_resolves():
    assert broken_links([ROOT / "README.md", *DOCS.rglob("*.md")]) == []
    # control: a page with a dead link (and a web link, not checked)
    page = DOCS / "guide" / "_scratch_link_check.md"
    try:
        page.write_text("[gone](nowhere.md) and [site](https://example.org)")
        assert broken_links([page]) == ["docs/guide/_scratch_link_check.md: nowhere.md"]
    finally:
        page.unlink()


def test_the_index_names_every_page():
    index = (DOCS / "README.md").read_text()
    # the site's landing pages (index.md and each section's) show the index themselves
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")
             if p.name not in ("README.md", "index.md")}
    pages = {p for p in pages if "/" not in p or p.split("/")[0] in ("guide", "results",
                                                                    "benchmarks")}
    # pages inside a result's own folder (its report) are reached from that result
    pages = {p for p in pages if p.count("/") <= 1}
    missing = {p for p in pages if f"]({p})" not in index}
    assert missing == set()

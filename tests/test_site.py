"""The documentation site as a reader opens it: built from docs/ (warnings as errors),
then four pages loaded in headless Chromium (Debian's package; ``.ci/run`` installs it
where it is missing): the landing page, a guide page, a results page with its figures
and an API page, each with the navigation bar to the four sections, the search, and
(below the landing page) the section's sidebar; every figure of the results page
loaded (its natural size read in the browser).  The control: the same results page
with a figure's file removed reports it unloaded.  Skipped, with one line, where the
site cannot be built or no Chromium can be had."""

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

DOCS = Path(__file__).parents[1] / "docs"
SECTIONS = ["Guide", "Results", "Benchmarks", "API reference"]

PROBE = """<!doctype html><html><body><iframe id="f" src="{page}" width="1200" height="900">
</iframe><script>
document.getElementById('f').addEventListener('load', function () {{
  const d = this.contentDocument;
  const images = Array.from(d.querySelectorAll('article img'));
  document.body.setAttribute('data-probe', JSON.stringify({{
    title: d.title,
    nav: Array.from(d.querySelectorAll('.navbar-nav a')).map(a => a.textContent.trim()),
    sidebar: !!d.querySelector('.bd-sidenav'),
    search: !!d.querySelector('.search-button, .bd-search'),
    images: images.map(i => [i.getAttribute('src'), i.naturalWidth, i.naturalHeight])
  }}));
}});
</script></body></html>"""


def _chromium():
    return next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
                 if shutil.which(n)), None)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    missing = [m for m in ("sphinx", "myst_parser", "pydata_sphinx_theme")
               if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"the site cannot be built here: pip install 'ase_sheet[docs]' ({missing})")
    if _chromium() is None:
        pytest.skip("no Chromium here to open the site in: apt-get install chromium")
    out = tmp_path_factory.mktemp("site")
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                          "html", str(DOCS), str(out)], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return out


def _open(site: Path, page: str) -> dict:
    probe = site / "_probe.html"
    probe.write_text(PROBE.format(page=page))
    run = subprocess.run([_chromium(), "--headless", "--no-sandbox", "--disable-gpu",
                          "--allow-file-access-from-files", "--virtual-time-budget=15000",
                          "--dump-dom", probe.as_uri()], capture_output=True, text=True,
                         timeout=120)
    start = run.stdout.find("data-probe='")
    if start < 0:
        start = run.stdout.find('data-probe="')
    assert start >= 0, f"{page} did not load: {run.stderr[-2000:]}"
    raw = run.stdout[start + len("data-probe='"):]
    raw = raw[:raw.index(run.stdout[start + len("data-probe=")])]
    return json.loads(raw.replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.parametrize("page, title, figures", [
    ("index.html", "ase_sheet", 0),
    ("guide/first_scene.html", "first scene", 0),
    ("results/standard_crescent.html", "standard crescent", 3),
    ("api/sheets.html", "Sheets: meshes and topology", 0)])
def test_a_page_renders_with_its_navigation(site, page, title, figures):
    seen = _open(site, page)
    assert title.lower() in seen["title"].lower() and "ase_sheet" in seen["title"]
    assert all(s in seen["nav"] for s in SECTIONS), seen["nav"]
    assert seen["search"]
    assert seen["sidebar"] or page == "index.html"
    loaded = [(src, w, h) for src, w, h in seen["images"] if w > 0 and h > 0]
    assert len(seen["images"]) == figures and len(loaded) == figures, seen["images"]


def test_a_missing_figure_is_seen_unloaded(site):
    """The control: the probe tells a figure that did not load."""
    page = site / "results" / "standard_crescent.html"
    broken = site / "results" / "_broken.html"
    broken.write_text(page.read_text().replace("crescent_sheet.png", "no_such_figure.png"))
    seen = _open(site, "results/_broken.html")
    sizes = {src.rsplit("/", 1)[-1]: (w, h) for src, w, h in seen["images"]}
    assert sizes["no_such_figure.png"] == (0, 0) and sizes["crescent_curvature.png"][0] > 0

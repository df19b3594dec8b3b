"""The guide's pages run as written: each page's ``# file:`` blocks are saved in an
empty folder and run in order, each in a fresh process, its shell blocks too (the
install page's are the README's two commands, run by CI itself)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

GUIDE = Path(__file__).parents[1] / "docs" / "guide"
PAGES = ["first_scene.md", "your_own_term.md", "reading_convergence.md", "a_study.md"]


def blocks(text: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced block, in order."""
    return re.findall(r"```(\w+)\n(.*?)```", text, flags=re.S)


@pytest.mark.parametrize("page", PAGES)
def test_every_python_block_compiles_and_names_its_file(page):
    found = [(lang, code) for lang, code in blocks((GUIDE / page).read_text())
             if lang == "python"]
    assert found, page
    for _, code in found:
        assert re.match(r"# file: \S+\.py\n", code), code[:60]
        compile(code, page, "exec")


@pytest.mark.slow  # each page a few seconds to half a minute: CI's slow tier
@pytest.mark.parametrize("page", PAGES)
def test_every_block_runs_in_a_fresh_folder(page, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(tmp_path), MPLBACKEND="Agg")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    for lang, code in blocks((GUIDE / page).read_text()):
        if lang == "python":
            name = re.match(r"# file: (\S+)", code).group(1)
            (tmp_path / name).write_text(code)
            cmd = [sys.executable, name]
        else:
            cmd = ["bash", "-euo", "pipefail", "-c", code]
        run = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True)
        assert run.returncode == 0, (f"{page}: {lang} block failed:\n{code}\n"
                                     f"{run.stdout}\n{run.stderr}")

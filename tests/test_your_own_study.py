"""docs/guide/your_own_scene.md runs as written: its ``# file:`` blocks are saved and run in
order in an empty folder, each script in a fresh process, then its shell lines."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).parents[1] / "docs" / "guide" / "your_own_scene.md"


def blocks(text: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced block, in order."""
    return re.findall(r"```(\w+)\n(.*?)```", text, flags=re.S)


def test_the_scene_is_at_most_forty_lines_of_code_as_the_page_says():
    lang, code = blocks(DOC.read_text())[0]
    assert lang == "python" and code.startswith("# file: plate.py")
    lines = [ln for ln in code.splitlines()[1:] if ln.strip() and not ln.strip().startswith(
        ("#", '"""'))]  # code lines: no blanks, comments or docstring lines
    term = next(k for k, ln in enumerate(lines) if ln.startswith("class CentreForce"))
    scene = next(k for k, ln in enumerate(lines) if ln.startswith("@register_scene"))
    assert (len(lines) - scene, scene - term) == (34, 12)  # the heading's counts
    assert len(lines) - scene <= 40


@pytest.mark.slow  # an end-to-end run (10-15 s): CI's slow tier
def test_every_code_block_runs_in_a_fresh_folder(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(tmp_path), MPLBACKEND="Agg")
    bin_dir = str(Path(sys.executable).parent)
    env["PATH"] = bin_dir + os.pathsep + env.get("PATH", "")
    said = []
    for lang, code in blocks(DOC.read_text()):
        if lang == "python":
            name = re.match(r"# file: (\S+)", code).group(1)
            (tmp_path / name).write_text(code)
            if name == "plate.py":
                continue  # a module, imported by the others
            run = subprocess.run([sys.executable, name], cwd=tmp_path, env=env,
                                 capture_output=True, text=True)
        else:
            run = subprocess.run(["bash", "-euo", "pipefail", "-c", code], cwd=tmp_path,
                                 env=env, capture_output=True, text=True)
        assert run.returncode == 0, f"{lang} block failed:\n{code}\n{run.stdout}\n{run.stderr}"
        said.append(run.stdout)
    out = "\n".join(said)
    assert "converged True" in out and "terms: ['RingSupport', 'CentreForce']" in out
    assert out.count("stored already") == 5  # the second run_series computed nothing
    assert "status: converged" in out  # the CLI's own subcommand for the user scene

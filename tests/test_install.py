"""numba's cache of the kernels never lands inside the package folder: there pip
neither records nor removes it, so an uninstalled (or reinstalled editable) package
left ``site-packages/ase_sheet/`` as an empty namespace package that shadowed the
real one (``No module named 'ase_sheet.kernels.elastic'``)."""

import os
import subprocess
import sys
from pathlib import Path

import ase_sheet

PACKAGE = Path(ase_sheet.__file__).parent

COMPILE = """
import numpy as np
from ase_sheet.kernels.potentials import add_rows
forces = np.zeros((4, 3))
add_rows(forces, np.ones((3, 4)))
print(add_rows._cache._cache_path)
"""


def _compile_in_fresh_process(env_extra: dict) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "ASE_SHEET_CACHE")}
    out = subprocess.run([sys.executable, "-c", COMPILE], capture_output=True, text=True,
                         env={**env, **env_extra})
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def _index_files(folder: Path) -> list[Path]:
    return sorted(folder.rglob("potentials.add_rows-*.nbi"))


def test_the_kernels_cache_goes_to_the_user_cache_folder(tmp_path):
    before = _index_files(PACKAGE)
    where = _compile_in_fresh_process({"ASE_SHEET_CACHE": str(tmp_path / "c")})
    assert Path(where).is_relative_to(tmp_path / "c" / "numba")
    assert _index_files(tmp_path / "c") and _index_files(PACKAGE) == before == []


def test_a_numba_cache_dir_the_user_set_still_wins(tmp_path):
    """The control: numba's own setting is honoured, so the locator is not the only
    place the test could find files."""
    where = _compile_in_fresh_process({"NUMBA_CACHE_DIR": str(tmp_path / "n"),
                                       "ASE_SHEET_CACHE": str(tmp_path / "c")})
    assert Path(where).is_relative_to(tmp_path / "n")
    assert _index_files(tmp_path / "n") and not (tmp_path / "c").exists()


def test_every_kernel_is_cached_outside_the_package():
    import importlib

    for mod in ("elastic", "hinges", "membrane", "potentials", "rest_hinges", "springs",
                "symmetry"):
        module = importlib.import_module(f"ase_sheet.kernels.{mod}")
        kernels = [v for v in vars(module).values() if hasattr(v, "_cache")
                   and getattr(v, "py_func", None) is not None
                   and v.py_func.__module__ == module.__name__]
        assert kernels, mod
        for k in kernels:
            assert not Path(k._cache._cache_path).is_relative_to(PACKAGE), k


def test_a_cache_folder_that_cannot_be_made_means_no_cache_not_the_package(tmp_path):
    """With the variable naming a plain file (or a path under one) numba fell back to
    writing into the package's own kernels/__pycache__."""
    plain = tmp_path / "plain"
    plain.write_text("not a folder")
    for var in ("ASE_SHEET_CACHE", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME"):
        env = {k: v for k, v in os.environ.items()
               if k not in ("NUMBA_CACHE_DIR", "ASE_SHEET_CACHE", "XDG_CACHE_HOME")}
        out = subprocess.run([sys.executable, "-c", COMPILE.replace(
            "print(add_rows._cache._cache_path)", "print(forces.sum())")],
            capture_output=True, text=True, env={**env, var: str(plain / "sub")})
        assert out.returncode == 0 and out.stdout.strip() == "12.0", out.stderr
        said = out.stderr.strip().splitlines()
        assert len(said) == 1 and "compile without a cache" in said[0] and var in said[0]
        assert _index_files(PACKAGE) == [] and not list(PACKAGE.rglob("*.nbc"))

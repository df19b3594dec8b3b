"""Writing results so that none is lost: checked paths, temporary files, renames.

Every file the package writes goes through here.  :func:`check_output` refuses a path
before any work is done (a folder that is missing or not writable, a directory, an
existing file unless ``overwrite``); :func:`replacing` yields a temporary file beside the
target and renames it over the target only when the writing finished, so a run that
is killed or fails leaves the earlier file as it was (and, when killed, a temporary
file named ``.NAME.*.part*`` next to it).  :func:`check_outputs` also refuses two outputs
of one command that share a path.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path


class OutputError(ValueError):
    """An output path that cannot be written, or would replace a result unasked
    (``path``: the path)."""

    def __init__(self, path, message: str):
        super().__init__(message)
        self.path = Path(path)


def check_output(path, overwrite: bool = False, suffixes: Iterable[str] | None = None) -> Path:
    """``path`` as a Path if a new result may be written there: its folder exists and is
    writable, it is not a directory, its suffix is one of ``suffixes`` (if given), and
    it does not exist yet unless ``overwrite`` (then it is replaced, once complete).
    Raises :class:`OutputError` naming the path and what is wrong."""
    p = Path(path)
    if p.is_dir():
        raise OutputError(p, f"{p} is a directory: name a file")
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise OutputError(p, f"{p}: the file name must end in {' or '.join(allowed)}")
    folder = p.parent
    if not folder.exists():
        raise OutputError(p, f"{p}: its folder {folder} does not exist")
    if not folder.is_dir():
        raise OutputError(p, f"{p}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(p, f"{p}: its folder {folder} is not writable")
    if (p.exists() or p.is_symlink()) and not overwrite:
        raise OutputError(p, f"{p} exists; refusing to replace it (--overwrite, or "
                          "overwrite=True, replaces it once the new one is complete)")
    return p


def check_outputs(paths: Iterable, overwrite: bool = False) -> list[Path]:
    """:func:`check_output` for each path, and no two of them the same file."""
    out = [check_output(p, overwrite) for p in paths]
    seen: dict[Path, Path] = {}
    for p in out:
        key = p.resolve()
        if key in seen:
            raise OutputError(p, f"two outputs would share one path: {seen[key]} and {p}")
        seen[key] = p
    return out


@contextmanager
def replacing(path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same folder and suffix) to write into; renamed
    over ``path`` when the block ends without an exception, removed when it raises."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".part{target.suffix}",
                               dir=target.parent)
    os.close(fd)
    tmp = Path(tmp)
    tmp.chmod(0o666 & ~_umask())  # mkstemp's 0600 would otherwise be the result's
    try:
        yield tmp
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, target)


@contextmanager
def staged(folder) -> Iterator[Path]:
    """A temporary folder inside ``folder`` for outputs whose names are known only once
    written (a scene's figures); :func:`publish` moves them out.  Removed on exit."""
    tmp = Path(tempfile.mkdtemp(prefix=".staged.", dir=folder))
    try:
        yield tmp
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()


def publish(files: Iterable, folder, overwrite: bool = False) -> list[Path]:
    """Move ``files`` (in a :func:`staged` folder) into ``folder`` under their names:
    all of them, once every target has passed :func:`check_output`, or none."""
    moves = [(Path(f), Path(folder) / Path(f).name) for f in files]
    check_outputs([target for _, target in moves], overwrite)
    for src, target in moves:
        src.chmod(0o666 & ~_umask())
        os.replace(src, target)
    return [target for _, target in moves]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_figure(fig, path, **options) -> Path:
    """``fig.savefig(path, **options)`` through a temporary file (the format follows
    the suffix)."""
    target = Path(path)
    with replacing(target) as tmp:
        fig.savefig(tmp, **options)
    return target


def write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file (no check of an existing
    file: call :func:`check_output` first where a rerun must not replace it)."""
    target = Path(path)
    with replacing(target) as tmp:
        tmp.write_text(text)
    return target

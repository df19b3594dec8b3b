"""Writing results so that none is lost: checked paths, temporary files, renames.

Every file the package writes goes through here.  :func:`check_output` refuses a path
before any work is done (a folder that is missing or not writable, a directory, an
existing file unless ``overwrite``); :func:`replacing` yields a temporary file beside the
target and renames it over the target only when the writing finished, so a run that
is killed or fails leaves the earlier file as it was (and, when killed, a temporary
file named ``.NAME.*.part*`` next to it).  :func:`check_outputs` also refuses two outputs
of one command that share a path.

A path checked free at the start can be taken while the work runs (two runs onto one
new ``-o`` path).  Unless asked to overwrite, the finished file is therefore linked into
place, which fails rather than replace what appeared meanwhile; the result then goes
beside it (``NAME.1.traj``, the first free number) and an :class:`OutputMoved` warning
says where.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path


class OutputError(ValueError):
    """An output path that cannot be written, or would replace a result unasked
    (``path``: the path)."""

    def __init__(self, path, message: str):
        super().__init__(message)
        self.path = Path(path)


class OutputMoved(UserWarning):
    """A result written beside its path, which another writer took meanwhile
    (``path``: the path asked for, ``written``: where the result is)."""

    def __init__(self, path, written):
        super().__init__(f"{path} appeared while this ran (another run wrote it): this "
                         f"result is {written}")
        self.path, self.written = Path(path), Path(written)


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


_PathType: type[Path] = type(Path())  # PosixPath or WindowsPath: Path itself is abstract


class Pending(_PathType):  # type: ignore[valid-type,misc]  # a concrete Path, chosen at import
    """The temporary file :func:`replacing` yields; ``written`` is where it went once
    the block ended."""

    written: Path


@contextmanager
def replacing(path, overwrite: bool = True) -> Iterator[Pending]:
    """A temporary path beside ``path`` (same folder and suffix) to write into, moved to
    ``path`` when the block ends without an exception, removed when it raises.  With
    ``overwrite`` it replaces whatever is there; without, an existing ``path`` is never
    replaced: the result goes beside it (:func:`commit`)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".part{target.suffix}",
                               dir=target.parent)
    os.close(fd)
    tmp = Pending(tmp)
    tmp.chmod(0o666 & ~_umask())  # mkstemp's 0600 would otherwise be the result's
    try:
        yield tmp
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.written = commit(tmp, target, overwrite)


def commit(tmp, target, overwrite: bool = False) -> Path:
    """Move the finished file ``tmp`` to ``target`` and return where it went: over it
    with ``overwrite``; else only if ``target`` is still free, or beside it
    (``stem.N.suffix``, warning :class:`OutputMoved`).  The check and the move are one
    step (a hard link fails on an existing name) where the file system links."""
    tmp, target = Path(tmp), Path(target)
    if overwrite:
        os.replace(tmp, target)
        return target
    for n in range(10_000):
        where = target if n == 0 else target.with_name(f"{target.stem}.{n}{target.suffix}")
        try:
            os.link(tmp, where)
        except FileExistsError:
            continue
        except OSError:  # no hard links here: checked, then renamed
            if where.exists() or where.is_symlink():
                continue
            os.replace(tmp, where)
        else:
            tmp.unlink()
        if n:
            warnings.warn(OutputMoved(target, where), stacklevel=3)
        return where
    raise OutputError(target, f"{target}: 10000 files of its name exist beside it")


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
    done = []
    for src, target in moves:
        src.chmod(0o666 & ~_umask())
        done.append(commit(src, target, overwrite))
    return done


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_figure(fig, path, overwrite: bool = True, **options) -> Path:
    """``fig.savefig(path, **options)`` through a temporary file (the format follows
    the suffix); returns where it went (:func:`replacing`)."""
    with replacing(path, overwrite) as tmp:
        fig.savefig(tmp, **options)
    return tmp.written


def write_text(path, text: str, overwrite: bool = True) -> Path:
    """Write ``text`` to ``path`` through a temporary file; returns where it went
    (:func:`replacing`: call :func:`check_output` first where a rerun must not replace
    a result, and pass ``overwrite`` as the user asked)."""
    with replacing(path, overwrite) as tmp:
        tmp.write_text(text)
    return tmp.written


class QuietStream:
    """``stream`` for progress output that stops quietly when its reader has gone (a pipe
    into ``head``): the run goes on and keeps its result.  The file descriptor is then
    pointed at ``os.devnull``, so every other writer to it (and the flush at exit) goes
    quiet too."""

    def __init__(self, stream):
        self._stream = stream
        self.reader_gone = False

    def write(self, text: str) -> int:
        if not self.reader_gone:
            try:
                return self._stream.write(text)
            except (BrokenPipeError, ValueError):  # ValueError: the stream was closed
                self._silence()
        return len(text)

    def flush(self) -> None:
        if not self.reader_gone:
            try:
                self._stream.flush()
            except (BrokenPipeError, ValueError):
                self._silence()

    def _silence(self) -> None:
        self.reader_gone = True
        try:
            fd = self._stream.fileno()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, fd)
            os.close(devnull)
        except (OSError, ValueError, AttributeError):  # no descriptor: nothing to point
            pass

    def __getattr__(self, name):
        return getattr(self._stream, name)


def quiet(stream):
    """``stream`` as a :class:`QuietStream` (once; None stays None)."""
    if stream is None or isinstance(stream, QuietStream):
        return stream
    return QuietStream(stream)


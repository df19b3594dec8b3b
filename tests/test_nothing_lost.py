"""Nothing lost at the edges: a reader that goes away (``| head -1``), two runs racing
onto one new path, a full disk, Ctrl-C.  Each case fails on the code before it: the pipe
killed the run and deleted its result, the race replaced one result silently, the
disk and the interrupt printed tracebacks."""

import errno
import os
import subprocess
import sys
import warnings

import pytest
from conftest import SMALL_ARGS

from ase_sheet.cli import main
from ase_sheet.outputs import OutputMoved, QuietStream, replacing, write_text


def test_a_pipe_into_head_keeps_the_result(tmp_path):
    out = tmp_path / "c.traj"
    proc = subprocess.Popen([sys.executable, "-m", "ase_sheet.cli", "crescent", *SMALL_ARGS,
                             "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            cwd=tmp_path)
    first = proc.stdout.readline()
    proc.stdout.close()  # the reader is gone: every later line meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert first.startswith(b"crescent: side = 20")
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert out.exists() and out.with_suffix(".json").exists()


def test_a_quiet_stream_stops_writing_once_the_reader_is_gone():
    r, w = os.pipe()
    raw = os.fdopen(w, "w", buffering=1)
    stream = QuietStream(raw)
    stream.write("one\n")
    assert os.read(r, 100) == b"one\n"
    os.close(r)
    stream.write("two\n")  # a plain stream raises BrokenPipeError here
    assert stream.reader_gone
    stream.write("three\n")
    stream.flush()
    raw.close()  # the descriptor now points at /dev/null: closes quietly
    r2, w2 = os.pipe()
    os.close(r2)
    try:
        with pytest.raises(BrokenPipeError):  # the control: a closed pipe, unwrapped
            os.write(w2, b"x")
    finally:
        os.close(w2)


def test_a_path_taken_meanwhile_is_never_replaced(tmp_path):
    target = tmp_path / "r.traj"
    with pytest.warns(OutputMoved, match="r.1.traj"):
        with replacing(target, overwrite=False) as tmp:
            tmp.write_text("second")
            target.write_text("first")  # another run finished first
    assert target.read_text() == "first" and tmp.written == tmp_path / "r.1.traj"
    assert tmp.written.read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.1.traj", "r.traj"]
    # the control: asked to overwrite, it replaces
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert write_text(target, "third", overwrite=True) == target
    assert target.read_text() == "third"


def test_two_runs_onto_one_new_path_both_keep_their_result(tmp_path, capsys, monkeypatch):
    """The second run to finish writes beside the first and says so."""
    from ase_sheet.cli import scene_command

    out = tmp_path / "c.traj"
    real = scene_command.cold_relax

    def racing(*args, **kwargs):  # the other run finishes while this one relaxes
        out.write_text("the other run's trajectory")
        out.with_suffix(".json").write_text("{}")
        return real(*args, **kwargs)

    monkeypatch.setattr(scene_command, "cold_relax", racing)
    assert main(["crescent", *SMALL_ARGS, "-o", str(out), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert out.read_text() == "the other run's trajectory"
    assert out.with_suffix(".json").read_text() == "{}"
    assert (tmp_path / "c.1.traj").exists() and (tmp_path / "c.1.json").exists()
    assert "c.traj appeared while this ran" in cap.err and "Traceback" not in cap.err
    assert f"wrote {tmp_path / 'c.1.traj'} and {tmp_path / 'c.1.json'}" in cap.out


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG])
def test_a_full_disk_is_one_line(tmp_path, capsys, monkeypatch, code):
    from ase_sheet.cli import scene_command

    def full(*args, **kwargs):
        raise OSError(code, os.strerror(code), str(tmp_path / "c.traj"))

    monkeypatch.setattr(scene_command, "cold_relax", full)
    assert main(["crescent", *SMALL_ARGS, "-o", str(tmp_path / "c.traj")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and os.strerror(code) in err and "c.traj" in err


def test_ctrl_c_is_one_line(tmp_path, capsys, monkeypatch):
    from ase_sheet.cli import scene_command

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(scene_command, "cold_relax", interrupted)
    assert main(["crescent", *SMALL_ARGS, "-o", str(tmp_path / "c.traj")]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err
    assert not (tmp_path / "c.traj").exists()

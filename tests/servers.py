"""Real servers for the tests that need them, started and stopped here: a PostgreSQL
server in a temporary folder on a free local port (Debian's package; ``.ci/run``
installs it where it is missing), and a Dask scheduler with worker processes.  Each
gives a skip reason, one line, where it cannot run."""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def postgres_bin() -> Path | None:
    """The folder of PostgreSQL's server programs (initdb, pg_ctl), or None."""
    found = shutil.which("initdb")
    if found:
        return Path(os.path.realpath(found)).parent
    versions = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return Path(versions[-1]).parent if versions else None


def postgres_missing() -> str | None:
    """Why no PostgreSQL server can be started here (None: one can)."""
    try:
        import ase_db_backends  # noqa: F401
        import psycopg2  # noqa: F401
    except ImportError as exc:
        return f"no server store backend ({exc.name}): pip install 'ase_sheet[server]'"
    if postgres_bin() is None:
        return "no PostgreSQL server here (initdb): apt-get install postgresql"
    if os.geteuid() == 0:
        try:
            pwd.getpwnam("postgres")
        except KeyError:
            return "running as root and no 'postgres' user to run the server as"
    return None


@contextlib.contextmanager
def postgres_server():
    """A fresh PostgreSQL server; yields ``new_database()``, which makes an empty
    database and returns its URL."""
    why = postgres_missing()
    if why:
        raise RuntimeError(why)
    bindir = postgres_bin()
    root = Path(tempfile.mkdtemp(prefix="ase_sheet_pg_"))
    data, sock = root / "data", root / "sock"
    sock.mkdir()
    as_user: list[str] = []
    if os.geteuid() == 0:  # the server refuses to run as root
        user = pwd.getpwnam("postgres")
        os.chown(root, user.pw_uid, user.pw_gid)
        os.chown(sock, user.pw_uid, user.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    port = free_port()

    def run(*cmd, **kw):
        return subprocess.run([*as_user, *map(str, cmd)], check=True, capture_output=True,
                              text=True, timeout=120, **kw)

    run(bindir / "initdb", "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8")
    run(bindir / "pg_ctl", "-D", data, "-l", root / "log", "-w", "-t", "60", "start", "-o",
        f"-p {port} -k {sock} -c listen_addresses=127.0.0.1 -c max_connections=100 "
        "-c fsync=off")
    names = iter(range(10**6))

    def new_database() -> str:
        name = f"study{next(names)}"
        run(bindir / "createdb", "-h", "127.0.0.1", "-p", port, "-U", "postgres", name)
        return f"postgresql://postgres@127.0.0.1:{port}/{name}"

    try:
        yield new_database
    finally:
        with contextlib.suppress(subprocess.SubprocessError, OSError):
            run(bindir / "pg_ctl", "-D", data, "-m", "fast", "-w", "stop")
        shutil.rmtree(root, ignore_errors=True)


@contextlib.contextmanager
def dask_cluster(workers: int = 2, env: dict | None = None):
    """A Dask scheduler and ``workers`` worker processes (one thread each), each its own
    process as on a cluster; yields the scheduler's address."""
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        raise RuntimeError("no Dask here: pip install 'ase_sheet[dask]'") from exc
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    bindir = Path(sys.executable).parent
    environ = {**os.environ, **(env or {})}
    logs = Path(tempfile.mkdtemp(prefix="ase_sheet_dask_"))
    procs = [subprocess.Popen([bindir / "dask", "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], env=environ,
                              stdout=open(logs / "scheduler", "w"), stderr=subprocess.STDOUT)]
    try:
        for i in range(workers):
            procs.append(subprocess.Popen(
                [bindir / "dask", "worker", address, "--nworkers", "1", "--nthreads", "1",
                 "--no-dashboard", "--no-nanny"], env=environ,
                stdout=open(logs / f"worker{i}", "w"), stderr=subprocess.STDOUT))
        from distributed import Client

        deadline = time.monotonic() + 60
        with Client(address, timeout=60) as client:
            while len(client.scheduler_info()["workers"]) < workers:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"{workers} Dask workers did not join in 60 s")
                time.sleep(0.2)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        shutil.rmtree(logs, ignore_errors=True)

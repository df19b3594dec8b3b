"""A study store on a database server: ASE's PostgreSQL backend, made safe for a study's
concurrent writers.

ASE's backend (``ase-db-backends``) reads a new row's id as the id sequence's
``last_value``, the last id given to *any* connection: with two workers writing
at once, one writes its species, keys and values under the other's row, and one run in
four lost a series to ``ForeignKeyViolation`` (four processes saving 30 rows each lost
19-29 of 120).  ``currval`` is the id this connection's own insert drew (PostgreSQL
manual, "Sequence Manipulation Functions"), so every writer stores its own row, and
each row is written in one transaction as before.  A new database's tables are made by
the first connection, which several workers starting at once raced to do
(``UniqueViolation`` on ``systems``): they are made under a PostgreSQL advisory lock.
Only PostgreSQL servers are supported: ASE's MySQL backend is not tested here.
"""

from __future__ import annotations

SCHEMES = ("postgresql://", "postgres://")

#: The advisory lock (a 64-bit key of this package's own) under which tables are made.
TABLES_LOCK = 0x61736573686565


class ServerStoreError(ValueError):
    """A server URL this package cannot use as a study store (the message says why)."""


#: Seconds a server has to answer before the store is refused.
CONNECT_TIMEOUT = 10


def check_server(url: str):
    """Refuse (:class:`ServerStoreError`, one line) a server store that cannot be used:
    not PostgreSQL, its backend not installed, the server not answering.  Returns an
    open connection (psycopg2) to the database; the caller closes it."""
    if not url.startswith(SCHEMES):
        scheme = url.split("://", 1)[0]
        raise ServerStoreError(f"{url}: a study store on a server is PostgreSQL "
                               f"(postgresql://...); {scheme}:// is not supported")
    try:
        import ase_db_backends.postgresql  # noqa: F401
        import psycopg2
    except ImportError as exc:
        raise ServerStoreError(f"{url}: a PostgreSQL store needs ASE's server backends "
                               f"({exc.name} is missing): pip install 'ase_sheet[server]'"
                               ) from None
    try:
        return psycopg2.connect(url, connect_timeout=CONNECT_TIMEOUT)
    except psycopg2.Error as exc:
        said = " ".join(str(exc).split())  # libpq's message spans lines
        raise ServerStoreError(f"{url}: the server does not answer ({said})") from None


def connect_server(url: str, **options):
    """An ase.db connection to the PostgreSQL database at ``url`` whose writes are safe
    from several processes at once; :class:`ServerStoreError` as :func:`check_server`."""
    lock = check_server(url)
    from ase_db_backends.postgresql import PostgreSQLDatabase

    class StudyPostgreSQL(PostgreSQLDatabase):
        def get_last_id(self, cur):
            cur.execute("SELECT currval('systems_id_seq')")  # this connection's insert
            return int(cur.fetchone()[0])

    db = StudyPostgreSQL(url, **options)
    try:
        cur = lock.cursor()
        cur.execute("SELECT pg_advisory_lock(%s)", (TABLES_LOCK,))
        try:
            db.count()  # its first connection makes the tables where there are none
        finally:
            cur.execute("SELECT pg_advisory_unlock(%s)", (TABLES_LOCK,))
    finally:
        lock.close()
    return db

"""Stores for the tests: a real SQLite file, and a real PostgreSQL server in a throwaway cluster.

The cluster (initdb as the postgres user, a Unix socket in its own directory, no TCP port) lives
for the test session; each test gets a database of its own. It is stopped and removed at the
end, also when tests fail.
"""

import itertools
import os
import pathlib
import shutil
import subprocess
import tempfile

import pytest

PG_BIN = pathlib.Path("/usr/lib/postgresql/15/bin")
_counter = itertools.count()


def _as_postgres(*cmd, **kw):
    prefix = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
    return subprocess.run([*prefix, *map(str, cmd)], capture_output=True, text=True, timeout=120, **kw)


@pytest.fixture(scope="session")
def pg_cluster():
    """The socket directory of a running throwaway PostgreSQL cluster."""
    if not (PG_BIN / "initdb").exists():
        # tools/bootstrap.sh installs them: their absence is a broken workspace, not a test to skip.
        pytest.fail(f"PostgreSQL binaries missing ({PG_BIN}/initdb): run tools/bootstrap.sh "
                    f"(or apt-get install postgresql)")
    root = pathlib.Path(tempfile.mkdtemp(prefix="autocal-pg-"))
    started = False
    try:
        if os.geteuid() == 0:
            shutil.chown(root, "postgres", "postgres")
        done = _as_postgres(PG_BIN / "initdb", "-D", root / "data", "-A", "trust", "-U", "autocal")
        assert done.returncode == 0, done.stderr
        done = _as_postgres(PG_BIN / "pg_ctl", "-D", root / "data", "-o", f"-k {root} -c listen_addresses=''",
                            "-l", root / "log", "-w", "-t", "60", "start")
        assert done.returncode == 0, done.stderr + (root / "log").read_text(errors="replace")
        started = True
        yield root
    finally:
        if started:
            _as_postgres(PG_BIN / "pg_ctl", "-D", root / "data", "-m", "immediate", "-w", "stop")
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture
def pg_url(pg_cluster):
    """A fresh database in the cluster, as the URL a lab would give with --store."""
    import psycopg
    name = f"store_{os.getpid()}_{next(_counter)}"
    with psycopg.connect(host=str(pg_cluster), user="autocal", dbname="postgres", autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return f"postgresql://autocal@/{name}?host={pg_cluster}"


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request, tmp_path):
    """Each store test on both backends: an SQLite file and a PostgreSQL database."""
    if request.param == "sqlite":
        return str(tmp_path / "store.sqlite")
    return request.getfixturevalue("pg_url")

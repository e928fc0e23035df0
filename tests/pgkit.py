"""A real PostgreSQL server for the tests: the OS package's initdb and pg_ctl in a temporary folder,
on a free loopback port, run as an unprivileged user (``postgres`` when the tests run as root)."""

import glob
import os
import pwd
import shutil
import subprocess
import tempfile
import time

from .linkkit import free_port

ADMIN_PASSWORD = "admin-pw-for-tests"
ROLE, ROLE_PASSWORD = "rbcnc", "s3cret-'; DROP TABLE x; --"  # a password with SQL in it, passed as data only


def binaries() -> str | None:
    found = shutil.which("pg_ctl")
    if found:
        return os.path.dirname(os.path.realpath(found))
    candidates = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"))
    return os.path.dirname(candidates[-1]) if candidates else None


class Server:
    def __init__(self) -> None:
        bindir = binaries()
        if bindir is None:
            raise FileNotFoundError("no PostgreSQL server binaries (initdb, pg_ctl)")
        self.bindir = bindir
        self.folder = tempfile.mkdtemp(prefix="rbcnc-pg-")
        self.data = os.path.join(self.folder, "data")
        self.port = free_port()
        self.as_user: list[str] = []
        if os.geteuid() == 0:
            user = pwd.getpwnam("postgres")
            os.chown(self.folder, user.pw_uid, user.pw_gid)
            self.as_user = ["runuser", "-u", "postgres", "--"]
        pwfile = os.path.join(self.folder, "pw")
        with open(pwfile, "w") as handle:
            handle.write(ADMIN_PASSWORD + "\n")
        if self.as_user:
            os.chown(pwfile, pwd.getpwnam("postgres").pw_uid, -1)
        self._run("initdb", "-D", self.data, "-U", "postgres", "--auth=scram-sha-256", f"--pwfile={pwfile}",
                  "-E", "UTF8", "--no-sync")
        options = f"-p {self.port} -k {self.folder} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=60"
        self._run("pg_ctl", "-D", self.data, "-o", options, "-l", os.path.join(self.folder, "log"), "-w", "start")
        self.admin = self.connect("postgres", ADMIN_PASSWORD, "postgres")
        from psycopg import sql

        with self.admin.cursor() as cur:
            cur.execute(sql.SQL("CREATE ROLE {} LOGIN PASSWORD {}").format(sql.Identifier(ROLE), sql.Literal(ROLE_PASSWORD)))
        self.count = 0

    def _run(self, tool: str, *args: str) -> None:
        done = subprocess.run([*self.as_user, os.path.join(self.bindir, tool), *args], capture_output=True, text=True,
                              cwd=self.folder)
        if done.returncode != 0:
            raise RuntimeError(f"{tool} failed: {done.stdout}{done.stderr}")

    def connect(self, user: str, password: str, database: str):
        import psycopg

        return psycopg.connect(host="127.0.0.1", port=self.port, user=user, password=password, dbname=database,
                               autocommit=True)

    def database(self) -> str:
        """A new empty database owned by the test role; its store URL."""
        self.count += 1
        name = f"shop{self.count}"
        with self.admin.cursor() as cur:
            cur.execute(f"CREATE DATABASE {name} OWNER {ROLE}")
        return f"postgresql://{ROLE}@127.0.0.1:{self.port}/{name}"

    def stop(self) -> None:
        try:
            self.admin.close()
        except Exception:
            pass
        try:
            self._run("pg_ctl", "-D", self.data, "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.folder, ignore_errors=True)


def wait_for(test, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not test():
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.02)

"""The OPC UA server's users: names and password hashes in a file the operator keeps.

One user a line, ``name scrypt$n$r$p$salt$hash`` (salt and hash in hex), in
the private folder (``files/private.py``) unless a file is named.  Passwords
are never taken from the command line (a process list shows it to everyone):
``rbcnc opcua-user NAME`` asks for one, or reads it from standard input.  The
hash is scrypt (the standard library's, RFC 7914) with a salt of its own, so
the file leaks no password and two users with one password look different;
a check compares in constant time.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import re
import secrets
from dataclasses import dataclass

from rbcnc.files import private
from rbcnc.files.atomic import write_atomic

NAME = re.compile(r"[A-Za-z0-9_.@-]{1,64}")
MAX_FILE = 256 * 1024
MIN_PASSWORD = 8
# scrypt's cost: 2^14 x 8 blocks (16 MiB, ~50 ms a check): the usual interactive-login setting
N, R, P = 1 << 14, 8, 1


class UsersError(ValueError):
    """A users file that cannot be used, or a name or password refused (the message says why)."""


@dataclass(frozen=True)
class Users:
    path: str
    hashes: dict[str, str]

    def check(self, name: str | None, password: str | None) -> bool:
        """Whether ``name`` with ``password`` is a user of the file (in constant time for the hash)."""
        if not name or password is None:
            return False
        stored = self.hashes.get(name)
        if stored is None:
            _hash(password, b"\0" * 16, N, R, P)  # as long as a real check: the answer's time names no user
            return False
        try:
            _, n, r, p, salt, digest = stored.split("$")
            wanted = bytes.fromhex(digest)
            got = _hash(password, bytes.fromhex(salt), int(n), int(r), int(p))
        except ValueError:
            return False
        return hmac.compare_digest(got, wanted)


def default_path() -> str:
    return os.path.join(private.folder("opcua"), "users")


def _hash(password: str, salt: bytes, n: int, r: int, p: int) -> bytes:
    if not (2 <= n <= 1 << 20 and 1 <= r <= 32 and 1 <= p <= 16):
        raise ValueError("scrypt parameters out of range")
    return hashlib.scrypt(password.encode("utf-8"), salt=salt, n=n, r=r, p=p, maxmem=256 * 1024 * 1024, dklen=32)


def hashed(password: str) -> str:
    salt = secrets.token_bytes(16)
    return f"scrypt${N}${R}${P}${salt.hex()}${_hash(password, salt, N, R, P).hex()}"


def load(path: str | None = None) -> Users:
    """The users of ``path`` (default: the private folder's); no file is no users."""
    path = path or default_path()
    try:
        data = private.read(path, MAX_FILE)
    except FileNotFoundError:
        return Users(path, {})
    except private.NotPrivate as exc:
        raise UsersError(str(exc)) from None
    hashes: dict[str, str] = {}
    for number, raw in enumerate(data.decode("utf-8", "replace").splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 2 or not NAME.fullmatch(parts[0]) or not parts[1].startswith("scrypt$") \
                or parts[1].count("$") != 5:
            raise UsersError(f"{path}:{number}: not a user line (NAME scrypt$…): add users with rbcnc opcua-user NAME")
        hashes[parts[0]] = parts[1]
    return Users(path, hashes)


def add(name: str, password: str, path: str | None = None) -> tuple[str, bool]:
    """Add ``name`` (or give it a new password): the file written whole, 0600.  (its path, whether it was new)"""
    if not NAME.fullmatch(name):
        raise UsersError(f"{name[:70]!r} is not a user name: letters, digits and . _ @ -, at most 64")
    if len(password) < MIN_PASSWORD:
        raise UsersError(f"a password is at least {MIN_PASSWORD} characters")
    users = load(path)
    new = name not in users.hashes
    hashes = dict(users.hashes)
    hashes[name] = hashed(password)
    _write(users.path, hashes)
    return users.path, new


def remove(name: str, path: str | None = None) -> str:
    users = load(path)
    if name not in users.hashes:
        raise UsersError(f"{name[:70]!r} is not a user of {users.path}")
    hashes = {user: value for user, value in users.hashes.items() if user != name}
    _write(users.path, hashes)
    return users.path


def _write(path: str, hashes: dict[str, str]) -> None:
    text = "# rbcnc OPC UA users: NAME scrypt$n$r$p$salt$hash (add one with rbcnc opcua-user NAME)\n" + "".join(
        f"{user} {value}\n" for user, value in sorted(hashes.items()))
    write_atomic(path, text, new_mode=0o600)

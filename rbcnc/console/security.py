"""Who may use the console, and from where.

Every state-changing request (any method but GET and HEAD) needs the
console's token — in its cookie (``SameSite=Strict``, ``HttpOnly``), an
``X-RBCNC-Token`` header or ``Authorization: Bearer`` — *and* an ``Origin``
(or, failing that, ``Referer``) of the console itself: a page of another site
can neither read the token nor pass for the console.  On loopback the pages
themselves are open and hand the browser its cookie; on any other address
every request but the static assets needs the token, which reaches a browser
once through ``?token=`` in the printed URL (then kept in the cookie and
taken out of the address bar).  The ``Host`` header must name the console
(on loopback: localhost, 127.0.0.1 or ::1), so a rebound DNS name cannot
reach it either.  Bodies are capped before they are read.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
from dataclasses import dataclass
from urllib.parse import parse_qsl, urlencode, urlsplit

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1", "[::1]")
SAFE_METHODS = ("GET", "HEAD")
MAX_BODY = 1024 * 1024 + 64 * 1024  # an upload's program plus its form


def is_loopback(host: str) -> bool:
    if host in ("localhost",):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    return secrets.token_urlsafe(24)


@dataclass(frozen=True, slots=True)
class Gate:
    token: str
    loopback: bool  # pages open without the token (the bind address is loopback and no token was given)
    allowed_hosts: tuple[str, ...] | None  # Host header names accepted (None: any)
    cookie: str  # the cookie's name (one per port: two consoles on one host keep theirs apart)

    def token_ok(self, given: str | None) -> bool:
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())


def _header(scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return value.decode("latin-1")
    return None


def _cookie(scope, name: str) -> str | None:
    raw = _header(scope, b"cookie")
    if not raw:
        return None
    for part in raw.split(";"):
        key, _, value = part.strip().partition("=")
        if key == name:
            return value
    return None


def presented(gate: Gate, scope) -> str | None:
    """The token a request carries (cookie, header or bearer), if any."""
    given = _header(scope, b"x-rbcnc-token")
    if given is None:
        auth = _header(scope, b"authorization") or ""
        if auth.lower().startswith("bearer "):
            given = auth[7:].strip()
    return given if given is not None else _cookie(scope, gate.cookie)


def same_origin(scope) -> bool:
    """The request comes from a page of this console (Origin, else Referer, names its own host)."""
    host = _header(scope, b"host")
    if not host:
        return False
    origin = _header(scope, b"origin")
    if origin is None or origin == "null":
        referer = _header(scope, b"referer")
        if not referer:
            return False
        origin = referer
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc == host


def host_ok(gate: Gate, scope) -> bool:
    if gate.allowed_hosts is None:
        return True
    host = _header(scope, b"host") or ""
    name = host[: host.find("]") + 1] if host.startswith("[") else host.split(":")[0]
    return name.lower() in gate.allowed_hosts


# on every answer: no other site may frame the console (a Stop button under someone else's page is
# clickjacking), and a browser takes each answer as the type it is said to be
EVERY_ANSWER = ((b"x-frame-options", b"DENY"), (b"content-security-policy", b"frame-ancestors 'none'"),
                (b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"same-origin"))


def _with_headers(send):
    async def sending(message):
        if message["type"] == "http.response.start":
            message = dict(message, headers=[*message.get("headers", []), *EVERY_ANSWER])
        await send(message)
    return sending


class GateMiddleware:
    """The checks above, before any route runs (pure ASGI: streams pass through untouched)."""

    def __init__(self, app, gate: Gate) -> None:
        self.app = app
        self.gate = gate

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        send = _with_headers(send)
        gate = self.gate
        if not host_ok(gate, scope):
            return await _plain(send, 421, "this console answers to its own address only")
        method = scope["method"]
        path = scope["path"]
        token = presented(gate, scope)
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
        if method in SAFE_METHODS and "token" in query:
            if not gate.token_ok(query["token"]):
                return await _plain(send, 403, "wrong token: use the URL rbcnc serve printed")
            rest = urlencode([(k, v) for k, v in parse_qsl(scope.get("query_string", b"").decode("latin-1"))
                              if k != "token"])
            return await _redirect(send, path + (f"?{rest}" if rest else ""), _set_cookie(gate))
        authorised = gate.token_ok(token)
        if method not in SAFE_METHODS:
            if not same_origin(scope):
                return await _plain(send, 403, "refused: the request does not come from this console's own pages")
            if not authorised:
                return await _plain(send, 403, "refused: the console's token is missing or wrong (open the URL "
                                               "rbcnc serve printed)")
            length = _header(scope, b"content-length")
            if length is not None and (not length.isdigit() or int(length) > MAX_BODY):
                return await _plain(send, 413, f"refused: larger than {MAX_BODY // 1024} KiB")
            started = False

            async def watched(message):
                nonlocal started
                started = started or message["type"] == "http.response.start"
                await send(message)

            try:
                return await self.app(scope, _capped(receive), watched)
            except BodyTooLarge:
                if not started:
                    return await _plain(send, 413, f"refused: larger than {MAX_BODY // 1024} KiB")
                raise
        if not gate.loopback and not authorised and not path.startswith("/static/"):
            return await _plain(send, 401, "this console needs its token: open the URL rbcnc serve printed "
                                           "(http://HOST:PORT/?token=…)")
        if authorised or not gate.loopback:
            return await self.app(scope, receive, send)

        async def with_cookie(message):  # loopback: the pages hand the browser its token
            if message["type"] == "http.response.start":
                message = dict(message, headers=[*message.get("headers", []), (b"set-cookie", _set_cookie(gate))])
            await send(message)

        return await self.app(scope, receive, with_cookie)


def _set_cookie(gate: Gate) -> bytes:
    return f"{gate.cookie}={gate.token}; Path=/; HttpOnly; SameSite=Strict".encode()


class BodyTooLarge(Exception):
    pass


def _capped(receive):
    seen = 0

    async def capped():
        nonlocal seen
        message = await receive()
        if message["type"] == "http.request":
            seen += len(message.get("body", b""))
            if seen > MAX_BODY:
                raise BodyTooLarge
        return message

    return capped


async def _plain(send, status: int, text: str, headers: list | None = None) -> None:
    body = (text + "\n").encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"text/plain; charset=utf-8"), (b"content-length", str(len(body)).encode()),
                            *(headers or [])]})
    await send({"type": "http.response.body", "body": body})


async def _redirect(send, location: str, cookie: bytes) -> None:
    await send({"type": "http.response.start", "status": 303,
                "headers": [(b"location", location.encode()), (b"set-cookie", cookie), (b"content-length", b"0")]})
    await send({"type": "http.response.body", "body": b""})

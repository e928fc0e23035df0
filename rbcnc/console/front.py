"""The console's front door: a request's head must arrive whole, and soon, before the console sees it.

uvicorn waits for a request's headers as long as a client cares to send them, so a few connections
that never finish theirs (a slow-loris) would be held open for ever. Each connection to the console's
address is taken here first. Its request head (the request line and headers) must arrive within
``HEAD_TIMEOUT`` and within ``MAX_HEAD`` bytes, else it is answered 408 or 431 and closed. Then the
connection is joined to uvicorn, which listens on a socket in a private folder of its own. Each
connection carries one request (``Connection: close`` is set), so every head is timed.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket

HEAD_TIMEOUT = 10.0  # s for a request line and its headers
MAX_HEAD = 64 * 1024  # bytes of them
PIPE_CHUNK = 64 * 1024


def _answer(status: str) -> bytes:
    body = f"{status}\n".encode()
    return (f"HTTP/1.1 {status}\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: {len(body)}\r\n"
            "Connection: close\r\n\r\n").encode() + body


def one_request(head: bytes) -> bytes:
    """The head with ``Connection: close`` in place of any Connection header (one request a connection)."""
    lines = head[:-4].split(b"\r\n")
    kept = [line for line in lines[1:] if not line.lower().startswith(b"connection:")]
    return b"\r\n".join([lines[0], *kept, b"Connection: close"]) + b"\r\n\r\n"


async def _forward(reader: asyncio.StreamReader, sock: socket.socket) -> None:
    """The rest of the request (its body) to the console, then its half-close.  A console that has answered and
    closed before the body ended (a refusal needs no body) ends this copy only: the answer is read apart."""
    loop = asyncio.get_running_loop()
    with contextlib.suppress(OSError, asyncio.IncompleteReadError):
        while data := await reader.read(PIPE_CHUNK):
            await loop.sock_sendall(sock, data)
        sock.shutdown(socket.SHUT_WR)


async def _connection(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, inner: str) -> None:
    loop = asyncio.get_running_loop()
    upstream: socket.socket | None = None
    try:
        try:
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), HEAD_TIMEOUT)
        except TimeoutError:
            writer.write(_answer("408 Request Timeout"))
            return
        except asyncio.LimitOverrunError:
            writer.write(_answer("431 Request Header Fields Too Large"))
            return
        except (asyncio.IncompleteReadError, ConnectionError):
            return
        # a socket of its own, not a stream: a failed write of the body (the console answered and closed before
        # it ended) must not take the answer already received with it
        upstream = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        upstream.setblocking(False)
        await loop.sock_connect(upstream, inner)
        await loop.sock_sendall(upstream, one_request(head))
        to_console = asyncio.ensure_future(_forward(reader, upstream))
        with contextlib.suppress(OSError):
            while data := await loop.sock_recv(upstream, PIPE_CHUNK):  # the answer, whole: then the connection is done
                writer.write(data)
                await writer.drain()
        to_console.cancel()
        with contextlib.suppress(OSError):
            await writer.drain()  # every byte of the answer on its way before the close
    except OSError:
        return
    finally:
        with contextlib.suppress(Exception):
            writer.close()
        if upstream is not None:
            upstream.close()


async def start(listening, inner: str) -> asyncio.AbstractServer:
    """Serve the front on the bound socket ``listening``, joining each connection to uvicorn at ``inner``."""
    return await asyncio.start_server(lambda r, w: _connection(r, w, inner), sock=listening, limit=MAX_HEAD)

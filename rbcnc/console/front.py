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


async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    with contextlib.suppress(ConnectionError, asyncio.IncompleteReadError):
        while data := await reader.read(PIPE_CHUNK):
            writer.write(data)
            await writer.drain()
        if writer.can_write_eof():
            writer.write_eof()


async def _connection(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, inner: str) -> None:
    upstream: asyncio.StreamWriter | None = None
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
        up_reader, upstream = await asyncio.open_unix_connection(inner)
        upstream.write(one_request(head))
        to_console = asyncio.ensure_future(_pipe(reader, upstream))
        await _pipe(up_reader, writer)  # the answer, whole: then the connection is done
        to_console.cancel()
    except OSError:
        return
    finally:
        for stream in (writer, upstream):
            if stream is not None:
                with contextlib.suppress(Exception):
                    stream.close()


async def start(listening, inner: str) -> asyncio.AbstractServer:
    """Serve the front on the bound socket ``listening``, joining each connection to uvicorn at ``inner``."""
    return await asyncio.start_server(lambda r, w: _connection(r, w, inner), sock=listening, limit=MAX_HEAD)

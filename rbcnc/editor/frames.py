"""The language server's input, read as the protocol frames it: header lines, a blank line, the body.

pygls reads its input through ``readline`` and ``read(n)`` (``LanguageServer.start_io(stdin=…)``
takes any such stream). A header block whose ``Content-Length`` is missing, negative, not a number
or larger than a document can be, pygls passes over in silence, and then reads the body as headers:
the server answers nothing ever again. Since after such a frame nothing can be found where it
starts, the server says so on stderr and exits 1, and the editor starts a fresh one.
"""

from __future__ import annotations

import os
import re
import sys
from typing import BinaryIO

MAX_HEADER_LINE = 1024  # bytes: a header line longer than this is no LSP header
MAX_BODY = 64 * 1024 * 1024  # bytes: a message larger than this is no program an editor sends (check's limit)
_LENGTH = re.compile(rb"Content-Length: (\d{1,12})\r\n")  # the form pygls reads, and the protocol writes


class FramedInput:
    """``raw`` as pygls reads it, each header block checked before pygls sees its end."""

    def __init__(self, raw: BinaryIO, lost=None) -> None:
        self.raw = raw
        self.length: int | None = None  # the header block's Content-Length, once read
        self.lost = lost or _exit_lost

    def readline(self) -> bytes:
        line = self.raw.readline(MAX_HEADER_LINE + 1)
        if not line:
            return line  # the input ended: pygls ends the server
        if len(line) > MAX_HEADER_LINE:
            self.lost(f"a header line longer than {MAX_HEADER_LINE} bytes")
        if line in (b"\r\n", b"\n"):
            if self.length is None:
                self.lost("a message with no Content-Length")
            self.length = None
            return line
        if line[:15].lower() == b"content-length:":
            found = _LENGTH.fullmatch(line)
            if found is None:
                self.lost("a Content-Length that is not a number of bytes (negative, not a number, or not "
                          "written as 'Content-Length: N')")
            elif int(found.group(1)) > MAX_BODY:
                self.lost(f"a message of {int(found.group(1))} bytes, more than the {MAX_BODY >> 20} MiB a "
                          "program may have")
            else:
                self.length = int(found.group(1))
        return line

    def read(self, n: int) -> bytes:
        return self.raw.read(n)


def _exit_lost(what: str) -> None:
    sys.stderr.write(f"rbcnc lsp: {what}: the messages after it cannot be found; exiting so that the editor "
                     "starts a fresh server\n")
    sys.stderr.flush()
    os._exit(1)

"""``rbcnc lsp``: a language server for .rbp over stdio (pygls + lsprotocol).

The same checker as ``rbcnc check`` publishes diagnostics on open, change and
save (the parser's per-shape cache makes re-checking a changed program cheap:
only new line shapes are parsed); hover explains codes, the feed of a radius
and setup data; go to definition and references follow O-word subroutines;
document symbols list subroutines and cycles; completion offers codes, setup
keywords, materials, section kinds and the program's named parameters;
formatting is ``rbcnc fmt``; code actions apply a diagnostic's did-you-mean.

Checks run in one worker thread, never in the loop that reads the editor's
messages, and they coalesce: a change is checked at once, and while a check
runs, the changes that arrive only mark the document as changed; when it ends, the newest version is checked once.  So
after a burst of a hundred changes the server checks the last one, not each.
Diagnostics are published only for the version they were made for.  A frame
that cannot be read (a bad ``Content-Length``, a body that is not JSON) leaves
the stream out of step for good: the server says so on stderr and exits, so
that the editor starts a fresh one, rather than stay alive and never answer.
"""

from __future__ import annotations

import os
import re
from typing import Any

from lsprotocol import types as lsp

NAME = "rbcnc"
_WORD = re.compile(r"#<[^>]*>|O<[^>]*>|X[12]\s*=|[A-Za-z_][A-Za-z0-9_\-]*|[-+]?\d*\.?\d+")
_MEAN = re.compile(r"did you mean ([^?]+)\?")


def _path(uri: str) -> str:
    from pygls.uris import to_fs_path

    return to_fs_path(uri) or "untitled.rbp"


def word_at(line: str, character: int) -> tuple[str, int, int] | None:
    """The word under the cursor: (text, start, end) on the line."""
    for match in _WORD.finditer(line):
        if match.start() <= character <= match.end():
            return match.group(0), match.start(), match.end()
    return None


def check(text: str, path: str, previous: Any = None) -> tuple[list[lsp.Diagnostic], Any]:
    """The checker's diagnostics as LSP diagnostics (each over its word), and the compile.  With the
    document's ``previous`` compile, the changed text is compiled from the last checkpoint before the
    change (interp/resume.py): the same diagnostics, sooner."""
    from rbcnc.interp.compile import compile_source

    result = compile_source(text, path, keep=True, previous=previous)
    lines = text.split("\n")
    found = []
    for diag in result.diagnostics:
        row = max(diag.line - 1, 0)
        start = max(diag.column - 1, 0)
        source = lines[row] if row < len(lines) else ""
        word = word_at(source, start)
        end = word[2] if word is not None and word[1] <= start else min(start + 1, max(len(source), start + 1))
        message = diag.message + (f"\n{diag.hint}" if diag.hint else "")
        found.append(lsp.Diagnostic(
            range=lsp.Range(start=lsp.Position(line=row, character=start), end=lsp.Position(line=row, character=end)),
            message=message, code=diag.code, source=NAME,
            severity=lsp.DiagnosticSeverity.Error if diag.is_error else lsp.DiagnosticSeverity.Warning))
    from rbcnc.canon import printed

    for value in printed(result.ops)[:MAX_VALUES]:  # DEBUG and PRINT: what each gave, as information at its line
        row = max(value["line"] - 1, 0)
        source = lines[row] if row < len(lines) else ""
        start = max(value["column"] - 1, 0)
        end = source.find(")", start) + 1 or len(source)
        found.append(lsp.Diagnostic(
            range=lsp.Range(start=lsp.Position(line=row, character=start), end=lsp.Position(line=row, character=end)),
            message=f"{value['kind']}: {value['text'].strip()}", source=NAME,
            severity=lsp.DiagnosticSeverity.Information))
    return found, result


MAX_VALUES = 500  # DEBUG and PRINT values shown in the editor (a loop may print thousands)


def hover_text(text: str, path: str, row: int, character: int, compiled: Any = None) -> str | None:
    from rbcnc.interp.codes import CODES
    from rbcnc.lang.diagnostics import CODES as DIAGNOSTICS

    lines = text.split("\n")
    if row >= len(lines):
        return None
    if lines[row].strip().upper().startswith("MATERIAL"):  # anywhere on the line, the name's quotes too
        quoted = re.search(r'"([^"]*)"', lines[row])
        if quoted:
            from rbcnc.jobs import listings

            try:
                (m,) = listings.materials(quoted.group(1))
            except listings.UnknownName:
                return "this material is not in the material library (`rbcnc materials` lists what is)"
            return (f"**{m['name']}**: E {m['modulus_gpa']:g} GPa, yield {m['yield_mpa']:g} MPa, hardening "
                    f"{m['hardening_mpa']:g} MPa\n\n{m['source']}")
    word = word_at(lines[row], character)
    if word is None:
        return None
    token = word[0].upper().replace(" ", "")
    feed = re.fullmatch(r"F([-+]?\d*\.?\d+)", token)
    if feed:
        return (f"**F{feed.group(1)}**: the feed rate, {float(feed.group(1)):g} mm/min (in/min after G20): how fast the "
                "profile runs through the rolls in a G1 or a cycle's passes; modal, it holds until the next F")
    code = re.fullmatch(r"([GM])0*(\d+)", token)
    if code:
        found = CODES.get((code.group(1), int(code.group(2))))
        if found is not None:
            words = " ".join(found.words) or "none"
            return f"**{found.name}** ({found.group}): {found.meaning}\n\nwords: {words}"
    if token in DIAGNOSTICS:
        severity, title = DIAGNOSTICS[token]
        return f"**{token}** ({severity}): {title}"
    if token.startswith("#<"):
        name = "".join(token[2:-1].split()).lower()
        sets = [(r, lines[r].strip()) for r, _, _, assigned in named_parameters(text).get(name, []) if assigned]
        if not sets:
            return f"**{token}** is never assigned in this program (reading it is E304 unless a caller sets it)"
        before = [item for item in sets if item[0] <= row] or sets
        shown = "\n".join(f"- line {r + 1}: `{t}`" for r, t in sets[:8])
        return f"**{token}**: at this line, as last set at line {before[-1][0] + 1}\n\n{shown}"
    if lines[row].strip().upper().startswith("SECTION"):
        from rbcnc.forming.materials import FormingError
        from rbcnc.forming.sections import parse_section

        try:
            section = parse_section(lines[row].strip()[len("SECTION"):].split("(")[0].split(";")[0])
        except FormingError:
            return None
        return (f"**SECTION {section.describe()}**: area {section.area:.1f} mm², I {section.inertia:,.0f} mm⁴, "
                f"neutral axis {section.centroid:.2f} mm from the inner face, depth {section.depth:g} mm\n\n"
                f"RADIUS INNER R is the centre line's R − {section.centroid:.2f}; RADIUS OUTER R is its "
                f"R + {section.depth - section.centroid:.2f}")
    if lines[row].strip().upper().startswith("RADIUS"):
        face = lines[row].strip()[len("RADIUS"):].split("(")[0].split(";")[0].strip().upper()
        said = {"INNER": "the inner face of the bend (nearest its centre)", "CENTRE": "the centre line (the neutral axis)",
                "CENTER": "the centre line (the neutral axis)", "OUTER": "the outer face of the bend"}.get(face)
        if said:
            return (f"**RADIUS {face}**: the radius words of the cycles after it (R, and G72's C and H) measure "
                    f"{said}, until the next RADIUS")
    if token[:1] in ("R", "C", "H") and compiled is not None:  # a radius word, or a chord or rise
        for index, why in sorted(compiled.explanations.items()):
            op = compiled.ops[index]
            if op.line == row + 1:
                low, high = compiled.curve.reachable(compiled.setup.tolerance) if compiled.curve else (None, None)
                reach = f"\n\nreachable: R{low:.0f} … R{high:.0f}" if low else ""
                spread = why.spread()
                expect = "" if spread is None else (f"\n\nexpect R{why.radius:.6g} ± {spread['spread_mm']:.1f} mm "
                                                    f"(1 σ: {spread['spread']['fit_basis']} and the yield scatter)")
                return (f"**{why.what}**: R{why.radius:g} at the centre line → d {why.feed:.3f} mm [{why.regime}] "
                        f"{why.fit}{expect}\n\n"
                        f"curve: {why.curve}; side roll {why.side_roll_force_kn:.2f} kN, drive "
                        f"{why.drive_torque_nm:.0f} N·m{reach}")
    return None


def subroutines(text: str) -> dict[str, list[tuple[int, int, int, bool]]]:
    """name -> [(line, start, end, is the definition)] of every O<name> word."""
    found: dict[str, list[tuple[int, int, int, bool]]] = {}
    for row, line in enumerate(text.split("\n")):
        for match in re.finditer(r"O<([^>]*)>\s*(\w+)?", line, re.I):
            name = "".join(match.group(1).split()).lower()
            keyword = (match.group(2) or "").lower()
            found.setdefault(name, []).append((row, match.start(), match.start() + len(match.group(0).split()[0]),
                                               keyword == "sub"))
    return found


def named_parameters(text: str) -> dict[str, list[tuple[int, int, int, bool]]]:
    """name -> [(line, start, end, is an assignment to it)] of every #<name>."""
    found: dict[str, list[tuple[int, int, int, bool]]] = {}
    for row, line in enumerate(text.split("\n")):
        # comments are blanked, but for DEBUG and PRINT, whose parameters are the program's (their values shown)
        code = re.sub(r"\([^)]*\)|;.*$", lambda m: m.group(0) if re.match(r"\(\s*(DEBUG|PRINT)\s*,", m.group(0), re.I)
                      else " " * len(m.group(0)), line)
        for match in re.finditer(r"#\s*<([^>]*)>(\s*=)?", code):
            name = "".join(match.group(1).split()).lower()
            assigned = match.group(2) is not None and re.fullmatch(r"\s*(/\s*)?(N\s*\d+\s*)?",
                                                                    code[: match.start()]) is not None
            end = match.start() + len(match.group(0).rstrip("= \t"))
            found.setdefault(name, []).append((row, match.start(), end, assigned))
    return found


def labels(text: str) -> dict[str, list[tuple[int, int, int, bool]]]:
    """A numbered O-word label -> its words; the opening word (if/while/do/repeat) is the definition."""
    found: dict[str, list[tuple[int, int, int, bool]]] = {}
    for row, line in enumerate(text.split("\n")):
        for match in re.finditer(r"\bO\s*(\d+)\s*(\w+)?", line, re.I):
            keyword = (match.group(2) or "").lower()
            found.setdefault(match.group(1), []).append(
                (row, match.start(), match.start() + len(match.group(0).split()[0]),
                 keyword in ("if", "while", "do", "repeat", "sub")))
    return found


WORD_MEANINGS = {"R": "radius (mm)", "Q": "passes (G72), straight edge (G71)", "L": "length (mm)", "A": "sweep (degrees)",
                 "C": "chord (mm)", "H": "rise over the chord (mm)", "K": "the radius it ends at (mm)",
                 "E": "which end: E1 leading, E2 trailing", "P": "force (kN), dwell (s) or subprogram",
                 "F": "feed rate (mm/min)", "Z": "profile travel (mm)", "X1": "left side roll (mm)",
                 "X2": "right side roll (mm)", "U": "lower roll opening (mm)"}


def completions_at(text: str, before: str) -> list[lsp.CompletionItem] | None:
    """What fits where the cursor stands (``before``: its line up to the cursor): a named parameter after
    ``#<``, a section's kind or its dimensions on a SECTION line, a face after RADIUS, a code's words after the
    code; None where anything may come (completions)."""
    from rbcnc.forming.sections import KINDS
    from rbcnc.interp.codes import CODES
    from rbcnc.jobs import listings

    if ";" in before or before.count("(") > before.count(")"):
        return []  # inside a comment
    code = re.sub(r"\([^)]*\)", " ", before)  # the closed comments before the cursor say nothing of the words
    if re.search(r"#\s*<[^>]*$", code):
        names = dict.fromkeys(m.group(1).strip() for m in re.finditer(r"#\s*<([^>]*)>", text))
        return [lsp.CompletionItem(label=name, kind=lsp.CompletionItemKind.Variable, detail="named parameter",
                                   insert_text=name + ">") for name in names if name]
    setup = re.match(r"\s*(?:N\d+\s+)?(SECTION|RADIUS)\b\s*(\w*)?", code, re.I)
    if setup:
        if setup.group(1).upper() == "RADIUS":
            return [lsp.CompletionItem(label=face, kind=lsp.CompletionItemKind.EnumMember, detail=what)
                    for face, what in (("INNER", "radii on the inner face of the bend"),
                                       ("CENTRE", "radii on the centre line (the default)"),
                                       ("OUTER", "radii on the outer face"))]
        kind = (setup.group(2) or "").upper()
        if kind in KINDS and re.search(r"\s$", code):
            given = {m.group(1).upper() for m in re.finditer(r"(\w+)\s*=", code)}
            return [lsp.CompletionItem(label=f"{name}=", kind=lsp.CompletionItemKind.Field,
                                       detail=listings.DIMENSIONS[name]) for name in KINDS[kind] if name not in given]
        return [lsp.CompletionItem(label=name, kind=lsp.CompletionItemKind.EnumMember, detail=example)
                for name, example in listings.SECTION_EXAMPLES.items()]
    found = [CODES.get((letter.upper(), int(number))) for letter, number in re.findall(r"\b([GM])\s*(\d+)\b", code)]
    codes = [c for c in found if c is not None]
    if codes and re.search(r"\s$", code):
        upper = code.upper()
        used = {m.group(1) for m in re.finditer(r"(?<![A-Z0-9])([A-FH-LN-Z])\s*[-+.\d\[#]", upper)}
        used |= {m.group(1) for m in re.finditer(r"(X[12])\s*=", upper)}
        words = dict.fromkeys(word for c in codes
                              for word in c.words + (("F",) if c.group in ("motion", "cycle") else ()))
        return [lsp.CompletionItem(label=word + ("=" if len(word) > 1 else ""), kind=lsp.CompletionItemKind.Field,
                                   detail=WORD_MEANINGS.get(word, "")) for word in words if word not in used]
    return None


def completions(text: str) -> list[lsp.CompletionItem]:
    from rbcnc.interp.codes import TABLE
    from rbcnc.jobs import listings
    from rbcnc.lang.parser import SETUP_KEYWORDS

    items = [lsp.CompletionItem(label=code.name, kind=lsp.CompletionItemKind.Keyword, detail=code.meaning)
             for code in TABLE]
    items += [lsp.CompletionItem(label=k, kind=lsp.CompletionItemKind.Keyword, detail="setup statement")
              for k in SETUP_KEYWORDS]
    items += [lsp.CompletionItem(label=f'"{m}"', kind=lsp.CompletionItemKind.Value, detail="material")
              for m in listings.material_names()]
    items += [lsp.CompletionItem(label=s["example"][len("SECTION "):], kind=lsp.CompletionItemKind.Value,
                                 detail="section") for s in listings.sections()]
    names = dict.fromkeys(m.group(0) for m in re.finditer(r"#<[^>]*>", text))
    items += [lsp.CompletionItem(label=n, kind=lsp.CompletionItemKind.Variable, detail="named parameter")
              for n in names]
    return items


SETTLE = 0.0  # s a change waits for the next before it is checked (the running check coalesces the rest)


def build_server() -> Any:
    import asyncio
    import json
    import sys
    from concurrent.futures import ThreadPoolExecutor

    from pygls.exceptions import (
        FeatureNotificationError,
        JsonRpcInvalidParams,
        JsonRpcMethodNotFound,
        JsonRpcServerNotInitialized,
    )
    from pygls.lsp.server import LanguageServer

    class Server(LanguageServer):
        exit_code = 1  # the stream ended without exit: as an exit without shutdown
        initialized = False  # an initialize request has been answered (LSP: until then every request is refused)
        shut_down = False  # a shutdown request has been answered: exit is then a clean exit (0)

        def report_server_error(self, error: Exception, source: Any) -> None:
            if isinstance(error, json.JSONDecodeError):  # the framing is lost: nothing after it can be trusted
                sys.stderr.write(f"rbcnc lsp: a message could not be read ({error.msg}: a bad Content-Length, or a "
                                 "body that is not JSON); exiting so that the editor starts a fresh server\n")
                sys.stderr.flush()
                os._exit(1)
            if isinstance(error, (JsonRpcServerNotInitialized, JsonRpcMethodNotFound, JsonRpcInvalidParams)):
                return  # answered with its error code, as the protocol says: nothing went wrong here
            if source is FeatureNotificationError:  # (a didChange of a document never opened, say): no answer is
                sys.stderr.write(f"rbcnc lsp: a notification was passed over ({type(error).__name__}: "
                                 f"{str(error)[:200]})\n")  # due, and no message box for the editor's own slip
                return
            sys.stderr.write(f"rbcnc lsp: {type(error).__name__}: {error}\n")
            super().report_server_error(error, source)

    import logging

    logging.getLogger("pygls").setLevel(logging.CRITICAL)  # its tracebacks and warnings: said above, in words
    server = Server(NAME, _version())

    def request(method: str) -> Any:
        """``server.feature`` for a request: one before ``initialize`` is answered ServerNotInitialized (-32002),
        as the protocol says, by raising pygls' own exception for it (pygls answers a handler's JsonRpcException
        as that error)."""
        register = server.feature(method)

        def decorate(handler: Any) -> Any:
            def guarded(params: Any) -> Any:
                if not server.initialized:
                    raise JsonRpcServerNotInitialized()
                return handler(params)

            guarded.__name__ = handler.__name__
            guarded.__doc__ = handler.__doc__
            register(guarded)
            return handler

        return decorate

    @server.feature(lsp.INITIALIZE)
    def on_initialize(_params: Any) -> None:
        server.initialized = True

    @server.feature(lsp.SHUTDOWN)
    def on_shutdown(_params: Any) -> None:
        server.shut_down = True
    compiled: dict[str, Any] = {}  # uri -> the newest compile (its version may be behind the text's)

    def document(uri: str) -> Any:
        """An open document (one never opened is empty: nothing is read from disk, nothing fails)."""
        from pygls.workspace import TextDocument

        return server.workspace.text_documents.get(uri) or TextDocument(uri, source="")

    # Positions: the checker counts code points; the client counts in the encoding the server announced
    # (UTF-16 unless it offered another), so an emoji in a comment moves nothing.
    def to_client(lines: list[str], found: lsp.Range) -> lsp.Range:
        return server.workspace.position_codec.range_to_client_units(lines, found)

    def from_client(lines: list[str], position: lsp.Position) -> tuple[int, int]:
        at = server.workspace.position_codec.position_from_client_units(lines, position)
        return at.line, at.character

    def locations(uri: str, ranges: list[lsp.Range]) -> list[lsp.Location]:
        lines = document(uri).source.split("\n")
        return [lsp.Location(uri=uri, range=to_client(lines, found)) for found in ranges]
    worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rbcnc-lsp-check")
    timers: dict[str, asyncio.TimerHandle] = {}
    running: set[str] = set()
    changed: set[str] = set()  # changed while being checked: checked again when that check ends

    def start(uri: str) -> None:
        timers.pop(uri, None)
        if uri in running:
            changed.add(uri)
            return
        opened = server.workspace.text_documents.get(uri)
        if opened is None:  # closed meanwhile
            return
        running.add(uri)
        loop = asyncio.get_running_loop()
        text, version = opened.source, opened.version
        previous = compiled.get(uri)

        def work() -> None:
            try:
                found = check(text, _path(uri), previous)
            except Exception as exc:  # noqa: BLE001 - a bug in a check must not end the server
                found = ([lsp.Diagnostic(range=_range(0, 0, 1), message=f"internal error: {type(exc).__name__}: "
                                         f"{exc} (this is a bug; please report it)", source=NAME)], None)
            rows = text.split("\n")
            for diagnostic in found[0]:
                diagnostic.range = to_client(rows, diagnostic.range)
            loop.call_soon_threadsafe(finished, uri, version, *found)

        worker.submit(work)

    def finished(uri: str, version: int | None, diagnostics: list[lsp.Diagnostic], result: Any) -> None:
        running.discard(uri)
        if result is not None:
            compiled[uri] = result
        opened = server.workspace.text_documents.get(uri)
        if opened is None:
            return
        now = opened.version
        if now == version:
            server.text_document_publish_diagnostics(
                lsp.PublishDiagnosticsParams(uri=uri, version=version, diagnostics=diagnostics))
        if uri in changed or now != version:
            changed.discard(uri)
            start(uri)

    def later(uri: str) -> None:
        pending = timers.pop(uri, None)
        if pending is not None:
            pending.cancel()
        timers[uri] = asyncio.get_running_loop().call_later(SETTLE, start, uri)

    @server.feature(lsp.EXIT)
    def on_exit(_params: Any) -> None:  # the protocol's exit code: 0 after shutdown, 1 without (pygls' own is lost)
        server.exit_code = 0 if server.shut_down else 1

    @server.feature(lsp.TEXT_DOCUMENT_DID_OPEN)
    def did_open(params: lsp.DidOpenTextDocumentParams) -> None:
        start(params.text_document.uri)  # the first answer at once

    @server.feature(lsp.TEXT_DOCUMENT_DID_CHANGE)
    def did_change(params: lsp.DidChangeTextDocumentParams) -> None:
        later(params.text_document.uri)

    @server.feature(lsp.TEXT_DOCUMENT_DID_SAVE)
    def did_save(params: lsp.DidSaveTextDocumentParams) -> None:
        later(params.text_document.uri)

    @server.feature(lsp.TEXT_DOCUMENT_DID_CLOSE)
    def did_close(params: lsp.DidCloseTextDocumentParams) -> None:
        compiled.pop(params.text_document.uri, None)  # its compile and checkpoints: the next open checks afresh

    @request(lsp.TEXT_DOCUMENT_HOVER)
    def hover(params: lsp.HoverParams) -> lsp.Hover | None:
        uri = params.text_document.uri
        source = document(uri).source
        row, character = from_client(source.split("\n"), params.position)
        text = hover_text(source, _path(uri), row, character, compiled.get(uri))
        if text is None:
            return None
        return lsp.Hover(contents=lsp.MarkupContent(kind=lsp.MarkupKind.Markdown, value=text))

    def _sub_at(params: Any) -> tuple[str, list[tuple[int, int, int, bool]]] | None:
        """The symbol under the cursor — a subroutine, a numbered label, a named parameter — and its uses."""
        opened = document(params.text_document.uri)
        lines = opened.source.split("\n")
        row, character = from_client(lines, params.position)
        if row >= len(lines):
            return None
        line = lines[row]
        word = word_at(line, character)
        if word is None:
            return None
        token = word[0]
        if token.upper().startswith("O<"):
            name = "".join(token[2:-1].split()).lower()
            return name, subroutines(opened.source).get(name, [])
        if token.startswith("#<"):
            name = "".join(token[2:-1].split()).lower()
            return name, named_parameters(opened.source).get(name, [])
        label = re.fullmatch(r"O\s*(\d+)", token, re.I)
        if label:
            return label.group(1), labels(opened.source).get(label.group(1), [])
        return None

    @request(lsp.TEXT_DOCUMENT_DEFINITION)
    def definition(params: lsp.DefinitionParams) -> list[lsp.Location]:
        found = _sub_at(params)
        if found is None:
            return []
        return locations(params.text_document.uri, [_range(row, a, b) for row, a, b, is_def in found[1] if is_def])

    @request(lsp.TEXT_DOCUMENT_REFERENCES)
    def references(params: lsp.ReferenceParams) -> list[lsp.Location]:
        found = _sub_at(params)
        if found is None:
            return []
        return locations(params.text_document.uri, [_range(row, a, b) for row, a, b, _ in found[1]])

    @request(lsp.TEXT_DOCUMENT_RENAME)
    def rename(params: lsp.RenameParams) -> lsp.WorkspaceEdit | None:
        """A named parameter, a subroutine or a numbered label renamed at every use in the program; a new name
        that is not a name, that would move a parameter between local and global, or that is taken, is refused
        (InvalidParams, with the reason)."""
        found = _sub_at(params)
        if found is None:
            return None
        name, uses = found
        uri = params.text_document.uri
        source = document(uri).source
        lines = source.split("\n")
        row, character = from_client(lines, params.position)
        token = (word_at(lines[row], character) or ("",))[0] if row < len(lines) else ""
        new = "".join(params.new_name.split())
        for prefix in ("#<", "O<", "o<"):
            if new.startswith(prefix) and new.endswith(">"):
                new = new[2:-1]
        if token.startswith("#<") or token.upper().startswith("O<"):
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", new):
                raise JsonRpcInvalidParams(f"{params.new_name!r} is not a name: letters, digits and _, "
                                           "not starting with a digit")
            new = new.lower()
            if token.startswith("#<"):
                if name.startswith("_") != new.startswith("_"):
                    raise JsonRpcInvalidParams(f"#<{name}> is {'global' if name.startswith('_') else 'local'}: "
                                               "a name starting with _ is global, so the new name must "
                                               + ("start with _" if name.startswith("_") else "not start with _"))
                taken = named_parameters(source)
                shown = f"#<{new}>"
            else:
                taken = subroutines(source)
                shown = f"O<{new}>"
        else:
            if not new.isdigit():
                raise JsonRpcInvalidParams(f"{params.new_name!r}: a numbered label is a whole number")
            new = str(int(new))
            taken = labels(source)
            shown = f"O{new}"
        if new != name and new in taken:
            raise JsonRpcInvalidParams(f"{shown} is already used in this program: renaming would join the two")
        edits = [lsp.TextEdit(range=to_client(lines, _range(line, a, b)), new_text=shown) for line, a, b, _ in uses]
        return lsp.WorkspaceEdit(changes={uri: edits})

    @request(lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
    def symbols(params: lsp.DocumentSymbolParams) -> list[lsp.DocumentSymbol]:
        opened = document(params.text_document.uri)
        out = []
        for name, uses in subroutines(opened.source).items():
            for row, a, b, is_def in uses:
                if is_def:
                    out.append(lsp.DocumentSymbol(name=f"O<{name}>", kind=lsp.SymbolKind.Function,
                                                  range=_range(row, a, b), selection_range=_range(row, a, b)))
        for row, line in enumerate(opened.source.split("\n")):
            cycle = re.search(r"\bG\s*7\s*[012]\b[^(;]*", line, re.I)
            if cycle:
                out.append(lsp.DocumentSymbol(name=" ".join(cycle.group(0).split()).upper(), kind=lsp.SymbolKind.Event,
                                              range=_range(row, cycle.start(), cycle.end()),
                                              selection_range=_range(row, cycle.start(), cycle.end())))
        return out

    @request(lsp.TEXT_DOCUMENT_COMPLETION)
    def complete(params: lsp.CompletionParams) -> lsp.CompletionList:
        opened = document(params.text_document.uri)
        lines = opened.source.split("\n")
        row, character = from_client(lines, params.position)
        before = lines[row][:character] if row < len(lines) else ""
        fitting = completions_at(opened.source, before)
        return lsp.CompletionList(is_incomplete=False,
                                  items=completions(opened.source) if fitting is None else fitting)

    @request(lsp.TEXT_DOCUMENT_FORMATTING)
    def formatting(params: lsp.DocumentFormattingParams) -> list[lsp.TextEdit]:
        from rbcnc.editor.fmt import format_text

        opened = document(params.text_document.uri)
        source = opened.source
        formatted = format_text(source)
        if formatted == source:
            return []
        rows = source.split("\n")
        return [lsp.TextEdit(range=lsp.Range(start=lsp.Position(line=0, character=0),
                                             end=lsp.Position(line=len(rows), character=0)), new_text=formatted)]

    @request(lsp.TEXT_DOCUMENT_RANGE_FORMATTING)
    def range_formatting(params: lsp.DocumentRangeFormattingParams) -> list[lsp.TextEdit]:
        """The lines of the range in the canonical layout (indentation and alignment from the whole program)."""
        from rbcnc.editor.fmt import format_text

        opened = document(params.text_document.uri)
        rows = opened.source.split("\n")
        formatted = format_text(opened.source).split("\n")
        if len(formatted) != len(rows):
            return []
        first, last = params.range.start.line, min(params.range.end.line, len(rows) - 1)
        return [lsp.TextEdit(range=lsp.Range(start=lsp.Position(line=row, character=0),
                                             end=lsp.Position(line=row, character=len(rows[row]))),
                             new_text=formatted[row]) for row in range(first, last + 1) if formatted[row] != rows[row]]

    @request(lsp.TEXT_DOCUMENT_CODE_ACTION)
    def code_actions(params: lsp.CodeActionParams) -> list[lsp.CodeAction]:
        actions = []
        opened = document(params.text_document.uri)
        rows = opened.source.split("\n")
        for diag in params.context.diagnostics:
            if diag.code == "E409" and diag.range.start.line < len(rows):  # G1 with no feed rate: give it one
                row = diag.range.start.line
                code_end = len(re.split(r"\(|;", rows[row])[0].rstrip())
                actions.append(lsp.CodeAction(
                    title="Give this G1 a feed rate (F1000 mm/min)", kind=lsp.CodeActionKind.QuickFix,
                    diagnostics=[diag], edit=lsp.WorkspaceEdit(changes={params.text_document.uri: [lsp.TextEdit(
                        range=_range(row, code_end, code_end), new_text=" F1000")]})))
                continue
            written = re.search(r"write: (.+?)(?: \(|\n|$)", diag.message)  # a slip's hint: the line as it should read
            if written and diag.range.start.line < len(rows):
                row = diag.range.start.line
                code_end = len(re.split(r"\(|;", rows[row])[0].rstrip())
                indent = len(rows[row]) - len(rows[row].lstrip())
                actions.append(lsp.CodeAction(
                    title=f"Write {written.group(1).strip()}", kind=lsp.CodeActionKind.QuickFix, diagnostics=[diag],
                    edit=lsp.WorkspaceEdit(changes={params.text_document.uri: [lsp.TextEdit(
                        range=_range(row, indent, max(code_end, indent)), new_text=written.group(1).strip())]})))
                continue
            mean = _MEAN.search(diag.message)
            if not mean or diag.range.end.character - diag.range.start.character <= 1:
                continue  # a fix needs the word it replaces
            for choice in re.split(r", | or ", mean.group(1)):
                actions.append(lsp.CodeAction(
                    title=f"Change to {choice}", kind=lsp.CodeActionKind.QuickFix, diagnostics=[diag],
                    edit=lsp.WorkspaceEdit(changes={params.text_document.uri: [
                        lsp.TextEdit(range=diag.range, new_text=_replacement(choice))]})))
        return actions

    return server


def _replacement(choice: str) -> str:
    return choice[:-1] if choice.endswith("=") else choice


def _range(row: int, start: int, end: int) -> lsp.Range:
    return lsp.Range(start=lsp.Position(line=row, character=start), end=lsp.Position(line=row, character=end))


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rbcnc")
    except PackageNotFoundError:
        return "0"


def main() -> None:
    import sys

    os.environ.setdefault("RBCNC_LSP", "1")
    from .frames import FramedInput

    server = build_server()
    server.start_io(stdin=FramedInput(sys.stdin.buffer))  # (any stream with readline and read, as pygls reads one)
    sys.exit(server.exit_code)

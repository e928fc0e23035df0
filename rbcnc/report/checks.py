"""Rendering check results: text (rich) for people; JSON, JUnit, GitHub for machines."""

from __future__ import annotations

import json

from rbcnc.canon import printed
from rbcnc.interp.compile import Compiled
from rbcnc.lang.diagnostics import Diagnostic


def summary(results: list[Compiled]) -> tuple[int, int]:
    return sum(r.errors for r in results), sum(r.warnings for r in results)


MAX_TEXT = 200  # diagnostics printed per file in text; the rest are counted by code

_CONTROL = {c: "?" for c in [*range(0, 9), *range(10, 32), 127, *range(128, 160)]}


def _clean(text: str) -> str:
    """Text from a program, safe for a terminal: control characters become '?'."""
    return text.translate(_CONTROL)


class _Styles:
    """ANSI styles when the console shows colour, nothing otherwise (rich decides which)."""

    def __init__(self, console) -> None:
        on = bool(console.is_terminal and console.color_system and not console.no_color)
        codes = {"bold": "1", "red": "1;31", "yellow": "1;33", "green": "1;32", "dim": "2", "cyan": "36"}
        self.styles = {name: (f"\x1b[{code}m", "\x1b[0m") if on else ("", "") for name, code in codes.items()}

    def __call__(self, name: str, text: str) -> str:
        start, end = self.styles[name]
        return f"{start}{text}{end}"


def render_text(results: list[Compiled], console, limit: int = MAX_TEXT, strict: bool = False) -> None:
    """Diagnostics as compilers print them: ``file:line:col: severity CODE: message``, the
    source line with a caret, the hint and the call chain.  Built as plain strings and
    written at once (tens of thousands per second); at most ``limit`` per file (0: all)."""
    style = _Styles(console)
    out: list[str] = []
    for result in results:
        path = _clean(result.path)
        shown = result.diagnostics if not limit else result.diagnostics[:limit]
        lines = result.program.lines if result.program is not None else []
        for value in printed(result.ops):  # DEBUG and PRINT: what the program asked to see, in the order it ran
            where = f"{path}:{value['line']}:"
            out.append(f"{style('bold', where)} {style('cyan', value['kind'])} {_clean(value['text'])}")
        for diag in shown:
            colour = "red" if diag.is_error else "yellow"
            out.append(f"{style('bold', f'{path}:{diag.line}:{diag.column}:')} "
                       f"{style(colour, f'{diag.severity} {diag.code}')}: {_clean(diag.message)}")
            source = lines[diag.line - 1].rstrip("\r") if 1 <= diag.line <= len(lines) else None
            if source is not None and len(source) <= 400:
                gutter = f"{diag.line:>5} | "
                out.append(style("dim", gutter) + _clean(source.expandtabs(1)))
                out.append(style("dim", " " * (len(gutter) - 2) + "| ") + " " * (diag.column - 1) + style(colour, "^"))
            if diag.hint:
                out.append(f"      {style('cyan', 'hint:')} {_clean(diag.hint)}")
            for site in diag.call_chain:
                out.append("      " + style("dim", f"in {_clean(str(site))}"))
        rest = result.diagnostics[len(shown):]
        if rest:
            counts: dict[str, int] = {}
            for diag in rest:
                counts[diag.code] = counts.get(diag.code, 0) + 1
            listed = ", ".join(f"{code} ×{count}" for code, count in sorted(counts.items()))
            out.append(f"{path}: {len(rest)} more not shown ({listed}); --max-diagnostics 0 shows them all")
    errors, warnings = summary(results)
    files = len(results)
    noun = "file" if files == 1 else "files"
    if errors:
        out.append(f"{style('red', f'{errors} error(s)')}, {warnings} warning(s) in {files} {noun}")
    elif warnings and strict:
        out.append(f"{style('red', f'{warnings} warning(s)')} in {files} {noun}, no errors: failing under --strict")
    elif warnings:
        out.append(f"{style('yellow', f'{warnings} warning(s)')} in {files} {noun}, no errors")
    else:
        out.append(f"{style('green', 'ok')}: {files} {noun}, no problems")
    console.file.write("\n".join(out) + "\n")
    console.file.flush()


def render_json(results: list[Compiled]) -> str:
    errors, warnings = summary(results)
    return json.dumps(
        {
            "files": [{"path": r.path, "diagnostics": [d.to_json() for d in r.diagnostics], "values": printed(r.ops)}
                      for r in results],
            "errors": errors,
            "warnings": warnings,
        },
        indent=2,
    )


def _describe(diag: Diagnostic) -> str:
    text = f"{diag.line}:{diag.column}: {diag.code} {diag.message}"
    if diag.hint:
        text += f"\nhint: {diag.hint}"
    for site in diag.call_chain:
        text += f"\nin {site}"
    return text


def render_junit(results: list[Compiled], strict: bool = False) -> str:
    from xml.etree import ElementTree

    errors, _ = summary(results)
    suites = ElementTree.Element("testsuites")
    suite = ElementTree.SubElement(suites, "testsuite", name="rbcnc check", tests=str(len(results)))
    failures = 0
    for result in results:
        case = ElementTree.SubElement(suite, "testcase", classname="rbcnc.check", name=result.path)
        for diag in result.diagnostics:
            if diag.is_error or strict:
                failures += 1
                failure = ElementTree.SubElement(
                    case, "failure", message=f"{diag.code}: {diag.message}", type=diag.code
                )
                failure.text = _describe(diag)
        warnings = [d for d in result.diagnostics if not d.is_error]
        if warnings and not strict:
            out = ElementTree.SubElement(case, "system-out")
            out.text = "\n".join(_describe(d) for d in warnings)
    suite.set("failures", str(failures))
    suite.set("errors", "0")
    suites.set("tests", str(len(results)))
    suites.set("failures", str(failures))
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(suites, encoding="unicode")


def _gh_data(text: str) -> str:
    return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _gh_property(text: str) -> str:
    return _gh_data(text).replace(":", "%3A").replace(",", "%2C")


def render_github(results: list[Compiled]) -> str:
    lines = []
    for result in results:
        for diag in result.diagnostics:
            kind = "error" if diag.is_error else "warning"
            message = diag.message + (f" (hint: {diag.hint})" if diag.hint else "")
            lines.append(
                f"::{kind} file={_gh_property(result.path)},line={diag.line},col={diag.column},"
                f"title={_gh_property(diag.code)}::{_gh_data(message)}"
            )
    return "\n".join(lines)


def _number(value) -> str:
    return f"{value:.3f}" if isinstance(value, (int, float)) and not isinstance(value, bool) else "?"


def _print_columns(console, heads: tuple[str, ...], rows: list[tuple[str, ...]], right=()) -> None:
    """Rows as aligned plain-text columns, written at once: linear in the rows (a rich Table laid out a 30 MB
    journal's hundred thousand rows at about 8 s a megabyte)."""
    widths = [max([len(head)] + [len(row[i]) for row in rows]) for i, head in enumerate(heads)]

    def line(cells: tuple[str, ...]) -> str:
        return " │ ".join(cell.rjust(width) if i in right else cell.ljust(width)
                           for i, (cell, width) in enumerate(zip(cells, widths))).rstrip()

    out = [line(heads), "─┼─".join("─" * width for width in widths), *map(line, rows)]
    console.file.write("\n".join(out) + "\n")
    console.file.flush()


def render_journal(record, console) -> None:
    """A run journal for people: one row per event, and what it says about the part."""
    import datetime

    from rich.markup import escape

    start = record.start
    console.print(f"[bold]{escape(record.path)}[/bold]: {escape(str(start.get('program')))} "
                  f"(sha256 {str(start.get('sha256'))[:12]}…), {start.get('moves')} operations", soft_wrap=True)
    rows: list[tuple[str, ...]] = []
    sent_feeds = {}  # operation -> (axis, the feed the force loop sent): a done row says it beside the planned one
    for event in record.events:
        if event.get("event") == "adjusted" and isinstance(event.get("index"), int) \
                and isinstance(event.get("feed"), (int, float)) and isinstance(event.get("axis"), str):
            sent_feeds[event["index"]] = (event["axis"], float(event["feed"]))
    for event in record.events:
        kind = event.get("event", "?")
        when = event.get("t")
        stamp = datetime.datetime.fromtimestamp(when).strftime("%H:%M:%S.%f")[:-3] if isinstance(when, (int, float)) else ""
        if kind in ("sent", "done"):
            moved = sent_feeds.get(event.get("index")) if kind == "done" else None
            parts = []
            for axis, value in (event.get("axes") or {}).items():
                if not isinstance(value, (int, float)):
                    continue
                if moved is not None and moved[0] == axis and abs(moved[1] - value) > 5e-4:
                    parts.append(f"{axis}={moved[1]:.3f} (planned {value:.3f})")
                else:
                    parts.append(f"{axis}={value:.3f}")
            what = " ".join(parts) or event.get("kind", "")
        elif kind == "stopped":
            what = f"{event.get('reason')}; quick stop confirmed: {' '.join(event.get('quick_stop') or []) or 'none'}"
            if event.get("not_taken") or event.get("unconfirmed"):
                what += f"; NOT confirmed: {' '.join(map(str, event.get('unconfirmed') or event.get('not_taken')))}"
        elif kind == "fault_reset":
            what = f"{event.get('axis')}: {event.get('error')}"
        elif kind in ("start", "resume"):
            what = f"from operation {event.get('first', 0)} on {event.get('endpoint')}"
        elif kind == "adjust":  # the force loop's decision (forming/control.py)
            what = f"{event.get('axis')}: {str(event.get('reason'))[:200]}"
        elif kind == "adjusted":
            force = event.get("force_after_N")
            what = f"{event.get('axis')}={_number(event.get('feed'))} sent" + (
                f", reads {force / 1000:.3f} kN" if isinstance(force, (int, float)) else "")
        elif kind == "measured":
            radius = event.get("radius")
            what = (f"R{_number(radius)} by the {event.get('source')}" if isinstance(radius, (int, float))
                    else f"no radius ({event.get('source')})") + f", the pass aimed at R{_number(event.get('aim'))}"
        elif kind == "watchdog":
            armed = event.get("armed")
            what = f"armed {event.get('ms')} ms on " + (" ".join(map(str, armed)) if isinstance(armed, list) and armed
                                                          else "no drive")
        else:
            what = ""
        index = event.get("index")
        rows.append((stamp, str(kind), "" if index is None else str(index), str(event.get("line") or ""),
                     str(what)[:300]))
    _print_columns(console, ("time", "event", "op", "line", "what"), rows, right=(2, 3))
    if record.cut_line:
        console.print(f"[yellow]line {record.cut_line} is cut short[/yellow] (the run ended while writing it); "
                      "it is left out above", soft_wrap=True)
    if record.bad_lines:
        console.print(f"[yellow]lines {', '.join(map(str, record.bad_lines))} are not journal records[/yellow]", soft_wrap=True)
    if record.ended():
        console.print("the run ended normally", soft_wrap=True)
    elif record.finished():
        console.print("finished: every operation is done (the run ended before its end line was written); "
                      "nothing to resume", soft_wrap=True)
    else:
        console.print(f"not finished: operations before {record.next_index()} are done; a resume starts at "
                      f"operation {record.next_index()}", soft_wrap=True)

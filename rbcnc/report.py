"""Rendering check results: text (rich) for people; JSON, JUnit, GitHub for machines."""

from __future__ import annotations

import json

from rbcnc.interp.compile import Compiled
from rbcnc.lang.diagnostics import Diagnostic


def summary(results: list[Compiled]) -> tuple[int, int]:
    return sum(r.errors for r in results), sum(r.warnings for r in results)


def _source_line(result: Compiled, line: int) -> str | None:
    program = result.program
    if program is None or not 1 <= line <= len(program.lines):
        return None
    return program.lines[line - 1].rstrip("\r")


def render_text(results: list[Compiled], console) -> None:
    from rich.markup import escape

    for result in results:
        for diag in result.diagnostics:
            colour = "red" if diag.is_error else "yellow"
            console.print(
                f"[bold]{escape(result.path)}:{diag.line}:{diag.column}:[/bold] "
                f"[bold {colour}]{diag.severity} {diag.code}[/bold {colour}]: {escape(diag.message)}",
                soft_wrap=True,
            )
            source = _source_line(result, diag.line)
            if source is not None and len(source) <= 400:
                gutter = f"{diag.line:>5} | "
                shown = source.expandtabs(1)
                console.print(f"[dim]{gutter}[/dim]{escape(shown)}", soft_wrap=True)
                console.print(
                    f"[dim]{' ' * (len(gutter) - 2)}| [/dim]{' ' * (diag.column - 1)}[bold {colour}]^[/bold {colour}]",
                    soft_wrap=True,
                )
            if diag.hint:
                console.print(f"      [cyan]hint:[/cyan] {escape(diag.hint)}", soft_wrap=True)
            for site in diag.call_chain:
                console.print(f"      [dim]in {escape(str(site))}[/dim]", soft_wrap=True)
    errors, warnings = summary(results)
    files = len(results)
    noun = "file" if files == 1 else "files"
    if errors:
        console.print(
            f"[bold red]{errors} error(s)[/bold red], {warnings} warning(s) in {files} {noun}", soft_wrap=True
        )
    elif warnings:
        console.print(f"[bold yellow]{warnings} warning(s)[/bold yellow] in {files} {noun}, no errors", soft_wrap=True)
    else:
        console.print(f"[bold green]ok[/bold green]: {files} {noun}, no problems", soft_wrap=True)


def render_json(results: list[Compiled]) -> str:
    errors, warnings = summary(results)
    return json.dumps(
        {
            "files": [{"path": r.path, "diagnostics": [d.to_json() for d in r.diagnostics]} for r in results],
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


def render_journal(record, console) -> None:
    """A run journal for people: one row per event, and what it says about the part."""
    import datetime

    from rich.markup import escape
    from rich.table import Table

    start = record.start
    console.print(f"[bold]{escape(record.path)}[/bold]: {escape(str(start.get('program')))} "
                  f"(sha256 {str(start.get('sha256'))[:12]}…), {start.get('moves')} operations", soft_wrap=True)
    table = Table(show_edge=False)
    for column in ("time", "event", "op", "line", "what"):
        table.add_column(column, justify="right" if column in ("op", "line") else "left")
    for event in record.events:
        kind = event.get("event", "?")
        when = event.get("t")
        stamp = datetime.datetime.fromtimestamp(when).strftime("%H:%M:%S.%f")[:-3] if isinstance(when, (int, float)) else ""
        if kind in ("sent", "done"):
            what = " ".join(f"{axis}={value:.3f}" for axis, value in (event.get("axes") or {}).items()) or event.get("kind", "")
        elif kind == "stopped":
            what = f"{event.get('reason')}; quick stop: {' '.join(event.get('quick_stop') or []) or 'none'}"
        elif kind == "fault_reset":
            what = f"{event.get('axis')}: {event.get('error')}"
        elif kind in ("start", "resume"):
            what = f"from operation {event.get('first', 0)} on {event.get('endpoint')}"
        else:
            what = ""
        index = event.get("index")
        table.add_row(stamp, kind, "" if index is None else str(index), str(event.get("line") or ""), escape(str(what)))
    console.print(table)
    if record.cut_line:
        console.print(f"[yellow]line {record.cut_line} is cut short[/yellow] (the run ended while writing it); "
                      "it is left out above", soft_wrap=True)
    if record.bad_lines:
        console.print(f"[yellow]lines {', '.join(map(str, record.bad_lines))} are not journal records[/yellow]", soft_wrap=True)
    if record.ended():
        console.print("the run ended normally", soft_wrap=True)
    else:
        console.print(f"not finished: operations before {record.next_index()} are done; a resume starts at "
                      f"operation {record.next_index()}", soft_wrap=True)

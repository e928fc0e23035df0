"""The console's web application (Starlette): pages, actions and the live run.

Pages are rendered on the server (Jinja2, autoescaped: a program's text is
shown, never interpreted); the one script, ``console.js``, follows the live
run over Server-Sent Events and works the Continue and Stop buttons.  Every
asset ships in the package — nothing comes from a CDN.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import quote

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, RedirectResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from rbcnc.interp.interpreter import Options

from .folder import MAX_PROGRAM_BYTES, NotInFolder, ProgramFolder, inside, source_lines
from .security import LOOPBACK_NAMES, Gate, GateMiddleware
from .session import Refused, RunBusy, RunManager, errors_said
from .work import Busy, HeavyWork

HERE = os.path.dirname(os.path.abspath(__file__))
EVENTS_PER_SECOND = 20


@dataclass
class Settings:
    programs: str
    curves: str
    link: str | None = None  # modbus://HOST:PORT[/UNIT]; None: the simulated machine
    token: str = ""
    loopback: bool = True
    token_given: bool = False
    allowed_hosts: tuple[str, ...] | None = LOOPBACK_NAMES
    port: int = 8080
    physics: str = "plant"
    speedup: float = 1.0
    options: Options = field(default_factory=Options)


def machine_for(settings: Settings) -> tuple[ProgramFolder, RunManager]:
    """The programs folder and the machine's one run, which every face of the machine shares (the console's
    pages, its OPC UA server)."""
    folder = ProgramFolder(settings.programs, settings.curves)
    options = Options(curves_dir=folder.curves, max_work=settings.options.max_work, confine=folder.root,
                      max_iterations=settings.options.max_iterations)
    folder.options = options
    manager = RunManager(options, settings.physics, settings.speedup)

    def drives_watch() -> bool:
        current = manager.current
        return current is not None and current.active and current.where != "sim"

    folder.drives_watch = drives_watch
    return folder, manager


def create_app(settings: Settings, machine: tuple[ProgramFolder, RunManager] | None = None) -> Starlette:
    """The console for ``settings`` (also what the tests drive through an HTTP client)."""
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    folder, manager = machine or machine_for(settings)
    options = folder.options
    heavy = HeavyWork()  # checks, simulations, plots, fits: never in Stop's way (work.py)
    env = Environment(loader=FileSystemLoader(os.path.join(HERE, "templates")), autoescape=select_autoescape(["html"]))
    env.filters["mm"] = lambda value, digits=1: "—" if value is None else _shop(value, digits)
    env.filters["pct"] = lambda value: "—" if value is None else _signed(value)
    env.filters["local"] = lambda value: _local_time(value, None)[0] if value else ""  # a time as people read it
    gate = Gate(settings.token, settings.loopback and not settings.token_given, settings.allowed_hosts,
                f"rbcnc_token_{settings.port}")

    def page(request: Request, template: str, status: int = 200, **context: Any) -> HTMLResponse:
        body = env.get_template(template).render(
            request=request, token=settings.token, run=manager.current, where=_where(settings), **context)
        return HTMLResponse(body, status_code=status)

    def missing(request: Request, what: str) -> HTMLResponse:
        return page(request, "error.html", 404, title="Not found", message=f"{what} is not in the console's folders.")

    def refused(request: Request, message: str, status: int = 409, **more: Any) -> HTMLResponse:
        return page(request, "error.html", status, title="Refused", message=message, **more)

    def program_or_404(request: Request):
        name = request.path_params["name"]
        try:
            return name, folder.path(name)
        except NotInFolder:
            return name, None

    # ------------------------------------------------------------------ pages
    async def programs(request: Request) -> Response:
        rows, pending = folder.listing()
        return page(request, "programs.html", rows=rows, pending=pending, folder=settings.programs)

    async def program(request: Request) -> Response:
        name, path = program_or_404(request)
        if path is None:
            return missing(request, name)
        checked = await heavy.run(folder.check, name)
        compiled = checked.compiled
        lines = source_lines(path)
        marks: dict[int, list] = {}
        for diagnostic in compiled.diagnostics:
            marks.setdefault(diagnostic.line, []).append(diagnostic)
        journal = await heavy.run(_journal_summary, path)
        return page(request, "program.html", name=name, checked=checked, lines=lines, marks=marks,
                    radii=_radii(compiled), journal=journal, link=settings.link)

    async def verifiable(request: Request):
        """The program a verify URL names, checked (or the page that says why it cannot be verified)."""
        name, path = program_or_404(request)
        if path is None:
            return name, missing(request, name)
        checked = await heavy.run(folder.check, name)
        if checked.errors:
            return name, refused(request, f"{name} does not pass the checker: nothing to verify", 422)
        return name, checked

    verified: dict[str, tuple[Any, Any]] = {}  # program -> (its check, the simulated part of that check)

    def simulated(name: str, checked):
        """The verify page and its plot simulate a check once (again when the program or the store changes)."""
        found = verified.get(name)
        if found is None or found[0] is not checked:
            folder.large_waits(name, os.stat(folder.path(name)).st_size, "simulated")
            found = verified[name] = (checked, _simulate(checked.compiled, settings.physics))
        return found[1]

    async def verify_plot(request: Request) -> Response:
        name, checked = await verifiable(request)
        if isinstance(checked, Response):
            return checked
        svg = await heavy.run(lambda: _verify_svg(simulated(name, checked)))
        if svg is None:
            return refused(request, f"{name}: the simulated machine stopped before the part was finished", 422)
        return Response(svg, media_type="image/svg+xml", headers={"Cache-Control": "no-store"})

    live_pictures: dict[tuple[int, int], str] = {}  # (run, version) -> its picture: one drawing per change

    async def run_picture(request: Request) -> Response:
        """The part being bent, as the run stands (on the drives: from their own readings)."""
        from rbcnc.console.session import so_far
        from rbcnc.jobs import runs

        current = manager.current
        if current is None or current.compiled is None:
            return refused(request, "no run to draw", 404)
        key = (current.number, current.version)
        svg = live_pictures.get(key)
        if svg is None:
            def draw() -> str | None:
                part = so_far(current, settings.physics)
                if part is None:
                    return None
                where = "the simulated machine" if current.where == "sim" else "the drives' readings"
                said = "as bent" if current.state == "done" else "as bent so far"
                return runs.live_svg(current.compiled, part, f"{current.program}: {said} ({where})")

            svg = await heavy.run(draw)
            if svg is None:
                return refused(request, "this run bends nothing to draw", 404)
            live_pictures.clear()
            live_pictures[key] = svg
        return Response(svg, media_type="image/svg+xml", headers={"Cache-Control": "no-store"})

    async def verify(request: Request) -> Response:
        name, checked = await verifiable(request)
        if isinstance(checked, Response):
            return checked
        outcome = await heavy.run(simulated, name, checked)
        return page(request, "verify.html", name=name, outcome=outcome, physics=settings.physics)

    async def history(request: Request) -> Response:
        name, path = program_or_404(request)
        if path is None:
            return missing(request, name)
        rows = await heavy.run(_history, path, folder.store)
        checked = await heavy.run(folder.check, name)
        setup = checked.compiled.setup if checked is not None and checked.compiled is not None else None
        tolerance = setup.tolerance if setup is not None else 1.0
        return page(request, "history.html", name=name, rows=rows, tolerance=tolerance,
                    today=_today(rows, tolerance))

    async def journal_page(request: Request) -> Response:
        name, path = program_or_404(request)
        if path is None:
            return missing(request, name)
        return page(request, "journal.html", name=name, journal=await heavy.run(_journal_summary, path, True),
                    link=settings.link)

    async def shown_curve(request: Request) -> tuple[str, dict | Response, str | None]:
        """The curve a URL names, as ``curve show`` gives it (or the page that says why not)."""
        from rbcnc.forming.materials import FormingError
        from rbcnc.jobs import curves as curve_tools
        from rbcnc.store.postgres import NoSuchCurve

        name = request.path_params["name"]
        try:
            ref = folder.store.ref(name)
            return name, await heavy.run(curve_tools.show, ref), ref
        except (NotInFolder, NoSuchCurve):
            return name, missing(request, name), None
        except FormingError as exc:
            return name, refused(request, str(exc), 422), None

    async def curve_page(request: Request) -> Response:
        name, shown, _ = await shown_curve(request)
        if isinstance(shown, Response):
            return shown
        nxt = None
        program_name = request.query_params.get("program")
        if program_name:
            try:
                nxt = _radii((await heavy.run(folder.check, program_name)).compiled)
            except NotInFolder:
                program_name = None
        return page(request, "curve.html", name=name, curve=shown, next_feeds=nxt, program=program_name)

    async def curve_plot(request: Request) -> Response:
        from rbcnc.jobs import curves as curve_tools
        from rbcnc.report import figures

        _, shown, ref = await shown_curve(request)
        if isinstance(shown, Response) or ref is None:
            return shown if isinstance(shown, Response) else missing(request, "the curve")
        svg = await heavy.run(lambda: figures.render(curve_tools.curve_figure(ref), "svg"))
        return Response(svg, media_type="image/svg+xml", headers={"Cache-Control": "no-store"})

    async def run_page(request: Request) -> Response:
        current = manager.current
        return page(request, "run.html", current=current, state=current.snapshot() if current else None,
                    link=settings.link)

    async def run_state(request: Request) -> Response:
        current = manager.current
        return JSONResponse(current.snapshot() if current else {"state": "idle"})

    async def run_events(request: Request) -> Response:
        current = manager.current
        if current is None:
            return JSONResponse({"state": "idle"}, status_code=404)

        async def stream():  # on the loop, no thread a stream: open streams never hold up Stop or a hold
            seen, quiet = -1, 0
            while True:
                version = current.version
                if version != seen:
                    seen, quiet = version, 0
                    yield f"data: {json.dumps(current.snapshot())}\n\n"
                    if not current.active:
                        yield "event: end\ndata: {}\n\n"
                        return
                elif quiet >= EVENTS_PER_SECOND:
                    quiet = 0
                    yield ": still here\n\n"  # keeps proxies from closing an idle stream
                quiet += 1
                if await request.is_disconnected():
                    return
                await asyncio.sleep(1.0 / EVENTS_PER_SECOND)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})

    # ------------------------------------------------------------------ actions
    async def start_run(request: Request) -> Response:
        name, path = program_or_404(request)
        if path is None:
            return missing(request, name)
        form = await request.form()
        checked = await heavy.run(folder.check, name)
        try:  # the one start path of the machine (the OPC UA server's Start takes it too)
            await asyncio.to_thread(manager.start_checked, name, path, checked, settings.link,
                                    form.get("on", "sim") == "link", form.get("reset_faults") == "1",
                                    form.get("measure") == "ask")
        except Refused as exc:
            return refused(request, str(exc), exc.status)
        return RedirectResponse("/run", status_code=303)

    async def resume(request: Request) -> Response:
        name, path = program_or_404(request)
        if path is None:
            return missing(request, name)
        if settings.link is None:
            return refused(request, "this console has no drive link (start it with --link URL)", 400)
        form = await request.form()
        from rbcnc.jobs import linked

        journal = linked.default_journal(path)
        if not os.path.exists(journal):
            return refused(request, f"{name} has no journal to resume from", 404)
        try:
            await asyncio.to_thread(manager.start_link, name, path, settings.link, journal,
                                    form.get("reset_faults") == "1", form.get("measure") == "ask")
        except RunBusy as exc:
            return refused(request, str(exc))
        except linked.SetupError as exc:
            return refused(request, str(exc), 422)
        return RedirectResponse("/run", status_code=303)

    async def press_continue(request: Request) -> Response:
        current = manager.current
        if current is None or not current.press_continue():
            return JSONResponse({"ok": False, "why": "no run is holding at an M0"}, status_code=409)
        return JSONResponse({"ok": True})

    async def press_measure(request: Request) -> Response:
        current = manager.current
        if current is None or current.state != "measure":
            return JSONResponse({"ok": False, "why": "no pass is waiting for its radius"}, status_code=409)
        from rbcnc.forming.control import operator_radius

        form = await request.form()
        value = form.get("radius")
        try:
            radius = operator_radius(value if isinstance(value, str) else "")
        except ValueError as exc:
            return JSONResponse({"ok": False, "why": str(exc)}, status_code=400)
        why = current.press_measure(radius)
        if why is not None:
            return JSONResponse({"ok": False, "why": why}, status_code=409)
        return JSONResponse({"ok": True, "radius": radius})

    async def press_stop(request: Request) -> Response:
        current = manager.current
        if current is None or not current.press_stop():  # on the loop itself: never behind page work
            return JSONResponse({"ok": False, "why": "nothing is running"}, status_code=409)
        return JSONResponse({"ok": True})

    async def record(request: Request) -> Response:
        current = manager.current
        if current is not None and current.recorded_into is not None:
            return refused(request, f"this part is recorded already (into {current.recorded_into}): a part is "
                                    "measured once; to correct a value, use rbcnc record --replace")
        if current is None or current.state != "done" or current.record is None:
            return refused(request, "no finished part to record: run one first")
        form = await request.form()
        radii: dict[int, float] = {}
        for key, value in form.items():
            if key.startswith("r") and key[1:].isdigit() and isinstance(value, str) and value.strip():
                try:
                    radius = float(value.replace(",", "."))
                except ValueError:
                    return refused(request, f"line {key[1:]}: {value[:40]!r} is not a radius in mm", 422)
                if not (math.isfinite(radius) and radius > 0):
                    return refused(request, f"line {key[1:]}: a measured radius is a positive number of mm", 422)
                radii[int(key[1:])] = radius
        if not radii:
            return refused(request, "enter at least one measured radius", 422)
        note = form.get("note")
        note = note.strip()[:200] if isinstance(note, str) and note.strip() else None
        bent, current.record = current.record, None  # claimed on the loop after the form's await, before the
        if bent is None:                                # next: a second click finds it gone (the store, too,
            return refused(request, "this part is being recorded already: a part is measured once")  # refuses)
        # a run that used the prior records into a new curve of the console's own store; one that used a
        # curve records into it, which must be in that store too
        curve = bent.get("curve")
        target = curve.get("path") if isinstance(curve, dict) else None
        if isinstance(target, str) and folder.store.name_of(target) is None:
            current.record = bent
            return refused(request, f"the program's curve {os.path.basename(target)} is outside the console's curve "
                                    "store: record it with rbcnc record", 422)
        from rbcnc.forming.materials import FormingError
        from rbcnc.jobs import runs

        try:
            done = await asyncio.to_thread(runs.record_from_run, bent, radii, options, note)
        except (runs.RecordError, FormingError) as exc:
            current.record = bent  # not recorded: the form may be sent again
            return refused(request, str(exc), 422)
        curve = folder.store.name_of(done.curve_path) or os.path.basename(done.curve_path)
        current.recorded_into = curve
        return RedirectResponse(f"/curves/{quote(curve)}?program={quote(current.program)}", status_code=303)

    async def upload(request: Request) -> Response:
        form = await request.form(max_files=1, max_fields=4, max_part_size=MAX_PROGRAM_BYTES + 1)
        item = form.get("program")
        if item is None or isinstance(item, str):
            return refused(request, "choose a .rbp file to upload", 422)
        name = os.path.basename((item.filename or "").replace("\\", "/"))
        data = await item.read(MAX_PROGRAM_BYTES + 1)
        if len(data) > MAX_PROGRAM_BYTES:
            return refused(request, f"{name}: larger than {MAX_PROGRAM_BYTES // 1024} KiB: not kept", 413)
        try:
            path = inside(folder.root, name, ".rbp", must_exist=False)
        except NotInFolder:
            return refused(request, "a program's name is letters, digits, '.', '-', '_' or spaces, ending in .rbp", 422)
        if os.path.lexists(path) and form.get("replace") != "1":
            return refused(request, f"{name} is already in the folder: tick Replace to replace it", 409)
        current = manager.current
        if current is not None and current.active and current.program == name:
            return refused(request, f"{name} is running: it cannot be replaced now")
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            return refused(request, f"{name} is not UTF-8 text: not kept", 422)
        from rbcnc.interp.compile import compile_source

        compiled = await heavy.run(compile_source, data, path, options)
        if compiled.errors:
            return page(request, "error.html", 422, title="Not kept",
                        message=f"{name} does not pass the checker ({errors_said(compiled.errors)}): it was not kept.",
                        diagnostics=compiled.diagnostics[:50])
        from rbcnc.files.atomic import write_atomic

        try:
            await asyncio.to_thread(write_atomic, path, data)
        except OSError as exc:
            return refused(request, f"{name} could not be written: {exc.strerror or exc}", 500)
        return RedirectResponse(f"/programs/{quote(name)}", status_code=303)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        # check the folder once in the background, so the first list is already known
        folder.check_later(folder.names())
        yield
        heavy.shutdown()
        await asyncio.to_thread(manager.shutdown, "the console was shut down")

    routes = [
        Route("/", programs),
        Route("/programs/{name}", program),
        Route("/programs/{name}/verify", verify),
        Route("/programs/{name}/verify.svg", verify_plot),
        Route("/run/part.svg", run_picture),
        Route("/programs/{name}/history", history),
        Route("/programs/{name}/journal", journal_page),
        Route("/programs/{name}/run", start_run, methods=["POST"]),
        Route("/programs/{name}/resume", resume, methods=["POST"]),
        Route("/curves/{name}", curve_page),
        Route("/curves/{name}/plot.svg", curve_plot),
        Route("/run", run_page),
        Route("/run/state", run_state),
        Route("/run/events", run_events),
        Route("/run/continue", press_continue, methods=["POST"]),
        Route("/run/measure", press_measure, methods=["POST"]),
        Route("/run/stop", press_stop, methods=["POST"]),
        Route("/run/record", record, methods=["POST"]),
        Route("/upload", upload, methods=["POST"]),
        Mount("/static", StaticFiles(directory=os.path.join(HERE, "static")), name="static"),
    ]
    async def busy(request: Request, exc: Exception) -> Response:
        answer = page(request, "error.html", 503, title="Busy", message=str(exc))
        answer.headers["Retry-After"] = "1"
        return answer

    app = Starlette(routes=routes, middleware=[Middleware(GateMiddleware, gate=gate)], lifespan=lifespan,
                    exception_handlers={Busy: busy})
    app.state.manager = manager
    app.state.folder = folder
    return app


# ---------------------------------------------------------------------- helpers
def _where(settings: Settings) -> str:
    return f"drives at {settings.link}" if settings.link else "the simulated machine"


def _shop(value: float, digits: int) -> str:
    from rbcnc.text.numbers import shop

    return shop(value, digits)


def _signed(value: float) -> str:
    from rbcnc.text.numbers import signed_pct

    return signed_pct(value, 2)


def _radii(compiled) -> list[dict[str, Any]]:
    """Each radius the program rolls: its line, feed, regime and forces (compile --explain's)."""
    rows, seen = [], set()
    for index, why in sorted(compiled.explanations.items()):
        op = compiled.ops[index]
        key = (op.line, why.what, round(why.radius, 6), round(why.feed, 6))  # every pass, even at one feed
        if key in seen:
            continue
        seen.add(key)
        spread = why.spread()
        rows.append({"line": op.line, "what": why.what, "radius": why.radius, "feed": why.feed, "regime": why.regime,
                     "fit": why.fit, "curve": why.curve, "force": why.side_roll_force_kn, "torque": why.drive_torque_nm,
                     "spread": None if spread is None else spread["spread_mm"]})
    return rows


def _simulate(compiled, physics: str):
    from rbcnc.jobs import runs

    return runs.execute(compiled, physics=physics)


def _verify_svg(outcome) -> bytes | None:
    from rbcnc.jobs import runs

    if outcome.sim is None or outcome.sim.part is None or outcome.sim.problem is not None:
        return None
    return runs.part_svg(outcome).encode()


def _history(path: str, store) -> list[dict[str, Any]]:
    """The program's parts, newest first: each run record with the radii measured on it."""
    from rbcnc.jobs import run_records

    records = []
    try:
        with open(run_records.path_for(path), "rb") as handle:
            data = handle.read(run_records.MAX_BYTES)
    except OSError:
        return []
    want = os.path.abspath(path)
    for raw in data.splitlines():
        try:
            record = json.loads(raw)
        except ValueError:
            continue
        if isinstance(record, dict) and record.get("rbcnc_run") == run_records.FORMAT and record.get("program") == want:
            records.append(record)
    everything = store.all_trials() if records else []
    rows: list[dict[str, Any]] = []
    day_above: str | None = None
    for record in reversed(records[-200:]):
        prefix = f"run {record.get('when')}, line "
        segments = []
        for item in record.get("segments") or []:
            if not isinstance(item, dict) or item.get("kind") != "G72" or not item.get("target_radius"):
                continue
            line = item.get("line")
            mark = f"{prefix}{line}"
            measured = [t for t in everything if (t.note or "").startswith(mark) and (t.note or "")[len(mark):][:1] in ("", ":")]
            radius = measured[-1].R if measured else None
            target = float(item["target_radius"])
            segments.append({"line": line, "target": target, "feed": item.get("feed"), "measured": radius,
                             "error": None if radius is None else 100.0 * (radius - target) / target})
        shown, day_above = _local_time(record.get("when"), day_above)
        rows.append({"when": record.get("when"), "shown": shown,
                     "where": record.get("where"), "physics": record.get("physics"),
                     "segments": segments})
    return rows


def _today(rows: list[dict[str, Any]], tolerance: float) -> dict[str, int]:
    """Today's parts of the program: how many, how many OK (every rolled segment measured within TOLERANCE),
    how many not (a segment measured outside it), how many not measured yet."""
    import datetime

    day = datetime.datetime.now().astimezone().strftime("%Y-%m-%d")
    counts = {"parts": 0, "ok": 0, "nok": 0, "unmeasured": 0}
    for row in rows:
        try:
            when = datetime.datetime.fromisoformat(str(row.get("when"))).astimezone().strftime("%Y-%m-%d")
        except (TypeError, ValueError):
            continue
        if when != day:
            continue
        counts["parts"] += 1
        errors = [s.get("error") for s in row.get("segments") or []]
        if not errors or any(error is None for error in errors):
            counts["unmeasured"] += 1
        elif all(abs(error) <= tolerance for error in errors):
            counts["ok"] += 1
        else:
            counts["nok"] += 1
    return counts


def _local_time(when: Any, day_above: str | None) -> tuple[str, str | None]:
    """A run's time as people read it: local, to the second, with the date only where it changes from the row
    above; and its date."""
    import datetime

    try:
        moment = datetime.datetime.fromisoformat(str(when)).astimezone()
    except (TypeError, ValueError):
        return str(when or ""), day_above
    day = moment.strftime("%Y-%m-%d")
    clock = moment.strftime("%H:%M:%S")
    return (clock if day == day_above else f"{day} {clock}"), day


SHOWN_EVENTS = 200  # the journal page shows a journal's last events, and says so when there are more


def _journal_summary(path: str, events: bool = False) -> dict[str, Any] | None:
    """The program's last drive-link journal: how far it got, why it stopped, whether it can be resumed."""
    from rbcnc.jobs import linked
    from rbcnc.machine.link import journal as journals

    journal = linked.default_journal(path)
    if not os.path.exists(journal):
        return None
    try:
        seen = journals.glance(journal, SHOWN_EVENTS if events else 0)  # (in the page pool: see work.py)
    except journals.JournalError as exc:
        return {"error": str(exc), "ended": True}
    return {"path": os.path.basename(journal), "ended": seen.finished(), "next": seen.next_index,
            "done": seen.next_index, "moves": seen.start.get("moves"), "stopped": seen.stopped, "cut": seen.cut_line,
            "events": seen.tail, "more": seen.more}

"""``rbcnc serve``: the console on uvicorn, stopped safely.

A signal to the console (Ctrl-C, SIGTERM, and every other catchable signal
whose default ends the process: SIGQUIT, SIGHUP, SIGUSR1, …) first stops a
run — on the drives through the link's one stop path — and only then lets
uvicorn close its connections (a live page's event stream would otherwise
hold the shutdown); the signal then takes its default course.
"""

from __future__ import annotations

import os

from .app import Settings, create_app, machine_for
from .security import LOOPBACK_NAMES, is_loopback, new_token


def settings_for(host: str, port: int, programs: str, curves: str | None, link: str | None, token: str | None,
                 physics: str = "plant", speedup: float = 1.0) -> Settings:
    from rbcnc.interp.curves import store_folder
    from rbcnc.store.curves import is_database

    loopback = is_loopback(host)
    curves_dir = curves or store_folder(os.path.abspath(programs), None)
    if not is_database(curves_dir):
        curves_dir = os.path.abspath(curves_dir)
    allowed = LOOPBACK_NAMES if loopback else None
    return Settings(programs=os.path.abspath(programs), curves=curves_dir, link=link,
                    token=token or new_token(), loopback=loopback, token_given=token is not None,
                    allowed_hosts=allowed, port=port, physics=physics, speedup=speedup)


def url_of(settings: Settings, host: str) -> str:
    shown = f"[{host}]" if ":" in host else host
    base = f"http://{shown}:{settings.port}/"
    return base if settings.loopback and not settings.token_given else f"{base}?token={settings.token}"


def serve(settings: Settings, host: str, say, opcua=None) -> None:
    """Serve the console until a signal: uvicorn in a thread of its own behind the front (front.py), the
    signals in this one — a signal stops a run first, then closes the server, then takes its course.
    ``opcua`` (OpcUaSettings): the OPC UA server too, over the same run, on an event loop of its own."""
    import asyncio
    import socket
    import tempfile
    import threading

    import uvicorn

    from . import front

    machine = machine_for(settings)
    app = create_app(settings, machine)
    manager = app.state.manager
    opc = _start_opcua(machine, settings, opcua, say) if opcua is not None else None  # refused: nothing listens
    try:
        listening = _bind(host, settings.port)  # before the URL is printed: a port in use is said as such
    except OSError:
        _stop_opcua(opc)
        raise
    private = tempfile.mkdtemp(prefix="rbcnc-console-")  # 0700: only this user reaches uvicorn behind the front
    inner_path = os.path.join(private, "console.sock")
    inner = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    inner.bind(inner_path)
    inner.listen(128)
    # uvicorn in a thread that is not the main one installs no signal handler: the signals are this thread's
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, timeout_graceful_shutdown=5,
                                           lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [inner]}, name="rbcnc-console")
    signals = _Ending(manager, "the console")

    async def main() -> None:
        ended = asyncio.Event()

        def closing() -> None:
            server.should_exit = True

        signals.catch(asyncio.get_running_loop(), ended, closing)
        gate = await front.start(listening, inner_path)
        thread.start()
        say(f"rbcnc console on {url_of(settings, host)}  (programs {settings.programs}, curves "
            f"{settings.curves}; {'drives at ' + settings.link if settings.link else 'the simulated machine'}; "
            "Ctrl-C stops it)")
        waiting = asyncio.ensure_future(asyncio.to_thread(thread.join))
        await asyncio.wait([waiting, asyncio.ensure_future(ended.wait())], return_when=asyncio.FIRST_COMPLETED)
        server.should_exit = True
        await waiting  # (its graceful shutdown runs a stopping run to its end: see app's lifespan)
        gate.close()

    try:
        asyncio.run(main())
    finally:
        _stop_opcua(opc)
        inner.close()
        for path in (inner_path, private):
            try:
                os.unlink(path) if path == inner_path else os.rmdir(path)
            except OSError:
                pass
    signals.take_course()


def _bind(host: str, port: int):
    """The listening socket (OSError, with its reason, when the address cannot be had)."""
    import socket

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host.strip("[]"), port))
        sock.listen(128)
    except OSError:
        sock.close()
        raise
    sock.set_inheritable(True)
    return sock


def _start_opcua(machine, settings: Settings, opcua, say):
    """The OPC UA server over the console's own run, started and listening (or its refusal raised)."""
    import threading

    from . import users
    from .opcua import MachineServer, serve_in_thread, wait_ready

    folder, manager = machine
    server = MachineServer(manager, folder, settings.link, opcua, users.load(opcua.users), say)
    ready, errors = threading.Event(), list[BaseException]()
    thread, stop = serve_in_thread(server, ready, errors)
    wait_ready(ready, errors)
    say(f"OPC UA listening on {server.url}  (machine {server.profile.name}; security {', '.join(opcua.policies)}; "
        f"{len(server.users.hashes)} user{'' if len(server.users.hashes) == 1 else 's'} may call methods)")
    return thread, stop


def _stop_opcua(opc) -> None:
    if opc is None:
        return
    thread, stop = opc
    stop()
    thread.join(10)


def serve_opcua(settings: Settings, opcua, say) -> None:
    """``rbcnc opcua``: the OPC UA server alone (a machine without a console), until a signal, which stops a
    run first (the drives through the link's stop path), then the server, then takes its course."""
    import asyncio

    from . import users
    from .opcua import MachineServer

    folder, manager = machine_for(settings)
    server = MachineServer(manager, folder, settings.link, opcua, users.load(opcua.users), say)
    signals = _Ending(manager, "the OPC UA server")

    async def main() -> None:
        ended = asyncio.Event()
        await server.start()
        signals.catch(asyncio.get_running_loop(), ended)
        say(f"rbcnc OPC UA server listening on {server.url}  (machine {server.profile.name}; programs {settings.programs}; "
            f"{'drives at ' + settings.link if settings.link else 'the simulated machine'}; security "
            f"{', '.join(opcua.policies)}; {len(server.users.hashes)} user(s); Ctrl-C stops it)")
        try:
            await server.run(ended)
        finally:
            await asyncio.to_thread(manager.shutdown, "the OPC UA server was shut down")
            await server.stop()

    asyncio.run(main())
    signals.take_course()


class _Ending:
    """A server's ending signals (Ctrl-C, SIGTERM, and every other catchable one whose default ends the process):
    caught on its event loop, where each stops a run first (the drives through the link's stop path), then
    ``closing`` and ``ended``; once the server has closed, the first takes its default course."""

    def __init__(self, manager, what: str) -> None:
        import signal

        from rbcnc.machine.link.client import ending_signals

        self.manager = manager
        self.what = what
        self.said: list[int] = []
        self.previous = {sig: signal.getsignal(sig) for sig in ending_signals()}

    def catch(self, loop, ended, closing=None) -> None:
        for sig in self.previous:
            try:
                loop.add_signal_handler(sig, self._heard, sig, ended, closing)
            except (OSError, ValueError, RuntimeError):
                continue

    def _heard(self, sig: int, ended, closing) -> None:
        self.said.append(sig)
        current = self.manager.current
        if current is not None and current.active:  # the drives first, through the link's stop path
            current.press_stop(f"{self.what} was shut down (signal {sig})")
        if closing is not None:
            closing()
        ended.set()

    def take_course(self) -> None:
        """The first signal heard takes its course (Ctrl-C: KeyboardInterrupt) now the machine is stopped and
        the server closed."""
        import signal

        if self.said:
            handler = self.previous.get(self.said[0])
            signal.signal(self.said[0], handler if handler is not None else signal.SIG_DFL)
            signal.raise_signal(self.said[0])

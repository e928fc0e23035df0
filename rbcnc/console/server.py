"""``rbcnc serve``: the console on uvicorn, stopped safely.

A signal to the console (Ctrl-C, SIGTERM, and every other catchable signal
whose default ends the process: SIGQUIT, SIGHUP, SIGUSR1, …) first stops a
run — on the drives through the link's one stop path — and only then lets
uvicorn close its connections (a live page's event stream would otherwise
hold the shutdown); the signal then takes its default course.
"""

from __future__ import annotations

import os

from .app import Settings, create_app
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


def serve(settings: Settings, host: str, say) -> None:
    import uvicorn

    app = create_app(settings)
    manager = app.state.manager

    import contextlib
    import signal
    import threading

    from rbcnc.machine.link.client import ending_signals

    class Server(uvicorn.Server):
        @contextlib.contextmanager
        def capture_signals(self):  # uvicorn's, for every signal that would end the process, not two
            previous = {}
            if threading.current_thread() is threading.main_thread():
                for sig in ending_signals():
                    try:
                        previous[sig] = signal.signal(sig, self.handle_exit)
                    except (OSError, ValueError):
                        continue
            try:
                yield
            finally:
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
                for captured in reversed(self._captured_signals):
                    signal.raise_signal(captured)

        def handle_exit(self, sig, frame) -> None:
            current = manager.current
            if current is not None and current.active:
                current.press_stop(f"the console was shut down (signal {sig})")
            super().handle_exit(sig, frame)

    config = uvicorn.Config(app, host=host, port=settings.port, log_level="warning", access_log=False,
                            timeout_graceful_shutdown=5, lifespan="on")
    server = Server(config)
    listening = _bind(host, settings.port)  # before the URL is printed: a port in use is said as such
    say(f"rbcnc console on {url_of(settings, host)}  (programs {settings.programs}, curves {settings.curves}; "
        f"{'drives at ' + settings.link if settings.link else 'the simulated machine'}; Ctrl-C stops it)")
    server.run(sockets=[listening])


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

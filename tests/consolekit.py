"""The operator console for the tests: in process (Starlette's TestClient) or served by `rbcnc serve`."""

import json
import os
import pathlib
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request
import warnings

from .linkkit import PROGRAMS, free_port

ORIGIN = "http://testserver"
M0_LINE = "N25 M0 (check the clamp before bending)\n"


def shop_folder(tmp_path, with_m0=False) -> pathlib.Path:
    """A programs folder with the example programs (and a Z-frame with an M0 after the clamp)."""
    folder = tmp_path / "programs"
    folder.mkdir(parents=True)
    for program in PROGRAMS.glob("*.rbp"):
        shutil.copy(program, folder / program.name)
    if with_m0:
        text = (PROGRAMS / "z-frame.rbp").read_text()
        (folder / "z-frame-m0.rbp").write_text(text.replace("N30 ", M0_LINE + "N30 ", 1))
    return folder


def client(folder, link=None, host="127.0.0.1", token=None, speedup=1000.0, physics="plant", curves=None):
    """A TestClient of the console on ``folder`` (the Host ``testserver`` allowed as if it were loopback)."""
    from starlette.testclient import TestClient

    from rbcnc.console.app import create_app
    from rbcnc.console.server import settings_for

    warnings.filterwarnings("ignore", message=".*httpx.*")
    settings = settings_for(host, 8080, str(folder), curves, link, token, physics, speedup)
    if settings.allowed_hosts is not None:
        settings.allowed_hosts = (*settings.allowed_hosts, "testserver")
    return TestClient(create_app(settings)), settings


def listed(http, timeout=30.0):
    """The program list once every program in it is checked."""
    deadline = time.monotonic() + timeout
    while True:
        page = http.get("/")
        if 'data-pending="no"' in page.text or time.monotonic() > deadline:
            return page
        time.sleep(0.02)


def post(http, url, data=None, files=None, origin=ORIGIN, **kwargs):
    headers = {"Origin": origin} if origin else {}
    return http.post(url, data=data, files=files, headers=headers, follow_redirects=False, **kwargs)


def wait_state(http, states, timeout=30.0, seen=None):
    """The run's state once it is one of ``states`` (``seen``: and its version at least this)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = http.get("/run/state").json()
        if state["state"] in states and (seen is None or state["version"] >= seen):
            return state
        time.sleep(0.02)
    raise AssertionError(f"the run did not reach {states}: {state}")


class Served:
    """`rbcnc serve` in a subprocess on a free loopback port."""

    def __init__(self, folder, *args, speedup=50):
        self.port = free_port()
        command = [sys.executable, "-m", "rbcnc.cli", "serve", "--programs", str(folder), "--port", str(self.port),
                   "--speedup", str(speedup), *args]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
        self.banner = self.proc.stderr.readline()
        assert "rbcnc console on" in self.banner, self.banner + self.proc.stderr.read()
        self.url = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 20
        while True:
            try:
                urllib.request.urlopen(self.url + "/run/state", timeout=2).read()
                self.ready = time.perf_counter()
                break
            except urllib.error.HTTPError:
                self.ready = time.perf_counter()
                break  # it answers (a console that wants its token)
            except OSError:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise
                time.sleep(0.05)

    def state(self):
        with urllib.request.urlopen(self.url + "/run/state", timeout=5) as response:
            return json.loads(response.read())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode

"""The README's five-minute tour, run as a new user would run it: every command, in order, in a fresh folder.

A command's exit status is 0 unless its comment says ``# exit N``. A command that ends in ``&`` (the
drive-sim) runs in the background until the tour ends; ``rbcnc serve`` is started, its first page read,
and stopped. The tour's ports are replaced by free ones, so that the suite can run it beside itself.
"""

import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from .golden import HERE

ROOT = HERE.parent.parent


def tour_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    tour = text[text.index("## A five-minute tour"):text.index("## The commands")]
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", tour, re.S):
        commands += [line for line in block.splitlines() if line.strip()]
    return commands


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def wait_for(predicate, seconds: float, what: str) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    pytest.fail(f"the tour's {what} did not come up in {seconds:g} s")


def listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
        return True
    except OSError:
        return False


@pytest.mark.slow
def test_the_readme_tour_runs_as_it_says(tmp_path):
    commands = tour_commands()
    assert len(commands) >= 12 and any("drive-sim" in c for c in commands) and any("serve" in c for c in commands)
    shutil.copytree(ROOT / "programs", tmp_path / "programs")
    modbus, console = free_port(), free_port()
    rbcnc = f"{shlex.quote(sys.executable)} -m rbcnc.cli"
    background = []
    try:
        for line in commands:
            code, _, comment = line.partition("#")
            expected = int(m.group(1)) if (m := re.match(r"\s*exit (\d+)", comment)) else 0
            code = code.strip().replace("5020", str(modbus))
            code = re.sub(r"(^|&& )rbcnc ", lambda m: m.group(1) + rbcnc + " ", code)
            if code.endswith("&"):
                proc = subprocess.Popen(code[:-1], shell=True, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, start_new_session=True)
                background.append(proc)
                wait_for(lambda: listening(modbus), 30, "drive-sim")
                continue
            if " serve " in code:
                proc = subprocess.Popen(f"{code} --port {console}", shell=True, cwd=tmp_path,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
                background.append(proc)
                wait_for(lambda: listening(console), 30, "console")
                with urllib.request.urlopen(f"http://127.0.0.1:{console}/", timeout=30) as page:
                    body = page.read().decode()
                assert page.status == 200 and "z-frame.rbp" in body and "frame.rbp" in body
                continue
            done = subprocess.run(code, shell=True, cwd=tmp_path, capture_output=True, text=True, timeout=300)
            assert done.returncode == expected, f"{line}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
            assert "Traceback" not in done.stderr, line
            if "--plot" in code:
                assert (tmp_path / code.split("--plot")[1].split()[0]).stat().st_size > 1000
            if "verify shop/z-frame.rbp --scatter" in code:
                assert "OK: every segment within" in done.stdout + done.stderr  # as the comment says
        for proc in background:
            assert proc.poll() is None, proc.stderr.read().decode()  # still serving at the end of the tour
    finally:
        for proc in background:
            if proc.poll() is None:
                import os

                os.killpg(proc.pid, signal.SIGINT)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)

"""The console end to end in a real headless Chromium (the OS package), driven by Playwright.

Screenshots of every page are kept in ``.artifacts/console/`` (or ``$RBCNC_ARTIFACTS``).
Without Chromium the tests are skipped — except under CI (``RBCNC_CI=1``, set by
``.ci/run``, which installs it), where a missing browser fails them.
"""

import json
import os
import pathlib
import shutil
import time

import pytest

from .consolekit import M0_LINE, Served
from .linkkit import PROGRAMS

pytestmark = pytest.mark.slow  # a real browser: left out of the fast subset (-m 'not slow')

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = pathlib.Path(os.environ.get("RBCNC_ARTIFACTS") or pathlib.Path(__file__).parent.parent / ".artifacts" / "console")
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]

if CHROMIUM is None:
    if os.environ.get("RBCNC_CI"):
        raise RuntimeError("CI needs Chromium for the console's browser tests (.ci/run installs the chromium package)")
    pytest.skip("no Chromium on this machine (apt-get install chromium)", allow_module_level=True)


@pytest.fixture
def browser():
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            yield chromium
        finally:
            chromium.close()


def shot(page, name):
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=True)


def folder_with_m0(tmp_path):
    folder = tmp_path / "programs"
    folder.mkdir()
    for program in PROGRAMS.glob("*.rbp"):
        shutil.copy(program, folder / program.name)
    text = (PROGRAMS / "z-frame.rbp").read_text()
    (folder / "z-frame.rbp").write_text(text.replace("N30 ", M0_LINE + "N30 ", 1))
    return folder


def test_the_adaptive_loop_in_the_browser(browser, tmp_path):
    folder = folder_with_m0(tmp_path)
    served = Served(folder, speedup=40)
    try:
        page = browser.new_page(viewport={"width": 1100, "height": 800})
        page.goto(served.url + "/")
        page.wait_for_selector("#programs")
        assert page.locator("a.program", has_text="z-frame.rbp").count() == 1
        shot(page, "1-programs")

        page.click("a.program:text-is('z-frame.rbp')")
        page.wait_for_selector("#radii")
        assert "G72 R1000 pass 3/3" in page.inner_text("#radii")
        shot(page, "2-program")

        page.click("#verify")
        page.wait_for_selector("#verdict")
        page.wait_for_function("document.getElementById('verify-plot').complete && "
                               "document.getElementById('verify-plot').naturalWidth > 0")
        shot(page, "3-verify")

        page.go_back()
        page.click("#run-sim")
        page.wait_for_selector("#continue:not([hidden])", timeout=30_000)  # the M0: Continue appears
        assert page.inner_text("#state") == "m0" and page.inner_text("#line") == "13"
        assert page.is_visible("#hold")
        shot(page, "4-run-m0")
        page.click("#continue")
        page.wait_for_function("document.getElementById('state') && document.getElementById('state').textContent === 'running'")
        z_first = float(page.inner_text("#pos-Z"))
        page.wait_for_function(f"parseFloat(document.getElementById('pos-Z').textContent) !== {z_first}")  # live axes
        assert page.locator("#live-segments").count() == 1  # the segments, each as it ends
        shot(page, "5-run-live")

        page.wait_for_selector("#measure", timeout=60_000)  # done: the page reloads with the form
        assert page.is_visible("#next-part")  # and one step to the next part
        shot(page, "6-measure")
        page.fill("#r15", "1008.4")
        page.fill("input[name=note]", "tape, browser test")
        page.click("#record")
        page.wait_for_selector("#trials")
        rows = page.locator("#trials tbody tr")
        assert rows.count() == 1 and "1 008.40" in rows.nth(0).inner_text()
        assert "tape, browser test" in rows.nth(0).inner_text()
        assert page.locator("#next-feeds tbody tr").count() >= 3
        page.wait_for_function("document.getElementById('curve-plot').complete && "
                               "document.getElementById('curve-plot').naturalWidth > 0")
        shot(page, "7-curve")

        page.goto(served.url + "/programs/z-frame.rbp/history")
        assert "+0.84 %" in page.inner_text("#history")
        shot(page, "8-history")
    finally:
        served.stop()
    curve = next((folder / "curves").glob("*.yaml")).read_text()
    assert "R: 1008.4" in curve


def test_stop_in_the_browser_quick_stops_the_drive_sim(browser, drives, tmp_path):
    sim = drives(speedup=5, log=tmp_path / "sim.log")
    folder = folder_with_m0(tmp_path)
    (folder / "z-frame.rbp").write_text((PROGRAMS / "z-frame.rbp").read_text())
    served = Served(folder, "--link", sim.url)
    try:
        page = browser.new_page(viewport={"width": 1100, "height": 800})
        page.goto(served.url + "/programs/z-frame.rbp")
        page.click("#run-link")
        page.wait_for_function("document.getElementById('line') && document.getElementById('line').textContent === '14'",
                               timeout=30_000)
        time.sleep(0.2)  # well into the first G72 pass
        shot(page, "9-link-running")
        pressed = time.time()
        page.click("#stop")
        page.wait_for_selector("#resume", timeout=30_000)
        assert "stopped by the operator at the console" in page.inner_text("#report")
        shot(page, "10-link-stopped")
        page.goto(served.url + "/programs/z-frame.rbp/journal")
        shot(page, "11-journal")
        assert page.is_visible("#resume")
    finally:
        served.stop()
    stops = {entry["set"][0]["axis"] for entry in sim.writes()
             if entry["t"] >= pressed and entry["set"] and entry["set"][0].get("means") == "quick stop"}
    assert stops == {"Z", "X1", "X2", "U", "P"}
    events = [json.loads(x) for x in (folder / "z-frame.journal.jsonl").read_text().splitlines() if x.strip()]
    assert events[-1]["event"] == "stopped" and "console" in events[-1]["reason"]

"""One part, one trial; a damaged curve store is an error, never read as no curve.  Real files,
real `rbcnc` subprocesses, and the console through its HTTP client."""

import json
import shutil
import subprocess
import sys
import threading

import pytest
import yaml

from .consolekit import client, post, shop_folder, wait_state
from .linkkit import PROGRAMS

CLI = [sys.executable, "-m", "rbcnc.cli"]


def rbcnc(*args, cwd):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=120)


def learnt(tmp_path):
    """A Z-frame run once with --learn: its curve holds the run's one trial."""
    shutil.copy(PROGRAMS / "z-frame.rbp", tmp_path / "z-frame.rbp")
    ran = rbcnc("run", "z-frame.rbp", "--learn", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    (curve,) = (tmp_path / "curves").glob("*.yaml")
    return curve


def trials(curve):
    return yaml.safe_load(curve.read_text())["trials"]


def test_recording_the_same_run_twice_is_refused_naming_the_first_and_replace_says_it_replaces(tmp_path):
    curve = learnt(tmp_path)
    first = trials(curve)
    again = rbcnc("record", "z-frame.rbp", "--radius", "1001.5", "--line", "14", cwd=tmp_path)
    assert again.returncode == 1 and "recorded already" in again.stderr and "trial 1" in again.stderr
    assert f"R {first[0]['R']:.2f} mm" in again.stderr and "--replace" in again.stderr
    assert trials(curve) == first  # nothing written
    replaced = rbcnc("record", "z-frame.rbp", "--radius", "1001.5", "--line", "14", "--replace", cwd=tmp_path)
    assert replaced.returncode == 0, replaced.stderr
    assert f"replacing the earlier R {first[0]['R']:.2f} mm" in replaced.stdout
    (only,) = trials(curve)
    assert only["R"] == 1001.5 and only["d"] == first[0]["d"]  # the same part's feed, its new radius
    # a new run is a new part: recorded at once
    rbcnc("run", "z-frame.rbp", cwd=tmp_path)
    assert rbcnc("record", "z-frame.rbp", "--radius", "999", "--line", "14", cwd=tmp_path).returncode == 0
    assert len(trials(curve)) == 2


def test_a_double_click_on_record_in_the_console_records_one_trial(tmp_path):
    folder = shop_folder(tmp_path)
    http, _ = client(folder)
    answers = []
    with http:
        http.get("/")  # the page that hands over the token
        post(http, "/programs/z-frame.rbp/run", {"on": "sim"})
        assert wait_state(http, ("done", "failed", "stopped"))["state"] == "done"
        clicks = [threading.Thread(target=lambda: answers.append(post(http, "/run/record", {"r14": "1012.5"})))
                  for _ in range(8)]
        for click in clicks:
            click.start()
        for click in clicks:
            click.join(60)
        later = post(http, "/run/record", {"r14": "1012.5"})
    assert sorted(a.status_code for a in answers) == [303] + [409] * 7
    assert later.status_code == 409 and "recorded already" in later.text
    (curve,) = (folder / "curves").glob("*.yaml")
    assert len(trials(curve)) == 1


@pytest.mark.slow
def test_a_damaged_curve_in_the_store_is_an_error_wherever_the_store_is_read(tmp_path):
    curve = learnt(tmp_path)
    good = curve.read_text()
    damaged = tmp_path / "curves" / "kept-by-hand.yaml"
    curve.rename(damaged)
    for name, text in {"cut": good[: len(good) // 2], "nan": good.replace("R: ", "R: .nan #", 1),
                       "no checksum": "\n".join(x for x in good.splitlines() if "sha256" not in x) + "\n",
                       "duplicate key": good.replace("model:", "material: 6061-T6\nmodel:", 1),
                       "garbage": "\x00\xff not yaml {{{"}.items():
        damaged.write_text(text)
        checked = rbcnc("check", "z-frame.rbp", "--format", "json", cwd=tmp_path)
        assert checked.returncode == 1, (name, checked.stdout)
        codes = {d["code"] for f in json.loads(checked.stdout)["files"] for d in f["diagnostics"]}
        assert "E508" in codes and "W502" not in codes, name  # never compiled from the prior
        assert "kept-by-hand.yaml" in checked.stdout and "damaged" in checked.stdout, name
        learned = rbcnc("run", "z-frame.rbp", "--learn", cwd=tmp_path)
        assert learned.returncode != 0, name
        assert sorted(p.name for p in (tmp_path / "curves").glob("*.yaml")) == ["kept-by-hand.yaml"], name  # no second


def test_two_curves_for_one_identity_is_an_error_naming_both(tmp_path):
    curve = learnt(tmp_path)
    twin = curve.with_name("copy.yaml")
    shutil.copy(curve, twin)
    checked = rbcnc("check", "z-frame.rbp", cwd=tmp_path)
    assert checked.returncode == 1 and "E508" in checked.stdout
    assert "two curves" in checked.stdout and curve.name in checked.stdout and "copy.yaml" in checked.stdout


def test_eight_clicks_on_record_at_a_real_console_record_one_trial(tmp_path):
    import http.cookiejar
    import time
    import urllib.error
    import urllib.request

    from .consolekit import Served

    folder = shop_folder(tmp_path)
    served = Served(folder, speedup=1000)
    try:
        opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
        opener.open(served.url + "/")

        def post_form(path, data):
            asked = urllib.request.Request(served.url + path, data=data, method="POST", headers={"Origin": served.url})
            try:
                with opener.open(asked, timeout=60) as answer:
                    return answer.status
            except urllib.error.HTTPError as refused:
                return refused.code

        post_form("/programs/z-frame.rbp/run", b"on=sim")
        deadline = time.monotonic() + 60
        while served.state()["state"] != "done" and time.monotonic() < deadline:
            time.sleep(0.05)
        codes = []
        clicks = [threading.Thread(target=lambda: codes.append(post_form("/run/record", b"r14=1012.5")))
                  for _ in range(8)]
        for click in clicks:
            click.start()
        for click in clicks:
            click.join(60)
    finally:
        served.stop()
    assert sorted(codes) == [200] + [409] * 7  # the one that recorded followed its redirect to the curve page
    (curve,) = (folder / "curves").glob("*.yaml")
    assert len(trials(curve)) == 1

"""The operator console (`rbcnc serve`): every endpoint through an HTTP client, a real drive-sim for the link."""

import json
import re
import signal
import time

import pytest

from .consolekit import Served, client, listed, post, shop_folder, wait_state
from .linkkit import PROGRAMS

BAD = "%\nMATERIAL \"6063-T5\"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nG21 G90\nG70 P8\nG72 R1000 Q3 X1=5\nM30\n%\n"


def cells(html, table_id):
    table = re.search(rf'<table[^>]*id="{table_id}".*?</table>', html, re.S)
    assert table, f"no table {table_id}"
    return [re.sub(r"<[^>]+>", "", row).split("\n") for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table.group(0), re.S)]


def feeds(html, table_id):
    """(line, what, R, feed) of each body row of a radii table."""
    table = re.search(rf'<table[^>]*id="{table_id}".*?</table>', html, re.S).group(0)
    found = []
    for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table, re.S):
        texts = [re.sub(r"<[^>]+>", "", cell).strip() for cell in re.findall(r"<td[^>]*>(.*?)</td>", row, re.S)]
        if len(texts) >= 4:
            found.append(tuple(texts[:4]))
    return found


# ---------------------------------------------------------------------- pages
def test_the_program_list_shows_each_programs_check(tmp_path):
    folder = shop_folder(tmp_path)
    (folder / "bad.rbp").write_text(BAD)
    (folder / "notes.txt").write_text("not a program")
    http, _ = client(folder)
    with http:
        first = http.get("/")
        page = listed(http)
    assert first.status_code == 200 and page.status_code == 200
    rows = re.findall(r'<tr class="(\w+)">\s*<td><a class="program" href="/programs/([^"]+)">', page.text)
    assert dict((name, status) for status, name in rows) == {
        "angle-arc.rbp": "warnings", "bad.rbp": "errors", "ring.rbp": "warnings", "three-radius-frame.rbp": "warnings",
        "wave-frame.rbp": "warnings", "z-frame.rbp": "warnings"}
    assert "notes.txt" not in page.text
    assert re.search(r"bad\.rbp</a></td>\s*<td class=\"status\">1 error</td>", page.text)


def test_a_program_page_shows_source_diagnostics_in_place_cycle_time_and_feeds(tmp_path):
    folder = shop_folder(tmp_path)
    (folder / "bad.rbp").write_text(BAD)
    http, _ = client(folder)
    with http:
        good = http.get("/programs/z-frame.rbp")
        bad = http.get("/programs/bad.rbp")
        unverifiable = [http.get("/programs/bad.rbp/verify"), http.get("/programs/bad.rbp/verify.svg")]
    assert good.status_code == 200
    assert re.search(r'id="cycle-time">\d+\.\d s<', good.text)
    radii = cells(good.text, "radii")
    assert any("G72 R1000 pass 3/3" in " ".join(row) and "19." in " ".join(row) for row in radii)
    assert '<li id="L14"' in good.text and "N40 G72 R#&lt;r&gt; Q3 F3000" in good.text  # escaped, never interpreted
    line = re.search(r'<li id="L7" class="has-error">(.*?)</li>', bad.text, re.S)
    assert line and "G72 R1000 Q3" in line.group(1) and 'class="diag error"' in line.group(1)
    assert 'id="run-sim" disabled' in bad.text
    assert all(page.status_code == 422 and "does not pass the checker" in page.text for page in unverifiable)


def test_verify_page_and_its_svg_plot(tmp_path):
    http, _ = client(shop_folder(tmp_path), physics="prior")
    with http:
        page = http.get("/programs/z-frame.rbp/verify")
        plot = http.get("/programs/z-frame.rbp/verify.svg")
    assert page.status_code == 200 and "OK: every segment within ±0.5 %" in page.text
    assert plot.status_code == 200 and plot.headers["content-type"] == "image/svg+xml"
    assert plot.content.lstrip().startswith(b"<?xml") and b"<svg" in plot.content


# ---------------------------------------------------------------------- the adaptive loop
def test_run_measure_record_and_the_next_part_gets_new_feeds(tmp_path):
    folder = shop_folder(tmp_path)
    http, _ = client(folder)
    with http:
        before = feeds(http.get("/programs/z-frame.rbp").text, "radii")
        started = post(http, "/programs/z-frame.rbp/run", {"on": "sim"})
        assert started.status_code == 303 and started.headers["location"] == "/run"
        done = wait_state(http, ("done", "failed", "stopped"))
        assert done["state"] == "done" and done["index"] == done["total"] - 1
        assert [s["line"] for s in done["ended"]] == [13, 14, 15]  # every segment, each as it ended
        assert all(s["radius"] and s["target_radius"] == 1000 for s in done["ended"])
        run = http.get("/run")
        assert 'id="measure"' in run.text and 'name="r14"' in run.text
        assert 'id="next-part"' in run.text and 'action="/programs/z-frame.rbp/run"' in run.text  # one step on
        assert 'id="segments"' in run.text and "1 000.0" in run.text  # the segment table: target and formed
        picture = http.get("/run/part.svg")
        assert picture.status_code == 200 and b"as bent" in picture.content and b"target contour" in \
            picture.content and 'id="part-live"' in run.text  # the part in view, kept on the done page
        simulated = float(re.search(r'name="r14" id="r14"[^>]*value="([\d.]+)"', run.text).group(1))
        recorded = post(http, "/run/record", {"r14": "1012.5", "note": "tape, J.S."})
        assert recorded.status_code == 303, recorded.text
        curve_url = recorded.headers["location"]
        curve = http.get(curve_url)
        again = post(http, "/run/record", {"r14": "1012.5"})
        history = http.get("/programs/z-frame.rbp/history")
        plot = http.get(curve_url.split("?")[0] + "/plot.svg")
    assert 900 < simulated < 1100
    assert "R–d curve: 6063-T5 Z H=40 B=20 T=2 on jing2023" in curve.text  # named by what it is, not its file
    trials = cells(curve.text, "trials")
    assert len(trials) == 2 and "1 012.50" in trials[1][0] + "".join(trials[1])
    assert "line 14: tape, J.S." in curve.text
    nxt = feeds(curve.text, "next-feeds")
    # the same moves; the measured passes aim nearer the target as the curve learns (docs/forming.md, "Measured
    # passes"), the others at the same radii …
    assert [row[:2] for row in nxt] == [row[:2] for row in before] and len(nxt) == 5
    assert [row[2] for row in nxt if "pass 1/3" not in row[1] and "pass 2/3" not in row[1]] == \
        [row[2] for row in before if "pass 1/3" not in row[1] and "pass 2/3" not in row[1]]
    assert all(new[3] != old[3] for new, old in zip(nxt, before))  # … each with the feed the curve learnt
    assert again.status_code == 409  # recorded once: the same part is not counted twice
    rows = cells(history.text, "history")
    assert any("1 012.50" in "".join(row) and "+1.25 %" in "".join(row) for row in rows)
    assert any("".join(row).endswith("NOK") for row in rows), rows  # +1.25 % on a TOLERANCE of 0.5 %
    assert "Today: <b>1</b> part" in history.text and "0 OK" in history.text and "1 not within ±0.5 %" in history.text
    assert "the simulated machine" in history.text
    assert plot.status_code == 200 and b"<svg" in plot.content
    record = json.loads((folder / "z-frame.runs.jsonl").read_text().splitlines()[-1])
    stored = next((folder / "curves").glob("*.yaml")).read_text()
    feed = next(s["feed"] for s in record["segments"] if s["kind"] == "G72")
    assert f"d: {round(feed, 6)}" in stored  # recorded against the feed the run record says was bent


def test_an_m0_holds_until_continue(tmp_path):
    http, _ = client(shop_folder(tmp_path, with_m0=True))
    with http:
        http.get("/")  # the page that hands the browser its token
        post(http, "/programs/z-frame-m0.rbp/run", {"on": "sim"})
        held = wait_state(http, ("m0", "done"))
        time.sleep(0.3)
        still = http.get("/run/state").json()
        page = http.get("/run")
        pressed = post(http, "/run/continue")
        done = wait_state(http, ("done",))
        late = post(http, "/run/continue")
    assert held["state"] == "m0" and held["line"] == 13 and still["state"] == "m0"
    assert 'id="continue" class="go" >' in page.text or 'id="continue" class="go">' in page.text
    assert pressed.json() == {"ok": True} and done["state"] == "done"
    assert late.status_code == 409


def test_stop_ends_a_simulated_run_and_keeps_no_record(tmp_path):
    folder = shop_folder(tmp_path)
    http, _ = client(folder, speedup=5)
    with http:
        http.get("/")  # the page that hands the browser its token
        post(http, "/programs/z-frame.rbp/run", {"on": "sim"})
        wait_state(http, ("running",))
        second = post(http, "/programs/ring.rbp/run", {"on": "sim"})
        stopped = post(http, "/run/stop")
        state = wait_state(http, ("stopped",))
        third = post(http, "/programs/ring.rbp/run", {"on": "sim"})
        wait_state(http, ("running", "done"))
        post(http, "/run/stop")
        wait_state(http, ("stopped", "done"))
    assert second.status_code == 409 and "z-frame.rbp is running on the simulated machine" in second.text
    assert stopped.json() == {"ok": True} and "stopped by the operator" in state["report"]
    assert third.status_code == 303
    assert not (folder / "z-frame.runs.jsonl").exists()


def test_events_stream_progress_and_end(tmp_path):
    http, _ = client(shop_folder(tmp_path), speedup=200)
    with http:
        http.get("/")  # the page that hands the browser its token
        post(http, "/programs/z-frame.rbp/run", {"on": "sim"})
        events = []
        with http.stream("GET", "/run/events") as stream:
            for line in stream.iter_lines():
                if line.startswith("data: ") and line != "data: {}":
                    events.append(json.loads(line[6:]))
                if line.startswith("event: end"):
                    break
    assert len(events) > 5
    assert events[-1]["state"] == "done"
    assert len({json.dumps(e["positions"], sort_keys=True) for e in events}) > 3  # the axes move between events
    assert all(set(e["positions"]) == {"Z", "X1", "X2", "U", "P"} for e in events[1:])


# ---------------------------------------------------------------------- security
def test_state_changes_need_the_same_origin_and_the_token(tmp_path):
    folder = shop_folder(tmp_path)
    http, _ = client(folder)
    with http:
        fresh = post(http, "/programs/z-frame.rbp/run", {"on": "sim"})  # no page seen: no cookie
        http.get("/")  # a page hands the browser its cookie
        no_origin = post(http, "/programs/z-frame.rbp/run", {"on": "sim"}, origin=None)
        other = post(http, "/programs/z-frame.rbp/run", {"on": "sim"}, origin="http://evil.example")
        referer = http.post("/run/stop", headers={"Referer": "http://evil.example/page"})
        rebound = http.get("/", headers={"Host": "evil.example"})
        ok = post(http, "/programs/z-frame.rbp/run", {"on": "sim"})
        wait_state(http, ("done",))
    assert fresh.status_code == 403 and "token" in fresh.text
    assert no_origin.status_code == 403 and other.status_code == 403 and referer.status_code == 403
    assert rebound.status_code == 421
    assert ok.status_code == 303


def test_another_address_needs_the_token_for_every_page(tmp_path):
    http, settings = client(shop_folder(tmp_path), host="0.0.0.0")
    with http:
        anonymous = http.get("/")
        asset = http.get("/static/console.css")
        wrong = http.get("/?token=nope", follow_redirects=False)
        login = http.get(f"/programs/z-frame.rbp?token={settings.token}", follow_redirects=False)
        after = http.get("/")
        bearer_client, _ = client(shop_folder(tmp_path / "b"), host="0.0.0.0", token="x" * 20)
    assert anonymous.status_code == 401 and settings.token not in anonymous.text
    assert asset.status_code == 200
    assert wrong.status_code == 403
    assert login.status_code == 303 and login.headers["location"] == "/programs/z-frame.rbp"
    assert "HttpOnly" in login.headers["set-cookie"] and "SameSite=Strict" in login.headers["set-cookie"]
    assert after.status_code == 200
    with bearer_client:
        assert bearer_client.get("/", headers={"Authorization": "Bearer " + "x" * 20}).status_code == 200
        assert bearer_client.get("/").status_code == 401


@pytest.mark.parametrize("url", [
    "/programs/..%2F..%2Fetc%2Fpasswd", "/programs/%2e%2e", "/programs/.hidden.rbp", "/programs/..%2Fz-frame.rbp",
    "/programs/escape.rbp", "/programs/notes.txt", "/curves/..%2F..%2Fetc%2Fpasswd", "/curves/escape.yaml",
    "/curves/..%2Fprograms%2Fz-frame.rbp", "/programs/escape.rbp/verify.svg", "/static/..%2F..%2Fapp.py",
    "/static/../app.py",
])
def test_nothing_outside_the_folders_is_served(tmp_path, url):
    folder = shop_folder(tmp_path)
    secret = tmp_path / "secret.rbp"
    secret.write_text((PROGRAMS / "z-frame.rbp").read_text().replace("Z-frame", "SECRET-FRAME"))
    (folder / "escape.rbp").symlink_to(secret)
    (folder / "curves").mkdir()
    (folder / "curves" / "escape.yaml").symlink_to(tmp_path / "secret.rbp")
    (folder / "notes.txt").write_text("x")
    http, _ = client(folder)
    with http:
        listing = http.get("/")
        found = http.get(url)
    assert "escape.rbp" not in listing.text
    assert found.status_code == 404, found.text
    assert "SECRET-FRAME" not in found.text and "root:" not in found.text


def test_an_uploaded_program_names_files_only_inside_the_programs_folder(tmp_path):
    folder = shop_folder(tmp_path)
    (folder / ".git").mkdir()  # the folder inside a project: the CLI's project root would reach further up
    (tmp_path / "x.yaml").write_text("secret_key: 1\n")  # outside, a file that exists ...
    good = (PROGRAMS / "z-frame.rbp").read_text()
    http, _ = client(folder)
    answers = {}
    with http:
        http.get("/")
        for name, machine in (("exists", "../x.yaml"), ("missing", "../nothing-here.yaml"),
                              ("absolute", str(tmp_path / "x.yaml"))):
            text = good.replace('MACHINE "jing2023"', f'MACHINE "{machine}"') if 'MACHINE "jing2023"' in good \
                else f'MACHINE "{machine}"\n' + good
            answers[name] = post(http, "/upload", files={"program": (f"{name}.rbp", text.encode())})
        inside = post(http, "/upload", files={"program": ("inside.rbp", good.encode())})
    for name, answer in answers.items():
        assert answer.status_code == 422 and "outside the programs folder" in answer.text, name
        assert str(tmp_path) not in answer.text and "secret_key" not in answer.text, name  # no path, no key
        assert not (folder / f"{name}.rbp").exists()
    assert answers["exists"].text.replace("exists", "missing") == answers["missing"].text  # existence not told
    assert inside.status_code == 303


def test_uploads_are_checked_capped_and_kept_in_the_folder(tmp_path):
    folder = shop_folder(tmp_path)
    http, _ = client(folder)
    good = (PROGRAMS / "z-frame.rbp").read_bytes().replace(b"O1001", b"O1002")
    with http:
        http.get("/")
        kept = post(http, "/upload", files={"program": ("new frame.rbp", good)})
        first = (folder / "new frame.rbp").read_bytes()
        again = post(http, "/upload", files={"program": ("new frame.rbp", good)})
        replaced = post(http, "/upload", data={"replace": "1"}, files={"program": ("new frame.rbp", good + b"\n")})
        bad = post(http, "/upload", files={"program": ("bad.rbp", BAD.encode())})
        traversal = post(http, "/upload", files={"program": ("../../outside.rbp", good)})
        dotted = post(http, "/upload", files={"program": ("..rbp", good)})
        not_text = post(http, "/upload", files={"program": ("bin.rbp", b"\xff\xfe\x00bad")})
        other_ext = post(http, "/upload", files={"program": ("x.py", good)})
        huge = post(http, "/upload", files={"program": ("huge.rbp", b"; " + b"x" * (2 * 1024 * 1024))})
        listing = http.get("/")
    assert kept.status_code == 303 and kept.headers["location"] == "/programs/new%20frame.rbp"
    assert first == good
    assert again.status_code == 409 and "Replace" in again.text
    assert replaced.status_code == 303 and (folder / "new frame.rbp").read_bytes() == good + b"\n"
    assert bad.status_code == 422 and "not kept" in bad.text and "line 7" in bad.text and not (folder / "bad.rbp").exists()
    assert traversal.status_code == 303 and (folder / "outside.rbp").exists()  # the name, never the path
    assert not (tmp_path / "outside.rbp").exists() and not (tmp_path.parent / "outside.rbp").exists()
    assert dotted.status_code == 422 and not_text.status_code == 422 and other_ext.status_code == 422
    assert huge.status_code == 413 and not (folder / "huge.rbp").exists()
    assert "new frame.rbp" in listing.text


# ---------------------------------------------------------------------- the drives
def _quick_stops(sim, after=0.0):
    return {entry["set"][0]["axis"] for entry in sim.writes()
            if entry["t"] >= after and entry["set"] and entry["set"][0].get("means") == "quick stop"}


@pytest.mark.slow
def test_stop_on_the_drives_goes_through_the_links_stop_path_and_resume_finishes(drives, tmp_path):
    sim = drives(speedup=10, log=tmp_path / "sim.log")
    folder = shop_folder(tmp_path)
    http, _ = client(folder, link=sim.url)
    with http:
        page = http.get("/programs/z-frame.rbp")
        assert 'id="run-link"' in page.text
        started = post(http, "/programs/z-frame.rbp/run", {"on": "link"})
        assert started.status_code == 303
        deadline = time.monotonic() + 30
        while True:  # into the first G72 pass (a long Z feed)
            state = http.get("/run/state").json()
            if state["line"] == 14 and state["state"] == "running" or time.monotonic() > deadline:
                break
            time.sleep(0.01)
        time.sleep(0.1)
        pressed = time.time()
        post(http, "/run/stop")
        stopped = wait_state(http, ("stopped", "failed"))
        drawn = http.get("/run/part.svg")  # the part as far as the drives bent it, from their own readings
        z_then = sim.registers()["Z"]["actual"]
        journal_page = http.get("/programs/z-frame.rbp/journal")
        run_page = http.get("/run")
        time.sleep(0.3)
        z_later = sim.registers()["Z"]["actual"]
        resumed = post(http, "/programs/z-frame.rbp/resume", {})
        finished = wait_state(http, ("done", "stopped", "failed"), timeout=120)
    assert stopped["state"] == "stopped" and "stopped by the operator at the console" in stopped["report"]
    assert drawn.status_code == 200 and b"the drives' readings" in drawn.content
    assert _quick_stops(sim, pressed) == {"Z", "X1", "X2", "U", "P"}
    assert z_later == z_then  # Z stands
    events = [json.loads(x) for x in (folder / "z-frame.journal.jsonl").read_text().splitlines() if x.strip()]
    assert any(e["event"] == "stopped" and "console" in e["reason"] for e in events)
    assert 'id="resume"' in journal_page.text and "stopped by the operator" in journal_page.text
    assert 'id="resume"' in run_page.text
    assert resumed.status_code == 303, resumed.text
    assert finished["state"] == "done", (finished["report"], [e for e in sim.writes() if e.get("event") == "watchdog"])
    record = json.loads((folder / "z-frame.runs.jsonl").read_text().splitlines()[-1])
    assert record["where"] == sim.url
    # the done page's axes are the drives' last reading (M11, G28: the lower roll open, no clamp force)
    final = sim.registers()
    for axis in ("Z", "X1", "X2", "U", "P"):
        assert finished["positions"][axis] == pytest.approx(final[axis]["actual"], abs=0.01), axis
    assert finished["positions"]["U"] == pytest.approx(20.0, abs=0.01) and abs(finished["positions"]["P"]) < 0.01


def test_an_m0_on_the_drives_holds_them_until_continue(drives, tmp_path):
    sim = drives(speedup=200)
    http, _ = client(shop_folder(tmp_path, with_m0=True), link=sim.url)
    with http:
        http.get("/")  # the page that hands the browser its token
        post(http, "/programs/z-frame-m0.rbp/run", {"on": "link"})
        held = wait_state(http, ("m0", "stopped", "failed"))
        before = sim.registers()
        time.sleep(0.3)
        after = sim.registers()
        post(http, "/run/continue")
        done = wait_state(http, ("done", "stopped", "failed"), timeout=60)
    assert held["state"] == "m0" and held["line"] == 13
    assert {a: before[a]["actual"] for a in before} == {a: after[a]["actual"] for a in after}
    assert done["state"] == "done", done


def test_a_measured_pass_on_the_drives_waits_for_the_operators_radius(drives, tmp_path):
    """The built-in machine has no gauge: asked to (the Run form's box), the console waits for the radius of each
    measured pass (the Z-frame's three passes measure the first two), with the drives polled meanwhile (their
    watchdog fed)."""
    sim = drives("--material", "6063-T5", "--section", "Z H=40 B=20 T=2", speedup=200)
    folder = shop_folder(tmp_path)
    http, _ = client(folder, link=sim.url)
    with http:
        http.get("/")
        post(http, "/programs/z-frame.rbp/run", {"on": "link", "measure": "ask"})
        first = wait_state(http, ("measure", "done", "stopped", "failed"))
        page = http.get("/run")
        time.sleep(0.4)  # twice the drives' watchdog: the link keeps talking to them while the operator measures
        wrong = post(http, "/run/measure", {"radius": "about a metre"})
        far = post(http, "/run/measure", {"radius": f"{first['asking']['aim'] * 1.2:.1f}"})  # a typo? asked again
        taken = post(http, "/run/measure", {"radius": f"{first['asking']['aim'] * 0.99:.1f}"})
        second = wait_state(http, ("measure", "done", "stopped", "failed"), seen=first["version"] + 1)
        skipped = post(http, "/run/measure", {"radius": ""})
        done = wait_state(http, ("done", "stopped", "failed"), timeout=60)
    assert first["state"] == "measure" and first["line"] == 14 and first["asking"]["aim"] > 1000, first
    assert 'id="pass"' in page.text and "its radius sets the next pass" in page.text
    assert wrong.status_code == 400 and "a radius in mm" in wrong.json()["why"]
    assert far.status_code == 409 and "enter it again to take it" in far.json()["why"]
    assert taken.status_code == 200 and taken.json()["ok"]
    assert second["state"] == "measure" and second["asking"]["aim"] < first["asking"]["aim"], second
    assert skipped.json() == {"ok": True, "radius": None}
    assert done["state"] == "done", done
    events = [json.loads(line) for line in (folder / "z-frame.journal.jsonl").read_text().splitlines()]
    measured = [e for e in events if e["event"] == "measured"]
    assert [(e["source"], e["radius"] is None) for e in measured] == [("operator", False), ("operator", True)]
    assert measured[0]["radius"] == pytest.approx(first["asking"]["aim"] * 0.99, abs=0.06)


def test_a_refused_start_on_the_drives_says_why(drives, tmp_path):
    sim = drives("--position", "X1=5", speedup=200)
    http, _ = client(shop_folder(tmp_path), link=sim.url)
    with http:
        http.get("/")
        answer = post(http, "/programs/z-frame.rbp/run", {"on": "link"})
        state = http.get("/run/state")
    assert answer.status_code == 422, answer.text
    assert "refused to start, nothing was sent" in answer.text and "X1: stands at 5.000" in answer.text
    assert state.json() == {"state": "idle"}, state.text  # nothing changed: the machine is as it was


# ---------------------------------------------------------------------- rbcnc serve itself
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGUSR1])
def test_serve_prints_its_url_and_a_signal_stops_a_run_on_the_drives(drives, tmp_path, sig):
    sim = drives(speedup=5, log=tmp_path / "sim.log")
    folder = shop_folder(tmp_path)
    served = Served(folder, "--link", sim.url)
    try:
        assert served.banner.startswith(f"rbcnc console on http://127.0.0.1:{served.port}/ ")
        import urllib.request

        with urllib.request.urlopen(served.url + "/") as response:
            cookie = response.headers["set-cookie"].split(";")[0]
        request = urllib.request.Request(served.url + "/programs/z-frame.rbp/run", data=b"on=link", method="POST",
                                         headers={"Origin": served.url, "Cookie": cookie})
        urllib.request.urlopen(request).read()
        deadline = time.monotonic() + 30
        while served.state()["line"] != 14 and time.monotonic() < deadline:
            time.sleep(0.01)
        signalled = time.time()
        served.proc.send_signal(sig)
        served.proc.wait(30)
    finally:
        served.stop()
    assert _quick_stops(sim, signalled) == {"Z", "X1", "X2", "U", "P"}
    events = [json.loads(x) for x in (folder / "z-frame.journal.jsonl").read_text().splitlines() if x.strip()]
    assert events[-1]["event"] == "stopped" and "shut down" in events[-1]["reason"]


@pytest.mark.slow
def test_stop_goes_first_with_thirty_plots_in_flight(drives, tmp_path):
    """Stop is answered on the event loop, never behind page work; heavy pages take their turn in a bounded
    pool and are told 503 when it is full; the link takes the Stop at its next poll."""
    import threading
    import urllib.error
    import urllib.request

    sim = drives(speedup=2, log=tmp_path / "sim.log")
    folder = shop_folder(tmp_path)
    served = Served(folder, "--link", sim.url)
    try:
        with urllib.request.urlopen(served.url + "/") as response:
            cookie = response.headers["set-cookie"].split(";")[0]

        def request(path, data=None):
            asked = urllib.request.Request(served.url + path, data=data, method="POST" if data is not None else "GET",
                                           headers={"Origin": served.url, "Cookie": cookie})
            try:
                with urllib.request.urlopen(asked, timeout=120) as answer:
                    return answer.status, answer.read()
            except urllib.error.HTTPError as refused:
                return refused.code, refused.read()

        assert request("/programs/z-frame.rbp/run", b"on=link")[0] == 200
        deadline = time.monotonic() + 30
        while served.state()["line"] != 14 and time.monotonic() < deadline:  # the first G72 pass: a long Z feed
            time.sleep(0.01)
        statuses: list[int] = []
        plots = [threading.Thread(target=lambda: statuses.append(request("/programs/z-frame.rbp/verify.svg")[0]))
                 for _ in range(30)]
        for plot in plots:
            plot.start()
        time.sleep(0.2)  # all thirty in flight
        at_press = served.state()["index"]
        pressed = time.time()
        assert request("/run/stop", b"")[0] == 200
        for plot in plots:
            plot.join(120)
        deadline = time.monotonic() + 30
        while served.state()["state"] not in ("stopped", "failed") and time.monotonic() < deadline:
            time.sleep(0.02)
        assert served.state()["state"] == "stopped"
    finally:
        served.stop()
    assert _quick_stops(sim, pressed) == {"Z", "X1", "X2", "U", "P"}
    events = [json.loads(x) for x in (folder / "z-frame.journal.jsonl").read_text().splitlines() if x.strip()]
    stopped = events[-1]
    assert stopped["event"] == "stopped" and "operator" in stopped["reason"]
    assert stopped["index"] == at_press  # the link went on to no further operation after Stop
    assert set(statuses) <= {200, 503} and statuses.count(503) >= 30 - 10  # two at work, eight queued, the rest told


def test_serve_on_another_address_prints_a_token_url(tmp_path):
    served = Served(shop_folder(tmp_path), "--host", "0.0.0.0")
    try:
        match = re.search(r"http://0\.0\.0\.0:\d+/\?token=([\w-]{20,})", served.banner)
        import urllib.error
        import urllib.request

        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(served.url + "/")
        import http.cookiejar

        browser = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
        with browser.open(f"{served.url}/?token={match.group(1)}") as response:
            assert response.status == 200 and "z-frame.rbp" in response.read().decode()  # redirected with the cookie
    finally:
        served.stop()
    assert match and refused.value.code == 401


def test_serve_refuses_bad_options(tmp_path):
    import subprocess
    import sys

    both = subprocess.run([sys.executable, "-m", "rbcnc.cli", "serve", "--sim", "--link", "modbus://127.0.0.1:5020"],
                          capture_output=True, text=True, cwd=tmp_path)
    short = subprocess.run([sys.executable, "-m", "rbcnc.cli", "serve", "--token", "abc"], capture_output=True, text=True,
                           cwd=tmp_path)
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        busy = subprocess.run([sys.executable, "-m", "rbcnc.cli", "serve", "--port", str(taken.getsockname()[1])],
                              capture_output=True, text=True, cwd=tmp_path, timeout=30)
    assert both.returncode == 2 and "choose one" in both.stderr
    assert short.returncode == 2 and "16 characters" in short.stderr
    assert busy.returncode == 1 and "Address already in use" in busy.stderr and "rbcnc console on" not in busy.stderr


def test_the_console_doc_lists_every_serve_option():
    import pathlib

    from rbcnc.cli.servers import serve_command

    doc = (pathlib.Path(__file__).parent.parent / "docs" / "console.md").read_text()
    table = set(re.findall(r"^\| `(--[a-z-]+)[^`]*`", doc, re.M)) | set(re.findall(r"^\| `--sim` / `(--link)", doc, re.M))
    options = {opt for param in serve_command.params for opt in param.opts if opt.startswith("--")} - {"--help"}
    assert table == options


@pytest.mark.slow
def test_a_simulated_runs_record_is_of_the_program_as_it_started(tmp_path):
    import hashlib

    folder = shop_folder(tmp_path)
    program = folder / "z-frame.rbp"
    started_with = hashlib.sha256(program.read_bytes()).hexdigest()
    http, _ = client(folder, speedup=40)
    with http:
        http.get("/")
        post(http, "/programs/z-frame.rbp/run", {"on": "sim"})
        wait_state(http, ("running",))
        program.write_text(program.read_text().replace("#<r> = 1000", "#<r> = 1200"))  # edited while it runs
        wait_state(http, ("done",))
    record = json.loads((folder / "z-frame.runs.jsonl").read_text().splitlines()[-1])
    assert record["sha256"] == started_with
    assert {s["target_radius"] for s in record["segments"] if s["kind"] == "G72"} == {1000.0}


def test_ctrl_c_ends_serve_quietly_with_130(tmp_path):
    served = Served(shop_folder(tmp_path))
    served.proc.send_signal(signal.SIGINT)
    assert served.proc.wait(30) == 130
    err = served.proc.stderr.read()
    assert "Aborted" not in err and "Traceback" not in err and "the console stopped" in err


@pytest.mark.slow
def test_a_large_program_is_checked_only_once_the_run_on_the_drives_has_ended(drives, tmp_path):
    """Parts of a check hold the interpreter lock without a pause (a 60 MB program's lines split for
    273 ms, its compile freed in 721 ms): in the console's process that silenced the link, and the drives'
    watchdog stopped the run mid-bend.  During a run on the drives a program past 1 MiB waits."""
    from rbcnc.console.folder import LARGE_WHILE_LINKED

    sim = drives(speedup=10)
    folder = shop_folder(tmp_path)
    move = "G1 Z100 X1=1\nG1 Z200 X1=1\n"
    text = "G21 G90\nM10\nF2400\n" + move * (LARGE_WHILE_LINKED // len(move) + 1) + "M30\n"
    (folder / "small.rbp").write_text("G21 G90\nM10\nF2400\n" + move * 100 + "M30\n")
    (folder / "checked.rbp").write_text(text)  # checked before the run, not yet simulated
    http, _ = client(folder, link=sim.url)
    with http:
        assert http.get("/programs/z-frame.rbp").status_code == 200  # (the page gives the console's cookie)
        assert 'data-pending="no"' in listed(http, timeout=120).text
        started = post(http, "/programs/z-frame.rbp/run", {"on": "link"})
        assert started.status_code == 303
        wait_state(http, ("running",))
        (folder / "big.rbp").write_text(text)  # copied into the folder while the drives run: not checked yet
        waiting = http.get("/programs/big.rbp")
        small = http.get("/programs/small.rbp")
        unsimulated = http.get("/programs/checked.rbp/verify")
        shown = http.get("/programs/checked.rbp")  # its check is kept: the page is shown
        during = http.get("/run/state").json()["state"]
        finished = wait_state(http, ("done", "stopped", "failed"), timeout=120)
        after = http.get("/programs/big.rbp")
    assert during == "running"  # the refusal came while the drives ran
    assert waiting.status_code == 503 and "checked once the run on the drives has ended" in waiting.text
    assert waiting.headers["Retry-After"] == "1"
    assert small.status_code == 200  # a program of ordinary size is checked as ever
    assert unsimulated.status_code == 503 and "simulated once the run on the drives has ended" in unsimulated.text
    assert shown.status_code == 200
    assert finished["state"] == "done", finished["report"]
    assert after.status_code == 200 and "big.rbp" in after.text


def test_the_parts_page_shows_local_times_no_empty_table_and_the_console_has_an_icon(tmp_path):
    http, _ = client(shop_folder(tmp_path))
    with http:
        http.get("/")
        empty = http.get("/programs/z-frame.rbp/history")
        icon = http.get("/static/favicon.svg")
    assert "No part of this program has been run yet" in empty.text and 'id="history"' not in empty.text
    assert icon.status_code == 200 and b"<svg" in icon.content and 'rel="icon"' in empty.text
    from rbcnc.console.app import _local_time

    first, day = _local_time("2026-12-22T00:44:33.587595+00:00", None)
    same, _ = _local_time("2026-12-22T00:50:01.000001+00:00", day)
    assert len(first) == len("2026-12-22 00:44:33") and ":" in same and len(same) == len("00:50:01")


def test_the_picture_on_the_drives_is_bent_from_their_own_readings():
    """The moves the drives' readings make bend the piece as the simulator would: a side roll read at 20 mm
    while Z ran from 300 to 700 bends that stretch, and only that stretch."""
    from rbcnc.interp.compile import compile_source
    from rbcnc.jobs import runs

    compiled = compile_source('MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nG70\nM30\n', "<t>")
    readings = [{"Z": 650.0, "X1": 0.0, "X2": 0.0, "U": 0.0, "P": 8.0},
                {"Z": 300.0, "X1": 0.0, "X2": 0.0, "U": 0.0, "P": 8.0},
                {"Z": 300.0, "X1": 0.0, "X2": 20.0, "U": 0.0, "P": 8.0}]
    readings += [{"Z": 300.0 + 10 * k, "X1": 0.0, "X2": 20.0, "U": 0.0, "P": 8.0} for k in range(1, 41)]
    part = runs.formed_so_far(compiled, runs.moves_read(readings), "plant")
    bent = part.curvature > 0
    assert bent[(part.s > 320) & (part.s < 680)].all() and not bent[(part.s < 280) | (part.s > 720)].any()
    svg = runs.live_svg(compiled, part, "as bent so far")
    assert "as bent so far" in svg and "target contour" in svg

"""Curve files: the format of forming.md, atomic writes, locking, and bad files."""

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap

import pytest
from filelock import FileLock

from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import Curve
from rbcnc.store.curves import create_curve, find_in_store, read_curve, record_trial, store_name
from rbcnc.store.document import CurveFileError, parse_curve, render_curve

SPEC_EXAMPLE = """rbcnc-curve: 1
machine: jing2023
material: 6063-T5
section: {kind: Z, H: 40, B: 20, T: 2}
trials:
  - {d: 18.40, R: 1012.4, at: 2026-12-01T10:02:00Z, program: z-frame.rbp}
  - {d: 22.10, R: 806.0, at: 2026-12-01T10:31:00Z}
fit: {a: 4830.0, b: -0.805, r2: 1.0, n: 2}
"""
SECTION = {"kind": "Z", "H": 40.0, "B": 20.0, "T": 2.0}


def new(tmp_path, name="c.yaml"):
    path = str(tmp_path / name)
    create_curve(path, Curve("jing2023", "6063-T5", SECTION))
    return path


def test_the_spec_example_reads_and_round_trips():
    curve = parse_curve(SPEC_EXAMPLE)
    assert curve.machine == "jing2023" and curve.material == "6063-T5" and curve.section == SECTION
    assert curve.trials[0] == Trial(18.4, 1012.4, "2026-12-01T10:02:00Z", "z-frame.rbp")
    text = render_curve(curve)
    assert parse_curve(text) == curve
    for key in ("rbcnc-curve: 1", "machine: jing2023", "material: 6063-T5", "section: {kind: Z, H: 40, B: 20, T: 2}", "fit: {a: "):
        assert key in text
    assert "  - {d: 18.4, R: 1012.4, at: '2026-12-01T10:02:00Z', program: z-frame.rbp}" in text


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "mapping"),
        ("rbcnc-curve: 2\n", "rbcnc-curve"),
        (SPEC_EXAMPLE[:120], "section|YAML|trial"),
        (SPEC_EXAMPLE.replace("d: 22.10", "d: -3"), "trial 2 d must be positive"),
        (SPEC_EXAMPLE.replace("R: 806.0", "R: lots"), "trial 2 R must be a number"),
        ("rbcnc-curve: 1\nmachine: x\nmaterial: y\nsection: [1, 2\n", "YAML"),
    ],
)
def test_bad_curve_files_say_what_and_where(text, match):
    with pytest.raises(CurveFileError, match=match) as caught:
        parse_curve(text, "shop/curve.yaml")
    assert "shop/curve.yaml" in str(caught.value)


def test_record_appends_and_refits(tmp_path):
    path = new(tmp_path)
    record_trial(path, Trial(18.4, 1012.4, "2026-12-01T10:02:00Z"))
    record_trial(path, Trial(22.1, 806.0))
    curve = read_curve(path)
    assert [t.d for t in curve.trials] == [18.4, 22.1]
    assert "fit: {a: 4786.8489, b: -0.80364356, r2: 1, n: 2}" in open(path).read()


def test_creating_over_a_curve_is_refused(tmp_path):
    path = new(tmp_path)
    record_trial(path, Trial(18.4, 1012.4))
    with pytest.raises(CurveFileError, match="already exists"):
        create_curve(path, Curve("jing2023", "6063-T5", SECTION))
    assert len(read_curve(path).trials) == 1


def test_a_curve_of_another_machine_is_refused_and_left_alone(tmp_path):
    path = new(tmp_path)
    before = open(path).read()
    with pytest.raises(CurveFileError, match="belongs to machine jing2023"):
        record_trial(path, Trial(18.4, 1012.4), expect=("other", "6063-T5", "Z", ()))
    assert open(path).read() == before


def test_bad_trial_writes_nothing(tmp_path):
    path = new(tmp_path)
    before = open(path).read()
    with pytest.raises(ValueError):
        record_trial(path, Trial(-1, 1000))
    assert open(path).read() == before


def test_store_finds_a_curve_by_machine_material_and_section(tmp_path):
    create_curve(str(tmp_path / "odd-name.yaml"), Curve("jing2023", "6063-T5", SECTION))
    assert find_in_store(str(tmp_path), "JING2023", "6063-t5", {"kind": "z", "H": 40, "B": 20, "T": 2}).endswith("odd-name.yaml")
    assert find_in_store(str(tmp_path), "jing2023", "6061-T6", SECTION) is None
    named = tmp_path / store_name("jing2023", "6061-T6", SECTION)
    create_curve(str(named), Curve("jing2023", "6061-T6", SECTION))
    assert find_in_store(str(tmp_path), "jing2023", "6061-T6", SECTION) == str(named)


def _record_many(path, worker, count):
    for i in range(count):
        record_trial(path, Trial(10 + worker + i / 100, 1000 + 10 * worker + i))


def test_concurrent_recorders_lose_nothing(tmp_path):
    path = new(tmp_path)
    ctx = multiprocessing.get_context("spawn")
    workers = [ctx.Process(target=_record_many, args=(path, w, 12)) for w in range(4)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(60)
        assert w.exitcode == 0
    trials = read_curve(path).trials
    assert len(trials) == 48
    assert len({(t.d, t.R) for t in trials}) == 48


def test_a_killed_writer_leaves_the_last_good_file(tmp_path):
    path = new(tmp_path)
    record_trial(path, Trial(18.4, 1012.4))
    good = open(path).read()
    # a writer that holds the lock and has written half of its temporary file ...
    script = textwrap.dedent(
        f"""
        import sys, time, tempfile, os
        from filelock import FileLock
        lock = FileLock({os.path.abspath(path) + ".lock"!r})
        lock.acquire()
        handle = tempfile.NamedTemporaryFile("w", dir={str(tmp_path)!r}, prefix=".~", suffix=".tmp", delete=False)
        handle.write({good[: len(good) // 2]!r}); handle.flush()
        print("writing", flush=True)
        time.sleep(120)
        """
    )
    writer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert writer.stdout.readline().strip() == "writing"
    os.kill(writer.pid, signal.SIGKILL)  # ... is killed
    writer.wait(10)
    assert open(path).read() == good
    with FileLock(os.path.abspath(path) + ".lock").acquire(timeout=0):  # the lock died with its holder: free at once
        pass
    record_trial(path, Trial(22.1, 806.0))
    assert len(read_curve(path).trials) == 2
    assert find_in_store(str(tmp_path), "jing2023", "6063-T5", SECTION) == path


def cli(*args):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_curve_commands_end_to_end(tmp_path):
    path = tmp_path / "z.yaml"
    made = cli("curve", "new", path, "--machine", "jing2023", "--material", "6063-T5", "--section", "Z H=40 B=20 T=2")
    assert made.returncode == 0, made.stderr
    prior = json.loads(cli("curve", "predict", path, "--radius", "1000", "--json").stdout)
    assert prior["regime"] == "prior" and 15 < prior["d"] < 25
    assert cli("curve", "record", path, "--feed", "18.4", "--radius", "1012.4", "--program", "z.rbp").returncode == 0
    one = json.loads(cli("curve", "predict", path, "--radius", "1012.4", "--json").stdout)
    assert one["regime"] == "one-trial" and one["d"] == pytest.approx(18.4)
    recorded = cli("curve", "record", path, "--feed", "22.1", "--radius", "806", "--note", "second")
    assert "2 trial(s)" in recorded.stdout and "R² = 1.00000" in recorded.stdout
    back = json.loads(cli("curve", "predict", path, "--feed", "18.4", "--json").stdout)
    assert back["regime"] == "fit" and back["radius"] == pytest.approx(1012.4, rel=0.01)
    shown = json.loads(cli("curve", "show", path, "--json").stdout)
    assert [t["note"] if "note" in t else None for t in shown["trials"]] == [None, "second"]
    assert all(abs(t["residual_pct"]) < 1 for t in shown["trials"])
    assert "residual" in cli("curve", "show", path).stdout
    for name in ("curve.png", "curve.svg"):
        plotted = cli("curve", "plot", path, "-o", tmp_path / name)
        assert plotted.returncode == 0, plotted.stderr
        assert (tmp_path / name).stat().st_size > 5000
    assert (tmp_path / "curve.png").read_bytes()[:4] == b"\x89PNG"


def test_forming_calculator():
    out = cli("forming", "radius", "--feed", "18.4", "--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--json")
    found = json.loads(out.stdout)
    assert found["loaded_radius"] == pytest.approx(931.94, abs=0.01)
    assert found["finished_radius"] == pytest.approx(1059.35, abs=0.01)
    assert (found["modulus_mpa"], found["yield_mpa"], found["hardening_mpa"]) == (68900, 145, 350)
    straight = json.loads(cli("forming", "radius", "--feed", "1", "--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--json").stdout)
    assert straight["finished_radius"] is None
    feed = json.loads(cli("forming", "feed", "--radius", "1059.35", "--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--json").stdout)
    assert feed["feed"] == pytest.approx(18.4, abs=1e-3)


@pytest.mark.parametrize(
    "args, message",
    [
        (["forming", "feed", "--radius", "0"], "positive"),
        (["forming", "feed", "--radius", "-100"], "positive"),
        (["forming", "feed", "--radius", "50"], "out of reach"),
        (["forming", "radius", "--feed", "75"], "past the side-roll travel"),
        (["forming", "radius", "--feed", "10", "--machine", "nope"], "unknown machine"),
        (["forming", "radius", "--feed", "10", "--material", "unobtainium"], "unknown material"),
        (["forming", "radius", "--feed", "10", "--section", "HEX D=3"], "unknown section kind"),
        (["forming", "radius", "--feed", "10", "--section", "Z H=40 B=20"], "needs T="),
    ],
)
def test_forming_bad_input(args, message):
    defaults = {"--material": "6063-T5", "--section": "Z H=40 B=20 T=2"}
    for key, value in defaults.items():
        if key not in args:
            args = args + [key, value]
    proc = cli(*args)
    assert proc.returncode == 1, proc.stdout
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_curve_commands_on_a_broken_file_write_nothing(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text(SPEC_EXAMPLE[:150])
    before = path.read_bytes()
    for args in (["record", path, "--feed", "10", "--radius", "1000"], ["predict", path, "--radius", "1000"], ["show", path]):
        proc = cli("curve", *args)
        assert proc.returncode == 1 and str(path) in proc.stderr and "Traceback" not in proc.stderr
    assert path.read_bytes() == before
    good = tmp_path / "good.yaml"
    good.write_text(SPEC_EXAMPLE)
    proc = cli("curve", "record", good, "--feed", "75", "--radius", "100")
    assert proc.returncode == 1 and "travel" in proc.stderr
    assert good.read_text() == SPEC_EXAMPLE


def test_the_physics_model_is_the_default_and_old_files_read_as_it(tmp_path):
    """Curves made before the physics model say ``model: default``; a hand-written one may say nothing."""
    made = tmp_path / "new.yaml"
    assert "(physics model)" in cli("curve", "new", made, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2").stdout
    assert "model: physics" in made.read_text()
    for header in ("model: default\n", ""):
        path = tmp_path / f"old{len(header)}.yaml"
        path.write_text("rbcnc-curve: 1\nmachine: jing2023\nmaterial: 6063-T5\nsection: {kind: Z, H: 40, B: 20, T: 2}\n"
                        f"{header}trials:\n  - {{d: 18.40, R: 1012.4}}\n  - {{d: 22.10, R: 806.0}}\n")
        shown = cli("curve", "predict", path, "--radius", "1000", "--json")
        assert shown.returncode == 0, shown.stderr
        assert json.loads(shown.stdout)["model"] == "physics"
        assert cli("curve", "record", path, "--feed", "15.0", "--radius", "1300").returncode == 0
        assert "model: physics" in path.read_text() and "{d: 18.4, R: 1012.4}" in path.read_text()
    local = tmp_path / "local.yaml"
    assert "(local model)" in cli("curve", "new", local, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2",
                                  "--model", "local").stdout
    assert "model: local" in local.read_text()


@pytest.mark.slow
def test_curve_show_reports_the_fitted_parameters_with_their_uncertainty(tmp_path):
    path = tmp_path / "z.yaml"
    cli("curve", "new", path, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2")
    for feed, radius in ((18.6, 1000), (12.9, 1600), (9.7, 2300)):
        assert cli("curve", "record", path, "--feed", feed, "--radius", radius).returncode == 0
    shown = cli("curve", "show", path)
    fitted = next(line for line in shown.stdout.splitlines() if "fitted:" in line)
    for name in ("yield ×", "hardening ×", "pinch ", "concentration ", "feed scale ×"):
        assert name in fitted
    assert "AT ITS BOUND" not in fitted
    physics = {p["name"]: p for p in json.loads(cli("curve", "show", "--json", path).stdout)["fit"]["physics"]}
    assert set(physics) == {"yield", "hardening", "pinch", "concentration", "feed scale"}
    assert physics["pinch"]["prior_width"] == 0.2 and physics["yield"]["prior_width"] == pytest.approx(10.0)
    # three bends teach the pinch (its spread narrows from the prior's) but hardly the hardening
    assert physics["pinch"]["sd"] < 0.2 and physics["hardening"]["sd"] > 20
    # trials no plausible machine makes: the parameter that runs out is named at its bound
    wild = tmp_path / "wild.yaml"
    cli("curve", "new", wild, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2")
    for feed, radius in ((18.2, 1000), (11.5, 1600)):
        cli("curve", "record", wild, "--feed", feed, "--radius", radius)
    assert "AT ITS BOUND" in cli("curve", "show", wild).stdout


@pytest.mark.slow
def test_first_records_at_once_all_land_in_the_one_curve_they_make(tmp_path):
    """No curve yet; four parts measured and recorded at the same moment (four programs of one profile): the
    first record makes the store's curve, the others find it, and every trial is kept. Ten tries."""
    import shutil

    from .linkkit import PROGRAMS

    cli = [sys.executable, "-m", "rbcnc.cli"]
    programs = []
    for number in range(4):
        program = tmp_path / f"z{number}.rbp"
        program.write_text((PROGRAMS / "z-frame.rbp").read_text())
        done = subprocess.run(cli + ["run", str(program), "--seed", str(number)], capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0, done.stderr
        programs.append(program)
    kept = 0
    for _ in range(10):
        shutil.rmtree(tmp_path / "curves", ignore_errors=True)
        recorders = [subprocess.Popen(cli + ["record", str(p), "--radius", str(990 + i), "--line", "14"],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                     for i, p in enumerate(programs)]
        for recorder in recorders:
            _, err = recorder.communicate(timeout=120)
            assert recorder.returncode == 0, err
        (curve,) = (tmp_path / "curves").glob("*.yaml")
        kept += len(read_curve(str(curve)).trials)
    assert kept == 40

"""A compile resumed from a checkpoint (interp/resume.py) equals the compile from the start, edit by edit.

Random edits of real programs (a number changed, a blank added, a line inserted or deleted, a syntax
error made and mended), each compiled twice: from the previous compile's checkpoints and from the
start. The canon, the diagnostics, the segments and the explanations must be the same, and the
resumed compile must really have resumed where it could.
"""

from __future__ import annotations

import os
import pathlib
import random

import pytest

from rbcnc.canon import trace
from rbcnc.interp.compile import compile_source

from .golden import HERE

ROOT = HERE.parent.parent
HEAD = 'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=4000\nG70\nG0 Z100\n'


def radii(blocks: int) -> str:
    return HEAD + "".join(f"G72 R{900 + 2100 * i / blocks:.1f} A0.05\n" for i in range(blocks)) + "M30\n"


def same(resumed, full) -> None:
    assert trace(resumed.ops) == trace(full.ops)
    assert [op.to_json() for op in resumed.ops] == [op.to_json() for op in full.ops]  # columns and origins too
    said = [(d.code, d.line, d.column, d.message, d.hint) for d in resumed.diagnostics]
    assert said == [(d.code, d.line, d.column, d.message, d.hint) for d in full.diagnostics]
    assert resumed.segments == full.segments
    assert {k: (v.radius, v.feed, v.regime) for k, v in resumed.explanations.items()} == \
        {k: (v.radius, v.feed, v.regime) for k, v in full.explanations.items()}


def edit(lines: list[str], rng: random.Random) -> list[str]:
    lines = list(lines)
    row = rng.randrange(len(lines))
    what = rng.randrange(6)
    if what == 0:  # a number moved
        lines[row] = lines[row].replace("0", "1", 1) if "0" in lines[row] else lines[row] + " "
    elif what == 1:
        lines[row] += "  "
    elif what == 2:
        lines.insert(row, "G4 P0.5")
    elif what == 3 and len(lines) > 8:
        del lines[row]
    elif what == 4:
        lines[row] = lines[row] + " G1 Z"  # a syntax error (or a follow-on)
    else:
        lines[row] = lines[row].replace("R", "R1", 1)
    return lines


def unsafe(blocks: int) -> str:
    """Radii with the machine's limits broken now and then (the safety checks run over every operation): the
    lower roll opened under the piece, Z moved unclamped, a side roll past its travel."""
    lines = radii(blocks).split("\n")
    for row in range(len(lines) - 40, 8, -40):
        lines[row:row] = ["M11", "G0 Z200", "M10", "G0 X1=999", "G0 X1=0"]
    return "\n".join(lines)


@pytest.mark.parametrize("name", ["radii", "unsafe", "z-frame", "three-radius-frame", "angle-arc", "ring",
                                  "wave-frame"])
def test_a_resumed_compile_equals_the_compile_from_the_start(name, tmp_path):
    source = radii(300) if name == "radii" else unsafe(300) if name == "unsafe" else \
        (ROOT / "programs" / f"{name}.rbp").read_text()
    path = str(tmp_path / f"{name}.rbp")
    lines = source.split("\n")
    previous = compile_source(source, path, keep=True)
    rng = random.Random(name)
    resumed = 0
    for _ in range(40):
        lines = edit(lines, rng)
        text = "\n".join(lines)
        again = compile_source(text, path, keep=True, previous=previous)
        same(again, compile_source(text, path))
        resumed += again.resumed_at is not None and again.resumed_at > 0
        previous = again
    if name == "wave-frame":  # O-word subs and calls: always from the start
        assert resumed == 0
    elif name in ("radii", "unsafe"):
        assert resumed >= 20
    if name == "unsafe":  # the safety checks resumed too, and found what a check from the start finds
        assert previous.kept is not None and previous.kept.checked is not None
        assert sum(d.code in ("E513", "E514") for d in previous.diagnostics) >= 10


def test_a_change_to_the_g71_e2_a_g72_looked_ahead_to_resumes_before_that_g72(tmp_path):
    """A G72 without L rolls to the edge a later G71 E2 leaves: a checkpoint after the G72 depends on that line."""
    body = [f"G72 R{1000 + i} L10" for i in range(200)] + ["G72 R1500"] + ["G4 P0.1"] * 200 + ["G71 E2 R1500 Q200"]
    text = HEAD.replace("G0 Z100\n", "G71 E1 R1000\n") + "\n".join(body) + "\nM30\n"
    path = str(tmp_path / "ahead.rbp")
    previous = compile_source(text, path, keep=True)
    changed = text.replace("Q200", "Q250")
    again = compile_source(changed, path, keep=True, previous=previous)
    same(again, compile_source(changed, path))
    assert again.resumed_at is not None and 0 < again.resumed_at <= 6 + 200  # not after the G72 at block 206


def test_a_curve_recorded_into_the_store_is_read_again_not_trusted(tmp_path):
    """The curve store changed (a curve added): the state after the first cycle came from the store as it was."""
    path = tmp_path / "radii.rbp"
    text = radii(200)
    previous = compile_source(text, str(path), keep=True)
    assert any(d.code == "W502" for d in previous.diagnostics)  # no curve: the prior
    store = tmp_path / "curves"
    store.mkdir()
    from rbcnc.jobs import curves as curve_tools

    curve_tools.new_curve(str(store / "z40.yaml"), "jing2023", "6063-T5", "Z H=40 B=20 T=2", "physics")
    changed = text.replace("G72 R1950.0", "G72 R1951.0")
    again = compile_source(changed, str(path), keep=True, previous=previous)
    full = compile_source(changed, str(path))
    same(again, full)
    assert again.resumed_at is None and not any(d.code == "W502" for d in again.diagnostics)


def test_a_database_store_is_never_taken_on_trust(tmp_path, monkeypatch):
    monkeypatch.setitem(os.environ, "RBCNC_CURVES", "postgresql://nobody@127.0.0.1:1/rbcnc")
    path = str(tmp_path / "radii.rbp")
    previous = compile_source(radii(100), path, keep=True)
    again = compile_source(radii(100).replace("R1005.0", "R1006.0"), path, keep=True, previous=previous)
    assert again.resumed_at is None or again.resumed_at == 0


def test_a_compile_without_keep_keeps_nothing(tmp_path):
    found = compile_source(radii(50), str(pathlib.Path(tmp_path) / "x.rbp"))
    assert found.kept is None and found.resumed_at is None


def test_a_machine_profile_changed_on_disk_is_read_again(tmp_path):
    """The profile a checkpoint's setup was loaded from changed: nothing after it is taken on trust."""
    import shutil

    profile = tmp_path / "press.yaml"
    shutil.copy(ROOT / "rbcnc" / "machine" / "profiles" / "jing2023.yaml", profile)
    path = str(tmp_path / "radii.rbp")
    text = 'MACHINE "press.yaml"\n' + radii(200)
    previous = compile_source(text, path, keep=True)
    assert previous.kept is not None and not any(d.is_error for d in previous.diagnostics)
    profile.write_text(profile.read_text().replace("max_passes: 20 ", "max_passes: 19 "))
    os.utime(profile, ns=(1, 1))  # a different time, whatever the clock's resolution
    changed = text.replace("G72 R1950.0", "G72 R1951.0")
    again = compile_source(changed, path, keep=True, previous=previous)
    same(again, compile_source(changed, path))
    assert again.resumed_at is None

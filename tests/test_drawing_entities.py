"""Every entity type a CAD program writes: the part's lines are read, everything else is left out and said.

A drawing is made with ezdxf for each kind, alone and beside a part; no kind may end in an internal
error. The part kinds are read into a program; the others are left out with the import's one line
(or, where a drawing holds nothing else, refused naming what it holds).
"""

import math
import re
import subprocess
import sys

import ezdxf
import pytest

from rbcnc.drawing import part, program, reader

Z = ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2"]
QUARTER = [(1000 * math.cos(a), 1000 * math.sin(a)) for a in (i * math.pi / 12 for i in range(7))]  # R1000, 90°


def rbcnc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def new_doc():
    doc = ezdxf.new("R2000")  # (the oldest version every kind below is written in)
    doc.header["$INSUNITS"] = 4
    return doc


def _block(doc):
    block = doc.blocks.new("PART")
    block.add_arc((0, 0), 1000, 0, 60)
    return "PART"


# each: how to draw one part of that kind (a model space, its document)
PART_KINDS = {
    "LINE": lambda m, d: m.add_line((0, 0), (800, 0)),
    "ARC": lambda m, d: m.add_arc((0, 0), 1000, 0, 60),
    "CIRCLE": lambda m, d: m.add_circle((0, 0), 600),
    "LWPOLYLINE with bulges and widths": lambda m, d: m.add_lwpolyline(
        [(0, 0, 5, 5, 0), (500, 0, 5, 5, math.tan(math.radians(60) / 4)),
         (500 + 1000 * math.sin(math.radians(60)), 1000 - 1000 * math.cos(math.radians(60)), 5, 5, 0)],
        format="xyseb"),
    "POLYLINE 2D with a bulge": lambda m, d: m.add_polyline2d(
        [(0, 0, 0, 0, math.tan(math.radians(45) / 4)), (1000 * math.sin(math.radians(45)),
                                                        1000 - 1000 * math.cos(math.radians(45)), 0, 0, 0)],
        format="xyseb"),
    "POLYLINE 3D, flat": lambda m, d: m.add_polyline3d([(0, 0, 5), (400, 0, 5), (800, 0, 5)]),
    "SPLINE by fit points": lambda m, d: m.add_spline(QUARTER),
    "SPLINE by fit points, the last repeated": lambda m, d: m.add_spline(QUARTER + [QUARTER[-1]]),
    "SPLINE by fit points, one in the middle repeated": lambda m, d: m.add_spline(QUARTER[:3] + QUARTER[2:]),
    "SPLINE by control points": lambda m, d: m.add_open_spline(QUARTER, degree=3),
    "SPLINE by control points, one repeated": lambda m, d: m.add_open_spline(QUARTER[:3] + QUARTER[2:], degree=3),
    "SPLINE through a control frame": lambda m, d: m.add_spline_control_frame(QUARTER),
    "ELLIPSE, a quarter": lambda m, d: m.add_ellipse((0, 0), major_axis=(1200, 0), ratio=0.6, start_param=0,
                                                     end_param=math.pi / 2),
    "INSERT of an ARC": lambda m, d: m.add_blockref(_block(d), (100, 100)),
}


def _hatch(m):
    m.add_hatch().paths.add_polyline_path([(0, 0), (10, 0), (10, 10)])


def _mpolygon(m):
    m.add_mpolygon().paths.add_polyline_path([(0, 0), (10, 0), (10, 10)])


def _dimension(m):
    m.add_linear_dim(base=(0, -50), p1=(0, 0), p2=(100, 0)).render()


SAT = ["700 0 1 0", "@33 Open Design Alliance ACIS Builder @12 ACIS 700 NT @24 Sat Jan 01 00:00:00 2000 ",
       "1 9.9999999999999995e-07 1e-10 ", "End-of-ACIS-data"]  # an empty ACIS body, as text (DXF R2000)


def _acis(add):
    def draw(m):
        body = add(m)
        body.sat = SAT
    return draw


def _mesh(m):
    with m.add_mesh().edit_data() as data:
        data.vertices = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
        data.faces = [(0, 1, 2)]


# each: something a drawing holds beside the part (its kind as the import names it, how to draw it)
OTHER_KINDS = {
    "TEXT": lambda m: m.add_text("PART 17"),
    "MTEXT": lambda m: m.add_mtext("bend to R1000"),
    "DIMENSION": _dimension,
    "HATCH": _hatch,
    "MPOLYGON": _mpolygon,
    "POINT": lambda m: m.add_point((0, 0)),
    "SOLID": lambda m: m.add_solid([(0, 0), (1, 0), (0, 1)]),
    "TRACE": lambda m: m.add_trace([(0, 0), (1, 0), (0, 1)]),
    "3DFACE": lambda m: m.add_3dface([(0, 0, 0), (1, 0, 0), (0, 1, 0)]),
    "LEADER": lambda m: m.add_leader([(0, 0), (10, 10)]),
    "MLINE": lambda m: m.add_mline([(0, 0), (10, 0)]),
    "XLINE": lambda m: m.add_xline((0, 0), (1, 0)),
    "RAY": lambda m: m.add_ray((0, 0), (1, 0)),
    "REGION": _acis(lambda m: m.add_region()),
    "3DSOLID": _acis(lambda m: m.add_3dsolid()),
    "BODY": _acis(lambda m: m.add_body()),
    "MESH": _mesh,
    "POLYLINE (a mesh)": lambda m: m.add_polymesh((2, 2)),
    "WIPEOUT": lambda m: m.add_wipeout([(0, 0), (10, 0), (10, 10)]),
    "HELIX": lambda m: m.add_helix(10, 2, 3),
    "ATTDEF": lambda m: m.add_attdef("TAG", (0, 0)),
    "SHAPE": lambda m: m.add_shape("X", (0, 0)),
}


@pytest.mark.parametrize("kind", sorted(PART_KINDS))
def test_every_part_kind_is_read_into_a_program_that_passes_the_checker(tmp_path, kind):
    doc = new_doc()
    PART_KINDS[kind](doc.modelspace(), doc)
    path = str(tmp_path / "part.dxf")
    doc.saveas(path)
    drawing = reader.read(path)
    imported = program.write(drawing, part.segments(drawing, 0.5), "6063-T5", "Z H=40 B=20 T=2")
    assert imported.developed_length > 100
    assert "G72" in imported.text and imported.text.endswith("M30\n")
    from rbcnc.interp.compile import compile_source

    assert not compile_source(imported.text.encode(), str(tmp_path / "part.rbp")).errors


def test_a_spline_with_a_repeated_fit_point_is_the_curve_without_it(tmp_path):
    """The repeat draws nothing: the program is the one of the same spline through its distinct points."""
    texts = []
    for points in (QUARTER, QUARTER + [QUARTER[-1]], QUARTER[:3] + QUARTER[2:]):
        doc = new_doc()
        doc.modelspace().add_spline(points)
        path = str(tmp_path / "s.dxf")
        doc.saveas(path)
        drawing = reader.read(path)
        texts.append(program.write(drawing, part.segments(drawing, 0.5), "6063-T5", "Z H=40 B=20 T=2").text)
    assert texts[0] == texts[1] == texts[2]


@pytest.mark.parametrize("kind", sorted(OTHER_KINDS))
def test_every_other_kind_beside_a_part_is_left_out_by_name(tmp_path, kind):
    doc = new_doc()
    msp = doc.modelspace()
    msp.add_arc((0, 0), 1000, 0, 60)
    OTHER_KINDS[kind](msp)
    path = str(tmp_path / "part.dxf")
    doc.saveas(path)
    drawing = reader.read(path)
    assert [p.kind for p in drawing.pieces] == ["ARC"]
    assert len(ezdxf.readfile(path).modelspace()) == 2  # the drawing holds it
    assert reader.left_out(drawing.ignored) == f"1 {kind}"


def test_a_drawing_of_nothing_but_notes_is_refused_naming_what_it_holds(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    for kind in ("TEXT", "DIMENSION", "HATCH", "POINT"):
        OTHER_KINDS[kind](msp)
    path = tmp_path / "notes.dxf"
    doc.saveas(path)
    done = rbcnc("import", path, *Z)
    assert done.returncode == 1 and "Traceback" not in done.stderr and "internal error" not in done.stderr
    assert "no LINE, ARC, CIRCLE" in done.stderr
    for kind in ("TEXT", "DIMENSION", "HATCH", "POINT"):
        assert f"1 {kind}" in done.stderr


def test_a_circle_imports_as_a_ring_with_its_flats_named_and_the_rest_is_said_in_one_line(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    msp.add_circle((0, 0), 600)
    msp.add_text("RING 1")
    msp.add_linear_dim(base=(0, -700), p1=(-600, 0), p2=(600, 0)).render()
    path = tmp_path / "ring.dxf"
    doc.saveas(path)
    done = rbcnc("import", path, *Z, "-o", tmp_path / "ring.rbp")
    assert done.returncode == 0, done.stderr
    left = [line for line in done.stderr.splitlines() if line.startswith("left out:")]
    assert left == ["left out: 1 DIMENSION, 1 TEXT (not lines of the part)"]
    text = (tmp_path / "ring.rbp").read_text()
    assert "closed ring" in text and "flats" in text
    assert text.count("G71 E1 R600") == 1 and text.count("G71 E2 R600") == 1  # both ends pre-bent
    from rbcnc.machine.profile import load_profile

    profile = load_profile("jing2023")
    span = profile.rolls.x0 + profile.prebend_overlap  # what a pre-bend bends of its end
    rolled = sum(float(n) for n in re.findall(r"G72 R600 L([\d.]+)", text))
    assert rolled + 2 * span == pytest.approx(2 * math.pi * 600, abs=0.01)  # the whole circle is bent
    checked = rbcnc("check", tmp_path / "ring.rbp")
    assert checked.returncode == 0, checked.stdout + checked.stderr

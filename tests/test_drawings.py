"""From drawing to program and back: import, verify --against, export (issue 12)."""

import json
import math
import re
import subprocess
import sys

import ezdxf
import pytest

from .golden import HERE

ROOT = HERE.parent.parent
DRAWINGS = ROOT / "tests" / "drawings"
Z = ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2"]


def rbcnc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


class Pen:
    """Draws a tangent chain of straights and arcs (turning left) with ezdxf."""

    def __init__(self, units=4, layer="0"):
        self.doc = ezdxf.new("R2010")
        self.doc.header["$INSUNITS"] = units
        self.msp = self.doc.modelspace()
        self.x = self.y = self.h = 0.0
        self.layer = layer

    def line(self, length):
        nx, ny = self.x + length * math.cos(self.h), self.y + length * math.sin(self.h)
        self.msp.add_line((self.x, self.y), (nx, ny), dxfattribs={"layer": self.layer})
        self.x, self.y = nx, ny
        return self

    def arc(self, radius, degrees):
        cx, cy = self.x - radius * math.sin(self.h), self.y + radius * math.cos(self.h)
        a0 = math.degrees(self.h) - 90
        self.msp.add_arc((cx, cy), radius, a0, a0 + degrees, dxfattribs={"layer": self.layer})
        self.h += math.radians(degrees)
        self.x, self.y = cx + radius * math.sin(self.h), cy - radius * math.cos(self.h)
        return self

    def save(self, path):
        self.doc.saveas(path)
        return path


def lines_dxf(path, lines):
    """A DXF R12 file of loose LINE entities in mm, written as text: tens of thousands of them in a blink
    (ezdxf takes seconds to build and save as many; the reader is what these tests are about)."""
    out = ["0", "SECTION", "2", "HEADER", "9", "$INSUNITS", "70", "4", "0", "ENDSEC", "0", "SECTION", "2", "ENTITIES"]
    for (x1, y1), (x2, y2) in lines:
        out += ["0", "LINE", "8", "0", "10", repr(x1), "20", repr(y1), "30", "0.0", "11", repr(x2), "21", repr(y2),
                "31", "0.0"]
    path.write_text("\n".join(out + ["0", "ENDSEC", "0", "EOF", ""]))
    return path


def import_to(tmp_path, drawing, *extra):
    out = tmp_path / "part.rbp"
    proc = rbcnc("import", drawing, *Z, "-o", out, *extra)
    return proc, out


@pytest.mark.slow
@pytest.mark.parametrize("build", ["lines-and-arcs", "lwpolyline", "polyline"])
def test_lines_arcs_and_bulged_polylines_round_trip_within_2_tenths(tmp_path, build):
    drawing = tmp_path / "part.dxf"
    if build == "lines-and-arcs":
        Pen().line(150).arc(1200, 40).line(200).arc(800, 30).line(150).save(drawing)
    else:
        # the same part as one polyline: straights, and arcs as bulges (tan of a quarter of the sweep)
        pen = Pen().line(150).arc(1200, 40).line(200).arc(800, 30).line(150)
        points = []
        for entity in pen.msp:
            if entity.dxftype() == "LINE":
                points.append((entity.dxf.start.x, entity.dxf.start.y, 0.0))
            else:
                sweep = entity.dxf.end_angle - entity.dxf.start_angle
                start = entity.start_point
                points.append((start.x, start.y, math.tan(math.radians(sweep) / 4)))
        points.append((pen.x, pen.y, 0.0))
        doc = ezdxf.new("R2010")
        doc.header["$INSUNITS"] = 4
        if build == "lwpolyline":
            doc.modelspace().add_lwpolyline(points, format="xyb")
        else:
            polyline = doc.modelspace().add_polyline2d([(x, y) for x, y, _ in points])
            for vertex, (_, _, bulge) in zip(polyline.vertices, points):
                vertex.dxf.bulge = bulge
        doc.saveas(drawing)
    proc, program = import_to(tmp_path, drawing)
    assert proc.returncode == 0, proc.stderr
    text = program.read_text()
    assert "G72 R1200 A40" in text and "G72 R800 A30" in text and text.count("G72 R0 L") == 3
    assert "STOCK LENGTH=" in text and rbcnc("check", program).returncode == 0
    verify = rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--json")
    data = json.loads(verify.stdout)
    # one continuous pass: at each tangent point the side roll ramps over the transition length (52 mm), where
    # the drawing's curvature steps; that costs about Δκ·h²/6, 0.14 mm between a straight and R800 (a pass that
    # stopped at each tangent point to raise the roll at rest matched it to 0.05 mm, and marked the profile there)
    assert verify.returncode == 0 and data["max_deviation_mm"] <= 0.2, data
    assert data["reference"] == "the drawing's own entities"
    assert len(data["entities"]) == (5 if build == "lines-and-arcs" else 1)  # judged entity by entity
    assert {"max_deviation_mm", "rms_deviation_mm", "handle"} <= set(data["entities"][0])


def test_curved_ends_are_pre_bent_and_an_inch_drawing_is_converted(tmp_path):
    drawing = Pen(units=1).arc(40, 30).line(8).arc(40, 30).save(tmp_path / "inch.dxf")  # inches: R1016 mm
    proc, program = import_to(tmp_path, drawing)
    assert proc.returncode == 0, proc.stderr
    text = program.read_text()
    assert "inches, converted to mm (x25.4)" in text
    assert "G71 E1 R1016 Q60" in text and "G71 E2 R1016 Q60" in text
    data = json.loads(rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--json").stdout)
    # the arcs and the straight roll as one continuous pass: the side roll ramps over the transition length
    # (the side roll's radius, 52 mm) at each tangent point, where the drawing's curvature steps
    assert data["max_deviation_mm"] <= 0.25, data


@pytest.mark.slow
def test_splines_and_ellipses_become_the_fewest_segments_within_the_tolerance(tmp_path):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    # a quarter of an ellipse, 1500 x 900 mm: its curvature varies along it
    msp.add_ellipse((0, 0), major_axis=(1500, 0), ratio=0.6, start_param=-math.pi / 2, end_param=0)
    drawing = tmp_path / "ellipse.dxf"
    doc.saveas(drawing)
    coarse, fine = tmp_path / "coarse", tmp_path / "fine"
    coarse.mkdir()
    fine.mkdir()
    loose, loose_program = import_to(coarse, drawing, "--tolerance-mm", "2")
    tight, tight_program = import_to(fine, drawing, "--tolerance-mm", "0.2")
    assert loose.returncode == 0 and tight.returncode == 0, loose.stderr + tight.stderr
    arcs_loose = loose_program.read_text().count("(segment")
    arcs_tight = tight_program.read_text().count("(segment")
    assert 2 <= arcs_loose < arcs_tight < 40
    # the ellipse's curvature changes along it: changing radii (G72 R… K…), each within the tolerance
    assert "a changing radius" in tight_program.read_text()
    verify = json.loads(rbcnc("verify", tight_program, "--physics", "prior", "--against", drawing, "--json").stdout)
    assert verify["max_deviation_mm"] < 0.35  # (constant arcs fitted together: 0.23 mm, in 1.21x one pass's time)
    spline = ezdxf.new("R2010")
    spline.header["$INSUNITS"] = 4
    spline.modelspace().add_spline_control_frame([(0, 0), (400, 20), (800, 120), (1200, 320)])
    spline_path = tmp_path / "spline.dxf"
    spline.saveas(spline_path)
    proc, program = import_to(tmp_path, spline_path)
    assert proc.returncode == 0 and rbcnc("check", program).returncode == 0, proc.stderr
    # a parabola through fit points, its flattest end a short straight: fitted together with it (0.85 mm before)
    parabola = ezdxf.new("R2010")
    parabola.header["$INSUNITS"] = 4
    parabola.modelspace().add_spline(fit_points=[(x, x * x / 4000.0) for x in range(0, 1501, 100)])
    parabola_path = tmp_path / "parabola.dxf"
    parabola.saveas(parabola_path)
    folder = tmp_path / "parabola"
    folder.mkdir()
    proc, program = import_to(folder, parabola_path, "--tolerance-mm", "0.2")
    assert proc.returncode == 0, proc.stderr
    verify = json.loads(rbcnc("verify", program, "--physics", "prior", "--against", parabola_path, "--json").stdout)
    assert verify["max_deviation_mm"] < 0.25


@pytest.mark.slow
def test_a_face_contour_is_moved_to_the_neutral_axis_and_layers_select_the_part(tmp_path):
    pen = Pen(layer="PART").line(200).arc(1000, 45).line(200)
    pen.msp.add_line((0, -500), (300, -500), dxfattribs={"layer": "FRAME"})  # something else on another layer
    drawing = pen.save(tmp_path / "layers.dxf")
    everything = rbcnc("import", drawing, *Z)
    assert everything.returncode == 1 and "not one chain" in everything.stderr
    from rbcnc.interp.compile import compile_source

    inner = rbcnc("import", drawing, *Z, "--layer", "part", "--contour", "inner").stdout  # layer names: any case
    assert "RADIUS INNER" in inner and "G72 R1000 A45" in inner  # the program reads as the drawing does ...
    arc = [s for s in compile_source(inner).segments if s.target_radius][0]
    assert arc.target_radius == pytest.approx(1020)  # ... and the Z section's neutral axis is 20 mm outside its inner face
    outer = rbcnc("import", drawing, *Z, "--layer", "PART", "--contour", "outer").stdout
    assert "RADIUS OUTER" in outer and "G72 R1000 A45" in outer
    arc = [s for s in compile_source(outer).segments if s.target_radius][0]
    assert arc.target_radius == pytest.approx(980)
    wrong = rbcnc("import", drawing, *Z, "--layer", "PRAT")
    assert wrong.returncode == 1 and "did you mean PART" in wrong.stderr


def _write(path, data):
    path.write_bytes(data)
    return path


@pytest.mark.slow
def test_malformed_drawings_are_clear_errors_with_the_place(tmp_path):
    cases = {
        "junk": (_write(tmp_path / "junk.dxf", bytes(range(256)) * 40), "not"),
        "truncated": (_write(tmp_path / "cut.dxf", (DRAWINGS / "minimal-r12.dxf").read_bytes()[:150]), "no LINE"),
        "gap": (Pen().line(100).save(tmp_path / "gap.dxf"), None),
        "zero": (None, "zero length"),
        "corner": (None, "corner"),
        "both ways": (None, "bends both ways"),
    }
    gap = Pen()
    gap.line(100)
    gap.x += 0.5  # a 0.5 mm gap
    gap.line(100)
    cases["gap"] = (gap.save(tmp_path / "gap.dxf"), "0.500 mm between LINE")
    zero = Pen().line(100)
    zero.msp.add_line((100, 0), (100, 0))
    cases["zero"] = (zero.save(tmp_path / "zero.dxf"), "zero length")
    corner = Pen().line(100)
    corner.h = math.radians(30)
    corner.line(100)
    cases["corner"] = (corner.save(tmp_path / "corner.dxf"), "corner of 30.0°")
    both = Pen().arc(1000, 20)
    both.msp.add_arc((both.x + 1000 * math.sin(both.h), both.y - 1000 * math.cos(both.h)), 1000,
                     math.degrees(both.h) + 90 - 20, math.degrees(both.h) + 90)
    cases["both ways"] = (both.save(tmp_path / "both.dxf"), None)
    for name, (path, wanted) in cases.items():
        proc = rbcnc("import", path, *Z)
        assert proc.returncode == 1 and "Traceback" not in proc.stderr, (name, proc.stderr)
        assert proc.stderr.startswith("error: ") and str(path) in proc.stderr, (name, proc.stderr)
        assert "\x00" not in proc.stderr and "\x01" not in proc.stderr  # nothing of the file's content
        if wanted:
            assert wanted in proc.stderr, (name, proc.stderr)


@pytest.mark.slow
def test_a_drawing_past_the_entity_limit_is_refused_before_it_is_read_and_bad_numbers_are_named(tmp_path):
    from rbcnc.drawing.reader import MAX_ENTITIES

    many = lines_dxf(tmp_path / "many.dxf", (((i / 10, 0.0), ((i + 1) / 10, 0.0)) for i in range(MAX_ENTITIES + 1)))
    refused = rbcnc("import", many, *Z)
    assert refused.returncode == 1 and "Traceback" not in refused.stderr
    assert "more than a drawing of one part needs" in refused.stderr and "export only the part" in refused.stderr
    # separate lines: every end loose (the gap report was quadratic in them)
    loose = lines_dxf(tmp_path / "loose.dxf", (((i * 2.0, 0.0), (i * 2.0 + 1.0, 0.0)) for i in range(MAX_ENTITIES // 2)))
    scattered = rbcnc("import", loose, *Z)
    assert scattered.returncode == 1 and "not one chain" in scattered.stderr and "LINE" in scattered.stderr
    for name, bad in (("nan", float("nan")), ("huge", 1e300), ("inf", float("inf"))):
        pen = Pen().line(100)
        pen.msp.add_line((100, 0), (bad, 0))
        proc = rbcnc("import", pen.save(tmp_path / f"{name}.dxf"), *Z)
        assert proc.returncode == 1 and "Traceback" not in proc.stderr, (name, proc.stderr)
        assert "has a coordinate or radius that is" in proc.stderr and "LINE" in proc.stderr, (name, proc.stderr)


@pytest.mark.slow
def test_files_written_by_other_programs(tmp_path):
    ok, program = import_to(tmp_path, DRAWINGS / "minimal-r12.dxf")
    assert ok.returncode == 0 and "unitless (taken as mm)" in program.read_text()
    data = json.loads(rbcnc("verify", program, "--physics", "prior", "--against", DRAWINGS / "minimal-r12.dxf",
                            "--json").stdout)
    assert data["max_deviation_mm"] <= 0.1  # (one continuous pass: its ramps across the tangent points)
    expected = {"AC1003_LINE_Example.dxf": "branches",  # its circle of two semicircles is no overlap
                "cc_dxflib.dxf": "is 3D", "Leica_Disto_S910.dxf": "is 3D",
                "6_closed_loop_with_arcs.dxf": "corner"}
    for name, wanted in expected.items():
        proc = rbcnc("import", DRAWINGS / name, *Z)
        assert proc.returncode == 1 and wanted in proc.stderr and "Traceback" not in proc.stderr, (name, proc.stderr)


@pytest.mark.slow
def test_export_writes_the_centre_line_and_both_faces(tmp_path):
    dxf, svg = tmp_path / "z.dxf", tmp_path / "z.svg"
    assert rbcnc("export", ROOT / "programs" / "z-frame.rbp", "--physics", "prior", "-o", dxf).returncode == 0
    doc = ezdxf.readfile(dxf)
    layers = {e.dxf.layer for e in doc.modelspace()}
    assert layers == {"CENTRE", "INNER", "OUTER"}
    centre = next(e for e in doc.modelspace() if e.dxf.layer == "CENTRE")
    points = list(centre.get_points("xy"))
    length = sum(math.dist(a, b) for a, b in zip(points, points[1:]))
    assert length == pytest.approx(1300, rel=1e-3)
    # the exported centre line is a drawing of the part: the part verifies against it, as drawn
    against = rbcnc("verify", ROOT / "programs" / "z-frame.rbp", "--physics", "prior", "--against", dxf, "--json",
                    "--layer", "CENTRE")
    assert against.returncode == 0 and json.loads(against.stdout)["max_deviation_mm"] < 0.5, against.stdout
    assert rbcnc("export", ROOT / "programs" / "z-frame.rbp", "-o", svg).returncode == 0
    assert svg.read_text().startswith("<?xml") and svg.read_text().count("<polyline") == 3
    assert rbcnc("export", ROOT / "programs" / "z-frame.rbp", "-o", tmp_path / "z.pdf").returncode == 1


@pytest.mark.slow
def test_verify_against_judges_the_drawing_as_drawn_not_the_imports_reading(tmp_path):
    """An R1000 arc drawn as 225 short straights (0.4° a joint, as CAM and Inkscape flatten): whatever the
    import makes of it, the part it bends is judged against those straights themselves."""
    pen = Pen().line(100)
    for _ in range(225):
        pen.h += math.radians(0.4)
        pen.line(1000 * math.radians(0.4))
    pen.line(100)
    drawing = pen.save(tmp_path / "flattened.dxf")
    proc, program = import_to(tmp_path, drawing)
    assert proc.returncode == 0, proc.stderr
    text = program.read_text()
    assert "G72 R1000" in text and " A90 " in text.replace("A90\n", "A90 ")  # the curve they draw, one arc
    verify = rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--json")
    data = json.loads(verify.stdout)
    assert verify.returncode == 0 and data["max_deviation_mm"] < 0.5, data
    # an import that read them as one straight bar (as before) is caught against the drawing: not 0.000 mm
    program.write_text(re.sub(r"G72 R1000[\d.]* A90", "G72 R0 L1570.796", text))
    bar = json.loads(rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--json").stdout)
    assert bar["max_deviation_mm"] > 100 and not bar["ok"]


def test_rbcncs_own_export_imports_again_to_the_same_radius(tmp_path):
    exported = tmp_path / "z.dxf"
    assert rbcnc("export", ROOT / "programs" / "z-frame.rbp", "--physics", "prior", "-o", exported).returncode == 0
    proc, program = import_to(tmp_path, exported, "--layer", "CENTRE")
    assert proc.returncode == 0, proc.stderr
    text = program.read_text()
    # the same program: the held ends are read as the export says they are held (not added a second time), and
    # the straight edges the pre-bends leave are straights, not radii beyond reach
    assert "STOCK LENGTH=1300 " in text
    blocks = [line.split("(")[0].split() for line in text.splitlines() if line.startswith(("G71", "G72"))]
    assert [words[:2] for words in blocks] == [["G71", "E1"], ["G72", "R1000"], ["G71", "E2"]], blocks
    assert blocks[0][2] == "R1000" and blocks[0][3] == "Q60" and blocks[1][2] == "L760"


def test_a_fresh_import_passes_fmt_check(tmp_path):
    out = tmp_path / "frame.rbp"
    made = rbcnc("import", HERE.parent.parent / "programs" / "frame.dxf", *Z, "-o", out)
    assert made.returncode == 0, made.stderr
    checked = rbcnc("fmt", "--check", out)
    assert checked.returncode == 0, checked.stdout + checked.stderr  # the rbcnc-fmt pre-commit hook takes it
    printed = rbcnc("import", HERE.parent.parent / "programs" / "frame.dxf", *Z)
    assert printed.stdout == out.read_text()


@pytest.mark.parametrize("gap, joined", [(0.009, True), (0.012, False), (0.0141, False)])
def test_ends_join_within_a_hundredth_of_a_millimetre_as_documented(tmp_path, gap, joined):
    pen = Pen().line(100)
    pen.x += gap / math.sqrt(2)  # diagonal: the gap a grid of 0.01 mm cells would have joined up to 0.014 mm
    pen.y += gap / math.sqrt(2)
    pen.line(100)
    proc = rbcnc("import", pen.save(tmp_path / "gap.dxf"), *Z)
    assert (proc.returncode == 0) == joined, proc.stderr


def test_what_cad_programs_write_mirrored_arcs_repeated_vertices_and_a_ring_of_two_halves(tmp_path):
    # an arc seen from below (extrusion 0, 0, -1), as a mirror command writes it: the same part as drawn from above
    above = Pen().line(150).arc(1200, 40).line(150)
    mirrored = ezdxf.new("R2010")
    mirrored.header["$INSUNITS"] = 4
    for entity in above.msp:
        if entity.dxftype() == "LINE":
            mirrored.modelspace().add_line(entity.dxf.start, entity.dxf.end)
        else:  # the same arc in the mirrored OCS: centre x negated, angles pi - a, their order swapped
            c = entity.dxf.center
            mirrored.modelspace().add_arc((-c.x, c.y), entity.dxf.radius, 180 - entity.dxf.end_angle,
                                          180 - entity.dxf.start_angle, dxfattribs={"extrusion": (0, 0, -1)})
    proc, program = import_to(tmp_path, mirrored.saveas(tmp_path / "mirrored.dxf") or tmp_path / "mirrored.dxf")
    assert proc.returncode == 0 and "G72 R1200 A40" in program.read_text(), proc.stderr
    # a metre of polyline with one vertex repeated, closed ones whose last vertex repeats the first
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_lwpolyline([(0, 0), (500, 0), (500, 0), (1000, 0)])
    repeated = tmp_path / "repeated.dxf"
    doc.saveas(repeated)
    proc, program = import_to(tmp_path, repeated)
    assert proc.returncode == 0 and "zero length" not in proc.stderr, proc.stderr
    # a ring drawn as two semicircles (AutoCAD's example does it): one ring, not an overlap
    ring = ezdxf.new("R2010")
    ring.header["$INSUNITS"] = 4
    ring.modelspace().add_arc((0, 0), 800, 0, 180)
    ring.modelspace().add_arc((0, 0), 800, 180, 360)
    ring_path = tmp_path / "ring.dxf"
    ring.saveas(ring_path)
    proc = rbcnc("import", ring_path, *Z)
    assert "overlap" not in proc.stderr, proc.stderr


@pytest.mark.slow
def test_a_part_in_mm_under_a_metres_header_is_refused_naming_the_units_and_units_override(tmp_path):
    pen = Pen(units=6).line(150).arc(1200, 40).line(150)  # ezdxf's new drawing says metres; drawn in mm
    drawing = pen.save(tmp_path / "metres.dxf")
    refused = rbcnc("import", drawing, *Z)
    assert refused.returncode == 1 and "read in m" in refused.stderr and "--units mm" in refused.stderr
    assert "E513" not in refused.stdout + refused.stderr  # one message about the units, not one per segment
    proc, program = import_to(tmp_path, drawing, "--units", "mm")
    assert proc.returncode == 0 and "G72 R1200 A40" in program.read_text(), proc.stderr
    verify = rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--units", "mm", "--json")
    assert verify.returncode == 0 and json.loads(verify.stdout)["max_deviation_mm"] < 0.1
    unknown = Pen(units=17).line(100).save(tmp_path / "unknown.dxf")
    odd = rbcnc("import", unknown, *Z)
    assert odd.returncode == 1 and "$INSUNITS 17" in odd.stderr and "--units" in odd.stderr


def test_a_corner_is_a_corner_whatever_the_entities_on_either_side(tmp_path):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    msp.add_line((-200, 0), (0, 0))
    turn = math.radians(20)  # the spline leaves the line's end at 20°
    msp.add_spline_control_frame([(0, 0), (200 * math.cos(turn), 200 * math.sin(turn)),
                                  (400 * math.cos(turn), 400 * math.sin(turn) + 30), (600, 250)])
    proc = rbcnc("import", doc.saveas(tmp_path / "corner.dxf") or tmp_path / "corner.dxf", *Z)
    assert proc.returncode == 1 and "corner of" in proc.stderr and "SPLINE" in proc.stderr, proc.stderr


def test_two_separate_parts_are_named_as_two_and_the_gap_is_between_them(tmp_path):
    pen = Pen().line(300)
    pen.msp.add_line((0, -500), (400, -500))  # another part, well away
    proc = rbcnc("import", pen.save(tmp_path / "two.dxf"), *Z)
    assert proc.returncode == 1 and "holds 2 separate parts" in proc.stderr and "--layer" in proc.stderr
    assert re.search(r"1: LINE \w+ \(400.0 mm\); 2: LINE \w+ \(300.0 mm\)", proc.stderr)  # each part, its length
    first = proc.stderr.split("nearest ends of different parts: ")[1]
    assert first.startswith("500.000 mm")  # the nearest end of the other part, not the far end of the same one
    assert "ends closer than 0.01 mm join; --join MM" in proc.stderr


@pytest.mark.parametrize("placement", [{"rotation": 30}, {"xscale": 2, "yscale": 2}, {"xscale": -1}])
def test_a_part_inside_a_block_is_read_as_the_insert_places_it(tmp_path, placement):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    block = doc.blocks.new("PART")
    block.add_line((0, 0), (150, 0))
    block.add_arc((150, 600), 600, 270, 310)  # R600, 40°
    doc.modelspace().add_blockref("PART", (100, 50), dxfattribs=placement)
    drawing = tmp_path / "insert.dxf"
    doc.saveas(drawing)
    proc, program = import_to(tmp_path, drawing)
    assert proc.returncode == 0, proc.stderr
    radius = 1200 if placement.get("xscale") == 2 else 600
    assert f"G72 R{radius}" in program.read_text() or f"G71 E2 R{radius}" in program.read_text()
    assert "34:" in program.read_text() or ":1" in program.read_text()  # the INSERT's handle, entity by entity
    named = rbcnc("import", drawing, *Z, "--no-blocks")
    assert named.returncode == 1 and "INSERT" in named.stderr and "without --no-blocks" in named.stderr


def test_a_part_longer_than_z_can_feed_is_said_once_and_no_message_cites_an_unwritten_file(tmp_path):
    pen = Pen()
    for _ in range(40):  # 40 segments over 12 m: one cause, not one error a segment
        pen.line(150).arc(2000, 4)
    proc = rbcnc("import", pen.save(tmp_path / "long.dxf"), *Z)
    assert proc.returncode == 1 and "longer than the machine can feed it" in proc.stderr, proc.stderr
    assert proc.stderr.count("E513") == 1
    assert "import.rbp" not in proc.stderr and "(the program imported from it, not written)" in proc.stderr


def test_a_part_drawn_at_a_constant_elevation_is_planar_and_one_that_varies_is_3d(tmp_path):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    msp.add_line((0, 0, 250), (150, 0, 250))
    msp.add_arc((150, 1200, 250), 1200, 270, 310)
    proc, program = import_to(tmp_path, doc.saveas(tmp_path / "raised.dxf") or tmp_path / "raised.dxf")
    assert proc.returncode == 0 and "R1200" in program.read_text(), proc.stderr
    msp.add_line(msp[1].end_point, (msp[1].end_point.x + 100, msp[1].end_point.y, 300))
    tilted = rbcnc("import", doc.saveas(tmp_path / "tilted.dxf") or tmp_path / "tilted.dxf", *Z)
    assert tilted.returncode == 1 and "is 3D" in tilted.stderr and "z = 250" in tilted.stderr


@pytest.mark.slow
@pytest.mark.parametrize("quarter", [(0.0, math.pi / 2), (math.pi, 1.5 * math.pi)])
def test_an_imported_ellipse_agrees_with_its_drawing_whichever_way_it_turns(tmp_path, quarter):
    """A part drawn turning left is the part the machine bends, seen from its other side: verify --against
    fits the part to the drawing with a mirror allowed (it said 496 mm for a part that lies 0.2 mm off)."""
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_ellipse((0, 0), major_axis=(1500, 0), ratio=0.6, start_param=quarter[0], end_param=quarter[1])
    drawing = tmp_path / "ellipse.dxf"
    doc.saveas(drawing)
    proc, program = import_to(tmp_path, drawing)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--json").stdout)
    assert data["max_deviation_mm"] < 0.35 and data["ok"], data


def test_join_closes_small_gaps_lists_each_and_verify_reads_what_the_import_read_with(tmp_path):
    pen = Pen(layer="PART").line(200)
    pen.x += 0.05  # a 0.05 mm gap between the line and the arc
    pen.arc(1000, 30).line(200)
    pen.msp.add_line((0, -500), (300, -500), dxfattribs={"layer": "FRAME"})
    drawing = pen.save(tmp_path / "gap.dxf")
    refused = rbcnc("import", drawing, *Z, "--layer", "PART")
    assert refused.returncode == 1 and "0.050 mm between" in refused.stderr and "--join 0.061" in refused.stderr
    proc, program = import_to(tmp_path, drawing, "--layer", "PART", "--join", "0.1")
    assert proc.returncode == 0, proc.stderr
    assert "joined: 0.050 mm between" in proc.stderr
    text = program.read_text()
    assert "; rbcnc import: contour=centre units=mm layer=PART tolerance_mm=0.2 join_mm=0.1" in text
    assert "; joined (--join 0.1): 0.050 mm between" in text
    # verify --against takes the layer and the join from the program: nothing repeated
    data = json.loads(rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--json").stdout)
    assert data["max_deviation_mm"] < 0.2, data


def test_a_repeated_vertex_with_a_bulge_draws_the_arc_that_follows_it(tmp_path):
    b = math.tan(math.radians(30) / 4)
    end = (200 + 1000 * math.sin(math.radians(30)), 1000 - 1000 * math.cos(math.radians(30)))
    points = [(0, 0, 0.3), (0, 0, 0.0), (200, 0, b), (200, 0, b), end + (0,),
              (end[0] + 200 * math.cos(math.radians(30)), end[1] + 200 * math.sin(math.radians(30)), 0)]
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_lwpolyline(points, format="xyb")
    drawing = tmp_path / "repeated.dxf"
    doc.saveas(drawing)
    proc, program = import_to(tmp_path, drawing)
    assert proc.returncode == 0, proc.stderr  # no "corner of 0.8° at (0.000, 0.000)", a place the drawing lacks
    blocks = [line.split("(")[0].split() for line in program.read_text().splitlines() if line.startswith("G72")]
    assert blocks == [["G72", "R0", "L200"], ["G72", "R1000", "A30"], ["G72", "R0", "L200"]]


def test_verify_reads_an_inner_contour_from_the_import_and_the_plot_says_so(tmp_path):
    pen = Pen().line(200).arc(1000, 30).line(200)
    drawing = pen.save(tmp_path / "inner.dxf")
    proc, program = import_to(tmp_path, drawing, "--contour", "inner")
    assert proc.returncode == 0, proc.stderr
    found = rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--json")
    data = json.loads(found.stdout)
    assert data["contour"] == "inner" and data["max_deviation_mm"] < 0.2, data  # no --contour repeated
    shown = rbcnc("verify", program, "--physics", "prior", "--against", drawing, "--contour", "centre", "--json")
    assert json.loads(shown.stdout)["max_deviation_mm"] > data["max_deviation_mm"]

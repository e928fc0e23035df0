"""The hot paths of a check give what the general paths give, block by block.

Four paths exist only for speed: the parser shapes the whole text in one pass of the regex engine
(lang/shape.fast_shapes), the interpreter takes a plain G0/G1 in one step (interp/words.Plain,
Interpreter._plain) and a run of them of one shape at once (Interpreter._run_of_plain), and the safety
checks take a plain move inline (machine/safety.Monitor.passes, in check_from).
Each is switched off here and the same programs compiled again: the blocks, the canon (columns and
origins too), and every diagnostic must be the same.  The programs are the shipped ones, the
check bench's, and random motion blocks made to hit every way out of a hot path: G codes other than 0
and 1, G20 and G91, a feed of zero, a G1 without Z or with U, N numbers, signs, parameters, comments,
CR line ends, limits broken, no clamp.
"""

from __future__ import annotations

import pathlib
import random
import sys

import pytest

import rbcnc.interp.words as words
import rbcnc.lang.parser as parsing
import rbcnc.machine.safety as safety
from rbcnc.canon import trace
from rbcnc.interp.compile import compile_source
from rbcnc.interp.interpreter import Interpreter, Options

from .golden import HERE

ROOT = HERE.parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from check_speed import plain_moves  # noqa: E402
from check_speed import program as bench_program  # noqa: E402


def result(text: str, options: Options | None = None, keep: bool = False):
    compiled = compile_source(text, "hot.rbp", options, keep=keep)
    blocks = [(b.line, b.template, b.numbers, b.source, b.messages) for b in compiled.program.blocks]
    kept = None if compiled.kept is None else compiled.kept.checkpoints
    return (blocks, trace(compiled.ops), [op.to_json() for op in compiled.ops],
            [(d.code, d.line, d.column, d.message, d.hint) for d in compiled.diagnostics], kept)


def general(monkeypatch, text: str):
    """The same compile with every hot path switched off."""
    with monkeypatch.context() as patch:
        patch.setattr(parsing, "_shaped", lambda text: None)
        patch.setattr(words, "_plain", lambda g, m, other: None)
        patch.setattr(Interpreter, "_run_of_plain", lambda self, pc, limit: 0)
        patch.setattr(safety.Monitor, "passes", lambda self, op: False)
        parsing._default_parser = parsing.Parser()
        try:
            return result(text)
        finally:
            parsing._default_parser = parsing.Parser()


WORDS = ["G0", "G1", "G1", "G1", "G2", "G90", "G91", "G20", "G21", "G4 P0.1", "G1.5", "G01", "G-1", "G[1]",
         "M10 P5", "M11", "F2400", "F0", "F-5", "F[#1*100]", "N10", "N10.5", "N7"]
AXES = ["Z", "X1=", "X2=", "U", "P"]


def motion_line(rng: random.Random) -> str:
    parts = []
    if rng.random() < 0.15:
        parts.append(f"N{rng.randint(1, 40)}")
    if rng.random() < 0.7:
        parts.append(rng.choice(WORDS))
    for axis in rng.sample(AXES, rng.randint(0, 3)):
        value = rng.choice([f"{rng.uniform(0, 900):.3f}", f"-{rng.uniform(0, 5):.2f}", "[#1+1]", "#2", "+3",
                            "1 000", "-0", f"{rng.uniform(0, 20):.1f}", "9999"])
        parts.append(axis + value)
    if rng.random() < 0.3:
        parts.append(rng.choice(["F3000", "F1200", "F0", "F30000", "F99999", "F12000"]))
    line = " ".join(parts)
    roll = rng.random()
    if roll < 0.08:
        line += " (a note 12)"
    elif roll < 0.08:
        line += "\r"
    elif roll < 0.09:
        line = "/" + line
    return line


def random_program(rng: random.Random, lines: int) -> str:
    head = rng.choice(["G21 G90\nM10 P5\nF2400\n#1 = 5\n#2 = 2\n", "M10\n", "", "#1 = 1\nG1 F100\n"])
    return head + "\n".join(motion_line(rng) for _ in range(lines)) + "\nM30\n"


def walk_program(rng: random.Random, lines: int) -> str:
    """Mostly valid moves, walking Z to and fro with the side rolls near their limits, now and then past a
    limit of travel or rate, unclamped, or off the stock (STOCK LENGTH=2000)."""
    out = ['MATERIAL "6063-T5"', "SECTION Z H=40 B=20 T=2", "STOCK LENGTH=2000", "M10 P5", "F3000", "#1 = 0", "#2 = 1"]
    z, x1 = 500.0, 10.0
    for _ in range(lines):
        roll = rng.random()
        z += rng.uniform(-150, 150)
        z = z if -100 <= z <= 2150 else 1000.0
        x1 = min(61.0, max(-0.5, x1 + rng.uniform(-3, 3)))
        if roll < 0.08:
            out.append(rng.choice(["M11", "M10 P5", "M10 P5", "M10 P1", "G0 U1", "G0 X1=0 X2=0 U0", "M10 P5", "F6005",
                                   "F5990", "F6000", "G1 Z2050", "G1 Z-20 X1=1", "G1 Z2000.0000000001", "G1 Z0", "TOLERANCE 0.5"]))
        elif roll < 0.55:
            out.append(f"G1 Z{z:.3f} X1={x1:.3f}" + (f" F{rng.choice([600, 3000, 6000, 2400])}" if roll < 0.15 else ""))
        elif roll < 0.75:
            out.append(f"Z{z:.2f} X2={rng.uniform(0, 8):.2f}")
        elif roll < 0.85:
            out.append(f"G0 Z{z:.1f} X1={x1:.1f} X2={rng.uniform(-1, 61):.1f}")
        elif roll < 0.92:
            out.append(f"N{rng.randint(1, 9)} G1 Z{z:.3f}")
        else:  # expressions (#1 = 0, #2 = 1), now and then one that cannot be evaluated
            out.append(rng.choice([f"G1 Z[#1 + {z:.2f}] X1=[#2 * {x1:.3f}]", f"Z[{z:.1f}] X2=-[#1] F[#2 * 2400]",
                                   f"G0 Z[{z:.1f} / #2] X1=#1", f"G1 Z[{z:.1f} / #1]", "G1 X1=[1/#1] Z[#<n>]"]))
    return "\n".join(out) + "\nM30\n"


@pytest.mark.parametrize("path", sorted((ROOT / "programs").glob("*.rbp")), ids=lambda p: p.name)
def test_shipped_programs(monkeypatch, path: pathlib.Path) -> None:
    text = path.read_text("utf-8")
    assert result(text) == general(monkeypatch, text)


@pytest.mark.parametrize("piece", [parsing.SHAPED_PIECE, 1000])
def test_the_bench_program(monkeypatch, piece: int) -> None:
    monkeypatch.setattr(parsing, "SHAPED_PIECE", piece)
    text = bench_program(3000)
    fast = result(text)
    assert fast == general(monkeypatch, text)
    assert len(fast[1]) > 2500  # it moves: the hot paths were taken


@pytest.mark.parametrize("make, seeds, count", [(random_program, range(12), 25), (walk_program, range(6), 10)],
                         ids=["words", "walks"])
def test_random_programs(monkeypatch, make, seeds, count) -> None:
    for seed in seeds:
        rng = random.Random(seed)
        for _ in range(count):
            text = make(rng, rng.randint(1, 40) if make is random_program else rng.randint(20, 200))
            assert result(text) == general(monkeypatch, text), text


PIECES = ["G1", "Z", "X1=", "5", "2.5", " ", "(c 12)", ";x 3", "%", "\r", "\n", "#1", "=", "[", "]", "$", "1e999",
          "N10", "1 000", "9" * 400, "MATERIAL G0", "F", "0", "<a>", '"s 1"', "O100 sub", "\n\n", "\t"]


EDGES = [
    "G1 Z5\nG1 Z" + "0" * 5000 + "5\n",  # a shape the cache holds, on a line past the length limit
    "G1 Z5\nG1 Z" + "9" * 400 + "\n",  # ... with a number beyond a double
    "G1 Z5 (c 12)\nG1 Z6 ()\nG1 Z7 (MSG, 8)\nG1 Z8 (MSG,)\n",  # comments whose shapes meet
    "G1 Z5\r\nG1 Z6\r\n\r\nG1 Z7\r\r\n",  # CR line ends
    "%\nG1 Z5\n%\nG1 Z6\n", "G1 Z5 %\n#1 = [5 % 2]\n",  # percent lines, and a % that is not one
    "G1 Z5\nG1 Z$\n", "G1 Z5 ($)\nG1 Z5\n",  # a HOLE of the text's own
    "G1 Z1 000.5\nG1 Z1\t2\n",  # blanks inside numbers
    "G1 Z5 (a 1)\nG1 Z6 (MSG, 7)\nG1 Z7 ( msg,x 2)\nG1 Z8 (a)(b 3)\nG1 Z9 (a 4) X1=5\n(only 5)\nG1 Z1 (a (b 6)\n"
    "G1 Z2 ;(c 7)\nG1 Z3 (\"s 8\")\nG1 Z4 (<n> 9)\nG1 Z5 ()\nG1 Z6 (MSGx 1)\n",  # comments at the end, and not
    "M10\nF100\nG1 X1=[1/0] Z[#<nope>]\n", "M10\nF100\nG1 Z[#<nope>] F[1/0]\n",  # two errors: the first said
    "M10\n#1 = 2\nF[#1 * 50]\nG1 Z[#1 * 3] X1=[#1 - 1.5] X2=-[#1]\nG0 Z-#1 X1=#1 U[0]\nG1 Z[1] F[-#1]\n",  # expressions
]


@pytest.mark.parametrize("text", EDGES)
def test_edges(monkeypatch, text: str) -> None:
    assert result(text) == general(monkeypatch, text)


@pytest.mark.parametrize("piece", [parsing.SHAPED_PIECE, 1, 17])
def test_random_text(monkeypatch, piece: int) -> None:
    """Text of every piece the shaping treats apart (a HOLE of the line's own, %, CR, comments, strings, names,
    numbers beyond a double, blanks inside numbers), parsed with a cold and a warm shape cache and a budget,
    and shaped in pieces of every size."""
    monkeypatch.setattr(parsing, "SHAPED_PIECE", piece)
    rng = random.Random(7 + piece)
    for _ in range(150):
        text = "".join(rng.choice(PIECES) for _ in range(rng.randint(1, 60)))
        for budget in (None, 200):
            for warm in (False, True):
                seen = []
                for shaped in (parsing._shaped, lambda text: None):
                    with monkeypatch.context() as patch:
                        patch.setattr(parsing, "_shaped", shaped)
                        parser = parsing.Parser()
                        if warm:
                            parser.parse(text)
                        got = parser.parse(text, "x.rbp", budget)
                    seen.append(([(b.line, b.template, b.numbers, b.source, b.messages) for b in got.blocks],
                                 [(d.code, d.line, d.column, d.message) for d in got.diagnostics],
                                 got.name, got.truncated, got.work))
                assert seen[0] == seen[1], text


RUN_SHAPES = ["G1 Z{z} X1={x} X2={x}", "G{g} Z{z} X1={x}", "Z{z} X1={x} X2={x}", "G1 Z{z} X1={x} F{f}",
              "N{n} G1 Z{z} X1={x}", "/G1 Z{z} X1={x}", "G0 Z{z} X1={x} X2={x}", "G1 Z{z} X1={x} (MSG, {n})",
              "G1 Z{z} X1={x} (step {n})", "G{g} X1={x} U{x}", "G1 X1={x} X2={x}", "G1 Z{z} X1={x} F[{f}]",
              "X1={x} X2={x}", "G-{g} Z{z} X1={x}", "F{f}", "G{g} F{f}"]
BREAKS = ["G20", "G21", "G91", "G90", "M11", "M10 P5", "F0", "F3000", "G0", "G1", "#1 = 2", "G2 Z5", "G1 Z5 X1=1"]


def run_program(rng: random.Random, blocks: int) -> str:
    """Runs of one shape or of several interleaved, as a drawing's program is, broken now and then: by a
    modal code, a feed of zero, a G that is neither 0 nor 1 or a feed that is not positive inside the run, a
    message, a deleted block, U."""
    out = ["M10 P5", "F2400"] if rng.random() < 0.8 else []
    while len(out) < blocks:
        shapes = [rng.choice(RUN_SHAPES) for _ in range(rng.choice((1, 1, 2, 3)))]  # a run of one shape, or of several
        for _ in range(rng.randint(1, 30)):
            shape = rng.choice(shapes)
            out.append(shape.format(z=f"{rng.uniform(0, 900):.3f}", x=f"{rng.uniform(0, 20):.2f}",
                                    g=rng.choice("1110112"), f=rng.choice(["2400", "1200", "0", "-5", "30000"]),
                                    n=rng.randint(1, 9)))
        if rng.random() < 0.5:
            out.append(rng.choice(BREAKS))
    return "\n".join(out) + "\nM30\n"


def one_at_a_time(monkeypatch, text: str, options: Options | None = None, keep: bool = False):
    """The same compile with only the runs switched off (each block through Interpreter._plain)."""
    with monkeypatch.context() as patch:
        patch.setattr(Interpreter, "_run_of_plain", lambda self, pc, limit: 0)
        return result(text, options, keep)


@pytest.mark.parametrize("seed", range(6))
def test_runs_of_one_shape_give_what_one_block_at_a_time_gives(monkeypatch, seed) -> None:
    """With block delete on and off, a work budget that runs out inside a run, and checkpoints (the language
    server's, every ``resume.spacing`` blocks; a run stops at each): the same blocks, canon, diagnostics and
    checkpoints (the work spent, the operations counted and the modal state at each)."""
    rng = random.Random(seed)
    for _ in range(12):
        text = run_program(rng, rng.randint(5, 400))
        for options in (None, Options(block_delete=True), Options(max_work=rng.randint(50, 3000))):
            for keep in (False, True):
                assert result(text, options, keep) == one_at_a_time(monkeypatch, text, options, keep), text


def test_the_runs_are_taken(monkeypatch) -> None:
    """Runs are taken on the bench's program and on a long run of one shape, and stop at every checkpoint."""
    taken = []
    run = Interpreter._run_of_plain

    def counted(self, pc, limit):
        found = run(self, pc, limit)
        taken.append((pc, found, limit))
        return found

    monkeypatch.setattr(Interpreter, "_run_of_plain", counted)
    assert compile_source(bench_program(500), "hot.rbp").errors == 0
    assert sum(found for _, found, _ in taken) > 100
    taken.clear()
    text = plain_moves(3002)  # the bench's program of plain moves, 3 000 of them
    compiled = compile_source(text, "hot.rbp", keep=True)
    assert compiled.errors == 0 and sum(op.origin == "G1" for op in compiled.ops) == 3000
    assert sum(found for _, found, _ in taken) >= 2900
    assert all(pc + found <= limit for pc, found, limit in taken)
    assert len(compiled.kept.checkpoints) > 3


@pytest.mark.parametrize("text", ["G1 Z5\n%\nG1 Z6\n", "N1 G1 Z5\nN1 G1 Z6\n%\n", "G1 Z5 (a 1)\n%\nG1 Z6\n"])
def test_a_warm_cache_reads_the_first_line_as_a_cold_one(monkeypatch, text: str) -> None:
    """With the shape cache warm, the first code line takes the hot path: a % after it still closes the
    program, and a repeated N is still said."""
    seen = []
    for shaped in (parsing._shaped, lambda text: None):
        with monkeypatch.context() as patch:
            patch.setattr(parsing, "_shaped", shaped)
            parser = parsing.Parser()
            parser.parse(text)
            got = parser.parse(text, "x.rbp")
        seen.append(([(b.line, b.template, b.numbers) for b in got.blocks],
                     [(d.code, d.line, d.column) for d in got.diagnostics]))
    assert seen[0] == seen[1]
    assert len(seen[0][0]) == text.split("%")[0].count("\n")  # nothing after the closing % is read


def test_the_hot_paths_are_taken(monkeypatch) -> None:
    """The bench's plain moves go through Interpreter._plain and the inline safety check (a hot path
    that never ran would pass the comparisons above)."""
    taken = {"plain": 0, "move": 0}
    plain, move = words._plain, safety.Monitor.passes

    def counted_plain(g, m, other):
        found = plain(g, m, other)
        taken["plain"] += found is not None
        return found

    def counted_move(self, op):
        found = move(self, op)
        taken["move"] += found
        return found

    monkeypatch.setattr(words, "_plain", counted_plain)
    monkeypatch.setattr(safety.Monitor, "passes", counted_move)
    compiled = compile_source(bench_program(500), "hot.rbp")
    assert compiled.errors == 0
    assert taken["plain"] >= 1 and taken["move"] > 300


EDITS = ["G1 Z5 X1=2", "%", "O100", "O200 sub", "N7 G1 Z9", "N7 G0 Z1", "(MSG, hi 5)", "G1 Z6 (MSG, there 6)", "(c 12)",
         "G1 Z$", "G1 Z7 (c 3)", "G1 Z1 000.5", "#1 = [#1 + 1]", "G1 Z[#1]", "G1 Z1e999", "G1 Z" + "9" * 400, "", "G1 Z8\r",
         "G1 Z)", "G1 X1=5 X1=6", "MATERIAL G0", "M30"]


def test_a_changed_text_read_beside_its_earlier_version_reads_as_a_fresh_parse() -> None:
    """Parser.parse(text, previous=…) takes the lines it held as blocks from the earlier version: the blocks,
    diagnostics, program name, truncation and work spent are what the same parser gives the text read alone
    (each parser having read the earlier text first), whatever the edit: lines changed, put in or taken out."""
    rng = random.Random(5)
    for _ in range(200):
        old = rng.choice([bench_program(rng.randint(5, 60)), random_program(rng, rng.randint(1, 30)),
                          "O100\n" + "\n".join(rng.choice(EDITS) for _ in range(rng.randint(1, 30)))]).split("\n")
        new = list(old)
        for _ in range(rng.randint(1, 4)):
            at = rng.randint(0, len(new))
            roll = rng.random()
            if roll < 0.4 and at < len(new):
                new[at] = rng.choice(EDITS)
            elif roll < 0.7:
                new.insert(at, rng.choice(EDITS))
            elif at < len(new):
                del new[at]
        budget = rng.choice([None, None, 300])
        seen = []
        for with_previous in (True, False):
            parser = parsing.Parser()
            before = parser.parse("\n".join(old), "x.rbp", budget)
            got = parser.parse("\n".join(new), "x.rbp", budget, before if with_previous else None)
            seen.append(([(b.line, b.template, b.numbers, b.source, b.messages) for b in got.blocks],
                         [(d.code, d.line, d.column, d.message, d.hint) for d in got.diagnostics],
                         got.name, got.truncated, got.work))
        assert seen[0] == seen[1], (old, new)


def test_the_language_server_reads_only_the_changed_line(monkeypatch) -> None:
    """A compile given the earlier one (the language server's) shapes the changed line alone: the rest of
    the text is taken from the earlier program, and the result is what a fresh compile gives."""
    text = bench_program(2000).split("\n")
    earlier = compile_source("\n".join(text), "hot.rbp", keep=True)
    text[1500] = "G1 Z500 X1=10 X2=10"
    shaped = []
    block = parsing.Parser.block

    def counted(self, line_no, line):
        shaped.append(line)
        return block(self, line_no, line)

    monkeypatch.setattr(parsing.Parser, "block", counted)
    resumed = compile_source("\n".join(text), "hot.rbp", keep=True, previous=earlier)
    assert [line for line in shaped if line.strip()] == ["G1 Z500 X1=10 X2=10"]  # (and the empty last line)
    fresh = compile_source("\n".join(text), "hot.rbp")
    assert trace(resumed.ops) == trace(fresh.ops) and resumed.diagnostics == fresh.diagnostics


def test_the_inline_safety_check_passes_only_what_problems_passes() -> None:
    """Monitor.passes (the check's inline filter) never passes a move that Monitor.problems finds wrong, and
    passes the plain moves it is there for; at the limits of travel, rate, clamp and stock, to the last bit."""
    import math

    from rbcnc.canon import FEED, RAPID, Op
    from rbcnc.machine.profile import load_profile

    profile = load_profile()
    monitor = safety.Monitor(profile, 2000.0)
    axes = profile.axes
    rng = random.Random(3)

    def near(value: float) -> float:
        return rng.choice([value, math.nextafter(value, math.inf), math.nextafter(value, -math.inf),
                           value + rng.choice([-1.5e-9, -0.5e-9, 0.5e-9, 1.5e-9]), value + rng.uniform(-1, 1),
                           value * rng.uniform(0.5, 1.5)])

    passed = 0
    for _ in range(20000):
        monitor.position = {"Z": near(rng.uniform(0, 2000)), "X1": near(rng.uniform(0, axes["X1"].max)),
                            "X2": near(rng.uniform(0, axes["X2"].max)), "U": rng.choice([0.0, 0.0, 1e-9, 2e-9, 1.0]),
                            "P": near(rng.choice([profile.feeding_minimum, 5.0, 0.0]))}
        targets = []
        for axis in rng.sample(["Z", "X1", "X2", "U", "P"], rng.randint(1, 3)):
            low, high = axes[axis].min, axes[axis].max
            value = rng.choice([near(low), near(high), rng.uniform(low, high)])
            if axis == "Z":
                value = rng.choice([value, near(2000.0), near(0.0), monitor.position["Z"] + rng.uniform(-5, 5)])
            elif rng.random() < 0.5:
                value = monitor.position[axis] + rng.uniform(-0.5, 0.5)
            targets.append((axis, value))
        kind = rng.choice([FEED, FEED, RAPID])
        feed = rng.choice([None, near(axes["Z"].rate * 60), rng.uniform(100, 6000)]) if kind == FEED else None
        op = Op(kind, 1, axes=tuple(targets), feed=feed)
        if monitor.passes(op):
            passed += 1
            assert monitor.problems(op) == [], (monitor.position, op)
    assert passed > 2000

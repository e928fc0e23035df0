"""The docs are part of the product: their examples are checked, their tables are the code's."""

import pathlib
import re

import pytest

from rbcnc.interp.codes import TABLE
from rbcnc.interp.compile import compile_source

ROOT = pathlib.Path(__file__).parent.parent
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
FENCE = re.compile(r"^```rbp\n(.*?)^```", re.M | re.S)
EXPECT = re.compile(r";\s*expect:\s*(\w+)")


def examples():
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for match in FENCE.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            yield pytest.param(match.group(1), id=f"{doc.name}:{line}")


@pytest.mark.parametrize("source", list(examples()))
def test_every_rbp_example_in_the_docs_checks_as_its_comment_says(source, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no curve store around: cycles use the prior (a warning, not an error)
    (tmp_path / "pyproject.toml").write_text("")
    path = tmp_path / "example.rbp"
    path.write_text(source)
    result = compile_source(source.encode(), str(path))
    errors = [d.code for d in result.diagnostics if d.is_error]
    expected = EXPECT.match(source)
    if expected:
        assert expected.group(1) in errors, result.diagnostics
    else:
        assert errors == [], result.diagnostics


def test_there_are_examples_of_both_kinds():
    sources = [p.values[0] for p in examples()]
    assert len(sources) >= 12
    assert sum(1 for s in sources if EXPECT.match(s)) >= 5


def test_the_code_table_in_the_language_reference_is_the_interpreters():
    text = (ROOT / "docs" / "language.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `([GM]\d+)` \| ([\w-]+) \| (\d+) \| ([^|]*)\| ([^|]*)\| ([^|]*) \|$", text, re.M)
    documented = {name: (group, int(order), words.split(), meaning.strip()) for name, group, order, words, _, meaning in rows}
    actual = {code.name: (code.group, code.order, list(code.words), code.meaning) for code in TABLE}
    assert documented == actual


def test_no_file_of_the_project_points_outside_it():
    tracked = [p for p in ROOT.rglob("*") if p.is_file() and not any(part.startswith(".") or part.endswith(".egg-info")
                                                                       for part in p.relative_to(ROOT).parts)]
    offenders = [str(p.relative_to(ROOT)) for p in tracked if p.suffix in (".md", ".py", ".toml", ".yaml", ".lark", ".rbp")
                 and "../shared" in p.read_text(encoding="utf-8", errors="replace")]
    assert offenders == [str(pathlib.Path(__file__).relative_to(ROOT))]


def test_every_profile_field_is_documented():
    from rbcnc.machine.profile import _KEYS, LinkTiming

    text = (ROOT / "docs" / "machine-profile.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^\| `([\w.-]+)`", text, re.M))
    wanted = set()
    for where, keys in _KEYS.items():
        if where in ("axes", "link.bases", "link.window", "link.scale", "link.force_per_permille") \
                or where.startswith("link.offsets"):
            continue
        for key in keys:
            full = f"{where}.{key}" if where else key
            if full not in ("rolls", "axes", "clamp", "bending", "link", "verify", "simulation", "limits", "handling", "gauge", "identification", "link.timing", "link.bases",
                            "link.offsets", "link.window", "link.scale"):
                wanted.add(full)
    wanted |= {"link.bases", "link.offsets", "link.window", "link.scale", "link.force_per_permille"}
    wanted |= {f"link.timing.{name}" for name in LinkTiming._fields}
    assert wanted - documented == set()


@pytest.mark.parametrize("source", [p for p in examples() if not EXPECT.match(p.values[0])
                                    and not p.values[0].startswith("; layout: free")])  # shows what any layout reads
def test_every_example_in_the_docs_is_in_the_projects_own_layout(source):
    from rbcnc.editor.fmt import format_text

    assert format_text(source) == source  # what the docs show passes rbcnc fmt --check (and its pre-commit hook)

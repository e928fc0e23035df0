"""rbcnc lsp through a real client over stdio (issue 13)."""

import json
import pathlib

import pytest

from .lspkit import Client

ROOT = pathlib.Path(__file__).parent.parent


@pytest.fixture
def client(tmp_path):
    c = Client().start(tmp_path)
    yield c
    c.stop()


def test_diagnostics_on_open_and_change_with_ranges_codes_and_hints(client, tmp_path):
    uri = f"file://{tmp_path}/p.rbp"
    client.open(uri, "M10\nG73 Z10\n")
    (diag,) = client.diagnostics(uri)
    assert diag["code"] == "E403" and diag["severity"] == 1
    assert diag["range"] == {"start": {"line": 1, "character": 0}, "end": {"line": 1, "character": 3}}
    assert "did you mean G72" in diag["message"]
    client.change(uri, "M10\nG0 Z10\n", 2)
    assert client.diagnostics(uri, 2) == []


def test_hover_definition_references_symbols_completion_formatting_and_fixes(client, tmp_path):
    text = (ROOT / "programs" / "wave-frame.rbp").read_text()
    uri = f"file://{tmp_path}/wave.rbp"
    client.open(uri, text)
    client.diagnostics(uri)
    lines = text.split("\n")
    g70 = next(i for i, line in enumerate(lines) if "G70" in line)
    hover = client.request("textDocument/hover", {"textDocument": {"uri": uri},
                                                  "position": {"line": g70, "character": lines[g70].index("G70") + 1}})
    assert "centring" in hover["contents"]["value"]
    call = next(i for i, line in enumerate(lines) if " call " in line)
    at = {"textDocument": {"uri": uri}, "position": {"line": call, "character": lines[call].index("O<") + 2}}
    (definition,) = client.request("textDocument/definition", at)
    assert definition["range"]["start"]["line"] == next(i for i, line in enumerate(lines) if line.endswith("> sub"))
    refs = client.request("textDocument/references", {**at, "context": {"includeDeclaration": True}})
    assert len(refs) == 3  # sub, endsub, call
    symbols = client.request("textDocument/documentSymbol", {"textDocument": {"uri": uri}})
    names = [s["name"] for s in symbols]
    assert "O<arc_then_straight>" in names and any(n.startswith("G72") for n in names)
    items = client.request("textDocument/completion", {"textDocument": {"uri": uri}, "position": {"line": 0,
                                                                                               "character": 0}})
    labels = {i["label"] for i in (items["items"] if isinstance(items, dict) else items)}
    assert {"G72", "MATERIAL", '"6063-T5"', "#<arcs>"} <= labels
    messy = f"file://{tmp_path}/messy.rbp"
    client.open(messy, "m10\ng0 z10\n")
    client.diagnostics(messy)
    (edit,) = client.request("textDocument/formatting", {"textDocument": {"uri": messy},
                                                         "options": {"tabSize": 2, "insertSpaces": True}})
    assert edit["newText"] == "M10\nG0 Z10\n"
    typo = f"file://{tmp_path}/typo.rbp"
    client.open(typo, "SECTON Z H=40 B=20 T=2\n")
    (diag,) = client.diagnostics(typo)
    actions = client.request("textDocument/codeAction", {"textDocument": {"uri": typo}, "range": diag["range"],
                                                         "context": {"diagnostics": [diag]}})
    (fix,) = actions
    assert fix["title"] == "Change to SECTION"
    assert fix["edit"]["changes"][typo][0]["newText"] == "SECTION"


def test_the_textmate_grammar_reads_and_its_patterns_compile():
    import json
    import re

    grammar = json.loads((ROOT / "editors" / "rbp.tmLanguage.json").read_text())
    assert grammar["scopeName"] == "source.rbp"
    patterns = list(grammar["patterns"]) + [p for r in grammar["repository"].values() for p in r.get("patterns", [])]
    for pattern in patterns:
        if "match" in pattern:
            re.compile(pattern["match"])
    code = next(p for p in grammar["patterns"] if p.get("name") == "keyword.other.cycle.rbp")
    assert re.search(code["match"], "N40 G72 R#<r> Q3") and not re.search(code["match"], "G720")


def test_parameters_and_labels_are_symbols_too_and_the_other_fixes(client, tmp_path):
    uri = f"file://{tmp_path}/p.rbp"
    text = "#<r> = 400\nO100 if [#<r> GT 2]\n  G0 Z#<R>\nO100 endif\nm10\nG1 Z10\n"
    client.open(uri, text)
    diagnostics = client.diagnostics(uri)
    at = {"textDocument": {"uri": uri}, "position": {"line": 2, "character": 7}}
    (definition,) = client.request("textDocument/definition", at)
    assert definition["range"]["start"] == {"line": 0, "character": 0}
    refs = client.request("textDocument/references", {**at, "context": {"includeDeclaration": True}})
    assert sorted(r["range"]["start"]["line"] for r in refs) == [0, 1, 2]
    label = {"textDocument": {"uri": uri}, "position": {"line": 3, "character": 1}}
    (opening,) = client.request("textDocument/definition", label)
    assert opening["range"]["start"]["line"] == 1
    (e409,) = [d for d in diagnostics if d["code"] == "E409"]
    (fix,) = client.request("textDocument/codeAction", {"textDocument": {"uri": uri}, "range": e409["range"],
                                                        "context": {"diagnostics": [e409]}})
    assert fix["edit"]["changes"][uri][0]["newText"] == " F1000"
    edits = client.request("textDocument/rangeFormatting", {
        "textDocument": {"uri": uri}, "options": {"tabSize": 2, "insertSpaces": True},
        "range": {"start": {"line": 4, "character": 0}, "end": {"line": 4, "character": 3}}})
    assert [e["newText"] for e in edits] == ["M10"]


def test_hover_on_parameters_sections_and_radii(client, tmp_path):
    text = (ROOT / "programs" / "z-frame.rbp").read_text()
    uri = f"file://{tmp_path}/z.rbp"
    client.open(uri, text)
    client.diagnostics(uri)
    lines = text.split("\n")

    def hover(row, column):
        found = client.request("textDocument/hover", {"textDocument": {"uri": uri},
                                                      "position": {"line": row, "character": column}})
        return found["contents"]["value"] if found else ""

    r_use = next(i for i, line in enumerate(lines) if "G72 R#<r>" in line)
    assert "as last set at line" in hover(r_use, lines[r_use].index("#<r>") + 2)
    section = next(i for i, line in enumerate(lines) if line.startswith("SECTION"))
    assert "neutral axis" in hover(section, 9)
    radius = hover(r_use, lines[r_use].index("R#<r>"))
    assert "d " in radius and "mm" in radius and "reachable" in radius
    assert "expect R" in radius and " ± " in radius and "curve: " in radius  # the radius to expect, its spread


@pytest.mark.slow
def test_a_burst_of_changes_is_checked_once_for_the_newest_version(client, tmp_path):
    uri = f"file://{tmp_path}/big.rbp"
    body = "".join(f"G1 Z{i % 50} X1={i % 7 * 0.1:.1f} F1000\n" for i in range(20_000))
    client.open(uri, "M10\n" + body)
    client.diagnostics(uri, 1, timeout=120)
    for version in range(2, 102):  # a hundred full changes, as fast as the pipe takes them
        client.change(uri, f"M10\n(edit {version})\n" + body + ("G73 Z1\n" if version == 101 else ""), version)
    published = []
    while not published or published[-1]["version"] != 101:
        message = client._read()
        if message.get("method") == "textDocument/publishDiagnostics":
            published.append(message["params"])
    assert "E403" in [d["code"] for d in published[-1]["diagnostics"]]  # the newest text's own (its last line)
    assert len(published) <= 5  # coalesced: not one check a change
    assert client.request("textDocument/hover", {"textDocument": {"uri": uri},
                                                 "position": {"line": 0, "character": 1}}) is not None


def test_a_bad_frame_ends_the_server_with_a_message_instead_of_silence(tmp_path):
    client = Client().start(tmp_path)
    body = b'{"jsonrpc": "2.0", "method": "initialized", "params": {}}'
    client.proc.stdin.write(b"Content-Length: %d\r\n\r\n" % (len(body) + 40) + body)  # 40 bytes too long ...
    client.proc.stdin.flush()
    client.notify("initialized", {})  # ... so it eats into the next frame
    client.proc.stdin.close()
    assert client.proc.wait(30) == 1
    err = client.proc.stderr.read().decode()
    assert "a message could not be read" in err and "Traceback" not in err


def test_protocol_edges_an_unopened_document_and_positions_in_utf16(tmp_path):
    early = Client()
    early._send({"jsonrpc": "2.0", "id": 1, "method": "textDocument/hover",
                 "params": {"textDocument": {"uri": "file:///x.rbp"}, "position": {"line": 0, "character": 0}}})
    answer = early._read()
    # ServerNotInitialized, not an internal error: pygls answers a feature's JsonRpcException as that error
    from importlib.metadata import version

    assert answer["id"] == 1 and answer["error"]["code"] == -32002, f"pygls {version('pygls')}: {answer}"
    early.start(tmp_path)
    early.notify("exit", None)  # without shutdown
    assert early.proc.wait(10) == 1
    client = Client().start(tmp_path)
    try:
        never = client.request("textDocument/hover", {"textDocument": {"uri": f"file://{tmp_path}/nowhere.rbp"},
                                                      "position": {"line": 0, "character": 0}})
        assert never is None  # a document never opened: no answer, no traceback
        uri = f"file://{tmp_path}/emoji.rbp"
        client.open(uri, "M10 (clamp 😋😋) G73 Z10\n")  # two characters outside the BMP before the error
        (diag,) = client.diagnostics(uri)
        assert diag["code"] == "E403" and diag["range"]["start"]["character"] == 17  # UTF-16 units: 15 code points
        other = f"file://{tmp_path}/emoji2.rbp"
        client.open(other, "(😋😋) G70 P8\n")
        client.diagnostics(other)
        hover = client.request("textDocument/hover", {"textDocument": {"uri": other},
                                                      "position": {"line": 0, "character": 9}})  # inside G70, in UTF-16
        assert hover is not None and "G70" in hover["contents"]["value"]
    finally:
        client.stop()


def test_hover_on_a_material_name_and_a_feed_rate():
    from rbcnc.editor.lsp import hover_text

    text = 'MATERIAL "6063-T5"\nG1 Z10 F3000\n'
    assert "yield 145 MPa" in hover_text(text, "x.rbp", 0, 9)  # on the opening quote
    assert "3000 mm/min" in hover_text(text, "x.rbp", 1, 9)


def _raw_session(data: bytes, timeout: float = 30):
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "lsp"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    out, err = proc.communicate(data, timeout=timeout)
    return proc.returncode, out, err.decode()


def _frame(message) -> bytes:
    body = json.dumps(message).encode()
    return b"Content-Length: %d\r\n\r\n" % len(body) + body


@pytest.mark.parametrize("header", [b"Content-Length: -5\r\n", b"Content-Length: abc\r\n", b"X-Other: 1\r\n",
                                    b"Content-Length: 999999999999\r\n", b"Content-Length: " + b"9" * 2000 + b"\r\n"])
def test_a_frame_whose_length_cannot_be_read_ends_the_server_with_a_message(header):
    """Silence would leave the editor waiting forever: the server says why on stderr and exits 1."""
    # the stream stays open after the bad frame (a communicate() would close it: wait for the exit instead)
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "lsp"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdin.write(header + b"\r\n{}")
    proc.stdin.flush()
    assert proc.wait(30) == 1
    err = proc.stderr.read().decode()
    proc.stdin.close()
    assert "rbcnc lsp:" in err and "fresh server" in err and "Traceback" not in err


def test_an_unknown_method_and_a_change_of_an_unopened_document_are_answered_quietly():
    init = _frame({"jsonrpc": "2.0", "id": 1, "method": "initialize", "params": {"capabilities": {}}})
    code, out, err = _raw_session(
        init + _frame({"jsonrpc": "2.0", "method": "initialized", "params": {}})
        + _frame({"jsonrpc": "2.0", "id": 2, "method": "foo/bar", "params": {}})
        + _frame({"jsonrpc": "2.0", "method": "textDocument/didChange",
                  "params": {"textDocument": {"uri": "file:///never.rbp", "version": 2}, "contentChanges": [{"text": "G0\n"}]}})
        + _frame({"jsonrpc": "2.0", "id": 3, "method": "textDocument/hover",
                  "params": {"textDocument": {"uri": "file:///never.rbp"}, "position": {"line": 99, "character": 99}}})
        + _frame({"jsonrpc": "2.0", "id": 4, "method": "shutdown"}) + _frame({"jsonrpc": "2.0", "method": "exit"}))
    assert code == 0
    answers = [json.loads(part[part.index(b"{"):]) for part in out.split(b"Content-Length")[1:]]
    by_id = {a.get("id"): a for a in answers if "id" in a}
    assert by_id[2]["error"]["code"] == -32601  # method not found, as the protocol says
    assert by_id[3]["result"] is None and by_id[4]["result"] is None
    assert not [a for a in answers if a.get("method") == "window/showMessage"]  # no message box for the editor's slip
    assert "Traceback" not in err


def test_debug_values_show_as_information_and_faces_in_hovers(client, tmp_path):
    uri = f"file://{tmp_path}/arch.rbp"
    text = ('MATERIAL "6063-T5"\nSECTION BOX H=40 B=20 T=2\nSTOCK LENGTH=1700\n#<c> = 1200\n'
            "(DEBUG, chord #<c>)\nRADIUS INNER\nG70\nG0 Z100\nG72 C#<c> H300\nM30\n")
    client.open(uri, text)
    found = client.diagnostics(uri)
    values = [d for d in found if d["severity"] == 3]
    assert [(d["range"]["start"]["line"], d["message"]) for d in values] == [(4, "DEBUG: chord 1200.000000")]
    assert all(d["severity"] != 1 for d in found)

    def hover(row, column):
        got = client.request("textDocument/hover", {"textDocument": {"uri": uri},
                                                    "position": {"line": row, "character": column}})
        return got["contents"]["value"] if got else ""

    assert "inner face" in hover(5, 2)
    assert "RADIUS INNER R is the centre line's R − 20.00" in hover(1, 9)
    assert "G72 C1200 H300 inner" in hover(8, 4) and "R770 at the centre line" in hover(8, 4)


def test_rename_a_named_parameter_and_a_subroutine_everywhere_and_refuse_a_bad_name(client, tmp_path):
    uri = f"file://{tmp_path}/r.rbp"
    text = ("#<r> = 1000\n#<q> = 2\nO<arc> sub\n  (DEBUG, #<r>)\nO<arc> endsub\nO<arc> call\n"
            "G0 X1=[#<r> / 100]\n")
    client.open(uri, text)
    client.diagnostics(uri)

    def rename(line, character, new):
        return client.answer("textDocument/rename", {"textDocument": {"uri": uri},
                                                     "position": {"line": line, "character": character},
                                                     "newName": new})

    found = rename(0, 2, "radius")["result"]
    edits = found["changes"][uri]
    assert sorted((e["range"]["start"]["line"], e["newText"]) for e in edits) == [(0, "#<radius>"), (3, "#<radius>"), (6, "#<radius>")]  # (a DEBUG shows it: renamed too)
    sub = rename(5, 2, "O<bend>")["result"]["changes"][uri]
    assert sorted(e["range"]["start"]["line"] for e in sub) == [2, 4, 5] and {e["newText"] for e in sub} == {"O<bend>"}
    for new, why in (("2r", "not a name"), ("_r", "local"), ("q", "already used")):
        refused = rename(0, 2, new)
        assert "error" in refused and why in refused["error"]["message"], (new, refused)


@pytest.mark.parametrize("line, fixed", [
    ("SECTION TUBE 40x20x2", "SECTION BOX H=40 B=20 T=2"),
    ("G72 R=750 Q3  (the arch)", "G72 R750 Q3"),
    ('MATERIAL 6061-T6', 'MATERIAL "6061-T6"'),
    ("TOLERANCE 0.5%", "TOLERANCE 0.5"),
    ("RADIUS INSIDE", "RADIUS INNER"),
])
def test_a_quick_fix_writes_the_line_a_slips_hint_gives(client, tmp_path, line, fixed):
    uri = f"file://{tmp_path}/slip.rbp"
    client.open(uri, line + "\n")
    diag = next(d for d in client.diagnostics(uri) if d["severity"] == 1)
    actions = client.request("textDocument/codeAction", {"textDocument": {"uri": uri}, "range": diag["range"],
                                                         "context": {"diagnostics": [diag]}})
    fix = next(a for a in actions if a["title"] == f"Write {fixed}")
    (edit,) = fix["edit"]["changes"][uri]
    text = line + "\n"
    start, end = edit["range"]["start"]["character"], edit["range"]["end"]["character"]
    changed = text[:start] + edit["newText"] + text[end:]
    assert changed.split("(")[0].strip() == fixed
    client.change(uri, changed, 2)
    assert diag["code"] not in {d["code"] for d in client.diagnostics(uri, 2)}  # the slip is gone


def test_completion_knows_where_it_is(client, tmp_path):
    uri = f"file://{tmp_path}/c.rbp"
    text = "#<radius> = 900\nSECTION Z \nRADIUS \nG72 R10 \nX = #<ra\n(a comment G72 \n"
    client.open(uri, text)
    client.diagnostics(uri)
    lines = text.split("\n")

    def labels(row):
        found = client.request("textDocument/completion", {"textDocument": {"uri": uri},
                                                           "position": {"line": row, "character": len(lines[row])}})
        return [item["label"] for item in (found["items"] if isinstance(found, dict) else found)]

    assert labels(1) == ["H=", "B=", "T="]  # a section kind's own dimensions
    assert labels(2) == ["INNER", "CENTRE", "OUTER"]
    assert labels(3) == ["Q", "L", "A", "C", "H", "K", "F"]  # the words G72 takes, less the one given
    assert labels(4) == ["radius"]  # a named parameter, after #<
    assert labels(5) == []  # nothing inside a comment
    assert "G72" in labels(6)  # a new line: anything

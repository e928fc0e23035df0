"""The LALR tables of the grammar, built into the package as JSON.

lark can cache a built parser, but its cache is a pickle (code, when loaded)
in a folder others may write.  rbcnc ships the tables instead:
``grammar-plain.json`` and ``grammar-shaped.json`` beside ``grammar.lark``,
each holding the SHA-256 of the grammar text it was built from.  JSON holds
data only; a table whose hash does not match the grammar is not used (the
parser is built from the grammar instead, and nothing is written anywhere).
``python -m rbcnc.lang.tables`` rebuilds them; a test checks that the shipped
tables are the grammar's.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from rbcnc.files import packaged

# the NUMBER rule exactly as grammar.lark writes it, and the shaped grammar's
NUMBER_RULE = "NUMBER: /[0-9](?:[ \\t]*[0-9])*(?:[ \\t]*\\.(?:[ \\t]*[0-9])*)?|\\.(?:[ \\t]*[0-9])+/"
SHAPED_NUMBER = (NUMBER_RULE, NUMBER_RULE[:-1] + "|\\$/")
OPTIONS = {"parser": "lalr", "lexer": "contextual"}


def grammar_text(shaped: bool) -> str:
    """The grammar; ``shaped`` lets NUMBER also match a hole (``$``)."""
    grammar = packaged.read_text("rbcnc.lang", "grammar.lark")
    if shaped:
        if SHAPED_NUMBER[0] not in grammar:
            raise RuntimeError("grammar.lark's NUMBER rule is not tables.NUMBER_RULE: update them together")
        return grammar.replace(*SHAPED_NUMBER)
    return grammar


def table_name(shaped: bool) -> str:
    return f"grammar-{'shaped' if shaped else 'plain'}.json"


def digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def build(shaped: bool, transformer: Any = None) -> Any:
    from lark import Lark

    return Lark(grammar_text(shaped), transformer=transformer, **OPTIONS)


def serialize(parser: Any, grammar: str) -> str:
    from lark.grammar import Rule
    from lark.lexer import TerminalDef

    data, memo = parser.memo_serialize([TerminalDef, Rule])
    return json.dumps({"grammar_sha256": digest(grammar), "lark": __import__("lark").__version__,
                       "data": data, "memo": memo}, sort_keys=True, separators=(",", ":"))


def _int_keys(pairs: list[tuple[str, Any]]) -> dict[Any, Any]:
    """JSON keeps object keys as strings; lark's tables key states and memo entries by int."""
    return {int(key) if key.isdigit() else key: value for key, value in pairs}


def load(shaped: bool, transformer: Any = None) -> Any:
    """The parser from the shipped tables, or built from the grammar when they do not match it."""
    from lark import Lark

    grammar = grammar_text(shaped)
    try:
        document = json.loads(packaged.read_bytes("rbcnc.lang", table_name(shaped)),
                              object_pairs_hook=_int_keys)
        if document.get("grammar_sha256") != digest(grammar) or document.get("lark") != __import__("lark").__version__:
            raise ValueError("the tables are not this grammar's")
        return _from_tables(Lark, document, transformer)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return build(shaped, transformer)


def _from_tables(lark_class: Any, document: dict[str, Any], transformer: Any) -> Any:
    """The one place rbcnc reaches inside a dependency: lark publishes no way to load its tables but a pickle
    (``Lark.load``), which is code when loaded, so its own loader behind it (``_load``) is called here, for
    tables made by the very lark version that reads them (``load`` checks; any other builds from the grammar).
    tests/test_untrusted.py fails, naming lark's version, when that version no longer reads them."""
    parser = lark_class.__new__(lark_class)
    return parser._load({"data": document["data"], "memo": document["memo"]}, transformer=transformer)


def main() -> None:
    for shaped in (False, True):
        text = serialize(build(shaped), grammar_text(shaped))
        with open(packaged.folder("rbcnc.lang", table_name(shaped)), "w", encoding="utf-8") as handle:
            handle.write(text + "\n")
        print(f"wrote {table_name(shaped)} ({len(text)} bytes)")


if __name__ == "__main__":
    main()

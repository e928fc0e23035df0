"""What a words block's template says, worked out once per template.

Unknown letters and repeated words depend only on the shape, so they are
found once; the values (and so which G and M codes) are evaluated per block.
"""

from __future__ import annotations

from dataclasses import dataclass

from rbcnc.lang.ast import Expr, Words

from .codes import WORD_LETTERS
from .errors import BlockError


@dataclass(slots=True)
class WordsPrep:
    g: tuple[tuple[Expr, int], ...]  # (value node, col) of each G word
    m: tuple[tuple[Expr, int], ...]  # (value node, col) of each M word
    other: tuple[tuple[str, Expr, int], ...]  # (letter, value node, col) of every other word
    error: BlockError | None = None
    simple: bool = False  # only Z X1 X2 U F besides G and M: no word-ownership questions


def prepare(body: Words) -> WordsPrep:
    g, m, other = [], [], []
    seen: dict[str, int] = {}
    error = None
    for word in body.words:
        letter = word.letter
        if letter == "G":
            g.append((word.value, word.col))
            continue
        if letter == "M":
            m.append((word.value, word.col))
            continue
        if letter not in WORD_LETTERS and error is None:
            if len(letter) > 1:
                error = BlockError(
                    "E413", word.col, f"{letter}= is not an extended address", "the extended addresses are X1= and X2="
                )
            elif letter == "X":
                error = BlockError("E401", word.col, "X is not an axis", "the side rolls are X1= and X2=")
            else:
                error = BlockError(
                    "E401",
                    word.col,
                    f"{letter} is not a word of .rbp",
                    "the words are G M F P Q R E L A Z U X1= X2=",
                )
        if letter in seen and error is None:
            error = BlockError(
                "E402", word.col, f"{letter} appears twice in the block", "one value per letter in a block"
            )
        seen[letter] = word.col
        other.append((letter, word.value, word.col))
    simple = all(letter in _SIMPLE for letter, _, _ in other)
    return WordsPrep(tuple(g), tuple(m), tuple(other), error, simple)


_SIMPLE = frozenset(("Z", "X1", "X2", "U", "F"))

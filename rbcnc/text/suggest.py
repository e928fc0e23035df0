"""Did-you-mean: the nearest known names to a misspelt one (difflib)."""

from __future__ import annotations

from collections.abc import Iterable


def close(word: str, known: Iterable[str], count: int = 3, cutoff: float = 0.6) -> list[str]:
    """The known names nearest to ``word`` (case-insensitive), best first."""
    import difflib  # only when a name is unknown: start-up does not pay for it

    names = {name.upper(): name for name in known}
    return [names[found] for found in difflib.get_close_matches(word.upper(), list(names), count, cutoff)]


def did_you_mean(word: str, known: Iterable[str], cutoff: float = 0.6) -> str | None:
    """``"did you mean SECTION?"`` (or two or three choices), None when nothing is near."""
    found = close(word, known, cutoff=cutoff)
    if not found:
        return None
    if len(found) == 1:
        return f"did you mean {found[0]}?"
    return f"did you mean {', '.join(found[:-1])} or {found[-1]}?"

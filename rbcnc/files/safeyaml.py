"""YAML from files anyone may have written: bounded before anything is built.

Profiles, curve files and the material library are YAML that people edit, and
that CI reads from pull requests.  Before a document is built its size is
capped and its events are scanned (libyaml's C parser): anchors and aliases
are refused (an alias bomb is a few lines that build gigabytes), and so are
duplicate keys (YAML would silently keep the last).  Messages name the place
(line, column) and never the file's content.
"""

from __future__ import annotations


class YamlError(ValueError):
    """A YAML document that is refused; ``str`` names the file and the place."""


def _loader():
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class Loader(base):
        pass

    def mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: the constructor reports it
                duplicate = False
            if duplicate:
                mark = key_node.start_mark
                raise YamlError(f"line {mark.line + 1}, column {mark.column + 1}: duplicate key (YAML would keep only "
                                "the last; remove one)")
            seen.add(key)
        return yaml.constructor.SafeConstructor.construct_mapping(loader, node, deep)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    return Loader


_LOADER = None


def load(data: bytes | str, path: str, max_bytes: int):
    """The document in ``data`` (from ``path``), or YamlError."""
    import yaml

    global _LOADER
    size = len(data.encode("utf-8") if isinstance(data, str) else data)
    if size > max_bytes:
        raise YamlError(f"{path}: {size} bytes is more than the {max_bytes} a file of this kind may have")
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise YamlError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    if "\0" in data:
        raise YamlError(f"{path}: holds a NUL byte: not a text file")
    if _LOADER is None:
        _LOADER = _loader()
    try:
        for event in yaml.parse(data, Loader=_LOADER):
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
                mark = event.start_mark
                where = f"{mark.line + 1}:{mark.column + 1}" if mark is not None else "?"
                raise YamlError(f"{path}:{where}: YAML anchors and aliases are not allowed "
                                "here (write the values out)")
        return yaml.load(data, Loader=_LOADER)
    except YamlError as exc:
        text = str(exc)
        raise YamlError(text if text.startswith(path) else f"{path}: {text}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "not valid YAML"
        raise YamlError(f"{path}{where}: not valid YAML ({problem})") from None
    except RecursionError:
        raise YamlError(f"{path}: nested too deeply") from None


def unknown_keys(table: dict, known, where: str) -> str | None:
    """A message for the first key of ``table`` that is not ``known`` (with a did-you-mean), or None."""
    import difflib  # only for a key that is not known

    for key in table:
        if key in known:
            continue
        name = str(key)
        shown = name if name.replace("_", "").replace("-", "").isalnum() and len(name) <= 40 else "(a key)"
        close = difflib.get_close_matches(name, [str(k) for k in known], n=1)
        hint = f"; did you mean '{close[0]}'?" if close else f"; the keys here are: {', '.join(map(str, known))}"
        return f"field '{where + '.' if where else ''}{shown}' is not known{hint}"
    return None

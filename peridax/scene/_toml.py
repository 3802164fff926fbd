"""TOML text of scene data: writing (``dumps``) and dotted-key overrides (``set_key``).

``tomllib.loads(dumps(d)) == d`` for any scene-like ``d`` (tables, arrays of tables,
booleans, integers, floats by ``repr``, strings with any characters): strings are
TOML basic strings with ``\\``, ``"`` and every control character escaped.
"""

from __future__ import annotations

import re
from typing import Any

from ._errors import SceneError

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def dumps(scene: dict) -> str:
    """TOML text of a scene; ``tomllib.loads(dumps(s)) == s`` (floats by ``repr``, exact)."""
    lines = _pairs(scene)
    _tables(scene, "", lines)
    return "\n".join(lines) + "\n"


def _pairs(table: dict) -> list[str]:
    return [f"{_key(k)} = {_value(v)}" for k, v in table.items() if not isinstance(v, (dict, list)) or _is_value_list(v)]


def _tables(table: dict, prefix: str, lines: list) -> None:
    for k, v in table.items():
        name = f"{prefix}{_key(k)}"
        if isinstance(v, dict):
            lines += ["", f"[{name}]"] + _pairs(v)
            _tables(v, name + ".", lines)
        elif isinstance(v, list) and v and not _is_value_list(v):
            for item in v:
                lines += ["", f"[[{name}]]"] + _pairs(item)
                _tables(item, name + ".", lines)


def _is_value_list(v) -> bool:
    return isinstance(v, list) and not any(isinstance(x, dict) for x in v)


def _key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else _string(k)


def _string(s: str) -> str:
    """A TOML basic string: ``\\``, ``"`` and the control characters U+0000-U+001F, U+007F escaped."""
    return '"' + "".join(_ESCAPES.get(c) or (f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else c) for c in s) + '"'


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    return "[" + ", ".join(_value(x) for x in v) + "]"


def set_key(scene: dict, dotted: str, value: Any) -> None:
    """Set ``a.b.c = value`` (``a.list.0.c`` indexes arrays of tables), creating tables on the way."""
    node: Any = scene
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if isinstance(node, list) and not _is_value_list(node):
            if not part.isdigit() or int(part) >= len(node):
                raise SceneError(
                    "--set", [(dotted, f"{part!r} is not an index of the array {'.'.join(parts[:i])} (0 to {len(node) - 1})")]
                )
            if i == len(parts) - 1:
                raise SceneError("--set", [(dotted, "cannot replace a whole table in an array; set one of its keys")])
            node = node[int(part)]
        elif isinstance(node, dict):
            if i == len(parts) - 1:
                node[part] = value
                return
            node = node.setdefault(part, {})
        else:
            raise SceneError("--set", [(dotted, f"{'.'.join(parts[:i])} is a value, not a table")])

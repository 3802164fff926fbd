"""Scene inputs: the scenes shipped in ``peridax/scenes/*.toml`` and scene files read from disk (results are written by :mod:`peridax.io`)."""

from __future__ import annotations

import difflib
from importlib import resources
from pathlib import Path

from ._errors import SceneError


def embedded_scenes() -> list[str]:
    """Names of the scenes shipped in ``peridax/scenes/*.toml``."""
    return sorted(p.name[:-5] for p in resources.files("peridax").joinpath("scenes").iterdir() if p.name.endswith(".toml"))


def embedded_scene_text(name: str) -> str:
    return resources.files("peridax").joinpath("scenes", f"{name}.toml").read_text(encoding="utf-8")


def read_scene_file(path: str) -> str:
    """Text of a scene file; a missing or unreadable one is a :class:`SceneError` that lists the embedded names.

    A missing file named like an embedded scene (``difflib.get_close_matches``) gets a did-you-mean.
    """
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        names = embedded_scenes()
        close = difflib.get_close_matches(str(path), names, n=1) if isinstance(e, FileNotFoundError) else []
        hint = f"; did you mean {close[0]!r}?" if close else ""
        why = f"is neither an embedded scene ({', '.join(names)}) nor a readable TOML file: {e}{hint}"
        raise SceneError(path, [("(file)", why)]) from None

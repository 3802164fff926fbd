"""Scene inputs: the scenes shipped in ``peridax/scenes/*.toml`` and scene files read from disk (results are written by :mod:`peridax.io`)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ._errors import SceneError


def embedded_scenes() -> list[str]:
    """Names of the scenes shipped in ``peridax/scenes/*.toml``."""
    return sorted(p.name[:-5] for p in resources.files("peridax").joinpath("scenes").iterdir() if p.name.endswith(".toml"))


def embedded_scene_text(name: str) -> str:
    return resources.files("peridax").joinpath("scenes", f"{name}.toml").read_text(encoding="utf-8")


def read_scene_file(path: str) -> str:
    """Text of a scene file; a missing or unreadable one is a :class:`SceneError` that lists the embedded names."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        known = ", ".join(embedded_scenes())
        raise SceneError(path, [("(file)", f"is neither an embedded scene ({known}) nor a readable TOML file: {e}")]) from None

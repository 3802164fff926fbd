"""The error of a scene that does not match the schema (shared by the schema, the TOML writer and io)."""

from __future__ import annotations


class SceneError(ValueError):
    """A scene file that does not match the schema; ``errors`` lists ``(path, message)`` pairs."""

    def __init__(self, source: str, errors: list[tuple[str, str]]):
        self.source, self.errors = source, errors
        lines = "\n".join(f"  {path}: {message}" for path, message in errors)
        super().__init__(f"{source}: {len(errors)} error{'s' if len(errors) > 1 else ''} in the scene\n{lines}")

"""User-facing errors: each names the file, the field and the fix; printed without a traceback."""

from __future__ import annotations

from pathlib import Path


class LightcrewError(Exception):
    """Base of every error that the command line prints as one clear message (exit status 2)."""

    exit_code = 2


class InputError(LightcrewError):
    """A malformed or impossible input: names ``file``, ``field`` and how to ``fix`` it."""

    def __init__(self, file: str | Path | None, field: str | None, problem: str, fix: str) -> None:
        self.file = str(file) if file is not None else None
        self.field = field
        self.problem = problem
        self.fix = fix
        where = ": ".join(part for part in (self.file, self.field) if part)
        super().__init__(f"{where}: {problem}. Fix: {fix}" if where else f"{problem}. Fix: {fix}")


class SceneError(InputError):
    """A scene breaks the scene convention (docs/scene_convention.md)."""


class MissionError(InputError):
    """A mission file is malformed or impossible (docs/missions.md)."""

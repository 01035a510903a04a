"""A family of point MDPs, as the family file defines it and famjoco validates it."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

from . import _famjoco


@dataclass(frozen=True)
class Point:
    """One point MDP: its id, its context (feature name -> value) and its importance."""

    id: int
    context: dict[str, float]
    importance: float


class Family:
    """A family: its features, points, importance, special points and score.

    Loaded and validated as the CLI loads it: a bad family file raises
    :class:`famjoco.FamilyError` with the CLI's message.
    """

    def __init__(self, name: str | None = None, file: str | os.PathLike[str] | None = None):
        self._adopt(_famjoco.Family(name, None if file is None else os.fspath(file)))

    @classmethod
    def _of(cls, rust: Any) -> "Family":
        """The wrapper of an already loaded ``_famjoco.Family`` (a results directory's)."""
        fam = cls.__new__(cls)
        fam._adopt(rust)
        return fam

    def _adopt(self, rust: Any) -> None:
        self._rust = rust
        self._data: dict[str, Any] = json.loads(self._rust.json())
        names = [f["name"] for f in self._data["features"]]
        self.points: list[Point] = [
            Point(p["id"], dict(zip(names, p["context"])), p["importance"]) for p in self._data["points"]
        ]

    @property
    def name(self) -> str:
        return self._data["name"]

    @property
    def task(self) -> str:
        return self._data["task"]

    @property
    def features(self) -> list[dict[str, Any]]:
        """Each context feature: name, unit, description, values, target."""
        return self._data["features"]

    @property
    def special(self) -> dict[str, int]:
        """The special points' ids: nominal, generic, simplified (where declared), random."""
        return {k: v["id"] for k, v in self._data["special"].items() if v is not None}

    @property
    def score(self) -> dict[str, Any]:
        """The score: metric, direction, normalization (with its anchors), failure threshold."""
        return self._data["score"]

    @property
    def text(self) -> str:
        """The family file's TOML text."""
        return self._rust.text

    def point(self, point: int | str) -> Point:
        """A point by id, or by a special point's name ("nominal", "generic", ...)."""
        return self.points[self._rust.point_id(str(point))]

    def mjcf(self, point: int | str) -> str:
        """The point's rewritten MJCF, after its compiled model was checked to carry its context."""
        return self._rust.mjcf(str(point))

    def __len__(self) -> int:
        return len(self.points)

    def __repr__(self) -> str:
        return f"Family({self.name!r}, task={self.task!r}, points={len(self.points)})"


def family(name: str | None = None, file: str | os.PathLike[str] | None = None) -> Family:
    """A shipped family by name, or a family file of your own."""
    return Family(name, file)

"""Selection and aggregation as library calls: the same points, weights and headline
numbers as ``famjoco select`` and ``famjoco aggregate`` (the same Rust code and seeds)."""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from . import _famjoco
from .family import Family


@dataclass(frozen=True)
class Selection:
    """A selection of points with their weights (a ``famjoco select`` file)."""

    text: str
    points: list[dict[str, Any]]

    @property
    def ids(self) -> list[int]:
        return [p["id"] for p in self.points]

    @property
    def weights(self) -> list[float]:
        return [p["weight"] for p in self.points]

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write the selection file (atomically: a complete file or none)."""
        path = os.fspath(path)
        d = os.path.dirname(os.path.abspath(path))
        with tempfile.NamedTemporaryFile("w", dir=d, delete=False, suffix=".tmp") as f:
            f.write(self.text)
            tmp = f.name
        os.replace(tmp, path)


def select(
    family: str | Family,
    budget: int,
    method: str = "m3",
    seed: int = 0,
    seeds_per_point: int = 1,
    restarts: int = 10,
    out: str | os.PathLike[str] | None = None,
) -> Selection:
    """Choose points before training, as ``famjoco select`` (m1, m2, m3, m2u)."""
    fam = family if isinstance(family, Family) else Family(family)
    text, points, warning = _famjoco.select(fam._rust, budget, method, seed, seeds_per_point, restarts)
    if warning:
        warnings.warn(warning, stacklevel=2)
    sel = Selection(text, json.loads(points))
    if out is not None:
        sel.write(out)
    return sel


def aggregate(
    scores: Mapping[str, Any],
    family: str | Family,
    points: Sequence[int] | None = None,
    selection: str | os.PathLike[str] | None = None,
    reps: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> dict[str, Any]:
    """The headline of raw scores, as ``famjoco aggregate --format json``.

    ``scores`` is rliable-shaped: ``{method: array[seeds, points]}`` of the family's raw
    score metric (NaN: not run). Its columns are the family's points in id order, or
    ``points`` (the ids of the columns: a selection's points, say). With ``selection``
    (a ``famjoco select`` file) the estimate uses its points and weights. Methods keep
    the mapping's order, as a table's rows do (each method's bootstrap seed follows it).
    """
    fam, full = _table(scores, family, points)
    out = _famjoco.aggregate(fam._rust, full, None if selection is None else os.fspath(selection), reps, level, seed)
    return json.loads(out)


def report(
    scores: Mapping[str, Any],
    family: str | Family,
    out: str | os.PathLike[str],
    points: Sequence[int] | None = None,
    selection: str | os.PathLike[str] | None = None,
    reps: int = 2000,
    sensitivity_reps: int = 50,
    seed: int = 0,
) -> str:
    """Write the report directory ``famjoco report`` writes for the same scores (as
    :func:`aggregate` takes them): ``report.md``, the profile, histogram and sensitivity
    charts (SVG and PNG), the headline as JSON and CSV, each point's contribution.
    Returns the path of ``report.md``."""
    fam, full = _table(scores, family, points)
    sel = None if selection is None else os.fspath(selection)
    return os.fspath(_famjoco.write_report(fam._rust, full, os.fspath(out), sel, reps, sensitivity_reps, seed))


def _table(scores: Mapping[str, Any], family: str | Family, points: Sequence[int] | None):
    """The family, and the scores widened to all its points (NaN where not run), in the
    mapping's method order."""
    fam = family if isinstance(family, Family) else Family(family)
    n = len(fam.points)
    full: list[tuple[str, list[list[float]]]] = []
    for m, a in scores.items():
        a = np.atleast_2d(np.asarray(a, dtype=np.float64))
        cols = list(range(n)) if points is None else [int(p) for p in points]
        if a.shape[1] != len(cols):
            raise ValueError(f"scores[{m!r}] has {a.shape[1]} columns; {len(cols)} points were named")
        wide = np.full((a.shape[0], n), np.nan)
        wide[:, cols] = a
        full.append((m, wide.tolist()))
    return fam, full

"""The jobs of a famjoco results directory from Python: a job's saved policy, read
without libtorch, and its final evaluation run again exactly as the job ran it.

    job = famjoco.load_job("results/pendulum5", point=2, method="sac", seed=0)
    job.policy(obs)                      # the deterministic action, float32
    again = famjoco.evaluate_job("results/pendulum5", point=2, method="sac")
    assert again["summary"]["score"] == job.record["score"]
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

from . import _famjoco
from ._famjoco import SavedPolicy
from .envs import evaluate
from .family import Family


@dataclass(frozen=True)
class Job:
    """One finished job: the family its run recorded, its point, its record (as the
    job wrote it), its saved policy (checked to be the file the job saved: the record
    holds its digest), and the seed and number of its evaluation episodes."""

    family: Family
    point: int
    record: dict[str, Any]
    policy: SavedPolicy
    eval_seed: int
    eval_episodes: int


def load_job(results: str | os.PathLike[str], point: int | str, method: str, seed: int = 0) -> Job:
    """Job (``point``, ``method``, ``seed``) of the results directory ``results``.

    ``point`` is an id or a special point's name. Raises :class:`famjoco.PolicyError`
    when the directory, the job, its record or its policy cannot be used (the CLI's
    message), :class:`famjoco.FamilyError` for a point the family does not have.
    """
    rust_family, pid, record, policy, eval_seed, episodes = _famjoco.job(os.fspath(results), str(point), method, seed)
    return Job(Family._of(rust_family), pid, json.loads(record), policy, eval_seed, episodes)


def evaluate_job(
    results: str | os.PathLike[str], point: int | str, method: str, seed: int = 0, episodes: int | None = None
) -> dict[str, Any]:
    """Run job (``point``, ``method``, ``seed``)'s final evaluation again: its saved
    policy, from its evaluation seed, for its number of episodes (or ``episodes``).
    With the job's own number, the episodes' returns and the score equal the job
    record's (``eval_returns``, ``score``) exactly."""
    job = load_job(results, point, method, seed)
    n = job.eval_episodes if episodes is None else episodes
    return evaluate(job.policy, job.family, job.point, episodes=n, seed=job.eval_seed)

"""Several point MDPs as one Gymnasium ``VectorEnv``, stepped in Rust across threads."""

from __future__ import annotations

import json
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from . import _famjoco
from .family import Family


class FamjocoVecEnv(gym.vector.VectorEnv):
    """Members ``points × envs_per_point`` of one family, each with its own context.

    Autoreset is Gymnasium 1.x's next-step mode: the step after a member's episode
    ended resets that member (its action is ignored, its reward 0, both flags false)
    and returns its first observation. The batched ``action_space`` keeps each member's
    own control range (a pendulum family's torque limit differs per point);
    ``single_action_space`` spans all of them. ``infos["point"]`` holds each member's
    point id; when episodes end, ``infos["episode"]`` their returns ``r``, lengths ``l``
    and task metrics (arrays over members, masked by ``infos["_episode"]``, as
    Gymnasium's ``RecordEpisodeStatistics`` writes them).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, family: str | Family, points: Sequence[int | str], envs_per_point: int = 1, threads: int = 0):
        self.family = family if isinstance(family, Family) else Family(family)
        self._vec = _famjoco.VecEnv(self.family._rust, [str(p) for p in points], envs_per_point, 0, threads)
        self.num_envs = len(self._vec.points)
        self.member_points = np.asarray(self._vec.points)
        n = self._vec.discrete
        od = self._vec.obs_dim
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (od,), dtype=np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        if n is not None:
            self.single_action_space = gym.spaces.Discrete(n)
            self.action_space = gym.spaces.MultiDiscrete(np.full(self.num_envs, n))
        else:
            low, high = (np.asarray(b, np.float32) for b in self._vec.action_bounds)
            self.single_action_space = gym.spaces.Box(low.min(0), high.max(0), dtype=np.float32)
            self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seed)
        elif not self._seeded:
            seed = int(self.np_random.integers(2**63))
        self._seeded = True
        obs = self._vec.reset(None if seed is None else int(seed) % 2**64)
        return obs, {"point": self.member_points.copy()}

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        obs, rew, term, trunc = self._vec.step(np.ascontiguousarray(a))
        infos: dict[str, Any] = {"point": self.member_points.copy()}
        ended = np.flatnonzero(term | trunc)
        if len(ended):
            # Gymnasium's vector-info convention (as RecordEpisodeStatistics): arrays over
            # members, `_episode` the mask of members whose episode just ended.
            r, length = np.zeros(self.num_envs), np.zeros(self.num_envs, np.int64)
            metrics: dict[str, np.ndarray] = {}
            for k in ended:
                e = json.loads(self._vec.episode_json(int(k)))["episode"]
                r[k], length[k] = e["return"], e["steps"]
                for name, value in e["metrics"]:
                    metrics.setdefault(name, np.full(self.num_envs, np.nan))[k] = value
            infos["episode"] = {"r": r, "l": length, "metrics": metrics}
            infos["_episode"] = term | trunc
        return obs, rew, term, trunc, infos

    def physics(self, k: int) -> dict[str, Any]:
        """Member ``k``'s compiled model's physical parameters, read from its own MuJoCo
        model (see :meth:`famjoco.FamjocoEnv.physics`)."""
        return json.loads(self._vec.physics_json(int(k)))

    def __repr__(self) -> str:
        return f"FamjocoVecEnv({self.family.name!r}, points={self.member_points.tolist()}, threads={self._vec.threads})"


def make_vec(family: str | Family, points: Sequence[int | str], envs_per_point: int = 1, threads: int = 0) -> FamjocoVecEnv:
    """A vector environment over ``points`` of ``family`` (``envs_per_point`` members each)."""
    return FamjocoVecEnv(family, points, envs_per_point, threads)

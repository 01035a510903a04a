"""famjoco's point MDPs as Gymnasium environments, and the CLI's evaluation protocol."""

from __future__ import annotations

import json
import os
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np

from . import _famjoco
from .family import Family

#: The version of the external-method job spec this package reads.
SPEC_VERSION = 1


class FamjocoEnv(gym.Env):
    """One point MDP of a famjoco family, stepped by famjoco's task in Rust.

    ``terminated`` and ``truncated`` are the task's own (a fall or a crash against the
    episode's time limit). ``info`` always holds the point's id and context; at an
    episode's end also its metrics, its raw and normalized score (the family's score
    specification) and MuJoCo's warnings.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        family: str | Family = "pendulum5",
        point: int | str = "nominal",
        family_file: str | os.PathLike[str] | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r}: this build of famjoco has no offscreen renderer (Debian's MuJoCo 2.2 "
                "without an OpenGL context); inspect episodes with `famjoco rollout --record` or `famjoco replay` in rerun"
            )
        self.family = family if isinstance(family, Family) else Family(None if family_file else family, family_file)
        self._env = _famjoco.Env(self.family._rust, str(point), 0)
        self.point = self.family.points[self._env.point]
        low, high = self._env.action_bounds
        n = self._env.discrete
        self.action_space = gym.spaces.Discrete(n) if n is not None else gym.spaces.Box(
            np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32
        )
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self._env.obs_dim,), dtype=np.float32)
        self._discrete = n is not None
        self._context = dict(self.point.context)
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # Unseeded: a seed from Gymnasium's own generator (itself random).
            seed = int(self.np_random.integers(2**63))
        if seed is not None:
            self._seeded = True
        obs = self._env.reset(None if seed is None else int(seed) % 2**64)
        return obs, {"point": self.point.id, "context": dict(self._context)}

    def step(self, action):
        if self._discrete:
            a = np.asarray([action], dtype=np.float32).reshape(-1)
        else:
            a = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        obs, reward, terminated, truncated = self._env.step(a)
        # A new context dict every call: Gymnasium (1.4's checker) requires infos that
        # share no object between calls, since users keep them.
        info: dict[str, Any] = {"point": self.point.id, "context": dict(self._context)}
        if terminated or truncated:
            ep = json.loads(self._env.episode_json())
            info["episode_metrics"] = dict(ep["episode"]["metrics"])
            info["score_raw"] = ep["summary"]["score_raw"]
            info["score"] = ep["summary"]["score"]
            info["mujoco_warnings"] = dict(ep["episode"]["warnings"])
        return obs, reward, bool(terminated), bool(truncated), info

    def physics(self) -> dict[str, Any]:
        """The compiled model's physical parameters, read back from MuJoCo's own model
        (not from the family file): ``gravity`` [x, y, z], ``body_mass`` {body: kg},
        ``geom_friction`` {geom: [sliding, torsional, rolling]}, ``geom_size`` {geom:
        [3]}, ``actuator_gear`` {actuator: gear}, ``actuator_ctrlrange`` {actuator:
        [low, high]} — what shows that the point's context reached the simulator."""
        return json.loads(self._env.physics_json())

    def __repr__(self) -> str:
        return f"FamjocoEnv({self.family.name!r}, point={self.point.id}, context={self.point.context})"


def make_from_spec(spec: str | os.PathLike[str] | Mapping[str, Any]) -> FamjocoEnv:
    """The environment of an external method's job (``famjoco run --method-file``):
    ``spec`` is the job spec famjoco gave the command (its path, ``{spec}`` or
    ``$FAMJOCO_SPEC``, or the parsed JSON). The point's model is compiled from the
    results directory's copy of the family and checked against the model famjoco
    verified for the job (``spec["mjcf"]``), so training and famjoco's evaluation see
    the same MDP. Seed resets from ``spec["stream_seed"]`` to follow the job's seed.
    """
    if not isinstance(spec, Mapping):
        with open(spec, encoding="utf-8") as f:
            spec = json.load(f)
    version = spec.get("famjoco_spec")
    if version != SPEC_VERSION:
        raise ValueError(f"job spec version {version!r}: this famjoco package reads version {SPEC_VERSION}")
    env = FamjocoEnv(point=int(spec["point"]), family_file=spec["family_file"])
    with open(spec["mjcf"], encoding="utf-8") as f:
        verified = f.read()
    if env.family.mjcf(int(spec["point"])) != verified:
        raise ValueError(
            f"{spec['mjcf']}: the job's verified model differs from the one this famjoco package compiles for point "
            f"{spec['point']} (famjoco {spec.get('famjoco_version')} wrote the spec): use the package of the same version"
        )
    return env


def evaluate(
    policy: Callable[[np.ndarray], Any] | str | _famjoco.SavedPolicy,
    family: str | Family,
    point: int | str = "nominal",
    episodes: int = 10,
    seed: int = 0,
) -> dict[str, Any]:
    """Evaluate ``policy`` on one point with the CLI's protocol (``famjoco rollout``).

    ``policy`` is a callable ``obs -> action`` (PyTorch, JAX, NumPy: anything returning
    numbers), one of the CLI's fixed policies, ``"zero"``, ``"random"``, ``"oracle"``, or
    a :class:`famjoco.SavedPolicy` (a famjoco job's, acting in Rust as in its job: see
    :func:`famjoco.evaluate_job`).
    Returns per-episode statistics and their summary: mean return, the family's raw and
    normalized score, the failure flag, metrics, reward terms and MuJoCo's engine resets
    (a score with resets is not valid), with the MuJoCo build that ran.
    """
    fam = family if isinstance(family, Family) else Family(family)
    return json.loads(_famjoco.evaluate(fam._rust, str(point), policy, episodes, seed))


def register_envs() -> None:
    """Register ``famjoco/<family>-v0`` with Gymnasium for every shipped family."""
    for name in _famjoco.shipped():
        env_id = f"famjoco/{name}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="famjoco.envs:FamjocoEnv", kwargs={"family": name})

"""famjoco from Python: the families of MuJoCo MDPs as Gymnasium environments, and
famjoco's exact evaluation protocol.

    import gymnasium as gym
    import famjoco

    env = gym.make("famjoco/half_cheetah-v0", point=62)      # or point="nominal"
    fam = famjoco.family("cartpole")                          # or famjoco.family(file="my.toml")
    result = famjoco.evaluate(my_policy, fam, point="nominal", episodes=10, seed=0)
    again = famjoco.evaluate_job("results/pendulum5", point=2, method="sac")  # a job's policy

Every point's model is compiled and checked against its context exactly as the CLI
does (the same MuJoCo 2.2.2, the same messages). Observations are ``numpy.float32``
arrays; continuous actions are ``float32`` arrays clipped to each actuator's control
range by the task, discrete actions integer indices.
"""

from __future__ import annotations

from ._famjoco import FamilyError, PolicyError, SavedPolicy, SimulationError
from . import _famjoco
from .family import Family, family
from .envs import FamjocoEnv, evaluate, make_from_spec, register_envs
from .vector import FamjocoVecEnv, make_vec
from .scores import Selection, aggregate, report, select
from .jobs import Job, evaluate_job, load_job

__all__ = [
    "Family",
    "FamilyError",
    "FamjocoEnv",
    "FamjocoVecEnv",
    "Job",
    "PolicyError",
    "SavedPolicy",
    "Selection",
    "SimulationError",
    "aggregate",
    "evaluate",
    "evaluate_job",
    "family",
    "load_job",
    "make_from_spec",
    "make_vec",
    "mujoco_version",
    "report",
    "select",
    "shipped_families",
]


def shipped_families() -> list[str]:
    """The names of the families famjoco ships (``famjoco families``)."""
    return list(_famjoco.shipped())


def mujoco_version() -> tuple[str, str]:
    """The MuJoCo this package runs: (version, where it comes from)."""
    return _famjoco.mujoco()


register_envs()

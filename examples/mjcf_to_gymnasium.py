"""famjoco's point MDPs inside Gymnasium's own MuJoCo environments: `famjoco mjcf`'s
rewritten model as `xml_file` of `HalfCheetah-v5`, for code written against
Gymnasium's environments.

    .venv/bin/python examples/mjcf_to_gymnasium.py [POINT]

What differs from `gymnasium.make("famjoco/half_cheetah-v0", point=POINT)`:
- MuJoCo: Gymnasium steps the model in the PyPI `mujoco` package (4.0.1 here), famjoco
  in 2.2.2 (the CLI's; numbers agree to MuJoCo's own version differences, not bits);
- observations are float64 (famjoco's float32), and Gymnasium's reset noise and
  generator are its own (famjoco's seeds do not carry over);
- the reward is Gymnasium's (forward velocity − 0.1·|a|², the same terms), but there is
  no famjoco score: `info` has no `score`, and `famjoco.evaluate` is the protocol for
  scoring (it runs famjoco's task on the same MJCF).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

import famjoco


def gymnasium_env(point: int | str, directory: str) -> gym.Env:
    """Gymnasium's HalfCheetah-v5 on half_cheetah's point `point`."""
    fam = famjoco.family("half_cheetah")
    path = Path(directory) / f"half_cheetah_p{fam.point(point).id}.xml"
    path.write_text(fam.mjcf(point))
    return gym.make("HalfCheetah-v5", xml_file=str(path))


def main(point: str = "62") -> None:
    fam = famjoco.family("half_cheetah")
    ctx = fam.point(point).context
    with tempfile.TemporaryDirectory() as d:
        env = gymnasium_env(point, d)
        model = env.unwrapped.model
        torso = model.body("torso").id
        print(f"point {point}: context {ctx}")
        print(f"Gymnasium's model: gravity {model.opt.gravity[2]:.3f}, torso mass {model.body_mass[torso]:.3f} kg")
        obs, _ = env.reset(seed=0)
        total = sum(env.step(np.zeros(6))[1] for _ in range(100))
        print(f"100 zero-action steps in Gymnasium: return {total:.3f}, obs dtype {obs.dtype}")


if __name__ == "__main__":
    main(*sys.argv[1:])

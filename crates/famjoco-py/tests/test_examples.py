"""The examples in examples/ run (at a smoke-test size) and do what they say."""

import sys
from pathlib import Path

import numpy as np
import pytest

import famjoco

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "examples"))


def test_the_mjcf_bridge_gives_gymnasium_the_points_model(tmp_path):
    pytest.importorskip("imageio")  # Gymnasium's MuJoCo environments import it
    from mjcf_to_gymnasium import gymnasium_env

    fam = famjoco.family("half_cheetah")
    p = next(p for p in fam.points if p.context["gravity"] == -2 and p.context["torso_mass"] == 0.5)
    env = gymnasium_env(p.id, str(tmp_path))
    model = env.unwrapped.model
    assert model.opt.gravity[2] == pytest.approx(-2)
    assert model.body_mass[model.body("torso").id] == pytest.approx(0.5)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (17,) and np.isfinite(env.step(np.zeros(6))[0]).all()


def test_the_cleanrl_example_trains_evaluates_and_aggregates():
    pytest.importorskip("torch")
    from cleanrl_ppo_over_a_family import main

    h = main(["--family", "pendulum5", "--budget", "1", "--total-timesteps", "2048", "--num-steps", "1024"])
    (m,) = h["methods"]
    assert m["method"] == "cleanrl-ppo" and 0.0 <= m["overall"] <= 1.0

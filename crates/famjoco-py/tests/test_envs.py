"""The families as Gymnasium environments: spaces, seeding, termination vs truncation,
episode-end info, and the errors a user meets."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import famjoco

TRAINABLE = [n for n in famjoco.shipped_families() if famjoco.family(n).task != "external"]


@pytest.mark.parametrize("name", TRAINABLE)
@pytest.mark.parametrize("point", ["nominal", "random"])
def test_check_env_passes_on_every_shipped_family(name, point):
    env = gym.make(f"famjoco/{name}-v0", point=point)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.point.id == famjoco.family(name).point(point).id


def rollout(env, seed, steps, act):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, r, term, trunc, info = env.step(act(k))
        out.append(np.append(obs, r))
        if term or trunc:
            out.append(env.reset()[0])
    return np.concatenate(out)


def test_a_seed_reproduces_an_episode_and_another_seed_does_not():
    env = famjoco.FamjocoEnv("cartpole", point="nominal")
    act = lambda k: k % 2
    a, b, c = rollout(env, 5, 300, act), rollout(env, 5, 300, act), rollout(env, 6, 300, act)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[: len(c)], c[: len(a)])
    # A second environment with the same seed is the same environment.
    assert np.array_equal(a, rollout(famjoco.FamjocoEnv("cartpole", point="nominal"), 5, 300, act))


def test_termination_and_truncation_are_the_tasks_and_the_episode_end_carries_the_score():
    # The cart-pole falls (terminated) under a constant push; the pendulum never
    # terminates, its time limit truncates it.
    env = famjoco.FamjocoEnv("cartpole", point="nominal")
    env.reset(seed=0)
    for _ in range(500):
        _, _, term, trunc, info = env.step(1)
        if term or trunc:
            break
    assert term and not trunc
    fam = famjoco.family("cartpole")
    assert info["score"] == pytest.approx(info["episode_metrics"]["balanced_fraction"])
    assert info["context"] == fam.point("nominal").context
    pend = famjoco.FamjocoEnv("pendulum5", point=2)
    pend.reset(seed=0)
    n = 0
    while True:
        n += 1
        _, _, term, trunc, info = pend.step(np.zeros(1, np.float32))
        if term or trunc:
            break
    assert trunc and not term and n == 200
    assert "swing_up_steps" in info["episode_metrics"] and np.isfinite(info["score"])


def test_each_point_is_its_own_mdp():
    # half_cheetah's gravity feature reaches the simulator: the torso falls faster at
    # g = -15 than at g = -2 under zero action.
    fam = famjoco.family("half_cheetah")
    light = next(p for p in fam.points if p.context["gravity"] == -2)
    heavy = next(p for p in fam.points if p.context["gravity"] == -15 and p.context["torso_mass"] == light.context["torso_mass"] and p.context["friction"] == light.context["friction"])
    z = {}
    for p in (light, heavy):
        env = famjoco.FamjocoEnv(fam, point=p.id)
        env.reset(seed=0)
        z[p.id] = [env.step(np.zeros(6, np.float32))[0][0] for _ in range(5)][-1]
    assert z[heavy.id] < z[light.id], z


def test_errors_name_what_is_wrong(tmp_path):
    with pytest.raises(famjoco.FamilyError, match="unknown family `half_cheeta`"):
        famjoco.FamjocoEnv("half_cheeta")
    with pytest.raises(famjoco.FamilyError, match=r"families/pendulum5.toml: no point with id `9` \(family `pendulum5` has ids 0..=4\)"):
        famjoco.FamjocoEnv("pendulum5", point=9)
    bad = tmp_path / "bad.toml"
    bad.write_text(famjoco.family("pendulum5").text.replace("episode_steps = 200", "episode_steps = 0"))
    with pytest.raises(famjoco.FamilyError, match="field `episode_steps` = 0: must lie in"):
        famjoco.family(file=bad)
    env = famjoco.FamjocoEnv("half_cheetah", point="nominal")
    env.reset(seed=0)
    with pytest.raises(famjoco.PolicyError, match="an action of 3 values; task `half_cheetah` takes 6 values"):
        env.step(np.zeros(3, np.float32))
    with pytest.raises(famjoco.PolicyError, match="non-finite"):
        env.step(np.full(6, np.nan, np.float32))
    with pytest.raises(ValueError, match="no offscreen renderer"):
        famjoco.FamjocoEnv("pendulum5", render_mode="rgb_array")
    # The environment is still usable after a refused action.
    assert env.step(np.zeros(6, np.float32))[0].shape == (17,)

"""famjoco.evaluate follows the CLI's protocol exactly: the same episodes, returns,
metrics and score as `famjoco rollout --json`, for the fixed policies and any callable."""

import json

import numpy as np
import pytest

import famjoco

CASES = [("pendulum5", "2"), ("cartpole", "nominal"), ("half_cheetah", "nominal"), ("swimmer5", "generic")]


@pytest.mark.parametrize("name,point", CASES)
@pytest.mark.parametrize("policy", ["zero", "random", "oracle"])
def test_fixed_policies_equal_the_cli_rollout(cli, name, point, policy):
    if policy == "oracle" and name == "half_cheetah":
        pytest.skip("half_cheetah has no oracle")
    want = json.loads(cli("rollout", name, "--point", point, "--policy", policy, "--episodes", "3", "--seed", "4", "--json"))
    got = famjoco.evaluate(policy, name, point=point, episodes=3, seed=4)
    assert got["episodes"] == want["episodes"]
    assert got["summary"] == want["summary"]
    assert (got["point"], got["seed"]) == (want["point"], 4)
    assert got["mujoco"] == {"version": "2.2.2", "source": "Debian libmujoco-dev (linked at build time)"}


def test_a_callable_is_evaluated_like_the_same_fixed_policy():
    zero = famjoco.evaluate("zero", "pendulum5", point=1, episodes=2, seed=1)
    same = famjoco.evaluate(lambda obs: np.zeros(1, np.float32), "pendulum5", point=1, episodes=2, seed=1)
    assert same["episodes"] == zero["episodes"] and same["summary"] == zero["summary"]
    # A discrete task takes an index; a plain int or a one-element list both work.
    a = famjoco.evaluate(lambda obs: int(obs[2] > 0), "cartpole", point="nominal", episodes=2, seed=0)
    b = famjoco.evaluate(lambda obs: [float(obs[2] > 0)], "cartpole", point="nominal", episodes=2, seed=0)
    assert a["episodes"] == b["episodes"] and a["summary"]["score"] > 0.1


def test_a_bad_policy_raises_and_nothing_is_returned():
    with pytest.raises(famjoco.PolicyError, match="the policy returned 2 action values; the task takes 1"):
        famjoco.evaluate(lambda obs: [0.0, 0.0], "pendulum5", point=0, episodes=1)
    with pytest.raises(famjoco.PolicyError, match="non-finite"):
        famjoco.evaluate(lambda obs: float("nan"), "pendulum5", point=0, episodes=1)

    def boom(obs):
        raise KeyError("inside the policy")

    with pytest.raises(KeyError, match="inside the policy"):
        famjoco.evaluate(boom, "pendulum5", point=0, episodes=1)
    with pytest.raises(famjoco.PolicyError, match="unknown policy `greedy`"):
        famjoco.evaluate("greedy", "pendulum5", point=0)


def test_the_family_as_the_cli_shows_it(cli):
    fam = famjoco.family("pendulum5")
    shown = json.loads(cli("show", "pendulum5", "--json"))
    assert fam.name == shown["name"] and len(fam) == shown["points"]
    assert fam.score["metric"] == shown["score"]["metric"]
    assert {k: v["id"] for k, v in shown["special"].items()} == fam.special
    assert fam.mjcf("generic") == cli("mjcf", "pendulum5", "--point", "generic")


def test_a_seeded_gymnasium_environment_runs_the_clis_episodes():
    # reset(seed=s), then plain resets: the episodes of `famjoco rollout --seed s`.
    want = famjoco.evaluate("zero", "swimmer5", point=3, episodes=2, seed=11)
    env = famjoco.FamjocoEnv("swimmer5", point=3)
    returns, seed = [], 11
    for _ in range(2):
        env.reset(seed=seed)
        seed, total, done = None, 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(np.zeros(env.action_space.shape, np.float32))
            total += r
            done = term or trunc
        returns.append(total)
    assert returns == pytest.approx([e["return"] for e in want["episodes"]], rel=0, abs=1e-9)

"""A policy a famjoco job saved, read from Python without libtorch, acts as it acted in
the job: its evaluation run again from Python gives the job record's returns and score
to the last bit, for continuous (SAC's tanh, PPO's clipped mean with normalized
observations) and discrete (DQN's argmax) policies; a job that cannot be used is
refused with the CLI's message."""

import json
import pathlib
import shutil

import numpy as np
import pytest

import famjoco

REPO = pathlib.Path(__file__).resolve().parents[3]
CARTPOLE = REPO / "tests" / "fixtures" / "cartpole_classic.toml"


@pytest.fixture(scope="module")
def runs(cli, tmp_path_factory):
    """Two small runs: pendulum5 points 0 and 3 with PPO and SAC (2 seeds), and the
    classic cart-pole with DQN (discrete actions)."""
    base = tmp_path_factory.mktemp("jobs")
    pend, cart = base / "pendulum5", base / "cartpole"
    cli("run", "pendulum5", "--points", "0,3", "--methods", "ppo,sac", "--seeds", "2", "--steps", "800",
        "--set", "ppo.n_steps=200", "--set", "sac.learning_starts=400", "--eval-episodes", "3", "--rerun", "off",
        "--out", str(pend))
    cli("run", "--family-file", str(CARTPOLE), "--points", "nominal", "--methods", "dqn", "--steps", "600",
        "--set", "dqn.learning_starts=200", "--eval-episodes", "3", "--rerun", "off", "--out", str(cart))
    return pend, cart


def record(results, key):
    return json.loads((results / "records" / f"{key}.json").read_text())


@pytest.mark.parametrize("point,method,seed", [(0, "ppo", 0), (3, "ppo", 1), (0, "sac", 1), (3, "sac", 0)])
def test_a_jobs_evaluation_run_again_from_python_equals_its_record(runs, point, method, seed):
    pend, _ = runs
    want = record(pend, f"p{point:04}-{method}-s{seed}")
    got = famjoco.evaluate_job(pend, point=point, method=method, seed=seed)
    assert [e["return"] for e in got["episodes"]] == want["eval_returns"]
    summary = got["summary"]
    assert (summary["score"], summary["score_raw"], summary["mean_return"]) == (want["score"], want["score_raw"], want["mean_return"])
    assert got["point"] == point and got["policy"] == "saved"


def test_a_discrete_jobs_policy_chooses_an_index_and_reproduces_its_record(runs):
    _, cart = runs
    want = record(cart, "p0000-dqn-s0")
    job = famjoco.load_job(cart, point="nominal", method="dqn")
    assert (job.point, job.eval_episodes, job.record["status"]) == (0, 3, "ok")
    assert job.policy.output == "argmax" and job.policy.obs_dim == 4 and job.policy.out_dim == 2
    action = job.policy(np.zeros(4, np.float32))
    assert action.dtype == np.float32 and action.shape == (1,) and action[0] in (0.0, 1.0)
    got = famjoco.evaluate(job.policy, job.family, job.point, episodes=job.eval_episodes, seed=job.eval_seed)
    assert [e["return"] for e in got["episodes"]] == want["eval_returns"] and got["summary"]["score"] == want["score"]


def test_a_saved_policy_acts_in_python_as_in_rust(runs):
    """Called from Python on the environment's observations, the policy drives the same
    episode as the evaluation that runs it in Rust."""
    pend, _ = runs
    job = famjoco.load_job(pend, point=3, method="ppo", seed=0)
    assert job.policy.output == "clipped" and job.policy.normalizes_observations
    assert "layers 3→64→64→1" in repr(job.policy)
    inside = famjoco.evaluate(job.policy, job.family, 3, episodes=2, seed=9)
    outside = famjoco.evaluate(lambda obs: job.policy(obs), job.family, 3, episodes=2, seed=9)
    assert outside["episodes"] == inside["episodes"]


def test_jobs_that_cannot_be_used_are_refused_with_the_clis_message(runs, tmp_path):
    pend, cart = runs
    with pytest.raises(famjoco.PolicyError, match=r"p0001-ppo-s0\.json: no such job in .* \(was it run\?"):
        famjoco.load_job(pend, point=1, method="ppo")
    with pytest.raises(famjoco.FamilyError, match="no point with id `99`"):
        famjoco.load_job(pend, point=99, method="ppo")
    with pytest.raises(famjoco.PolicyError, match="not a famjoco run results directory"):
        famjoco.load_job(tmp_path, point=0, method="ppo")
    # A policy file copied over from another job: its digest is not the record's.
    copy = tmp_path / "copy"
    shutil.copytree(pend, copy)
    jobs = copy / "jobs"
    shutil.copy(jobs / "p0000-sac-s0" / "policy.safetensors", jobs / "p0003-sac-s0" / "policy.safetensors")
    with pytest.raises(famjoco.PolicyError, match=r"is not the policy job p0003-sac-s0 saved \(digest"):
        famjoco.load_job(copy, point=3, method="sac")
    # A pendulum policy on other tasks: what does not fit is named.
    pendulum_policy = famjoco.SavedPolicy(jobs / "p0000-ppo-s0" / "policy.safetensors")
    with pytest.raises(famjoco.PolicyError, match="the policy takes 3 observations and gives 1 action numbers, the task has 17 and 6"):
        famjoco.evaluate(pendulum_policy, "half_cheetah", point="nominal", episodes=1)
    with pytest.raises(famjoco.PolicyError, match="the policy's actions are continuous, the task's are discrete"):
        famjoco.evaluate(pendulum_policy, "cartpole", point="nominal", episodes=1)
    with pytest.raises(famjoco.PolicyError, match="an observation of 4 values; the policy takes 3"):
        pendulum_policy(np.zeros(4, np.float32))
    (tmp_path / "junk.safetensors").write_bytes(b"junk")
    with pytest.raises(famjoco.PolicyError, match="junk.safetensors: not a safetensors file"):
        famjoco.SavedPolicy(tmp_path / "junk.safetensors")

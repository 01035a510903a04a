"""`famjoco.make_from_spec`: an external method's command builds its job's point MDP
from the spec famjoco gave it — the same point, context and compiled model famjoco
evaluates it on — and a spec of another version or a model that differs is refused."""

import json
import pathlib

import numpy as np
import pytest

import famjoco

REPO = pathlib.Path(__file__).resolve().parents[3]
EXTERNAL = REPO / "tests" / "fixtures" / "external"


@pytest.fixture(scope="module")
def spec_path(cli, tmp_path_factory):
    """The command spec of an external job (the Perl-policy method on the classic cart-pole)."""
    out = tmp_path_factory.mktemp("external") / "r"
    cli("run", "--family-file", str(REPO / "tests" / "fixtures" / "cartpole_classic.toml"), "--methods", "heuristic",
        "--method-file", str(EXTERNAL / "methods.toml"), "--steps", "100", "--eval-episodes", "1", "--rerun", "off",
        "--out", str(out))
    return out / "jobs" / "p0000-heuristic-s0" / "command-spec.json"


def test_the_spec_builds_the_jobs_point_mdp(spec_path):
    spec = json.loads(spec_path.read_text())
    env = famjoco.make_from_spec(spec_path)
    assert env.point.id == spec["point"] == 0
    assert env.point.context == spec["context"]
    assert env.observation_space.shape == (spec["observation_dim"],)
    assert env.action_space.n == spec["action_space"]["n"] == 2
    # The same as from the parsed JSON, and seeded resets follow the job's stream seed.
    again = famjoco.make_from_spec(spec)
    a, _ = env.reset(seed=spec["stream_seed"])
    b, _ = again.reset(seed=spec["stream_seed"])
    np.testing.assert_array_equal(a, b)
    # The spec's own line builds it too.
    scope = {}
    exec(spec["python_env"], scope)
    assert scope["env"].point.id == 0


def test_a_spec_of_another_version_or_model_is_refused(spec_path, tmp_path):
    spec = json.loads(spec_path.read_text())
    with pytest.raises(ValueError, match=r"job spec version 2: this famjoco package reads version 1"):
        famjoco.make_from_spec({**spec, "famjoco_spec": 2})
    other = tmp_path / "point.xml"
    other.write_text(pathlib.Path(spec["mjcf"]).read_text().replace("<mujoco", "<mujoco ", 1))
    with pytest.raises(ValueError, match=r"the job's verified model differs from the one this famjoco package compiles"):
        famjoco.make_from_spec({**spec, "mjcf": str(other)})


def test_an_external_jobs_policy_is_not_loaded_as_famjocos_own(spec_path):
    results = spec_path.parents[2]
    with pytest.raises(famjoco.PolicyError, match=r"job p0000-heuristic-s0 is an external method's \(its policy is a command"):
        famjoco.load_job(results, point=0, method="heuristic")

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


def test_a_vector_environment_steps_members_with_their_own_contexts_as_single_environments_do():
    # Members of three pendulum points (different torque limits) × 2: each member is
    # exactly its point's single environment with the member's seed, autoreset next-step.
    fam = famjoco.family("pendulum")
    vec = famjoco.make_vec(fam, [0, 17, 100], envs_per_point=2)
    assert vec.member_points.tolist() == [0, 0, 17, 17, 100, 100]
    low = vec.action_space.low[:, 0]
    assert low.tolist() == [famjoco.FamjocoEnv(fam, point=p).action_space.low[0] for p in [0, 0, 17, 17, 100, 100]]
    assert len(set(low.tolist())) == 3, "the members' control ranges differ"
    obs, _ = vec.reset(seed=3)
    rng = np.random.default_rng(0)
    acts = [rng.uniform(-1, 1, size=(6, 1)).astype(np.float32) for _ in range(230)]
    stepped = [vec.step(a) for a in acts]
    ends = [k for k, s in enumerate(stepped) if "episode" in s[4]]
    assert ends == [199], ends
    assert stepped[199][3].all() and not stepped[199][2].any(), "the pendulum truncates"
    assert (stepped[200][1] == 0).all() and not (stepped[200][2] | stepped[200][3]).any(), "next-step autoreset"
    # Each member is its point's single environment reset with the member's seed,
    # through the autoreset into its second episode; the members' starts differ.
    assert len({tuple(o) for o in obs}) == 6
    for k in range(6):
        single = famjoco.FamjocoEnv(fam, point=int(vec.member_points[k]))
        want = [single.reset(seed=int(vec._vec.seeds[k]))[0]]
        for t, a in enumerate(acts):
            if t == 200:
                want.append(single.reset()[0])
            else:
                want.append(single.step(a[k])[0])
        got = [obs[k]] + [s[0][k] for s in stepped]
        assert np.array_equal(np.asarray(got), np.asarray(want)), k
    ep = stepped[199][4]["episode"]
    assert ep["l"].tolist() == [200] * 6 and stepped[199][4]["_episode"].all()
    assert ep["r"] == pytest.approx([sum(s[1][k] for s in stepped[:200]) for k in range(6)])
    with pytest.raises(famjoco.PolicyError, match=r"actions of shape \[6, 2\]; this vector environment takes \(6, 1\)"):
        vec.step(np.zeros((6, 2), np.float32))


def test_each_vector_member_carries_its_points_gravity_mass_and_friction_in_mujoco():
    # Read back from each member's own compiled MuJoCo model (not from the family file):
    # three half_cheetah points that differ in all three features, two members each,
    # spread over two threads.
    fam = famjoco.family("half_cheetah")
    chosen, seen = [], set()
    for p in fam.points:
        c = p.context
        if all(c[f] not in {fam.points[q].context[f] for q in chosen} for f in ("gravity", "torso_mass", "friction")):
            chosen.append(p.id)
        if len(chosen) == 3:
            break
    vec = famjoco.make_vec(fam, chosen, envs_per_point=2, threads=2)
    for k in range(6):
        point = fam.points[int(vec.member_points[k])]
        got = vec.physics(k)
        assert got["gravity"] == [0.0, 0.0, point.context["gravity"]], (k, got["gravity"])
        assert got["body_mass"]["torso"] == pytest.approx(point.context["torso_mass"], rel=1e-12)
        assert {g: f[0] for g, f in got["geom_friction"].items()} == dict.fromkeys(got["geom_friction"], point.context["friction"])
        assert got == famjoco.FamjocoEnv(fam, point=point.id).physics(), "the member's model is its point's"
        seen.add((got["gravity"][2], got["body_mass"]["torso"], got["geom_friction"]["floor"][0]))
    assert len(seen) == 3, seen
    with pytest.raises(IndexError, match="no member 6"):
        vec.physics(6)


def test_a_vector_member_is_its_points_environment():
    # Threads or not, a member steps exactly as a single environment of its point reset
    # to the same state: compare observations step for step on half_cheetah.
    for threads in (1, 2):
        vec = famjoco.make_vec("half_cheetah", [5, 62], envs_per_point=1, threads=threads)
        a = vec.reset(seed=9)[0]
        b = famjoco.make_vec("half_cheetah", [5, 62], envs_per_point=1, threads=1).reset(seed=9)[0]
        assert np.array_equal(a, b)
        act = np.full((2, 6), 0.3, np.float32)
        for _ in range(50):
            oa = vec.step(act)[0]
        vec1 = famjoco.make_vec("half_cheetah", [5, 62], envs_per_point=1, threads=1)
        vec1.reset(seed=9)
        for _ in range(50):
            ob = vec1.step(act)[0]
        assert np.array_equal(oa, ob), threads
        assert not np.array_equal(oa[0], oa[1]), "points 5 and 62 are different MDPs"


def test_a_mujoco_engine_error_raises_and_the_interpreter_survives(tmp_path, monkeypatch):
    # The shipped half-cheetah with a MuJoCo stack too small for its contacts: it loads
    # and resets, then overflows once the feet touch the ground. The CLI ends a job
    # there (exit 3); here it is an exception and the environment refuses more steps.
    from pathlib import Path

    repo = Path(__file__).resolve().parents[3]
    # MuJoCo writes every engine error to MUJOCO_LOG.TXT in the working directory.
    monkeypatch.chdir(tmp_path)
    xml = (repo / "models" / "half_cheetah.xml").read_text()
    (tmp_path / "small_stack.xml").write_text(xml.replace('nstack="6000"', 'nstack="400"'))
    toml = (repo / "families" / "half_cheetah.toml").read_text().replace('model = "half_cheetah.xml"', 'model = "small_stack.xml"')
    (tmp_path / "hc.toml").write_text(toml)
    env = famjoco.FamjocoEnv(family_file=tmp_path / "hc.toml", point="nominal")
    env.reset(seed=0)
    with pytest.raises(famjoco.SimulationError, match="MuJoCo engine error: Stack overflow"):
        for _ in range(100):
            env.step(np.ones(6, np.float32))
    with pytest.raises(famjoco.SimulationError, match="unusable after a MuJoCo engine error .*: make a new one"):
        env.step(np.ones(6, np.float32))
    with pytest.raises(famjoco.SimulationError, match="unusable"):
        env.reset()
    # The same in a vector environment; a fresh environment of the shipped model runs.
    vec = famjoco.make_vec(famjoco.family(file=tmp_path / "hc.toml"), ["nominal", "nominal"], threads=2)
    vec.reset(seed=0)
    with pytest.raises(famjoco.SimulationError, match="Stack overflow"):
        for _ in range(100):
            vec.step(np.ones((2, 6), np.float32))
    ok = famjoco.FamjocoEnv("half_cheetah", point="nominal")
    ok.reset(seed=0)
    assert np.isfinite(ok.step(np.ones(6, np.float32))[0]).all()


def test_a_wheel_runs_its_own_mujoco():
    # Installed from the manylinux wheel, the package loads the libmujoco 2.2.2 that
    # auditwheel vendored into famjoco.libs, not the system's.
    from pathlib import Path

    libs = Path(famjoco.__file__).resolve().parent.parent / "famjoco.libs"
    if not libs.is_dir():
        pytest.skip("an editable install (the source tree): MuJoCo is the system's")
    famjoco.FamjocoEnv("pendulum5").reset(seed=0)
    loaded = [l.split()[-1] for l in Path("/proc/self/maps").read_text().splitlines() if "libmujoco" in l]
    assert loaded and all(p.startswith(str(libs)) for p in loaded), loaded
    assert famjoco.mujoco_version()[0] == "2.2.2"

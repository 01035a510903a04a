"""famjoco's environments from Python against Gymnasium's own MuJoCo environments, in
one run (ratios against baselines measured here, not against remembered numbers).

    .venv/bin/python crates/famjoco-py/bench/bench_envs.py [STEPS]

1. one famjoco half_cheetah environment against Gymnasium's HalfCheetah-v5 (PyPI
   MuJoCo), the same random actions: env-steps/s (target >= 1.5x);
2. famjoco's vector environment of 8 members against Gymnasium's SyncVectorEnv of 8
   HalfCheetah-v5 (target >= 3x on 2 cores);
3. the Python step's overhead over the Rust step alone (target <= 3 us per step).
"""

import sys
import time

import gymnasium as gym
import numpy as np

import famjoco

STEPS = int(sys.argv[1]) if len(sys.argv) > 1 else 20000


def rate(env, actions, vector=False):
    env.reset(seed=0)
    t = time.perf_counter()
    for a in actions:
        out = env.step(a)
        if not vector and (out[2] or out[3]):
            env.reset()
    dt = time.perf_counter() - t
    return len(actions) * (env.num_envs if vector else 1) / dt


def best(f, reps=3):
    return max(f() for _ in range(reps))


def main():
    rng = np.random.default_rng(0)
    single = rng.uniform(-1, 1, size=(STEPS, 6)).astype(np.float32)
    ours = famjoco.FamjocoEnv("half_cheetah", point="nominal")
    theirs = gym.make("HalfCheetah-v5").unwrapped
    r_ours, r_theirs = best(lambda: rate(ours, single)), best(lambda: rate(theirs, single.astype(np.float64)))
    print(f"single env, half_cheetah: famjoco {r_ours:,.0f} steps/s, Gymnasium HalfCheetah-v5 {r_theirs:,.0f}: {r_ours / r_theirs:.2f}x (target >= 1.5x)")

    n = 8
    batched = rng.uniform(-1, 1, size=(STEPS // n, n, 6)).astype(np.float32)
    vec = famjoco.make_vec("half_cheetah", [5, 17, 29, 41, 62, 77, 89, 101])
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("HalfCheetah-v5") for _ in range(n)])
    v_ours = best(lambda: rate(vec, batched, vector=True))
    v_theirs = best(lambda: rate(sync, batched.astype(np.float64), vector=True))
    print(f"vector env of {n}: famjoco {v_ours:,.0f} steps/s ({vec._vec.threads} threads), SyncVectorEnv {v_theirs:,.0f}: {v_ours / v_theirs:.2f}x (target >= 3x)")
    wide = rng.uniform(-1, 1, size=(STEPS // 32, 32, 6)).astype(np.float32)
    many = famjoco.make_vec("half_cheetah", [5, 17, 29, 41, 62, 77, 89, 101], envs_per_point=4)
    one = famjoco.make_vec("half_cheetah", [5, 17, 29, 41, 62, 77, 89, 101], envs_per_point=4, threads=1)
    b_many, b_one = best(lambda: rate(many, wide, vector=True)), best(lambda: rate(one, wide, vector=True))
    print(f"vector env of 32: {many._vec.threads} threads {b_many:,.0f} steps/s, 1 thread {b_one:,.0f}: {b_many / b_one:.2f}x")

    # The same trajectory both ways (reset with seed 0, zero actions), so the physics
    # costs the same; pairs alternate and the median difference is reported. On the
    # half-cheetah a step is ~40 us and one pair's difference mostly the machine's
    # noise; the pendulum's ~1 us step shows the overhead itself.
    for name, dim in (("half_cheetah", 6), ("pendulum5", 1)):
        env = ours if name == "half_cheetah" else famjoco.FamjocoEnv(name, point="nominal")
        a = np.zeros(dim, np.float32)
        pairs = []
        for _ in range(9):
            env.reset(seed=0)
            rust = env._env.time_rust_steps(a, STEPS) / STEPS
            pairs.append((rust, 1 / rate_raw(env, a)))
        rust, py = (float(np.median([p[i] for p in pairs])) for i in (0, 1))
        overhead = float(np.median([p[1] - p[0] for p in pairs])) * 1e6
        print(f"Python overhead per step, {name}: Rust alone {rust * 1e6:.2f} us, through FamjocoEnv.step {py * 1e6:.2f} us: {overhead:.2f} us (median of 9 pairs; target <= 3 us)")

def rate_raw(env, a):
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(STEPS):
        out = env.step(a)
        if out[2] or out[3]:
            env.reset()
    return STEPS / (time.perf_counter() - t)


if __name__ == "__main__":
    main()

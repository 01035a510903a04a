"""Train Stable-Baselines3's PPO on points of a famjoco family, evaluate each model with
famjoco's protocol, and aggregate over the selection — the Python user's family
evaluation end to end.

    .venv/bin/pip install stable-baselines3==2.7.1
    .venv/bin/python examples/sb3_over_a_family.py [--family-file tests/fixtures/cartpole_classic.toml]
        [--budget 4] [--steps 60000] [--seeds 1]

Each point MDP gets its own model (one model per point MDP and seed), trained with RL
Baselines3 Zoo's CartPole-v1 settings (8 environments × 32 steps, linear schedules),
evaluated deterministically for 10 episodes with `famjoco.evaluate` (the CLI's seeds
and episodes), and the scores aggregated over an M3 selection of `--budget` points.
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import famjoco

ZOO_CARTPOLE = dict(n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20, ent_coef=0.0)


def linear(x0: float):
    return lambda progress_remaining: progress_remaining * x0


def train(family: famjoco.Family, point: int, steps: int, seed: int) -> PPO:
    env = make_vec_env(lambda: famjoco.FamjocoEnv(family, point=point), n_envs=8, seed=seed)
    model = PPO("MlpPolicy", env, learning_rate=linear(1e-3), clip_range=linear(0.2), seed=seed, device="cpu", **ZOO_CARTPOLE)
    return model.learn(total_timesteps=steps)


def score(model: PPO, family: famjoco.Family, point: int) -> float:
    policy = lambda obs: model.predict(obs, deterministic=True)[0]
    return famjoco.evaluate(policy, family, point=point, episodes=10, seed=0)["summary"]["score_raw"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--family", default=None)
    ap.add_argument("--family-file", default="tests/fixtures/cartpole_classic.toml")
    ap.add_argument("--budget", type=int, default=4)
    ap.add_argument("--steps", type=int, default=60000)
    ap.add_argument("--seeds", type=int, default=1)
    a = ap.parse_args()
    family = famjoco.family(a.family) if a.family else famjoco.family(file=a.family_file)
    sel = famjoco.select(family, budget=a.budget, method="m3", seed=0)
    table = np.full((a.seeds, len(sel.ids)), np.nan)
    for k, point in enumerate(sel.ids):
        for s in range(a.seeds):
            table[s, k] = score(train(family, point, a.steps, s), family, point)
            print(f"point {point} seed {s}: {family.score['metric']} = {table[s, k]:.3f}")
    with tempfile.TemporaryDirectory() as d:
        sel.write(f"{d}/selection.toml")
        h = famjoco.aggregate({"sb3-ppo": table}, family, points=sel.ids, selection=f"{d}/selection.toml", reps=1000)
    m = h["methods"][0]
    print(f"E_R over the selection ({len(sel.ids)} points): {m['overall']:.3f} [{m['ci_low']:.3f}, {m['ci_high']:.3f}]")


if __name__ == "__main__":
    main()

"""Stable-Baselines3 side of scripts/bench_parity.sh: train SB3's PPO (or SAC, or
SB3-contrib's TRPO) with
famjoco's defaults on famjoco's own compiled model of one point (the MJCF that
`famjoco mjcf FAMILY --point P` prints, loaded by the PyPI MuJoCo), then evaluate the
final policy as famjoco does — 10 deterministic episodes, observations normalized with
the frozen training statistics, raw rewards — and print one JSON line:
{"method", "seed", "steps", "seconds", "eval_returns", "eval_mean", "curve"}, where
"curve" is the learning curve: [env-steps done, raw return] at the end of every
training episode, as famjoco's record keeps it (`train_curve`).

The task is famjoco's half_cheetah (crates/famjoco-sim/src/tasks/half_cheetah.rs):
17-D observation (qpos[1:], qvel), reward = forward velocity − 0.1 |a|², frame skip 5,
1 000 steps, reset noise U(±0.1) on qpos and 0.1·N(0, 1) on qvel.
"""
import argparse
import json
import pathlib
import sys
import time

import numpy as np
import torch


sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from sb3_baseline import HalfCheetah as _Base  # noqa: E402  (the same task, one definition)


class HalfCheetah(_Base):
    """The task, keeping the learning curve of the raw (unnormalized) training returns."""

    def __init__(self, xml, seed):
        super().__init__(seed=seed, xml=xml)
        self.done_steps, self.ret, self.curve = 0, 0.0, []

    def step(self, action):
        obs, r, term, trunc, info = super().step(action)
        self.done_steps += 1
        self.ret += r
        if term or trunc:
            self.curve.append([self.done_steps, self.ret])
            self.ret = 0.0
        return obs, r, term, trunc, info


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--method", choices=["ppo", "sac", "trpo"], required=True)
    p.add_argument("--xml", required=True, help="the point's MJCF (famjoco mjcf …)")
    p.add_argument("--steps", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=10)
    a = p.parse_args()
    torch.set_num_threads(1)
    xml = open(a.xml).read()
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    t0 = time.perf_counter()
    train_env = HalfCheetah(xml, a.seed)
    if a.method == "ppo":
        venv = VecNormalize(DummyVecEnv([lambda: train_env]), norm_obs=True, norm_reward=True,
                            clip_obs=10.0, clip_reward=10.0, gamma=0.99)
        model = PPO("MlpPolicy", venv, n_steps=2048, batch_size=64, n_epochs=10, learning_rate=3e-4,
                    gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
                    max_grad_norm=0.5, device="cpu", seed=a.seed,
                    policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64])))
    elif a.method == "trpo":
        from sb3_contrib import TRPO
        # famjoco's TRPO defaults are SB3-contrib's (KL averaged over action dimensions).
        venv = VecNormalize(DummyVecEnv([lambda: train_env]), norm_obs=True, norm_reward=True,
                            clip_obs=10.0, clip_reward=10.0, gamma=0.99)
        model = TRPO("MlpPolicy", venv, n_steps=2048, batch_size=128, learning_rate=1e-3, gamma=0.99,
                     gae_lambda=0.95, cg_max_steps=15, cg_damping=0.1, line_search_shrinking_factor=0.8,
                     line_search_max_iter=10, n_critic_updates=10, normalize_advantage=True, target_kl=0.01,
                     device="cpu", seed=a.seed, policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64])))
    else:
        venv = None
        model = SAC("MlpPolicy", train_env, learning_starts=5000, batch_size=256,
                    learning_rate=3e-4, buffer_size=1_000_000, tau=0.005, gamma=0.99, train_freq=1,
                    gradient_steps=1, ent_coef="auto", device="cpu", seed=a.seed,
                    policy_kwargs=dict(net_arch=[256, 256]))
    model.learn(total_timesteps=a.steps)
    seconds = time.perf_counter() - t0
    # Evaluation: a fresh environment with its own seed, deterministic actions, the
    # training observation statistics frozen, raw rewards.
    env = HalfCheetah(xml, a.seed ^ 0x00E7A100)
    returns = []
    for _ in range(a.episodes):
        obs, _ = env.reset()
        done, ret = False, 0.0
        while not done:
            o = venv.normalize_obs(obs) if venv is not None else obs
            act, _ = model.predict(o, deterministic=True)
            obs, r, term, trunc, _ = env.step(act)
            ret += r
            done = term or trunc
        returns.append(ret)
    print(json.dumps({"method": a.method, "seed": a.seed, "steps": a.steps, "seconds": seconds,
                      "eval_returns": returns, "eval_mean": float(np.mean(returns)),
                      "curve": train_env.curve}))


if __name__ == "__main__":
    main()

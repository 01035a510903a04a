"""Stable-Baselines3 side of scripts/bench_parity.sh: train SB3's PPO (or SAC) with
famjoco's defaults on famjoco's own compiled model of one point (the MJCF that
`famjoco mjcf FAMILY --point P` prints, loaded by the PyPI MuJoCo), then evaluate the
final policy as famjoco does — 10 deterministic episodes, observations normalized with
the frozen training statistics, raw rewards — and print one JSON line:
{"method", "seed", "steps", "seconds", "eval_returns", "eval_mean"}.

The task is famjoco's half_cheetah (crates/famjoco-sim/src/tasks/half_cheetah.rs):
17-D observation (qpos[1:], qvel), reward = forward velocity − 0.1 |a|², frame skip 5,
1 000 steps, reset noise U(±0.1) on qpos and 0.1·N(0, 1) on qvel.
"""
import argparse
import json
import time

import gymnasium as gym
import mujoco
import numpy as np
import torch


class HalfCheetah(gym.Env):
    def __init__(self, xml, seed, frame_skip=5, episode_steps=1000):
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.frame_skip, self.episode_steps = frame_skip, episode_steps
        self.dt = self.model.opt.timestep * frame_skip
        lo, hi = self.model.actuator_ctrlrange.T.astype(np.float32)
        self.action_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (17,), dtype=np.float32)
        self.rng = np.random.default_rng(seed)
        self.t = 0

    def _obs(self):
        return np.concatenate([self.data.qpos[1:], self.data.qvel]).astype(np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] += self.rng.uniform(-0.1, 0.1, self.model.nq)
        self.data.qvel[:] += 0.1 * self.rng.standard_normal(self.model.nv)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        a = np.clip(action, self.action_space.low, self.action_space.high)
        x0 = self.data.qpos[0]
        self.data.ctrl[:] = a
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        reward = (self.data.qpos[0] - x0) / self.dt - 0.1 * float(np.square(a).sum())
        self.t += 1
        return self._obs(), reward, False, self.t >= self.episode_steps, {}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--method", choices=["ppo", "sac"], required=True)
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
    if a.method == "ppo":
        venv = VecNormalize(DummyVecEnv([lambda: HalfCheetah(xml, a.seed)]), norm_obs=True, norm_reward=True,
                            clip_obs=10.0, clip_reward=10.0, gamma=0.99)
        model = PPO("MlpPolicy", venv, n_steps=2048, batch_size=64, n_epochs=10, learning_rate=3e-4,
                    gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
                    max_grad_norm=0.5, device="cpu", seed=a.seed,
                    policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64])))
    else:
        venv = None
        model = SAC("MlpPolicy", HalfCheetah(xml, a.seed), learning_starts=5000, batch_size=256,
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
                      "eval_returns": returns, "eval_mean": float(np.mean(returns))}))


if __name__ == "__main__":
    main()

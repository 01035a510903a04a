"""Stable-Baselines3 baseline for `cargo bench --bench agents`.

Trains SB3's SAC or PPO on famjoco's own half_cheetah model (models/half_cheetah.xml,
loaded by the PyPI MuJoCo) with the same observation, reward, episode length, frame
skip and hyper-parameters as famjoco's defaults, on one torch thread, and prints one
JSON line: {"method", "steps", "seconds", "steps_per_second"} for the timed phase
(SAC: the learning phase after `learning_starts`; PPO: whole rollouts + updates).
"""
import argparse
import json
import pathlib
import time

import gymnasium as gym
import mujoco
import numpy as np
import torch

ROOT = pathlib.Path(__file__).resolve().parent.parent


class HalfCheetah(gym.Env):
    """famjoco's half_cheetah task (src/tasks/half_cheetah.rs) in Python."""

    def __init__(self, frame_skip=5, episode_steps=1000, seed=0, xml=None):
        # famjoco's base model, or a point's rewritten MJCF (`famjoco mjcf … --point P`).
        if xml is None:
            self.model = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "half_cheetah.xml"))
        else:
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
    p.add_argument("--method", choices=["sac", "ppo"], required=True)
    p.add_argument("--steps", type=int, required=True, help="timed steps")
    p.add_argument("--learning-starts", type=int, default=1000)
    a = p.parse_args()
    torch.set_num_threads(1)
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    class Clock(BaseCallback):
        def __init__(self, start_at):
            super().__init__()
            self.start_at, self.t_start = start_at, None

        def _on_step(self):
            if self.t_start is None and self.num_timesteps >= self.start_at:
                self.t_start = time.perf_counter()
            return True

    if a.method == "sac":
        # famjoco's SAC defaults: SB3's, 256x256, batch 256, lr 3e-4, tau 0.005, auto entropy.
        model = SAC("MlpPolicy", HalfCheetah(), learning_starts=a.learning_starts, batch_size=256,
                    learning_rate=3e-4, buffer_size=1_000_000, tau=0.005, gamma=0.99,
                    train_freq=1, gradient_steps=1, ent_coef="auto", device="cpu", seed=0,
                    policy_kwargs=dict(net_arch=[256, 256]))
        clock = Clock(a.learning_starts + 1)
        total = a.learning_starts + 1 + a.steps
    else:
        env = VecNormalize(DummyVecEnv([HalfCheetah]), norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=10.0, gamma=0.99)
        model = PPO("MlpPolicy", env, n_steps=2048, batch_size=64, n_epochs=10, learning_rate=3e-4,
                    gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
                    max_grad_norm=0.5, device="cpu", seed=0,
                    policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64])))
        clock = Clock(0)
        total = a.steps
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, callback=clock)
    t1 = time.perf_counter()
    start = clock.t_start if clock.t_start is not None else t0
    timed = total - (a.learning_starts + 1 if a.method == "sac" else 0)
    print(json.dumps({"method": a.method, "steps": timed, "seconds": t1 - start, "steps_per_second": timed / (t1 - start)}))


if __name__ == "__main__":
    main()

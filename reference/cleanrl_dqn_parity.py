"""CleanRL's dqn.py (vwxyzjn/cleanrl, cleanrl/dqn.py: QNetwork 120-84 ReLU, Adam 2.5e-4,
buffer 10 000, γ 0.99, τ 1, target every 500 steps, batch 128, ε 1 → 0.05 over half
the budget, learning starts 10 000, a gradient step every 10, MSE TD loss, terminations
masked and truncations bootstrapped) — the reference famjoco's DQN follows — on
famjoco's own discrete cart-pole model of one point (the MJCF `famjoco mjcf … --point P`
prints, loaded by the PyPI MuJoCo). Evaluates the greedy policy for 10 episodes and
prints one JSON line {"method", "seed", "steps", "seconds", "eval_returns", "eval_mean",
"curve"}; "curve" is [env-steps done, return] at the end of every training episode.

The task is famjoco's cartpole (crates/famjoco-sim/src/tasks/cartpole.rs): obs
(x, ẋ, θ, θ̇), actions push left / right with the full gear, one MuJoCo step of the
model's timestep per control step, +1 per step, termination |θ| > 12° or |x| > 2.4,
500 steps, start U(±0.05) on all four.
"""
import argparse
import json
import math
import random
import time

import mujoco
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


class CartPole:
    def __init__(self, xml, seed, episode_steps=500):
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.rng = np.random.default_rng(seed)
        self.episode_steps, self.t = episode_steps, 0
        self.x, self.th = self.model.joint("slider"), self.model.joint("hinge")

    def _obs(self):
        q, v = self.data.qpos, self.data.qvel
        return np.array([q[self.x.qposadr[0]], v[self.x.dofadr[0]], q[self.th.qposadr[0]], v[self.th.dofadr[0]]], dtype=np.float32)

    def reset(self):
        mujoco.mj_resetData(self.model, self.data)
        u = self.rng.uniform(-0.05, 0.05, 4)
        self.data.qpos[self.x.qposadr[0]], self.data.qvel[self.x.dofadr[0]] = u[0], u[1]
        self.data.qpos[self.th.qposadr[0]], self.data.qvel[self.th.dofadr[0]] = u[2], u[3]
        mujoco.mj_forward(self.model, self.data)
        self.t = 0
        return self._obs()

    def step(self, action):
        self.data.ctrl[0] = 1.0 if action == 1 else -1.0
        mujoco.mj_step(self.model, self.data)
        self.t += 1
        o = self._obs()
        fell = not (abs(o[0]) <= 2.4 and abs(o[2]) <= 12 * math.pi / 180)
        return o, 1.0, fell, (not fell) and self.t >= self.episode_steps


class QNetwork(nn.Module):
    def __init__(self, n_obs, n_act):
        super().__init__()
        self.network = nn.Sequential(nn.Linear(n_obs, 120), nn.ReLU(), nn.Linear(120, 84), nn.ReLU(), nn.Linear(84, n_act))

    def forward(self, x):
        return self.network(x)


def linear_schedule(start_e, end_e, duration, t):
    slope = (end_e - start_e) / duration
    return max(slope * t + start_e, end_e)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--xml", required=True)
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=10)
    a = p.parse_args()
    torch.set_num_threads(1)
    random.seed(a.seed)
    np.random.seed(a.seed)
    torch.manual_seed(a.seed)
    xml = open(a.xml).read()
    env = CartPole(xml, a.seed)
    q, target = QNetwork(4, 2), QNetwork(4, 2)
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=2.5e-4)
    n = 10_000
    B_o, B_n = np.zeros((n, 4), np.float32), np.zeros((n, 4), np.float32)
    B_a, B_r, B_d = np.zeros(n, np.int64), np.zeros(n, np.float32), np.zeros(n, np.float32)
    size = pos = 0
    t0 = time.perf_counter()
    obs = env.reset()
    ep_ret, curve = 0.0, []
    for step in range(a.steps):
        eps = linear_schedule(1.0, 0.05, 0.5 * a.steps, step)
        if random.random() < eps:
            act = random.randrange(2)
        else:
            with torch.no_grad():
                act = int(torch.argmax(q(torch.from_numpy(obs))).item())
        nxt, r, term, trunc = env.step(act)
        B_o[pos], B_n[pos], B_a[pos], B_r[pos], B_d[pos] = obs, nxt, act, r, float(term)
        ep_ret += r
        if term or trunc:
            curve.append([step + 1, ep_ret])
            ep_ret = 0.0
        pos, size = (pos + 1) % n, min(size + 1, n)
        obs = env.reset() if (term or trunc) else nxt
        if step > 10_000:
            if step % 10 == 0:
                idx = np.random.randint(0, size, 128)
                o, nx = torch.from_numpy(B_o[idx]), torch.from_numpy(B_n[idx])
                ac, rw, dn = torch.from_numpy(B_a[idx]), torch.from_numpy(B_r[idx]), torch.from_numpy(B_d[idx])
                with torch.no_grad():
                    tm, _ = target(nx).max(dim=1)
                    td = rw + 0.99 * tm * (1 - dn)
                old = q(o).gather(1, ac.view(-1, 1)).squeeze()
                loss = F.mse_loss(td, old)
                opt.zero_grad()
                loss.backward()
                opt.step()
            if step % 500 == 0:
                target.load_state_dict(q.state_dict())
    seconds = time.perf_counter() - t0
    ev = CartPole(xml, a.seed ^ 0x00E7A100)
    rets = []
    for _ in range(a.episodes):
        o, done, ret = ev.reset(), False, 0.0
        while not done:
            with torch.no_grad():
                act = int(torch.argmax(q(torch.from_numpy(o))).item())
            o, r, term, trunc = ev.step(act)
            ret += r
            done = term or trunc
        rets.append(ret)
    print(json.dumps({"method": "dqn", "seed": a.seed, "steps": a.steps, "seconds": seconds, "eval_returns": rets, "eval_mean": float(np.mean(rets)), "curve": curve}))


if __name__ == "__main__":
    main()

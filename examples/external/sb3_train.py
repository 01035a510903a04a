"""Stable-Baselines3 as a famjoco external method: train SB3's PPO or SAC on the point
MDP of a famjoco job spec, then leave the deterministic policy as TorchScript for
famjoco to evaluate with its own protocol (`docs/src/external.md`).

    famjoco run pendulum5 --methods sb3-ppo,ppo --method-file examples/external/methods.toml

The spec's `hyper` (a `--hyper` table or `--set sb3-ppo.KEY=VALUE`) is passed to SB3's
constructor, so SB3's own defaults apply unless set. On SIGTERM/SIGUSR1 (a Slurm time
limit, Ctrl-C in `famjoco run`) it saves the model (and SAC's replay buffer) at the next
step and exits 75; called again with `resume` it loads them and trains the remaining
steps. Progress and training episodes are reported with famjoco's progress lines.
"""

import json
import os
import signal
import sys

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

import famjoco

ALGOS = {"ppo": PPO, "sac": SAC}
CHECKPOINTED = 75


class Famjoco(BaseCallback):
    """famjoco's progress lines, and a stop at the next step after a signal."""

    def __init__(self, total, stop):
        super().__init__()
        self.total, self.stop, self.every = total, stop, max(1, total // 100)

    def _on_step(self):
        for info in self.locals.get("infos", []):
            if "episode" in info:
                print(f"famjoco-episode {self.num_timesteps} {info['episode']['r']}")
        if self.num_timesteps % self.every == 0:
            print(f"famjoco-progress {self.num_timesteps}", flush=True)
        return not self.stop


class Deterministic(torch.nn.Module):
    """Observation -> the action SB3's `predict(obs, deterministic=True)` takes."""

    def __init__(self, model, low, high):
        super().__init__()
        self.policy, self.sac = model.policy, isinstance(model, SAC)
        self.low, self.high = torch.tensor(low, dtype=torch.float32), torch.tensor(high, dtype=torch.float32)

    def forward(self, obs):
        if self.sac:  # tanh-squashed in [-1, 1], unscaled to the bounds
            a = self.policy.actor(obs, deterministic=True)
            return self.low + 0.5 * (a + 1.0) * (self.high - self.low)
        a, _, _ = self.policy(obs, deterministic=True)
        return torch.max(torch.min(a, self.high), self.low)


def main(spec_path, algo):
    spec = json.load(open(spec_path))
    if spec["action_space"]["kind"] != "continuous":
        sys.exit("sb3_train.py exports continuous policies only")
    torch.set_num_threads(spec["threads"])
    env = Monitor(famjoco.make_from_spec(spec))
    saved = os.path.join(spec["out_dir"], "model.zip")
    buffer = os.path.join(spec["out_dir"], "replay_buffer.pkl")
    stop = []
    for sig in (signal.SIGTERM, signal.SIGUSR1, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.append(1))
    Algo = ALGOS[algo]
    if spec["resume"] and os.path.exists(saved):
        model = Algo.load(saved, env=env, device="cpu")
        if algo == "sac" and os.path.exists(buffer):
            model.load_replay_buffer(buffer)
        print(f"resumed at env-step {model.num_timesteps}", file=sys.stderr)
    else:
        model = Algo("MlpPolicy", env, seed=spec["stream_seed"], device="cpu", **spec["hyper"])
    model.learn(total_timesteps=spec["steps"] - model.num_timesteps, callback=Famjoco(spec["steps"], stop), reset_num_timesteps=False)
    if model.num_timesteps < spec["steps"]:
        model.save(saved)
        if algo == "sac":
            model.save_replay_buffer(buffer)
        print(f"checkpointed at env-step {model.num_timesteps}", file=sys.stderr)
        sys.exit(CHECKPOINTED)
    a = spec["action_space"]
    example = torch.zeros(1, spec["observation_dim"])
    with torch.no_grad():
        script = torch.jit.trace(Deterministic(model, a["low"], a["high"]).eval(), example)
    script.save(spec["policy"]["path"])
    print(f"famjoco-progress {spec['steps']}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

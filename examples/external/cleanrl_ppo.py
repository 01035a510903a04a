"""CleanRL's `ppo_continuous_action.py` (vwxyzjn/cleanrl at fe8d8a0) as a famjoco
external method, in one file: train on the point MDP of a famjoco job spec, leave the
deterministic policy (mean action, frozen observation normalization) as TorchScript for
famjoco to evaluate with its own protocol (`docs/src/external.md`).

    famjoco run pendulum5 --methods cleanrl-ppo,ppo --method-file examples/external/methods.toml

CleanRL's hyper-parameters are its defaults, overridden by the spec's `hyper` (a
`--hyper` table or `--set cleanrl-ppo.num_steps=512`); the budget is the spec's
`steps`, the seed its `stream_seed`. What differs from CleanRL's file is as in
`examples/cleanrl_ppo_over_a_family.py`: famjoco's environment instead of `gym.make`,
Gymnasium 1.x's next-step autoreset handled, no tensorboard/wandb; and progress lines.
It does not checkpoint (no `checkpoint_signal`): stopped, it starts again.
"""

from __future__ import annotations

import json
import sys
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.optim as optim
from torch.distributions.normal import Normal

import famjoco

DEFAULTS = dict(num_envs=1, num_steps=2048, learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, num_minibatches=32,
                update_epochs=10, clip_coef=0.2, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5)


def make_env(spec, gamma):
    def thunk():
        env = famjoco.make_from_spec(spec)
        env = gym.wrappers.RecordEpisodeStatistics(env)
        env = gym.wrappers.ClipAction(env)
        env = gym.wrappers.NormalizeObservation(env)
        env = gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10), env.observation_space)
        env = gym.wrappers.NormalizeReward(env, gamma=gamma)
        env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
        return env

    return thunk


def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    def __init__(self, envs):
        super().__init__()
        n_obs, n_act = int(np.prod(envs.single_observation_space.shape)), int(np.prod(envs.single_action_space.shape))
        self.critic = nn.Sequential(layer_init(nn.Linear(n_obs, 64)), nn.Tanh(), layer_init(nn.Linear(64, 64)), nn.Tanh(), layer_init(nn.Linear(64, 1), std=1.0))
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(n_obs, 64)), nn.Tanh(), layer_init(nn.Linear(64, 64)), nn.Tanh(), layer_init(nn.Linear(64, n_act), std=0.01)
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, n_act))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        action_mean = self.actor_mean(x)
        probs = Normal(action_mean, torch.exp(self.actor_logstd.expand_as(action_mean)))
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def train(a, spec, seed):
    """CleanRL's loop on `a.num_envs` environments of the spec's point; the agent and
    the observation normalizer of environment 0 (frozen for evaluation)."""
    torch.manual_seed(seed)
    np.random.seed(seed)
    envs = gym.vector.SyncVectorEnv([make_env(spec, a.gamma) for _ in range(a.num_envs)])
    agent = Agent(envs)
    optimizer = optim.Adam(agent.parameters(), lr=a.learning_rate, eps=1e-5)
    batch = a.num_envs * a.num_steps
    iterations, minibatch = a.total_timesteps // batch, batch // a.num_minibatches
    shape = (a.num_steps, a.num_envs)
    obs = torch.zeros(shape + envs.single_observation_space.shape)
    actions = torch.zeros(shape + envs.single_action_space.shape)
    logprobs, rewards, dones, values, valid = (torch.zeros(shape) for _ in range(5))
    next_obs, _ = envs.reset(seed=seed)
    next_obs, next_done = torch.Tensor(next_obs), torch.zeros(a.num_envs)
    done_steps = 0
    for iteration in range(1, iterations + 1):
        optimizer.param_groups[0]["lr"] = (1.0 - (iteration - 1.0) / iterations) * a.learning_rate
        for step in range(a.num_steps):
            obs[step], dones[step] = next_obs, next_done
            # Next-step autoreset: a step right after an episode's end only resets.
            valid[step] = 1.0 - next_done
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            values[step], actions[step], logprobs[step] = value.flatten(), action, logprob
            o, r, term, trunc, infos = envs.step(action.numpy())
            done_steps += a.num_envs
            for k in np.flatnonzero(infos.get("_episode", [])):
                print(f"famjoco-episode {done_steps} {infos['episode']['r'][k]}")
            rewards[step] = torch.tensor(r, dtype=torch.float32)
            next_obs, next_done = torch.Tensor(o), torch.Tensor(np.logical_or(term, trunc).astype(np.float32))
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages, lastgaelam = torch.zeros_like(rewards), 0
            for t in reversed(range(a.num_steps)):
                nextnonterminal = 1.0 - (next_done if t == a.num_steps - 1 else dones[t + 1])
                nextvalues = next_value if t == a.num_steps - 1 else values[t + 1]
                delta = rewards[t] + a.gamma * nextvalues * nextnonterminal - values[t]
                advantages[t] = lastgaelam = delta + a.gamma * a.gae_lambda * nextnonterminal * lastgaelam
            returns = advantages + values
        update(a, agent, optimizer, [x.reshape((-1,) + x.shape[2:]) for x in (obs, logprobs, actions, advantages, returns, values, valid)], minibatch)
        print(f"famjoco-progress {done_steps}", flush=True)
    return agent, envs.envs[0]


def update(a, agent, optimizer, flat, minibatch):
    b_obs, b_logprobs, b_actions, b_advantages, b_returns, b_values, b_valid = flat
    inds = np.flatnonzero(b_valid.numpy())
    for _ in range(a.update_epochs):
        np.random.shuffle(inds)
        for start in range(0, len(inds), minibatch):
            mb = inds[start : start + minibatch]
            _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb], b_actions[mb])
            ratio = (newlogprob - b_logprobs[mb]).exp()
            adv = b_advantages[mb]
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            pg_loss = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - a.clip_coef, 1 + a.clip_coef)).mean()
            newvalue = newvalue.view(-1)
            v_clipped = b_values[mb] + torch.clamp(newvalue - b_values[mb], -a.clip_coef, a.clip_coef)
            v_loss = 0.5 * torch.max((newvalue - b_returns[mb]) ** 2, (v_clipped - b_returns[mb]) ** 2).mean()
            loss = pg_loss - a.ent_coef * entropy.mean() + v_loss * a.vf_coef
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), a.max_grad_norm)
            optimizer.step()


class Exported(torch.nn.Module):
    """The deterministic mean action on observations normalized as in training (frozen),
    clipped to the action bounds: what famjoco evaluates."""

    def __init__(self, agent, env0, low, high):
        super().__init__()
        norm = env0
        while not isinstance(norm, gym.wrappers.NormalizeObservation):
            norm = norm.env
        self.actor_mean = agent.actor_mean
        self.mean = torch.tensor(norm.obs_rms.mean, dtype=torch.float32)
        self.std = torch.tensor(np.sqrt(norm.obs_rms.var + 1e-8), dtype=torch.float32)
        self.low, self.high = torch.tensor(low, dtype=torch.float32), torch.tensor(high, dtype=torch.float32)

    def forward(self, obs):
        x = torch.clamp((obs - self.mean) / self.std, -10.0, 10.0)
        return torch.max(torch.min(self.actor_mean(x), self.high), self.low)


def main(spec_path):
    spec = json.load(open(spec_path))
    unknown = set(spec["hyper"]) - set(DEFAULTS)
    if unknown:
        sys.exit(f"cleanrl_ppo.py: unknown hyper-parameters {sorted(unknown)} (known: {sorted(DEFAULTS)})")
    a = SimpleNamespace(**{**DEFAULTS, **spec["hyper"], "total_timesteps": spec["steps"]})
    torch.set_num_threads(spec["threads"])
    agent, env0 = train(a, spec, spec["stream_seed"])
    space = spec["action_space"]
    script = torch.jit.script(Exported(agent, env0, space["low"], space["high"]).eval())
    script.save(spec["policy"]["path"])
    print(f"famjoco-progress {spec['steps']}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1])

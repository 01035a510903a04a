"""CleanRL's `ppo_continuous_action.py` (vwxyzjn/cleanrl at fe8d8a0), top to bottom, run
once per point MDP of a famjoco selection; each trained agent evaluated with famjoco's
protocol and the scores aggregated — a single-file family evaluation for CleanRL users.

    .venv/bin/python examples/cleanrl_ppo_over_a_family.py --family pendulum5 --budget 5 \
        --total-timesteps 200000

What differs from CleanRL's file: the environments are `famjoco.FamjocoEnv` of one
point (instead of `gym.make(env_id)`), Gymnasium 1.x's next-step autoreset is handled
(the step after an episode's end is a reset, not a transition: it gets no advantage),
no tensorboard/wandb, and the evaluation is `famjoco.evaluate` on the deterministic
mean action with the frozen observation normalization.
"""

from __future__ import annotations

import argparse
import tempfile

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.optim as optim
from torch.distributions.normal import Normal

import famjoco


def make_env(family, point, gamma):
    def thunk():
        env = famjoco.FamjocoEnv(family, point=point)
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


def train(a, family, point, seed):
    """CleanRL's loop on `a.num_envs` environments of `point`; the agent and the
    observation normalizer of environment 0 (frozen for evaluation)."""
    torch.manual_seed(seed)
    np.random.seed(seed)
    envs = gym.vector.SyncVectorEnv([make_env(family, point, a.gamma) for _ in range(a.num_envs)])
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
    for iteration in range(1, iterations + 1):
        optimizer.param_groups[0]["lr"] = (1.0 - (iteration - 1.0) / iterations) * a.learning_rate
        for step in range(a.num_steps):
            obs[step], dones[step] = next_obs, next_done
            # Next-step autoreset: a step right after an episode's end only resets.
            valid[step] = 1.0 - next_done
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            values[step], actions[step], logprobs[step] = value.flatten(), action, logprob
            o, r, term, trunc, _ = envs.step(action.numpy())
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


def policy_of(agent, env0):
    """The deterministic mean action on observations normalized as in training (frozen)."""
    norm = env0.env.env  # RecordEpisodeStatistics > ClipAction > NormalizeObservation
    while not isinstance(norm, gym.wrappers.NormalizeObservation):
        norm = norm.env
    mean, var = norm.obs_rms.mean.copy(), norm.obs_rms.var.copy()

    def act(obs):
        x = np.clip((obs - mean) / np.sqrt(var + 1e-8), -10, 10)
        with torch.no_grad():
            return agent.actor_mean(torch.as_tensor(x, dtype=torch.float32)[None]).numpy()[0]

    return act


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--family", default="pendulum5")
    ap.add_argument("--budget", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--total-timesteps", type=int, default=200_000)
    ap.add_argument("--num-envs", type=int, default=1)
    ap.add_argument("--num-steps", type=int, default=2048)
    ap.add_argument("--learning-rate", type=float, default=3e-4)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--gae-lambda", type=float, default=0.95)
    ap.add_argument("--num-minibatches", type=int, default=32)
    ap.add_argument("--update-epochs", type=int, default=10)
    ap.add_argument("--clip-coef", type=float, default=0.2)
    ap.add_argument("--ent-coef", type=float, default=0.0)
    ap.add_argument("--vf-coef", type=float, default=0.5)
    ap.add_argument("--max-grad-norm", type=float, default=0.5)
    a = ap.parse_args(argv)
    family = famjoco.family(a.family)
    sel = famjoco.select(family, budget=a.budget, method="m1", seed=0)
    table = np.full((a.seeds, len(sel.ids)), np.nan)
    for k, point in enumerate(sel.ids):
        for s in range(a.seeds):
            agent, env0 = train(a, family, point, s)
            r = famjoco.evaluate(policy_of(agent, env0), family, point=point, episodes=10, seed=0)
            table[s, k] = r["summary"]["score_raw"]
            print(f"point {point} seed {s}: {family.score['metric']} = {table[s, k]:.3f} (score {r['summary']['score']:.3f})")
    with tempfile.TemporaryDirectory() as d:
        sel.write(f"{d}/selection.toml")
        h = famjoco.aggregate({"cleanrl-ppo": table}, family, points=sel.ids, selection=f"{d}/selection.toml", reps=1000)
    m = h["methods"][0]
    print(f"E_R over the selection ({len(sel.ids)} points): {m['overall']:.3f} [{m['ci_low']:.3f}, {m['ci_high']:.3f}]")
    return h


if __name__ == "__main__":
    main()

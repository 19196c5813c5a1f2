"""PPO on ORVArm-v1 in one file, in the style of CleanRL's ppo_continuous_action.py, for Gymnasium 1.x.

    python examples/ppo_cleanrl.py                                  # residual PPO on the ORV, 200k steps
    python examples/ppo_cleanrl.py --env-id orv_gym/MVSArm-v1 --total-timesteps 50000
    tensorboard --logdir runs/examples

Read it top to bottom: arguments, the vector env (Gymnasium's standard
wrapper chain), the agent, then the rollout / GAE / clipped-surrogate loop.
What differs from CleanRL's original (which pins gymnasium 0.29):

* ``gym.make_vec(..., vectorization_mode="sync")`` with Gymnasium 1.x's
  default next-step autoreset: the step after an episode's end is a reset,
  not a transition (its action is ignored, its reward is 0). Those steps are
  kept in the buffer but masked out of the losses (``valid``), and the GAE
  stops at every episode end (``ended``: the step's own terminated or
  truncated).
* Episode statistics come from ``gymnasium.wrappers.vector.RecordEpisodeStatistics``
  (``infos["episode"]`` with its ``infos["_episode"]`` mask).
* The end of the rise (truncation) is treated as terminal: the observation
  holds the reference phase t / period, so the time limit is part of the
  state and nothing is lost by not bootstrapping through it.
"""

from __future__ import annotations

import argparse
import random
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from torch.distributions.normal import Normal
from torch.utils.tensorboard import SummaryWriter

import orv_gym


@dataclass
class Args:
    env_id: str = "orv_gym/ORVArm-v1"
    action_mode: str = "residual"
    agent_dt: float = 0.005  # 100 agent steps per 0.5 s rise
    total_timesteps: int = 200_000
    num_envs: int = 8
    num_steps: int = 256
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    num_minibatches: int = 8
    update_epochs: int = 10
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    seed: int = 1
    torch_threads: int = 1  # small MLPs: more threads only add contention on a 2-core machine
    log_dir: str = "runs/examples"


def parse_args() -> Args:
    defaults = Args()
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for name, value in vars(defaults).items():
        p.add_argument("--" + name.replace("_", "-"), type=type(value), default=value)
    return Args(**vars(p.parse_args()))


def make_envs(args: Args) -> gym.vector.VectorEnv:
    envs = gym.make_vec(
        args.env_id, num_envs=args.num_envs, vectorization_mode="sync",
        action_mode=args.action_mode, agent_dt=args.agent_dt,
    )
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gym.wrappers.vector.ClipAction(envs)
    envs = gym.wrappers.vector.NormalizeObservation(envs)
    envs = gym.wrappers.vector.NormalizeReward(envs, gamma=args.gamma)
    return envs


def layer(in_features: int, out_features: int, std: float = np.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(in_features, out_features)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int) -> None:
        super().__init__()
        self.critic = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
        self.actor_mean = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(),
                                        layer(64, act_dim, 0.01))
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), -1.0))

    def get_value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x)

    def get_action_and_value(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.critic(x)


def main() -> dict:
    args = parse_args()
    gym.register_envs(orv_gym)
    run_name = f"{args.env_id.split('/')[-1]}__ppo__{args.seed}__{int(time.time())}"
    writer = SummaryWriter(f"{args.log_dir}/{run_name}")
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)

    envs = make_envs(args)
    obs_dim = envs.single_observation_space.shape[0]
    act_dim = envs.single_action_space.shape[0]
    agent = Agent(obs_dim, act_dim)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    batch_size = args.num_envs * args.num_steps
    iterations = max(1, args.total_timesteps // batch_size)
    obs = torch.zeros((args.num_steps, args.num_envs, obs_dim))
    actions = torch.zeros((args.num_steps, args.num_envs, act_dim))
    logprobs = torch.zeros((args.num_steps, args.num_envs))
    rewards = torch.zeros((args.num_steps, args.num_envs))
    ended = torch.zeros((args.num_steps, args.num_envs))  # the step ended its episode
    valid = torch.zeros((args.num_steps, args.num_envs))  # 0: an autoreset step, not a transition
    values = torch.zeros((args.num_steps, args.num_envs))

    global_step, started, episodes = 0, time.time(), []
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs = torch.as_tensor(next_obs, dtype=torch.float32)
    resetting = np.zeros(args.num_envs, dtype=bool)  # the next step of env i is its autoreset
    for iteration in range(1, iterations + 1):
        optimizer.param_groups[0]["lr"] = args.learning_rate * (1.0 - (iteration - 1.0) / iterations)
        for step in range(args.num_steps):
            global_step += args.num_envs
            obs[step] = next_obs
            valid[step] = torch.as_tensor(~resetting, dtype=torch.float32)
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            values[step], actions[step], logprobs[step] = value.flatten(), action, logprob
            next_obs, reward, terminated, truncated, infos = envs.step(action.numpy())
            rewards[step] = torch.as_tensor(reward, dtype=torch.float32)
            next_obs = torch.as_tensor(next_obs, dtype=torch.float32)
            resetting = np.logical_or(terminated, truncated)
            ended[step] = torch.as_tensor(resetting, dtype=torch.float32)
            if "episode" in infos:
                for i in np.nonzero(infos["_episode"])[0]:
                    ret, length = float(infos["episode"]["r"][i]), int(infos["episode"]["l"][i])
                    episodes.append(ret)
                    writer.add_scalar("charts/episodic_return", ret, global_step)
                    writer.add_scalar("charts/episodic_length", length, global_step)

        # generalized advantage estimation
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            last = torch.zeros(args.num_envs)
            for t in reversed(range(args.num_steps)):
                nonterminal = 1.0 - ended[t]
                following = next_value if t == args.num_steps - 1 else values[t + 1]
                delta = rewards[t] + args.gamma * following * nonterminal - values[t]
                last = delta + args.gamma * args.gae_lambda * nonterminal * last
                advantages[t] = last
            returns = advantages + values

        b_obs, b_actions = obs.reshape(-1, obs_dim), actions.reshape(-1, act_dim)
        b_logprobs, b_adv = logprobs.reshape(-1), advantages.reshape(-1)
        b_returns, b_values = returns.reshape(-1), values.reshape(-1)
        b_valid = valid.reshape(-1).bool()
        order = np.nonzero(b_valid.numpy())[0]
        minibatch_size = max(1, len(order) // args.num_minibatches)
        for _ in range(args.update_epochs):
            np.random.shuffle(order)
            for start in range(0, len(order), minibatch_size):
                mb = order[start:start + minibatch_size]
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb], b_actions[mb])
                ratio = (newlogprob - b_logprobs[mb]).exp()
                adv = (b_adv[mb] - b_adv[mb].mean()) / (b_adv[mb].std() + 1e-8)
                clipped = torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(-adv * ratio, -adv * clipped).mean()
                v_loss = 0.5 * ((newvalue.view(-1) - b_returns[mb]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()
        ret, val = b_returns[b_valid], b_values[b_valid]
        explained = 1.0 - float(torch.var(ret - val) / (torch.var(ret) + 1e-12))
        writer.add_scalar("losses/value_loss", v_loss.item(), global_step)
        writer.add_scalar("losses/policy_loss", pg_loss.item(), global_step)
        writer.add_scalar("losses/explained_variance", explained, global_step)
        writer.add_scalar("charts/SPS", int(global_step / (time.time() - started)), global_step)
        recent = np.mean(episodes[-20:]) if episodes else float("nan")
        print(f"iteration {iteration}/{iterations}  steps {global_step}  mean return (last 20) {recent:.4f}")

    envs.close()
    writer.close()
    return {"global_step": global_step, "episodes": len(episodes), "returns": episodes}


if __name__ == "__main__":
    main()

"""A single-file DQN on ``RobotEnv``, in the style of CleanRL's ``dqn.py``: Gymnasium's
``SyncVectorEnv`` around robot 0 of an arena this script starts itself (``arena serve``,
lockstep, fixed-length episodes so that the vector env's autoreset has something to do),
epsilon-greedy with a linear schedule, a replay buffer, a target network, Adam, MSE on the TD
target. Not the paper's agent (that is ``arena_agent.learner``, with Boltzmann exploration and
the LSTM): a starting point for your own.

    .venv/bin/python agent-py/examples/dqn_robot_env.py --total-timesteps 5000
"""

from __future__ import annotations

import argparse
import random
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from arena_agent.env import RobotEnv
from arena_agent.serve import LocalServer
from torch import nn


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--total-timesteps", type=int, default=5_000)
    p.add_argument("--episode-ticks", type=int, default=500)
    p.add_argument("--learning-rate", type=float, default=2.5e-4)
    p.add_argument("--buffer-size", type=int, default=10_000)
    p.add_argument("--gamma", type=float, default=0.9)
    p.add_argument("--target-network-frequency", type=int, default=500)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--start-e", type=float, default=1.0)
    p.add_argument("--end-e", type=float, default=0.05)
    p.add_argument("--exploration-fraction", type=float, default=0.5)
    p.add_argument("--learning-starts", type=int, default=200)
    p.add_argument("--train-frequency", type=int, default=1)
    return p.parse_args()


class QNetwork(nn.Module):
    def __init__(self, envs: gym.vector.VectorEnv):
        super().__init__()
        n_obs = int(np.prod(envs.single_observation_space.shape))
        n_actions = int(envs.single_action_space.n)
        self.network = nn.Sequential(
            nn.Linear(n_obs, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, n_actions))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.network(x)


def linear_schedule(start_e: float, end_e: float, duration: int, t: int) -> float:
    slope = (end_e - start_e) / duration
    return max(slope * t + start_e, end_e)


class ReplayBuffer:
    def __init__(self, size: int, n_obs: int):
        self.obs = np.zeros((size, n_obs), np.float32)
        self.next_obs = np.zeros((size, n_obs), np.float32)
        self.actions = np.zeros(size, np.int64)
        self.rewards = np.zeros(size, np.float32)
        self.dones = np.zeros(size, np.float32)
        self.size, self.pos, self.full = size, 0, False

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: int, reward: float,
            done: bool) -> None:
        i = self.pos
        self.obs[i], self.next_obs[i], self.actions[i] = obs, next_obs, action
        self.rewards[i], self.dones[i] = reward, float(done)
        self.pos = (self.pos + 1) % self.size
        self.full = self.full or self.pos == 0

    def sample(self, n: int, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        idx = rng.integers(0, self.size if self.full else self.pos, n)
        return tuple(torch.as_tensor(a[idx]) for a in
                     (self.obs, self.actions, self.next_obs, self.rewards, self.dones))


def main() -> None:
    args = parse_args()
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    with LocalServer(robots=2, seed=args.seed, episode_ticks=args.episode_ticks,
                     agents={1: "random"}) as server:
        envs = gym.vector.SyncVectorEnv([lambda: RobotEnv(robot=0, connect=server.connect)])
        q_network = QNetwork(envs)
        optimizer = torch.optim.Adam(q_network.parameters(), lr=args.learning_rate)
        target_network = QNetwork(envs)
        target_network.load_state_dict(q_network.state_dict())
        rb = ReplayBuffer(args.buffer_size, int(np.prod(envs.single_observation_space.shape)))
        obs, _ = envs.reset(seed=args.seed)
        episode_return, episodes, started = 0.0, 0, time.monotonic()
        # Gymnasium 1.x's vector envs reset a finished sub-env on the *next* step (the action is
        # ignored and the first observation returned): that step is no transition.
        autoreset = False
        for global_step in range(args.total_timesteps):
            epsilon = linear_schedule(args.start_e, args.end_e,
                                      int(args.exploration_fraction * args.total_timesteps),
                                      global_step)
            if rng.random() < epsilon:
                actions = np.array([envs.single_action_space.sample()])
            else:
                with torch.no_grad():
                    actions = q_network(torch.as_tensor(obs)).argmax(dim=1).numpy()
            next_obs, rewards, terminations, truncations, infos = envs.step(actions)
            if not autoreset:
                episode_return += float(rewards[0])
                # A truncated episode's last transition is not terminal: its next state is
                # bootstrapped like any other (only `terminated` zeroes the target).
                rb.add(obs[0], next_obs[0], int(actions[0]), float(rewards[0]),
                       bool(terminations[0]))
            autoreset = bool(terminations[0] or truncations[0])
            if autoreset:
                episodes += 1
                print(f"step {global_step + 1}: episode {episodes} return {episode_return:.2f} "
                      f"(epsilon {epsilon:.2f}, tick {infos['arena_tick'][0]})", flush=True)
                episode_return = 0.0
            obs = next_obs
            if global_step > args.learning_starts and global_step % args.train_frequency == 0:
                b_obs, b_actions, b_next, b_rewards, b_dones = rb.sample(args.batch_size, rng)
                with torch.no_grad():
                    target_max, _ = target_network(b_next).max(dim=1)
                    td_target = b_rewards + args.gamma * target_max * (1 - b_dones)
                old_val = q_network(b_obs).gather(1, b_actions.unsqueeze(1)).squeeze(1)
                loss = F.mse_loss(td_target, old_val)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
            if global_step % args.target_network_frequency == 0:
                target_network.load_state_dict(q_network.state_dict())
        envs.close()
        secs = time.monotonic() - started
        print(f"done: {args.total_timesteps} steps in {secs:.1f} s "
              f"({args.total_timesteps / secs:.0f} steps/s), {episodes} episodes")


if __name__ == "__main__":
    main()

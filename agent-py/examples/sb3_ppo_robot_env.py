"""stable-baselines3's PPO on ``RobotEnv``: robot 0 of each of ``--arenas`` arenas this script
starts itself (``arena serve``, lockstep, fixed-length episodes; a Rust ``arena-agent`` drives
robot 1), one ``SubprocVecEnv`` worker process per arena, SB3's ``Monitor`` for the episode
statistics (``info["episode"]``: Arena's own info keys start with ``arena_`` and leave it free).

    .venv/bin/python agent-py/examples/sb3_ppo_robot_env.py --arenas 2 --total-timesteps 20000
"""

from __future__ import annotations

import argparse
import functools
import time

import gymnasium as gym
import numpy as np
from arena_agent.env import RobotEnv
from arena_agent.serve import LocalServer
from arena_agent.transport import ConnectArgs
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv


def make_env(connect: ConnectArgs) -> gym.Env:
    """Runs in the worker process (SubprocVecEnv pickles this factory, not the environment)."""
    return Monitor(RobotEnv(robot=0, connect=connect))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arenas", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--total-timesteps", type=int, default=20_000)
    p.add_argument("--episode-ticks", type=int, default=500)
    p.add_argument("--n-steps", type=int, default=256, help="PPO's rollout length per arena")
    p.add_argument("--opponent", default="random", help="arena-agent's policy on robot 1")
    p.add_argument("--save", help="where to save the trained model (SB3's .zip)")
    args = p.parse_args()
    servers = [LocalServer(robots=2, seed=args.seed + i, episode_ticks=args.episode_ticks,
                           agents={1: args.opponent}) for i in range(args.arenas)]
    try:
        venv = SubprocVecEnv([functools.partial(make_env, s.connect) for s in servers])
        try:
            started = time.monotonic()
            model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=64,
                        seed=args.seed, device="cpu")
            model.learn(total_timesteps=args.total_timesteps)
            secs = time.monotonic() - started
            episodes = list(model.ep_info_buffer)  # the last 100, from Monitor
            mean = np.mean([e["r"] for e in episodes]) if episodes else float("nan")
            print(f"done: {model.num_timesteps} steps in {secs:.1f} s, {len(episodes)} recent "
                  f"episodes of mean length {np.mean([e['l'] for e in episodes]):.0f}, mean "
                  f"return {mean:.2f}", flush=True)
            if args.save:
                model.save(args.save)
        finally:
            venv.close()
    finally:
        for s in servers:
            s.stop()


if __name__ == "__main__":  # SubprocVecEnv's workers import this file: start nothing then
    main()

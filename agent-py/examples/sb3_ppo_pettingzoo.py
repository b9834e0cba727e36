"""One stable-baselines3 PPO policy shared by every robot, PettingZoo's recipe: SuperSuit turns
``arena_agent.pettingzoo.parallel_env`` into a vector environment of one sub-environment per
robot (``pettingzoo_env_to_vec_env_v1``) and concatenates ``--copies`` copies of it
(``concat_vec_envs_v1``, which copies the environment by pickling it: each copy is a new arena,
its own ``arena serve``, from the same arguments), in ``--num-cpus`` processes.

    .venv/bin/python agent-py/examples/sb3_ppo_pettingzoo.py --robots 3 --copies 2 --num-cpus 2

SuperSuit 3.11's SB3 wrapper has no ``seed()``: the model is not given a seed (SB3 would call
it); ``set_random_seed`` seeds SB3's generators instead.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import supersuit as ss
from arena_agent.pettingzoo import parallel_env
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecMonitor


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=2)
    p.add_argument("--copies", type=int, default=2, help="arenas (copies of the environment)")
    p.add_argument("--num-cpus", type=int, default=1,
                   help="processes stepping them (0 or 1: this one; more: forked workers)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--total-timesteps", type=int, default=20_000)
    p.add_argument("--episode-ticks", type=int, default=500)
    p.add_argument("--n-steps", type=int, default=128, help="PPO's rollout length per robot")
    args = p.parse_args()
    set_random_seed(args.seed)
    env = parallel_env(robots=args.robots, seed=args.seed, episode_ticks=args.episode_ticks)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, args.copies, num_cpus=args.num_cpus,
                                 base_class="stable_baselines3")
    env.close()  # the copies are the arenas that are used: stop the original's server
    with warnings.catch_warnings():
        # SuperSuit's vector envs have no get_attr(): SB3 cannot read render_mode (None) there.
        warnings.filterwarnings("ignore", "The `render_mode` attribute is not defined")
        venv = VecMonitor(venv)  # episode statistics (info["episode"]) for SB3's logs
    try:
        started = time.monotonic()
        model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=64, device="cpu")
        model.learn(total_timesteps=args.total_timesteps)
        secs = time.monotonic() - started
        episodes = list(model.ep_info_buffer)
        mean = np.mean([e["r"] for e in episodes]) if episodes else float("nan")
        print(f"done: {model.num_timesteps} steps of {venv.num_envs} robots in {secs:.1f} s, "
              f"{len(episodes)} recent episodes of mean length "
              f"{np.mean([e['l'] for e in episodes]):.0f}, mean return {mean:.2f}", flush=True)
    finally:
        venv.close()


if __name__ == "__main__":
    main()

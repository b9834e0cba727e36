"""A PettingZoo loop over every robot of an arena: ``parallel_env`` starts its own
``arena serve`` (lockstep, fixed-length episodes), each robot keeps its own Zenoh session and
sees only its own observation; random actions, a few episodes, the returns printed.

    .venv/bin/python agent-py/examples/pettingzoo_loop.py --robots 3 --episodes 2
"""

from __future__ import annotations

import argparse

from arena_agent.pettingzoo import parallel_env


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--episode-ticks", type=int, default=200)
    args = p.parse_args()
    env = parallel_env(robots=args.robots, seed=args.seed, episode_ticks=args.episode_ticks)
    try:
        for episode in range(args.episodes):
            observations, infos = env.reset(seed=args.seed + episode)
            returns = dict.fromkeys(env.agents, 0.0)
            steps = 0
            while env.agents:
                actions = {agent: env.action_space(agent).sample() for agent in env.agents}
                observations, rewards, terminations, truncations, infos = env.step(actions)
                for agent, reward in rewards.items():
                    returns[agent] += reward
                steps += 1
            print(f"episode {episode} (seed {args.seed + episode}): {steps} steps, returns "
                  + ", ".join(f"{a} {r:.2f}" for a, r in returns.items()), flush=True)
    finally:
        env.close()


if __name__ == "__main__":
    main()

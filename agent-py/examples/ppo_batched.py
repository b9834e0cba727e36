"""stable-baselines3's PPO trained in the batched in-process mode (``BatchRobotEnv``: N arenas
of 2 robots stepped by Rust in one call, no server), turns of ±0.5 rad/s, one policy shared by
every robot; then the trained policy, exported as SB3's ``.zip``, drives robot 0 of a real
lockstep ``arena serve`` through ``RobotEnv`` (a Rust ``arena-agent`` on robot 1) — a policy
trained in-process driving a networked robot.

    .venv/bin/python agent-py/examples/ppo_batched.py --total-timesteps 1000000 \\
        --out docs/results/ppo-batched/4-normalized

``--eval-only POLICY.zip`` skips the training and writes the evaluations of that policy to
``--out``/``eval-greedy.json`` (``eval-sampled.json`` with ``--eval-sample``).

Writes to ``--out``: ``policy.zip`` (the final policy, ``PPO.load``) and ``obs_norm.json``
(the observation normaliser it needs; none with ``--no-normalize-obs``), ``curve.json`` (the
learning curve — the mean reward per robot-step of each rollout against the steps — the wall
times, the steps per second and both evaluations) and ``curve.svg`` (the curve as a figure,
beside the ``avoid`` rule's and the paper-size DQN's mean rewards at ±0.5 rad/s).

The batch's next-step autoreset (the step after an episode's last observation only respawns)
is turned into SB3's convention (the step that ends an episode returns the next episode's first
observation, the final one in ``info["terminal_observation"]``) by :class:`Sb3BatchVecEnv`: every
arena of a batch is reset together and has the same episode length, so all truncate at once.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from arena_agent.batch import BatchRobotEnv
from arena_agent.env import RobotEnv
from arena_agent.serve import LocalServer
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

#: Mean reward per robot-step at ±0.5 rad/s of the references (docs/results/README.md): the
#: reactive ``avoid`` rule (``arena run``, second 10 000-tick segment) and the paper's DQN
#: (``arena study studies/anticipation.toml``, baseline: whole 100 000-tick runs, 8 seeds).
REFERENCES = {"avoid rule": 1.00, "DQN, 100k ticks (paper's sizes)": 0.725}


class Sb3BatchVecEnv(VecEnv):
    """A :class:`BatchRobotEnv` as an SB3 ``VecEnv`` (sub-env ``i·R + r``: robot r of arena i)."""

    def __init__(self, env: BatchRobotEnv):
        self.env = env
        self._actions: np.ndarray | None = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, _ = self.env.reset(seed=None if seed is None else int(seed))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        assert self._actions is not None
        obs, rewards, terminated, truncated, _ = self.env.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            if not dones.all():
                raise RuntimeError("the arenas of a batch end their episodes together")
            for i in range(self.num_envs):
                infos[i] = {"terminal_observation": obs[i], "TimeLimit.truncated": True}
            # The batch's autoreset step: no action applied, the next episode's first obs.
            obs, _, _, _, _ = self.env.step(np.ones(self.num_envs, dtype=np.int64))
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError("the sub-environments of a batch have no attributes of their own")

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise AttributeError("the sub-environments of a batch have no methods of their own")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class Curve(BaseCallback):
    """After each rollout: the steps so far, the rollout's mean reward per robot-step (the
    environment's rewards as they come, read at each step before SB3 adds the bootstrapped
    value of a time-limit truncation to them in place), the wall time since training started."""

    def __init__(self) -> None:
        super().__init__()
        self.points: list[dict[str, float]] = []
        self.started = time.monotonic()
        self._sum, self._count = 0.0, 0

    def _on_step(self) -> bool:
        rewards = self.locals["rewards"]
        self._sum += float(np.sum(rewards))
        self._count += len(rewards)
        return True

    def _on_rollout_end(self) -> None:
        mean = self._sum / max(self._count, 1)
        self._sum, self._count = 0.0, 0
        secs = time.monotonic() - self.started
        self.points.append({"timesteps": self.num_timesteps, "mean_reward": mean,
                            "wall_secs": round(secs, 2)})
        print(f"{self.num_timesteps:>9} steps  {secs:7.1f} s  mean reward {mean:+.3f}", flush=True)


def svg_curve(points: list[dict[str, float]], references: dict[str, float], title: str) -> str:
    """The learning curve as a standalone SVG line plot (no plotting library in the venv)."""
    w, h, left, right, top, bottom = 640, 400, 60, 20, 40, 50
    xs = [p["timesteps"] for p in points]
    ys = [p["mean_reward"] for p in points]
    x_max = max(xs) if xs else 1.0
    y_lo, y_hi = min([*ys, *references.values(), -1.0]), max([*ys, *references.values(), 1.0])

    def px(x: float) -> float:
        return left + (w - left - right) * x / x_max

    def py(y: float) -> float:
        return top + (h - top - bottom) * (y_hi - y) / (y_hi - y_lo)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
           f'font-family="sans-serif" font-size="12">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<text x="{w / 2}" y="20" text-anchor="middle" font-size="14">{title}</text>',
           f'<line x1="{left}" y1="{h - bottom}" x2="{w - right}" y2="{h - bottom}" stroke="black"/>',
           f'<line x1="{left}" y1="{top}" x2="{left}" y2="{h - bottom}" stroke="black"/>']
    for k in range(5):
        y = y_lo + (y_hi - y_lo) * k / 4
        out.append(f'<text x="{left - 6}" y="{py(y) + 4:.1f}" text-anchor="end">{y:+.2f}</text>')
        x = x_max * k / 4
        out.append(f'<text x="{px(x):.1f}" y="{h - bottom + 16}" text-anchor="middle">'
                   f'{x / 1e6:.2f}M</text>')
    out.append(f'<text x="{w / 2}" y="{h - 10}" text-anchor="middle">robot-steps</text>')
    out.append(f'<text x="14" y="{h / 2}" text-anchor="middle" transform="rotate(-90 14 {h / 2})">'
               f'mean reward per robot-step (rollout)</text>')
    for (name, y), colour in zip(references.items(), ("#2a7", "#c50"), strict=False):
        out.append(f'<line x1="{left}" y1="{py(y):.1f}" x2="{w - right}" y2="{py(y):.1f}" '
                   f'stroke="{colour}" stroke-dasharray="6 4"/>')
        out.append(f'<text x="{w - right - 4}" y="{py(y) - 4:.1f}" text-anchor="end" '
                   f'fill="{colour}">{name} {y:+.2f}</text>')
    line = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in zip(xs, ys, strict=True))
    out.append(f'<polyline points="{line}" fill="none" stroke="#36c" stroke-width="2"/>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


class NormalizedPolicy:
    """The exported policy with ``--normalize-obs``: SB3's ``VecNormalize`` observation
    normalisation (its running mean and variance at the end of training, saved beside the
    policy as ``obs_norm.json``) before the network."""

    def __init__(self, model: PPO, norm: dict[str, Any]):
        self.model = model
        self.mean = np.array(norm["mean"])
        self.std = np.sqrt(np.array(norm["var"]) + norm["epsilon"])
        self.clip = norm["clip_obs"]

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[Any, Any]:
        x = np.clip((obs - self.mean) / self.std, -self.clip, self.clip).astype(np.float32)
        return self.model.predict(x, deterministic=deterministic)


def load_policy(path: Path) -> Any:
    """``policy.zip`` (and its ``obs_norm.json``, when there is one beside it)."""
    model = PPO.load(path, device="cpu")
    norm = path.with_name("obs_norm.json")
    return NormalizedPolicy(model, json.loads(norm.read_text())) if norm.exists() else model


def evaluate_networked(model: Any, args: argparse.Namespace) -> dict[str, Any]:
    """Robot 0 of a lockstep ``arena serve`` (one continuing episode) driven by the policy
    through ``RobotEnv`` (greedy actions, or sampled with ``--eval-sample``), robot 1 by
    ``arena-agent --policy args.partner``."""
    with LocalServer(robots=2, seed=args.eval_seed, agents={1: args.partner},
                     agent_args=("--turn-radps", str(args.turn_radps))) as server:
        env = RobotEnv(robot=0, connect=server.connect, turn_radps=args.turn_radps)
        try:
            obs, _ = env.reset()
            rewards, actions = [], np.zeros(3, dtype=np.int64)
            started = time.monotonic()
            for _ in range(args.eval_ticks):
                action, _ = model.predict(obs, deterministic=not args.eval_sample)
                actions[int(action)] += 1
                obs, reward, _, truncated, _ = env.step(int(action))
                rewards.append(reward)
                if truncated:
                    break
            secs = time.monotonic() - started
        finally:
            env.close()
    half = len(rewards) // 2
    return {"steps": len(rewards), "seed": args.eval_seed, "partner": f"arena-agent --policy "
            f"{args.partner} --turn-radps {args.turn_radps}",
            "mean_reward": float(np.mean(rewards)),
            "mean_reward_second_half": float(np.mean(rewards[half:])),
            "collision_steps": int(sum(r == -1.0 for r in rewards)),
            "action_fractions": (actions / actions.sum()).round(4).tolist(),
            "wall_secs": round(secs, 2), "steps_per_sec": round(len(rewards) / secs, 1)}


def evaluate_batched(model: Any, args: argparse.Namespace) -> dict[str, Any]:
    """The policy on every robot of ``args.arenas`` fresh arenas (one continuing episode of
    ``args.eval_ticks`` ticks each; greedy actions, or sampled with ``--eval-sample``)."""
    env = BatchRobotEnv(args.arenas, seed=args.eval_seed, episode_ticks=0,
                        turn_radps=args.turn_radps)
    obs, _ = env.reset()
    total, counts = np.zeros(env.num_envs), np.zeros(3, dtype=np.int64)
    for _ in range(args.eval_ticks):
        actions, _ = model.predict(obs, deterministic=not args.eval_sample)
        counts += np.bincount(actions, minlength=3)
        obs, rewards, _, _, _ = env.step(actions)
        total += rewards
    return {"arenas": args.arenas, "ticks": args.eval_ticks,
            "mean_reward": float(total.mean() / args.eval_ticks),
            "action_fractions": (counts / counts.sum()).round(4).tolist()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arenas", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--total-timesteps", type=int, default=1_000_000)
    p.add_argument("--episode-ticks", type=int, default=500)
    p.add_argument("--turn-radps", type=float, default=0.5)
    p.add_argument("--n-steps", type=int, default=256, help="PPO's rollout length per robot")
    p.add_argument("--batch-size", type=int, default=1024)
    p.add_argument("--n-epochs", type=int, default=4)
    p.add_argument("--learning-rate", type=float, default=3e-4,
                   help="Adam's step size at the start; --lr-decay: falls linearly to 0")
    p.add_argument("--lr-decay", action="store_true")
    p.add_argument("--ent-coef", type=float, default=0.0, help="PPO's entropy bonus")
    p.add_argument("--normalize-obs", action=argparse.BooleanOptionalAction, default=True,
                   help="SB3's VecNormalize on the observations (saved as obs_norm.json); "
                   "without it PPO settles on turning left at every tick")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--eval-ticks", type=int, default=10_000)
    p.add_argument("--eval-seed", type=int, default=100)
    p.add_argument("--eval-sample", action="store_true",
                   help="evaluate with actions sampled from the policy (default: greedy)")
    p.add_argument("--eval-only", type=Path, help="no training: evaluate this policy.zip")
    p.add_argument("--partner", default="avoid", help="arena-agent's policy on robot 1 (eval)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    torch.set_num_threads(args.torch_threads)
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True,
                            text=True, cwd=Path(__file__).parent).stdout.strip()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.eval_only:
        policy = load_policy(args.eval_only)
        record = {"policy": str(args.eval_only), "commit": commit,
                  "greedy": not args.eval_sample, "eval_batched": evaluate_batched(policy, args),
                  "eval_networked": evaluate_networked(policy, args),
                  "load_average_at_end": os.getloadavg()}
        name = "eval-sampled.json" if args.eval_sample else "eval-greedy.json"
        (args.out / name).write_text(json.dumps(record, indent=1) + "\n")
        print(json.dumps(record, indent=1))
        return
    batch = BatchRobotEnv(args.arenas, seed=args.seed, episode_ticks=args.episode_ticks,
                          turn_radps=args.turn_radps)
    venv: VecEnv = VecMonitor(Sb3BatchVecEnv(batch))
    if args.normalize_obs:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False)
    lr = args.learning_rate
    model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=args.batch_size,
                n_epochs=args.n_epochs, learning_rate=(lambda left: lr * left) if args.lr_decay
                else lr, ent_coef=args.ent_coef, seed=args.seed, device="cpu")
    curve = Curve()
    started, cpu = time.monotonic(), time.process_time()
    model.learn(total_timesteps=args.total_timesteps, callback=curve)
    secs, cpu_secs = time.monotonic() - started, time.process_time() - cpu
    model.save(args.out / "policy.zip")
    if isinstance(venv, VecNormalize):
        rms = venv.obs_rms
        (args.out / "obs_norm.json").write_text(json.dumps(
            {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "epsilon": venv.epsilon,
             "clip_obs": venv.clip_obs}) + "\n")
    print(f"done: {model.num_timesteps} steps in {secs:.1f} s ({model.num_timesteps / secs:,.0f} "
          f"steps/s), final rollout mean reward {curve.points[-1]['mean_reward']:+.3f}", flush=True)
    policy = load_policy(args.out / "policy.zip")  # the exported policy
    batched = evaluate_batched(policy, args)
    print(f"batched eval: mean reward {batched['mean_reward']:+.3f} per robot-step", flush=True)
    networked = evaluate_networked(policy, args)
    print(f"networked eval: {networked['steps']} steps, robot 0 mean reward "
          f"{networked['mean_reward']:+.3f} ({networked['steps_per_sec']:.0f} steps/s)",
          flush=True)
    record = {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
              "greedy": not args.eval_sample,
              "commit": commit, "timesteps": model.num_timesteps, "wall_secs": round(secs, 1),
              "cpu_secs": round(cpu_secs, 1), "steps_per_sec": round(model.num_timesteps / secs),
              "load_average_at_end": os.getloadavg(), "references": REFERENCES,
              "curve": curve.points, "eval_batched": batched, "eval_networked": networked}
    (args.out / "curve.json").write_text(json.dumps(record, indent=1) + "\n")
    (args.out / "curve.svg").write_text(svg_curve(
        curve.points, REFERENCES,
        f"SB3 PPO, batched mode, ±{args.turn_radps} rad/s, {args.arenas} arenas × 2 robots"))


if __name__ == "__main__":
    main()

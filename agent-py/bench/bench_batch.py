"""Robot-steps per second of the batched in-process mode (``BatchRobotEnv``) against the number
of arenas, random discrete actions, 2 robots per arena — beside the networked ``RobotEnv`` (a
real lockstep ``arena serve`` on loopback, a Rust ``random`` agent on robot 1) in the same run.

    .venv/bin/python agent-py/bench/bench_batch.py [--arenas 1,2,4,...,256] [--threads 1,2]
        [--repeats 3]

Prints one line per configuration (arenas × threads; median of the repeats: robot-steps per
wall second and per CPU-second of the process, all its threads) and the machine's load average, and
the resident memory per arena (RSS growth when building the largest batch, divided by its
arenas). Needs the release binaries (``cargo build --release``) for the networked row.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from arena_agent.batch import BatchRobotEnv
from arena_agent.env import RobotEnv
from arena_agent.transport import ConnectArgs, Role

ROOT = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"


def rss_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS")


def batch_rate(n_arenas: int, threads: int, robot_steps: int, seed: int) -> tuple[float, float]:
    """(robot-steps per wall second, per CPU second of this process) of ``n_arenas`` stepped by
    ``threads`` threads."""
    env = BatchRobotEnv(n_arenas, seed=seed, episode_ticks=200, threads=threads)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    steps = max(10, robot_steps // env.num_envs)
    actions = rng.integers(0, 3, size=(steps, env.num_envs))
    start, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        env.step(a)
    n = steps * env.num_envs
    return n / (time.perf_counter() - start), n / (time.process_time() - cpu)


def networked_rate(steps: int, seed: int) -> float:
    """Steps/s of one ``RobotEnv`` (robot 0) in lockstep with a Rust random agent (robot 1)."""
    with tempfile.TemporaryDirectory() as tmp:
        ready = Path(tmp) / "ready.json"
        logs = [open(Path(tmp) / f"{n}.log", "wb") for n in ("server", "agent")]  # noqa: SIM115
        server = subprocess.Popen(
            [TARGET / "arena", "serve", "--listen", "tcp/127.0.0.1:0", "--ready-file", ready,
             "--ticks", str(steps + 2), "--seed", str(seed), "--out", Path(tmp) / "run",
             "--no-mcap"], stdout=logs[0], stderr=subprocess.STDOUT)
        procs = [server]
        try:
            deadline = time.monotonic() + 30
            while not ready.exists():
                if time.monotonic() > deadline or server.poll() is not None:
                    raise RuntimeError("the server did not get ready")
                time.sleep(0.05)
            ep = json.loads(ready.read_text())["endpoints"][0]
            procs.append(subprocess.Popen(
                [TARGET / "arena-agent", "--robot", "1", "--policy", "random", "--seed", "1",
                 "--connect", ep, "--wait-server-secs", "20"],
                stdout=logs[1], stderr=subprocess.STDOUT))
            env = RobotEnv(robot=0, connect=ConnectArgs.loopback(Role.AGENT, ep),
                           wait_server_secs=20)
            env.reset()
            rng = np.random.default_rng(seed)
            start = time.perf_counter()
            for _ in range(steps):
                env.step(int(rng.integers(0, 3)))
            elapsed = time.perf_counter() - start
            env.step(1)
            env.close()
            return steps / elapsed
        finally:
            for p in procs:  # by PID, only the processes started here
                if p.poll() is None:
                    p.kill()
                p.wait(timeout=10)
            for f in logs:
                f.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arenas", default="1,2,4,8,16,32,64,128,256")
    parser.add_argument("--threads", default="1,2", help="thread counts of the batch")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--robot-steps", type=int, default=20_000,
                        help="robot-steps per measurement (per configuration and repeat)")
    parser.add_argument("--networked-steps", type=int, default=1000)
    args = parser.parse_args()
    arenas = [int(a) for a in args.arenas.split(",")]
    thread_counts = [int(t) for t in args.threads.split(",")]
    print(f"cores {os.cpu_count()}, load average at start {os.getloadavg()}")
    before = rss_bytes()
    big = BatchRobotEnv(max(arenas), episode_ticks=200)
    big.reset(seed=0)
    per_arena = (rss_bytes() - before) / max(arenas)
    del big
    print(f"memory: {per_arena / 1024:.0f} KiB resident per arena (2 robots, {max(arenas)} arenas)")
    if (TARGET / "arena").is_file():
        rates = [networked_rate(args.networked_steps, r) for r in range(args.repeats)]
        print(f"networked RobotEnv (1 robot, lockstep, Rust partner): "
              f"{statistics.median(rates):,.0f} steps/s (median of {args.repeats})")
    else:
        print(f"networked RobotEnv: skipped, {TARGET / 'arena'} missing", file=sys.stderr)
    print("arenas  threads  robot-steps/s (median)  robot-steps per CPU-second (median)")
    for n in arenas:
        for threads in thread_counts:
            rates = [batch_rate(n, threads, args.robot_steps, r) for r in range(args.repeats)]
            wall = statistics.median(r[0] for r in rates)
            cpu = statistics.median(r[1] for r in rates)
            print(f"{n:6d}  {threads:7d}  {wall:,.0f}  {cpu:,.0f}", flush=True)
    print(f"load average at end {os.getloadavg()}")


if __name__ == "__main__":
    main()

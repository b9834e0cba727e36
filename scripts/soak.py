#!/usr/bin/env python3
"""A soak run: one long lockstep `arena run` (default 10⁶ ticks, 2 robots, DQN agents, no
run.mcap), with the resident memory (VmRSS) of the server and of each agent process sampled every
few seconds. Prints, per process, the RSS after the warm-up (the first --warmup-fraction of the
run's wall time: the DQN's replay buffer fills in its first 10 000 ticks) and its largest value
after, and the growth between them; writes every sample to OUT/rss.csv. Exits 1 if the run fails
or a process grows more than --max-growth-pct.

    scripts/soak.py [--ticks N] [--robots K] [--policy dqn] [--out DIR] [--every-secs S]
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    return None


def children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except FileNotFoundError:
        return []
    return [int(p) for p in text.split()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=1_000_000)
    parser.add_argument("--robots", type=int, default=2)
    parser.add_argument("--policy", default="dqn")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "soak")
    parser.add_argument("--every-secs", type=float, default=5.0)
    parser.add_argument("--warmup-fraction", type=float, default=0.1)
    parser.add_argument("--max-growth-pct", type=float, default=5.0)
    parser.add_argument("--bin-dir", type=Path, default=ROOT / "target" / "release",
                        help="where arena and arena-agent are (a copy keeps a long soak "
                             "independent of rebuilds)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    run_dir = args.out / "run"
    cmd = [str(args.bin_dir / "arena"), "run", "--quiet", "--no-mcap",
           "--ticks", str(args.ticks), "--robots", str(args.robots), "--policy", args.policy,
           "--seed", str(args.seed), "--out", str(run_dir)]
    print("soak:", " ".join(cmd), flush=True)
    log = open(args.out / "arena.log", "wb")
    started = time.monotonic()
    server = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    samples: list[tuple[float, str, int]] = []
    roles: dict[int, str] = {server.pid: "server"}
    with open(args.out / "rss.csv", "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["elapsed_secs", "process", "pid", "rss_kb"])
        while server.poll() is None:
            for child in children(server.pid):
                roles.setdefault(child, f"agent_{len(roles) - 1}")
            elapsed = time.monotonic() - started
            for pid, role in roles.items():
                kb = rss_kb(pid)
                if kb is not None:
                    samples.append((elapsed, role, kb))
                    out.writerow([f"{elapsed:.1f}", role, pid, kb])
            f.flush()
            try:
                server.wait(timeout=args.every_secs)
            except subprocess.TimeoutExpired:
                pass
    wall = time.monotonic() - started
    print(f"soak: the run ended with {server.returncode} after {wall:.0f} s "
          f"({args.ticks / wall:.0f} ticks/s)")
    ok = server.returncode == 0
    warm = wall * args.warmup_fraction
    print(f"{'process':<10} {'after warm-up (kB)':>19} {'largest after (kB)':>19} {'growth':>8}")
    for role in sorted(set(r for _, r, _ in samples)):
        series = [(t, kb) for t, r, kb in samples if r == role]
        after = [kb for t, kb in series if t >= warm]
        if len(after) < 2:
            print(f"{role:<10} too few samples after the warm-up")
            continue
        base, top = after[0], max(after)
        growth = 100.0 * (top - base) / base
        print(f"{role:<10} {base:>19} {top:>19} {growth:>7.1f}%")
        ok = ok and growth <= args.max_growth_pct
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

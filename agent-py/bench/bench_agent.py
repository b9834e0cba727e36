"""Benchmark of the Python agent beside the Rust agent.

    .venv/bin/python agent-py/bench/bench_agent.py [--ticks 3000] [--record-ticks 2000]

1. **Per-tick compute on the same inputs.** A live run (``arena serve`` + a Rust agent) records
   the observations robot 1 receives; then the Python agent (``Learner.decide``) and the Rust
   agent (``Learner::decide``, in ``bench/rust``, built on demand) each decide every one of them:
   DQN with LSTM anticipation (the PyTorch reference LSTM of ``agent-rs/nn/tests/fixtures``),
   one training step per tick after a 32-transition warm-up. Medians per tick in µs, whole tick
   and parts (core = identification + state + reward + history; act = Q-values + Boltzmann;
   train = replay sample + one DQN step; LSTM = one prediction), Rust / Python ratio.
2. **Lockstep runs.** ``arena serve`` with robot 0 = Rust agent, robot 1 = Python agent, both
   DQN (warm-up 100), with and without anticipation, and the same with two Rust agents:
   the server's ``steady_ticks_per_sec`` (after every agent attached).

Everything runs on loopback with free ports; every process is killed by its PID.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from arena_agent import Observation  # noqa: E402
from arena_agent._native import (  # noqa: E402
    AnticipationConfig,
    BoltzmannPolicy,
    HistoryRow,
    ReplayBuffer,
    RewardConfig,
    Rng,
    RollingHistory,
    SelfIdentifier,
    StateConfig,
    build_state,
    nearest_other,
)
from arena_agent.learner import Learner, LearnerConfig  # noqa: E402
from arena_agent.models import Dqn, DqnConfig, LstmPredictor, set_threads  # noqa: E402
from arena_agent.twin import write_observations  # noqa: E402
from harness import (  # noqa: E402
    ROOT,
    TARGET,
    Proc,
    endpoint,
    free_port,
    python_agent,
    record_observations,
    rust_agent,
    serve,
)

LSTM = ROOT / "agent-rs" / "nn" / "tests" / "fixtures" / "lstm_torch.safetensors"
SKIP = 100  # ticks left out of the medians (allocation, first bootstrap, warm-up)


def us(start: float) -> float:
    return (time.perf_counter() - start) * 1e6


def python_compute(observations: list[bytes]) -> dict[str, float]:
    learner = Learner(LearnerConfig(seed=1, warmup_steps=32, model=LSTM))
    decoded = [Observation.decode(raw) for raw in observations]
    ticks, cpu = [], []
    for i, obs in enumerate(decoded):
        start, start_cpu = time.perf_counter(), time.thread_time()
        learner.decide(obs)
        if i >= SKIP:
            ticks.append(us(start))
            cpu.append((time.thread_time() - start_cpu) * 1e6)
    # The parts, as the Rust bench times them.
    lstm, dqn = LstmPredictor.load(LSTM), Dqn(DqnConfig())
    identifier, state_config, reward_config = SelfIdentifier(), StateConfig(), RewardConfig()
    boltzmann, anticipation = BoltzmannPolicy(), AnticipationConfig()
    replay, history, rng = ReplayBuffer(10_000), RollingHistory(20), Rng(2)
    previous = None
    parts: dict[str, list[float]] = {"core": [], "act": [], "train": [], "lstm": []}
    for i, obs in enumerate(decoded):
        start = time.perf_counter()
        scan, poses = obs.ranges, obs.poses
        me = identifier.identify(obs.odom_pose, scan, poses)
        v, w = obs.odom_twist
        state = build_state(state_config, v, scan, poses, me.self_index)
        j = nearest_other(poses, me.self_index)
        history.push(HistoryRow(obs.tick, v, w, me.self_pose,
                                tuple(poses[j]) if j is not None else me.self_pose))
        reward = reward_config.reward_for_scan(scan)
        core = us(start)
        start = time.perf_counter()
        window = history.window()
        cr = anticipation.cr_from_prediction(lstm.predict(window)) if window is not None else 0.0
        lstm_t = us(start)
        start = time.perf_counter()
        if previous is not None:
            replay.push(previous[0], previous[1], reward, cr, state)
        train_t = None
        if len(replay) >= 32:
            dqn.train_step(*replay.sample(32, rng))
            train_t = us(start)
        start = time.perf_counter()
        choice = boltzmann.choose(dqn.q_values(state), i, rng)
        act = us(start)
        previous = (state, choice.action)
        if i >= SKIP:
            parts["core"].append(core)
            parts["act"].append(act)
            parts["lstm"].append(lstm_t)
            if train_t is not None:
                parts["train"].append(train_t)
    out = {"ticks": len(ticks), "tick_us": statistics.median(ticks),
           "tick_cpu_us": statistics.median(cpu)}
    out.update({f"{k}_us": statistics.median(v) for k, v in parts.items()})
    return out


def rust_compute(d: Path, observations: list[bytes]) -> dict[str, float]:
    obs_file = d / "observations.bin"
    write_observations(obs_file, observations)
    manifest = HERE / "rust" / "Cargo.toml"
    subprocess.run(["cargo", "build", "--release", "--quiet", "--manifest-path", manifest],
                   check=True, env={**__import__("os").environ, "CARGO_TARGET_DIR": str(TARGET)})
    out = subprocess.run([TARGET / "release" / "agent-tick-bench", obs_file, LSTM, str(SKIP)],
                         capture_output=True, text=True, check=True, timeout=600)
    return json.loads(out.stdout)


def lockstep(d: Path, name: str, ticks: int, python_robot1: bool, extra: list[str]) -> dict:
    ep = endpoint(free_port())
    run = d / name
    flags = ["--policy", "dqn", "--warmup-steps", "100", *extra]
    procs: list[Proc] = [serve(ep, run, ticks, 2, d / f"{name}.log")]
    try:
        procs.append(rust_agent(0, ep, d / f"{name}_0.log", *flags, "--seed", "1"))
        start = rust_agent if not python_robot1 else python_agent
        procs.append(start(1, ep, d / f"{name}_1.log", *flags, "--seed", "2"))
        if procs[0].wait(1800) != 0:
            raise RuntimeError(procs[0].log_text())
        s = json.loads((run / "summary.json").read_text())
        return {"ticks_per_sec": s["ticks_per_sec"], "steady": s["steady_ticks_per_sec"],
                "startup_secs": s["startup_secs"]}
    finally:
        for p in procs:
            p.kill()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--record-ticks", type=int, default=2000)
    ap.add_argument("--ticks", type=int, default=3000, help="ticks of each lockstep run")
    a = ap.parse_args()
    set_threads(1)
    with tempfile.TemporaryDirectory(prefix="arena-bench-") as tmp:
        d = Path(tmp)
        observations = record_observations(d, a.record_ticks)
        py = python_compute(observations)
        rs = rust_compute(d, observations)
        print(f"per-tick compute on the same {len(observations)} observations "
              f"(medians over {py['ticks']} ticks, µs; torch {__import__('torch').__version__}, "
              "1 thread)")
        print(f"{'':28}{'Python':>10}{'Rust':>10}{'Rust/Python':>13}")
        for key, label in [("tick_us", "whole tick (decide)"), ("core_us", "core (pyo3 / Rust)"),
                           ("act_us", "act: Q + Boltzmann"), ("train_us", "train: sample + step"),
                           ("lstm_us", "LSTM inference")]:
            print(f"{label:28}{py[key]:>10.1f}{rs[key]:>10.1f}{rs[key] / py[key]:>13.3f}")
        print(f"(Python's whole tick in its thread's CPU time: {py['tick_cpu_us']:.1f} µs, the "
              "figure a loaded machine disturbs least)")
        print(f"\nlockstep runs of {a.ticks} ticks (DQN, warm-up 100; server steady ticks/s)")
        lstm = ["--anticipation", "lstm", "--model", str(LSTM)]
        for name, python_robot1, extra in [
            ("mixed", True, []), ("mixed_lstm", True, lstm),
            ("rust_only", False, []), ("rust_only_lstm", False, lstm),
        ]:
            r = lockstep(d, name, a.ticks, python_robot1, extra)
            who = "Rust + Python" if python_robot1 else "Rust + Rust  "
            print(f"{who} {'LSTM' if extra else 'none':>5}: {r['steady']:8.0f} ticks/s "
                  f"(overall {r['ticks_per_sec']:.0f}, start-up {r['startup_secs']:.1f} s)")


if __name__ == "__main__":
    main()

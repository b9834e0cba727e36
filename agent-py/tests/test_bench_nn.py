"""``bench/bench_nn.py --quick`` runs (it builds the Rust example ``nn_bench`` first) and prints
its table: every benchmark's row with finite positive PyTorch and Rust medians and ratio, and the
checks line (the script fails if both sides did not compute the same losses and predictions).
No timing threshold: the machine's speed is not under test."""

from __future__ import annotations

import math
import subprocess

import pytest
from harness import PYTHON, ROOT

BENCH = ROOT / "agent-py" / "bench" / "bench_nn.py"
ROWS = ["LSTM train step (batch 32)", "DQN train step (batch 32)", "LSTM inference (1 window)"]


# A cold build of arena-nn's example can take minutes; built, the run takes a few seconds.
@pytest.mark.timeout(1800)
def test_bench_nn_quick_prints_the_table() -> None:
    out = subprocess.run([PYTHON, BENCH, "--quick"], capture_output=True, text=True,
                         timeout=1800, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert any(line.startswith("machine: ") and "Rust ISA path" in line for line in lines), \
        out.stdout
    for label in ROWS:
        rows = [line for line in lines if line.startswith(label)]
        assert len(rows) == 1, f"{label!r} row missing:\n{out.stdout}"
        fields = rows[0][len(label):].split()
        # PyTorch µs, Rust µs, ratio, per-round ratio range, "≤", target, verdict
        assert len(fields) == 7, rows[0]
        py_us, rust_us, ratio = (float(x) for x in fields[:3])
        for value in (py_us, rust_us, ratio):
            assert math.isfinite(value) and value > 0, rows[0]
        assert math.isclose(ratio, rust_us / py_us, rel_tol=0.05, abs_tol=2e-3), rows[0]
        assert fields[6] in ("ok", "OVER"), rows[0]
    assert any(line.startswith("checks: ") and "MISMATCH" not in line for line in lines), \
        out.stdout

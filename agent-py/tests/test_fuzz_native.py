"""A short run of the Python bindings' fuzzing campaign (``bench/fuzz_native.py``; the full one,
10⁶ inputs per target, is ``scripts/fuzz.sh``)."""

from __future__ import annotations

import importlib.util
import io
import sys
from pathlib import Path

spec = importlib.util.spec_from_file_location(
    "fuzz_native", Path(__file__).resolve().parents[1] / "bench" / "fuzz_native.py")
assert spec is not None and spec.loader is not None
fuzz_native = importlib.util.module_from_spec(spec)
sys.modules["fuzz_native"] = fuzz_native  # dataclasses look their module up
spec.loader.exec_module(fuzz_native)


def test_every_native_decoder_survives_a_short_campaign() -> None:
    out = io.StringIO()
    assert fuzz_native.campaign(5_000, 3, max_rss_growth_mb=64.0, out=out), out.getvalue()
    for target in fuzz_native.targets():
        report = fuzz_native.fuzz(target, 2_000, 4)
        assert report.accepted > 0 and not report.failures, report
        if target.name != "status":  # the status parser accepts anything (False when unsure)
            assert report.refused > 0, report


def test_the_campaign_catches_a_decoder_that_raises_anything_but_value_error() -> None:
    def fragile(data: bytes) -> bool:
        if len(data) < 20:
            raise RuntimeError("short input")
        return True

    target = fuzz_native.Target("fragile", fragile, [b"x" * 64])
    report = fuzz_native.fuzz(target, 2_000, 1)
    assert report.failures and "RuntimeError: short input" in report.failures[0][1]

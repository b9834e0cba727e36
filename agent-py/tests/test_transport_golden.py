"""``arena_agent.transport`` against the golden table ``transport/tests/golden_config.json``:
connection flags → the Zenoh configuration they give (or the refusal). The Rust crate checks
its own implementation against the same table (``transport/tests/golden.rs``), so the two
implementations of arena-transport's rules cannot drift apart unnoticed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from arena_agent.transport import ConnectArgs, Role
from harness import ROOT

TABLE = json.loads((ROOT / "transport" / "tests" / "golden_config.json").read_text())


def matches(expected: object, actual: object) -> bool:
    """Equal (numbers as numbers); an object matches when it has the expected fields."""
    if isinstance(expected, dict):
        return isinstance(actual, dict) and all(
            k in actual and matches(v, actual[k]) for k, v in expected.items())
    if isinstance(expected, bool) or isinstance(actual, bool):
        return expected is actual
    return expected == actual


@pytest.mark.parametrize("case", TABLE["cases"], ids=[c["name"] for c in TABLE["cases"]])
def test_golden_table(case: dict, tmp_path: Path) -> None:
    args = dict(case["args"])
    if "zenoh_config" in args:
        file = tmp_path / "zenoh.json5"
        file.write_text(args["zenoh_config"])
        args["zenoh_config"] = str(file)
    connect = ConnectArgs(**args)
    role = {"server": Role.SERVER, "agent": Role.AGENT}[case["role"]]
    if "error" in case:
        with pytest.raises(ValueError, match=case["error"].replace("[", r"\[")):
            connect.to_config(role)
        return
    config = connect.to_config(role)
    for key, expected in case["expect"].items():
        actual = json.loads(str(config.get_json(key)))
        assert matches(expected, actual), f"{key} = {actual}, expected {expected}"


def test_the_table_covers_both_roles_and_refusals() -> None:
    cases = TABLE["cases"]
    assert {c["role"] for c in cases} == {"server", "agent"}
    assert sum("error" in c for c in cases) >= 5 and sum("expect" in c for c in cases) >= 8

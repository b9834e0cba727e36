#!/usr/bin/env bash
# Checks that the Python agent's wheel works with no source checkout (scripts/test.sh runs it):
#   scripts/test-wheel.sh               third-party packages borrowed from .venv (CI; seconds)
#   scripts/test-wheel.sh --from-pypi   everything from the package index (about 6 GB, minutes)
# Builds the wheel (scripts/build-wheel.sh: nothing compiled again after scripts/test.sh's cargo
# build), makes a fresh virtual environment in a temporary directory outside the repository,
# installs the wheel with pip, leaves the checkout (cd into the temporary directory) and runs:
# `python -m arena_agent --help`; a check that arena_agent, its native module and the `arena` /
# `arena-agent` executables come from the new environment, not the checkout; and a 500-tick mixed
# run, `arena run --agents mixed` (robot 0 the wheel's `arena-agent`, robot 1 the wheel's Python
# agent, in lockstep), whose records must be complete.
#
# By default the new environment does NOT download its third-party dependencies (torch, zenoh,
# numpy, gymnasium, safetensors and theirs): PyPI's torch is a 5.5 GB CUDA build and CI has no
# pip cache. A `.pth` file in the new environment points at a directory of links to every package
# of the repository's .venv except arena_agent itself, so pip finds them installed; pip runs with
# --no-index, so a dependency that is not there fails the install instead of being fetched.
# arena_agent comes only from the wheel. --from-pypi installs everything from the index instead
# (versions constrained by agent-py/requirements.txt), as a new user would.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
from_pypi=0
case "${1:-}" in
    "") ;;
    --from-pypi) from_pypi=1 ;;
    *) echo "usage: $0 [--from-pypi]" >&2; exit 2 ;;
esac
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
tmp="$(mktemp -d "${TMPDIR:-/tmp}/arena-wheel.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
case "$tmp" in "$root"/*) echo "test-wheel: $tmp is inside the checkout" >&2; exit 1 ;; esac

start=$SECONDS
wheel="$("$root/scripts/build-wheel.sh" "$tmp/wheels" | tail -1)"
echo "test-wheel: built $(basename "$wheel") ($(du -h "$wheel" | cut -f1)) in $((SECONDS - start)) s"

# The same base interpreter as .venv (the wheel is built for its version).
"$root/.venv/bin/python" -m venv "$tmp/venv"
venv="$tmp/venv"
py="$venv/bin/python"
start=$SECONDS
if ((from_pypi)); then
    "$py" -m pip install --quiet --disable-pip-version-check \
        -c "$root/agent-py/requirements.txt" "$wheel"
else
    deps="$tmp/deps"
    mkdir "$deps"
    site="$("$root/.venv/bin/python" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')"
    for entry in "$site"/*; do
        case "$(basename "$entry")" in
            arena_agent* | *.pth | pip | pip-* | __pycache__) ;;  # arena_agent: only the wheel's
            *) ln -s "$entry" "$deps/" ;;
        esac
    done
    echo "$deps" >"$("$py" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')/arena-deps.pth"
    # The new environment's own (older) setuptools would shadow the one torch requires.
    "$py" -m pip uninstall --quiet --disable-pip-version-check -y setuptools
    "$py" -m pip install --quiet --disable-pip-version-check --no-index "$wheel"
fi
echo "test-wheel: installed in $((SECONDS - start)) s"

cd "$tmp"  # away from the checkout: nothing may be imported or run from it
export ARENA_CHECKOUT="$root" ARENA_VENV="$venv"
unset ARENA_BIN_DIR CARGO_TARGET_DIR PYTHONPATH
"$py" -m arena_agent --help >/dev/null
"$py" - <<'EOF'
import os
import sys
from pathlib import Path

import arena_agent
import arena_agent._native
from arena_agent import binaries

checkout, venv = Path(os.environ["ARENA_CHECKOUT"]), Path(os.environ["ARENA_VENV"])
found = [("arena_agent", arena_agent.__file__), ("_native", arena_agent._native.__file__)]
found += [(name, binaries.find(name)) for name in binaries.NAMES]
for what, file in found:
    path = Path(file).resolve()
    assert path.is_relative_to(venv.resolve()), f"{what} is {path}, not in {venv}"
    print(f"test-wheel: {what}: {path}")
assert not any(Path(p).resolve().is_relative_to(checkout) for p in sys.path if p), sys.path
EOF
start=$SECONDS
"$venv/bin/arena" run --agents mixed --policy dqn --ticks 500 --seed 1 --quiet --out "$tmp/run"
"$py" - "$tmp/run" <<'EOF'
import json
import sys
from pathlib import Path

run = Path(sys.argv[1])
summary = json.loads((run / "summary.json").read_text())
assert summary["status"] == "completed" and summary["ticks_completed"] == 500, summary
languages = [json.loads((run / f"robot_{k}" / "agent.json").read_text())["language"] for k in (0, 1)]
assert languages == ["rust", "python"], languages
assert len((run / "ticks.csv").read_text().splitlines()) == 1 + 2 * 500
EOF
echo "test-wheel: 500-tick mixed run in $((SECONDS - start)) s; ok"

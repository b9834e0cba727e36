#!/usr/bin/env bash
# One-step set-up of the Python agent (agent-py/): a virtual environment in .venv with the pinned
# packages of agent-py/requirements.txt (PyTorch from PyPI, eclipse-zenoh, numpy, safetensors,
# gymnasium, rosbags, maturin, pytest), then the native module built into it with
# `maturin develop --release` (editable: the pure-Python files are used in place).
#
# Idempotent and fast when already done: the packages are reinstalled only when
# requirements.txt changed, the native module rebuilt only when its Rust sources (or those of
# arena-protocol / arena-core / arena-records) or the commit changed. Needs python3 >= 3.11
# (PYTHON=... to choose another), a Rust toolchain, and PyPI through pip. First run: about
# 1.5 min and 5.5 GB (torch's Linux wheel is the CUDA build and brings its nvidia-* packages),
# plus ~1 min to compile.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
venv="$root/.venv"
python="${PYTHON:-python3}"
requirements="$root/agent-py/requirements.txt"

hash_of() { sha256sum "$@" | sha256sum | cut -d' ' -f1; }

if [[ ! -x "$venv/bin/python" ]]; then
    "$python" -c 'import sys; assert sys.version_info >= (3, 11), "Python >= 3.11 needed"'
    echo "setup-python: creating $venv"
    "$python" -m venv "$venv"
fi

req_hash="$(hash_of "$requirements")"
req_stamp="$venv/.arena-requirements.sha256"
if [[ "$(cat "$req_stamp" 2>/dev/null || true)" != "$req_hash" ]]; then
    echo "setup-python: installing the pinned packages (agent-py/requirements.txt)"
    start=$SECONDS
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$requirements"
    echo "setup-python: packages installed in $((SECONDS - start)) s"
    echo "$req_hash" >"$req_stamp"
fi

# Everything the native module is built from, and the commit it reports (`GIT_COMMIT`).
mapfile -t sources < <(find agent-py/src protocol/src protocol/msg core/src records/src \
    build-info/src agent-rs/src transport/src step/src sim/src bag/src -type f | sort)
native_hash="$({
    hash_of agent-py/Cargo.toml agent-py/Cargo.lock agent-py/pyproject.toml agent-py/build.rs \
        protocol/Cargo.toml core/Cargo.toml records/Cargo.toml build-info/Cargo.toml \
        agent-rs/Cargo.toml transport/Cargo.toml step/Cargo.toml sim/Cargo.toml bag/Cargo.toml \
        "${sources[@]}"
    git -C "$root" rev-parse HEAD 2>/dev/null || true
} | sha256sum | cut -d' ' -f1)"
native_stamp="$venv/.arena-native.sha256"
if [[ "$(cat "$native_stamp" 2>/dev/null || true)" != "$native_hash" ]] \
    || ! "$venv/bin/python" -c 'import arena_agent._native' 2>/dev/null; then
    echo "setup-python: building arena_agent._native (maturin develop --release)"
    start=$SECONDS
    (
        cd agent-py
        export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH"
        # The shared target directory: dependencies resolved like the workspace's are reused.
        export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
        log="$(mktemp)"
        if ! maturin develop --release >"$log" 2>&1; then
            cat "$log" >&2
            rm -f "$log"
            exit 1
        fi
        rm -f "$log"
    )
    echo "setup-python: native module built in $((SECONDS - start)) s"
    echo "$native_hash" >"$native_stamp"
fi
"$venv/bin/python" -c 'import arena_agent, torch; print("setup-python: ok (arena_agent", arena_agent.__version__, "protocol", arena_agent.PROTOCOL_VERSION, "torch", torch.__version__ + ")")'

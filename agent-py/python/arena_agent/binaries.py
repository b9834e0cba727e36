"""Where the Rust executables ``arena`` (the server, ``arena run``, …) and ``arena-agent`` are.

The wheel ships both (``scripts/build-wheel.sh`` puts them in its ``.data/scripts``, which pip
installs beside the environment's ``python``, e.g. ``.venv/bin/arena``), so an installed package
needs no Rust toolchain and no checkout. :func:`find` looks, in this order:

1. ``$ARENA_BIN_DIR/<name>``, when ``ARENA_BIN_DIR`` is set (and nowhere else then);
2. the copy installed with this package (the files its distribution's ``RECORD`` lists);
3. a source checkout's release build, when the package is imported from one
   (``$CARGO_TARGET_DIR/release`` or ``<checkout>/target/release``);
4. ``PATH``.
"""

from __future__ import annotations

import os
import shutil
from importlib import metadata
from pathlib import Path

NAMES = ("arena", "arena-agent")
DISTRIBUTION = "arena-agent"
"""The distribution (wheel) name of this package."""


def _installed(name: str) -> Path | None:
    try:
        files = metadata.files(DISTRIBUTION) or []
    except metadata.PackageNotFoundError:
        return None
    for f in files:
        # `<name>.data/scripts/<name>` is installed as `<scripts dir>/<name>`.
        if f.name == name and f.parent.name in ("bin", "Scripts"):
            path = Path(str(f.locate())).resolve()
            if path.is_file() and os.access(path, os.X_OK):
                return path
    return None


def _checkout(name: str) -> Path | None:
    root = Path(__file__).resolve().parents[3]
    if not (root / "Cargo.toml").is_file() or not (root / "agent-py").is_dir():
        return None
    target = Path(os.environ.get("CARGO_TARGET_DIR", root / "target"))
    path = target / "release" / name
    return path if path.is_file() else None


def find(name: str) -> Path:
    """The executable ``name`` (one of :data:`NAMES`), looked up in the order of the module docs;
    ``FileNotFoundError`` saying where it looked if it is nowhere."""
    if name not in NAMES:
        raise ValueError(f"unknown executable {name!r}: expected one of {NAMES}")
    bin_dir = os.environ.get("ARENA_BIN_DIR")
    if bin_dir:
        path = Path(bin_dir) / name
        if not path.is_file():
            raise FileNotFoundError(f"{path} does not exist (ARENA_BIN_DIR={bin_dir})")
        return path
    for found in (_installed(name), _checkout(name)):
        if found is not None:
            return found
    on_path = shutil.which(name)
    if on_path is not None:
        return Path(on_path)
    raise FileNotFoundError(
        f"{name} not found: not installed with the {DISTRIBUTION} wheel, not in a checkout's "
        "target/release, not on PATH (set ARENA_BIN_DIR to its directory)"
    )

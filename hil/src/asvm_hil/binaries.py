"""Finding the project's host-built programs (``asvm-firmware``, ``asvm-servos``, ...).

They are built on the host with cargo into the repo's ``target/`` directory. In the VM the host
root is shared read-only at ``/``, so the very same path works inside the guest.
"""

from __future__ import annotations

import os
from pathlib import Path


def repo_root() -> Path:
    """The repository root: ``HIL_REPO_ROOT`` (set by ``hil/run``) or found from this file."""
    env = os.environ.get("HIL_REPO_ROOT")
    if env:
        return Path(env)
    # hil/src/asvm_hil/binaries.py -> repo (editable install keeps the source path)
    return Path(__file__).resolve().parents[3]


def target_dir() -> Path:
    """Cargo's target dir: ``HIL_TARGET_DIR``, then ``CARGO_TARGET_DIR``, then ``<repo>/target``."""
    for var in ("HIL_TARGET_DIR", "CARGO_TARGET_DIR"):
        if os.environ.get(var):
            return Path(os.environ[var])
    return repo_root() / "target"


def find_binary(name: str, profiles: tuple[str, ...] | None = None) -> Path:
    """The path of a host-built binary, newest first among the profiles searched.

    ``HIL_BIN_<NAME>`` (the name in capitals, ``-`` as ``_``: ``HIL_BIN_ASVM``) names the binary
    itself: ``scripts/test-all`` points it at the ``asvm`` its workspace tests built (with
    SocketCAN), while a ``cargo install`` of another section may write ``target/release/asvm``
    without it. ``HIL_PROFILE`` restricts the search to one profile (e.g. ``release``). Raises
    FileNotFoundError naming the build command, never returns a missing path.
    """
    override = os.environ.get("HIL_BIN_" + name.upper().replace("-", "_"))
    if override:
        if not Path(override).is_file():
            raise FileNotFoundError(f"{name}: HIL_BIN_{name.upper().replace('-', '_')}={override} is not a file")
        return Path(override)
    if profiles is None:
        p = os.environ.get("HIL_PROFILE")
        profiles = (p,) if p else ("release", "debug")
    tdir = target_dir()
    found = [tdir / prof / name for prof in profiles if (tdir / prof / name).is_file()]
    if not found:
        raise FileNotFoundError(
            f"{name} not built: looked in {', '.join(str(tdir / p) for p in profiles)}; "
            f"run `cargo build --release --bin {name}` on the host first"
        )
    return max(found, key=lambda p: p.stat().st_mtime)

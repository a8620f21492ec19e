"""Harness configuration, read from the environment that ``hil/run`` (or the developer) sets."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from .binaries import repo_root


@dataclass(frozen=True)
class HilConfig:
    """Where the buses are and where artifacts go.

    ``HIL_ARM_BUS`` / ``HIL_BASE_BUS``: SocketCAN interface names (default vcan0 / vcan1).
    ``HIL_RESULTS_DIR``: artifact root (default ``hil/results``); per-test folders go under
    ``<results>/tests/``.
    ``HIL_BACKEND``: informational, ``host`` or ``vm`` as chosen by ``hil/run``.
    """

    arm_bus: str
    base_bus: str
    results_dir: Path
    backend: str

    @property
    def buses(self) -> tuple[str, str]:
        return (self.arm_bus, self.base_bus)

    def test_dir(self, nodeid: str) -> Path:
        """A per-test artifact folder named after the pytest node id (made safe as a file name)."""
        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", nodeid.replace("::", "__").replace("/", "_"))
        d = self.results_dir / "tests" / name.strip("_")[:150]
        d.mkdir(parents=True, exist_ok=True)
        return d


def config() -> HilConfig:
    """The configuration in force now (read from the environment on each call)."""
    results = os.environ.get("HIL_RESULTS_DIR") or str(repo_root() / "hil" / "results")
    return HilConfig(
        arm_bus=os.environ.get("HIL_ARM_BUS", "vcan0"),
        base_bus=os.environ.get("HIL_BASE_BUS", "vcan1"),
        results_dir=Path(results),
        backend=os.environ.get("HIL_BACKEND", "host"),
    )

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
    ``HIL_WORK_DIR``: where the programs and the recorder write while a test runs (default: the
    results folder itself). In the VM it is a tmpfs inside the guest (set by ``guest.sh``): the
    results folder is a 9p share served by the host, whose latency follows the host's load, and
    a program blocked on it would miss its cycles; each test's folder is copied to the results
    folder when the test ends.
    """

    arm_bus: str
    base_bus: str
    results_dir: Path
    backend: str
    work_dir: Path | None = None

    @property
    def buses(self) -> tuple[str, str]:
        return (self.arm_bus, self.base_bus)

    def test_dir(self, nodeid: str) -> Path:
        """A per-test artifact folder named after the pytest node id (made safe as a file name)."""
        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", nodeid.replace("::", "__").replace("/", "_"))
        d = self.results_dir / "tests" / name.strip("_")[:150]
        d.mkdir(parents=True, exist_ok=True)
        return d

    def work_test_dir(self, nodeid: str) -> Path:
        """The folder a test works in: ``test_dir(nodeid)``, or its twin under ``HIL_WORK_DIR``."""
        final = self.test_dir(nodeid)
        if self.work_dir is None:
            return final
        d = self.work_dir / "tests" / final.name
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
        work_dir=Path(os.environ["HIL_WORK_DIR"]) if os.environ.get("HIL_WORK_DIR") else None,
    )

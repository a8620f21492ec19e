"""Recording every frame seen on a set of buses to a candump-format log (python-can ``.log``).

The log is the format written by ``candump -L`` and python-can's ``CanutilsLogWriter``::

    (1734076800.123456) vcan0 123#DEADBEEF
    (1734076800.123789) vcan1 1F334455##1<64 bytes hex>      # CAN FD, flags nibble 1 = BRS

and is read back with ``can.LogReader(path)``.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from pathlib import Path

import can

from .buses import open_bus, set_rcvbuf


class _Tap(can.Listener):
    """Counts frames per channel and remembers when the last one arrived."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self.errors: list[str] = []
        self.last = time.monotonic()
        self._lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            self.counts[str(msg.channel)] += 1
            self.last = time.monotonic()

    def on_error(self, exc: Exception) -> None:
        """A receive error (e.g. ENETDOWN once when a test takes its link down): counted, and the
        recording goes on (python-can's Notifier would otherwise end that bus's thread)."""
        with self._lock:
            self.errors.append(str(exc))
        time.sleep(0.01)  # a lasting error must not spin


class BusRecorder:
    """Listen-only sockets on each channel feeding one candump log file.

    Each channel gets its own socket, so the recorder sees every frame any other socket sends on
    that interface. Use as a context manager, or call ``start()`` / ``stop()``.
    """

    def __init__(self, channels, path: Path | str, filters=None) -> None:
        self.channels = list(channels)
        self.filters = filters  # python-can can_filters (kernel-side), None = every frame
        self.path = Path(path)
        self._buses: list[can.BusABC] = []
        self._notifier: can.Notifier | None = None
        self._writer = None
        self.tap = _Tap()

    def start(self) -> "BusRecorder":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for ch in self.channels:
            bus = open_bus(ch, fd=True, can_filters=self.filters) if self.filters else open_bus(ch, fd=True)
            set_rcvbuf(bus)
            self._buses.append(bus)
        self._writer = can.Logger(str(self.path))  # .log -> CanutilsLogWriter
        self._notifier = can.Notifier(self._buses, [self._writer, self.tap], timeout=0.1)
        return self

    def settle(self, idle: float = 0.3, limit: float = 60.0) -> None:
        """Wait until no frame has arrived for ``idle`` seconds (at most ``limit`` seconds)."""
        end = time.monotonic() + limit
        while time.monotonic() < end and time.monotonic() - self.tap.last < idle:
            time.sleep(idle / 4)

    @property
    def counts(self) -> dict[str, int]:
        return dict(self.tap.counts)

    @property
    def errors(self) -> list[str]:
        """Receive errors the recording went on after (e.g. a link taken down by the test)."""
        return list(self.tap.errors)

    def stop(self) -> None:
        if self._notifier is not None:
            self.settle()
            self._notifier.stop(timeout=2.0)
            self._notifier = None
        if self._writer is not None:
            self._writer.stop()
            self._writer = None
        for bus in self._buses:
            bus.shutdown()
        self._buses = []

    def __enter__(self) -> "BusRecorder":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def read_log(path: Path | str) -> list[can.Message]:
    """All frames in a log file, read back with python-can's ``can.LogReader``."""
    return list(can.LogReader(str(path)))

"""Fixtures for the CAN-in-the-loop suite.

One test body, several bus backends chosen by the environment: ``hil/run`` provides the SocketCAN
interfaces named by ``HIL_ARM_BUS`` / ``HIL_BASE_BUS`` (default vcan0 / vcan1) either on the host
kernel or inside a QEMU guest; the tests only see python-can ``socketcan`` buses with CAN FD on.

A test that uses ``arm_bus``, ``base_bus``, ``bus_factory`` or ``can_log`` gets every frame seen
on both buses recorded to ``<results>/tests/<test>/candump.log`` (candump ``-L`` format, readable
with ``can.LogReader``). Missing CAN is a failure, never a skip.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import time
from pathlib import Path

import pytest

from asvm_hil import BusRecorder, describe_timing, link_info, open_bus, timing
from asvm_hil import config as env_config
from asvm_hil.buses import af_can_available


def pytest_report_header(config):  # noqa: D103 - pytest hook
    c = env_config()
    return [
        f"asvm-hil: backend={c.backend} kernel={platform.release()} "
        f"arm_bus={c.arm_bus} base_bus={c.base_bus} results={c.results_dir}",
        f"asvm-hil: {describe_timing()}",
    ]


@pytest.fixture(scope="session")
def hil_config():
    """The harness configuration (bus names, results folder, backend)."""
    return env_config()


@pytest.fixture(scope="session")
def can_interfaces(hil_config):
    """Both interfaces exist, are up and carry CAN FD (mtu 72); fails (never skips) otherwise."""
    if not af_can_available():
        pytest.fail(
            f"kernel {platform.release()} has no SocketCAN (socket(AF_CAN) fails): run the suite "
            "through hil/run, which boots a VM with CAN when the host kernel has none",
            pytrace=False,
        )
    infos = {}
    for name in hil_config.buses:
        try:
            info = link_info(name)
        except RuntimeError as e:
            pytest.fail(f"CAN interface {name} missing ({e}); hil/run creates it", pytrace=False)
        if info.get("mtu") != 72:
            pytest.fail(f"{name} has mtu {info.get('mtu')}, need 72 (CAN FD)", pytrace=False)
        if "UP" not in info.get("flags", []):
            pytest.fail(f"{name} is not up", pytrace=False)
        infos[name] = info
    return infos


def copy_back(work: Path, final: Path) -> None:
    """Moves what a test left in its work folder (guest tmpfs in the VM) to the results folder."""
    if work == final or not work.exists():
        return
    shutil.copytree(work, final, dirs_exist_ok=True)
    shutil.rmtree(work, ignore_errors=True)


@pytest.fixture
def result_dir(request, hil_config):
    """A per-test artifact folder: ``<results>/tests/<test>/`` (in the VM the test works in a
    tmpfs twin of it, ``HIL_WORK_DIR``, copied there when the test ends)."""
    work = hil_config.work_test_dir(request.node.nodeid)
    yield work
    copy_back(work, hil_config.test_dir(request.node.nodeid))


def pytest_configure(config):  # noqa: D103 - pytest hook
    config.addinivalue_line(
        "markers",
        "can_filters(filters): what can_log records: None = every frame (the default), a list = "
        "python-can can_filters (kernel-side), e.g. NO_FEEDBACK")


#: Every id but the 10 000 feedback frames/s (0x180..0x1BF): E-stop, NMT, commands, EMCY
#: (0x000..0x0FF), object pose, heartbeats (0x700..0x73F) and the flash transfer (0x7C0..0x7C3).
NO_FEEDBACK = [
    {"can_id": 0x000, "can_mask": 0x700},
    {"can_id": 0x200, "can_mask": 0x7FF},
    {"can_id": 0x700, "can_mask": 0x7C0},
    {"can_id": 0x7C0, "can_mask": 0x7FC},
]


@pytest.fixture
def can_log(request, can_interfaces, hil_config, result_dir):
    """Records the frames on both buses to ``<result_dir>/candump.log`` for the whole test: every
    frame, or only the ids of the test's ``can_filters([...])`` marker (kernel-side filters). The
    program tests record everything but the feedback frames (``NO_FEEDBACK``): under the emulated
    CPU a Python recorder cannot take all of the programs' 12 000 frames/s without slowing them
    down; one test records every frame for a few seconds."""
    marker = request.node.get_closest_marker("can_filters")
    filters = marker.args[0] if marker is not None else None
    rec = BusRecorder(hil_config.buses, result_dir / "candump.log", filters)
    rec.start()
    t0 = time.monotonic()
    yield rec
    rec.stop()
    (result_dir / "candump-summary.json").write_text(
        json.dumps(
            {"log": str(rec.path), "frames_per_channel": rec.counts, "receive_errors": rec.errors,
             "duration_s": round(time.monotonic() - t0, 3)},
            indent=2,
        )
    )


@pytest.fixture
def bus_factory(can_log):
    """``bus_factory(channel, fd=True, **kw)`` opens extra python-can buses, closed after the test."""
    opened = []

    def make(channel, fd=True, **kw):
        bus = open_bus(channel, fd=fd, **kw)
        opened.append(bus)
        return bus

    yield make
    for bus in opened:
        bus.shutdown()


@pytest.fixture
def arm_bus(bus_factory, hil_config):
    """A CAN FD python-can bus on the arm interface (``HIL_ARM_BUS``, default vcan0)."""
    return bus_factory(hil_config.arm_bus)


@pytest.fixture
def base_bus(bus_factory, hil_config):
    """A CAN FD python-can bus on the base interface (``HIL_BASE_BUS``, default vcan1)."""
    return bus_factory(hil_config.base_bus)


def _clocksource() -> str:
    try:
        return Path("/sys/devices/system/clocksource/clocksource0/current_clocksource").read_text().strip()
    except OSError:
        return "?"


@pytest.fixture(scope="session", autouse=True)
def _run_info(hil_config):
    """Writes ``<results>/run-info.json`` (backend, kernel, interfaces) once per run."""
    hil_config.results_dir.mkdir(parents=True, exist_ok=True)
    info = {
        "backend": hil_config.backend,
        "kernel": platform.release(),
        "buses": list(hil_config.buses),
        "af_can": af_can_available(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "timing": timing(),
        "clocksource": _clocksource(),
    }
    (hil_config.results_dir / "run-info.json").write_text(json.dumps(info, indent=2))
    yield


_METRICS: list[dict] = []


@pytest.fixture
def hil_metric(request):
    """``hil_metric(name, value, unit)`` records a figure, printed at the end of the run and saved to
    ``<results>/metrics.json`` (and into the junit XML as a test property)."""

    def record(name, value, unit=""):
        _METRICS.append({"test": request.node.nodeid, "name": name, "value": value, "unit": unit})
        request.node.user_properties.append((name, f"{value} {unit}".strip()))

    return record


def host_load(results_dir: Path) -> str:
    """The host's load average while the run went on, from the samples ``hil/run`` takes on the
    host (``<results>/host-load.txt``: time and /proc/loadavg every few seconds; in the VM it is
    read through the results share)."""
    try:
        rows = [ln.split() for ln in (results_dir / "host-load.txt").read_text().splitlines()]
        one = [float(r[1]) for r in rows if len(r) >= 2]
    except (OSError, ValueError):
        return "host load average: not sampled (run through hil/run)"
    if not one:
        return "host load average: no sample yet"
    return (f"host load average (1 min) during the run: mean {sum(one) / len(one):.2f}, "
            f"max {max(one):.2f} ({len(one)} samples of /proc/loadavg)")


def pytest_terminal_summary(terminalreporter):  # noqa: D103 - pytest hook
    if not _METRICS:
        return
    c = env_config()
    t = timing()
    terminalreporter.section("asvm-hil metrics")
    if t["clock"] == "icount":
        terminalreporter.write_line(
            "clock=icount: times are the guest's, counted in executed instructions (QEMU -icount): "
            "the emulated machine's schedule, not real-time performance; reported, not asserted")
    elif t["clock"] == "realtime":
        terminalreporter.write_line(
            "clock=realtime: the guest's wall clock under TCG emulation, stalls included; reported, not asserted")
    else:
        terminalreporter.write_line("clock=host: the host kernel's monotonic clock")
    terminalreporter.write_line(f"{describe_timing()}")
    load = host_load(c.results_dir)
    terminalreporter.write_line(load)
    for m in _METRICS:
        v = m["value"]
        if isinstance(v, float):
            v = f"{v:,.1f}" if abs(v) >= 1 or v == 0 else f"{v:.3e}"
        else:
            v = str(v)
        terminalreporter.write_line(f"{m['name']:<40} {v:>14} {m['unit']:<8} ({m['test']})")
    try:
        c.results_dir.mkdir(parents=True, exist_ok=True)
        for m in _METRICS:
            m["clock"] = t["clock"]
            m["timing"] = t["mode"]
        (c.results_dir / "metrics.json").write_text(json.dumps(_METRICS, indent=2))
        (c.results_dir / "metrics-context.json").write_text(json.dumps(
            {"backend": c.backend, "timing": t, "host_load": load}, indent=2))
    except OSError as e:
        terminalreporter.write_line(f"could not write metrics.json: {e}")

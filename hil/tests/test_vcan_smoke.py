"""Smoke test: the suite reaches real SocketCAN vcan interfaces with CAN FD, whichever backend.

On each of the two buses: classic and CAN FD frames (BRS, 64 bytes) go from one python-can socket
to another with bytes and flags intact, the link reports mtu 72, frames do not leak to the other
bus, throughput is measured, and the candump log left in the results folder reads back with
``can.LogReader``.
"""

from __future__ import annotations

import os
import socket
import struct
import subprocess
import tempfile
import time

import can
import pytest

from asvm_hil import link_info, read_log

pytestmark = pytest.mark.smoke

CANFD_MTU = 72
CANFD_BRS = 0x01

# (arbitration_id, is_extended_id, data, is_fd, bitrate_switch, is_remote_frame)
FRAMES = [
    (0x123, False, bytes(range(8)), False, False, False),
    (0x7FF, False, b"", False, False, False),
    (0x1ABCDE0F, True, b"\xde\xad\xbe", False, False, False),
    (0x321, False, b"", False, False, True),  # classic remote frame, dlc 4
    (0x100, False, bytes(range(64)), True, True, False),  # CAN FD, BRS, 64 bytes
    (0x1F334455, True, bytes(255 - i for i in range(64)), True, True, False),
    (0x101, False, bytes(range(12)), True, False, False),  # CAN FD without BRS, 12 bytes
    (0x102, False, b"\x01\x02\x03", True, True, False),  # FD, 3 bytes
]


def make(fid, ext, data, fd, brs, rtr, channel=None):
    return can.Message(
        arbitration_id=fid, is_extended_id=ext, data=data, is_fd=fd, bitrate_switch=brs,
        is_remote_frame=rtr, dlc=4 if rtr else None, channel=channel,
    )


def assert_same(got: can.Message | None, sent: can.Message, from_log: bool = False):
    assert got is not None, f"frame {sent} not received"
    assert got.arbitration_id == sent.arbitration_id
    assert got.is_extended_id == sent.is_extended_id
    assert got.is_fd == sent.is_fd
    assert got.bitrate_switch == sent.bitrate_switch
    assert got.is_remote_frame == sent.is_remote_frame
    assert not got.is_error_frame
    if sent.is_remote_frame:
        # python-can's CanutilsLogWriter writes "123#R" without the DLC (candump writes "123#R4").
        assert got.dlc == (0 if from_log else sent.dlc)
    else:
        assert bytes(got.data) == bytes(sent.data)
        assert got.dlc == len(sent.data)


def test_links_are_vcan_with_fd_mtu(can_interfaces, hil_config):
    for name in hil_config.buses:
        info = link_info(name)
        assert info["kind"] == "vcan", info
        assert info["mtu"] == 72
        assert "UP" in info["flags"]
        text = subprocess.run(["ip", "link", "show", "dev", name], capture_output=True,
                              text=True, check=True).stdout
        assert " mtu 72 " in text, text


@pytest.mark.parametrize("which", ["arm", "base"])
def test_classic_and_fd_frames_roundtrip(which, hil_config, bus_factory, can_log):
    chan = hil_config.arm_bus if which == "arm" else hil_config.base_bus
    other = hil_config.base_bus if which == "arm" else hil_config.arm_bus
    tx, rx = bus_factory(chan), bus_factory(chan)
    spy = bus_factory(other)
    for spec in FRAMES:
        msg = make(*spec)
        tx.send(msg, timeout=1.0)
        got = rx.recv(timeout=2.0)
        assert_same(got, msg)
        assert got.channel == chan
        assert got.timestamp > 0
    # Nothing sent on this bus shows up on the other one, and tx does not hear itself.
    assert spy.recv(timeout=0.05) is None
    assert tx.recv(timeout=0.05) is None


def test_frames_with_receive_own_messages(hil_config, bus_factory, can_log):
    bus = bus_factory(hil_config.arm_bus, receive_own_messages=True)
    msg = make(*FRAMES[4])
    bus.send(msg)
    assert_same(bus.recv(timeout=2.0), msg)


def raw_fd_socket(channel: str) -> socket.socket:
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    s.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FD_FRAMES, 1)
    s.bind((channel,))
    s.settimeout(2.0)
    return s


@pytest.mark.parametrize("which", ["arm", "base"])
def test_fd_throughput(which, hil_config, bus_factory, can_log, hil_metric):
    """64-byte CAN FD (BRS) frames, in order and intact, through python-can and through bare
    AF_CAN sockets (the kernel's own speed); the recorder must log every one of them.

    Every frame must arrive intact and in order; the throughput (wall time under emulation) is
    reported as a metric, never asserted.
    """
    chan = hil_config.arm_bus if which == "arm" else hil_config.base_bus
    n = int(os.environ.get("HIL_SMOKE_FRAMES", "2000"))
    batch = 50  # well inside the receiver's socket buffer
    payloads = [i.to_bytes(4, "little") + bytes(range(60)) for i in range(n)]

    tx, rx = bus_factory(chan), bus_factory(chan)
    t0 = time.perf_counter()
    for start in range(0, n, batch):
        for i in range(start, min(start + batch, n)):
            tx.send(can.Message(arbitration_id=0x200, is_extended_id=False, is_fd=True,
                                bitrate_switch=True, data=payloads[i]))
        for i in range(start, min(start + batch, n)):
            got = rx.recv(timeout=2.0)
            assert got is not None, f"frame {i} of {n} lost"
            assert got.is_fd and got.bitrate_switch
            assert bytes(got.data) == payloads[i], f"frame {i} out of order or corrupted"
    fps = n / (time.perf_counter() - t0)
    print(f"{chan}: python-can {n} FD frames, {fps:,.0f} frames/s")
    hil_metric(f"python-can fd64 round trip {which} ({chan})", fps, "frames/s")

    a, b = raw_fd_socket(chan), raw_fd_socket(chan)
    try:
        t0 = time.perf_counter()
        for start in range(0, n, batch):
            for i in range(start, min(start + batch, n)):
                a.send(struct.pack("=IBBxx64s", 0x201, 64, CANFD_BRS, payloads[i]))
            for i in range(start, min(start + batch, n)):
                frame = b.recv(CANFD_MTU)
                assert len(frame) == CANFD_MTU
                can_id, length, flags = struct.unpack_from("=IBB", frame)
                assert (can_id, length) == (0x201, 64) and flags & CANFD_BRS
                assert frame[8:] == payloads[i], f"raw frame {i} out of order or corrupted"
        raw_fps = n / (time.perf_counter() - t0)
    finally:
        a.close()
        b.close()
    print(f"{chan}: raw AF_CAN {n} FD frames, {raw_fps:,.0f} frames/s")
    hil_metric(f"raw AF_CAN fd64 round trip {which} ({chan})", raw_fps, "frames/s")

    # Throughput is reported, not asserted: it is wall time on a shared, emulated machine.
    can_log.settle()
    assert can_log.counts.get(chan, 0) == 2 * n, "the candump recorder missed frames"


def test_candump_log_reads_back(hil_config, bus_factory, can_log, result_dir):
    sent = []
    tx = {ch: bus_factory(ch) for ch in hil_config.buses}
    for k, spec in enumerate(FRAMES):
        ch = hil_config.buses[k % 2]
        msg = make(*spec, channel=ch)
        tx[ch].send(msg)
        sent.append(msg)
        time.sleep(0.001)  # keep the two channels' order unambiguous in the log
    can_log.stop()  # flush and close the log; the fixture's own stop is then a no-op
    path = result_dir / "candump.log"
    assert path.is_file() and path.stat().st_size > 0
    lines = path.read_text().splitlines()
    assert len(lines) == len(sent), lines
    # candump -L format: "(seconds.micro) iface id#data" or "id##<flags><data>" for FD.
    fd_line = [ln for ln in lines if ln.split()[2].startswith("100##")]
    assert len(fd_line) == 1 and fd_line[0].split()[1] == hil_config.buses[0], lines
    assert fd_line[0].split()[2].startswith("100##1"), fd_line  # FD, flags nibble 1 = BRS
    back = read_log(path)
    assert len(back) == len(sent)
    # Neither the log's order nor the kernel timestamps are a reliable order under the emulated
    # CPU (its two vCPUs deliver frames in their own softirqs), so every frame sent is matched by
    # its channel and identifier (unique in FRAMES) instead.
    by_key = {(m.channel, m.arbitration_id): m for m in back}
    assert len(by_key) == len(sent), back
    for msg in sent:
        got = by_key.get((msg.channel, msg.arbitration_id))
        assert_same(got, msg, from_log=True)


def test_guest_environment(hil_config):
    """What later tests need: a writable /tmp, a writable results folder, host binaries run."""
    with tempfile.NamedTemporaryFile(dir=tempfile.gettempdir()) as f:
        f.write(b"ok")
    probe = hil_config.results_dir / ".write-probe"
    probe.write_text("ok")
    probe.unlink()
    # Host-built programs are found at their host paths (the host root is shared at / in the VM).
    assert subprocess.run(["/bin/true"]).returncode == 0
    if hil_config.backend == "vm":
        assert os.environ.get("PYTHONDONTWRITEBYTECODE") == "1"

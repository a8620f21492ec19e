"""Opening python-can SocketCAN buses and inspecting the links they sit on."""

from __future__ import annotations

import json
import socket
import subprocess

import can


def af_can_available() -> bool:
    """Whether this kernel supports SocketCAN raw sockets at all."""
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (OSError, AttributeError):
        return False
    s.close()
    return True


def open_bus(channel: str, fd: bool = True, **kwargs) -> can.BusABC:
    """A python-can ``socketcan`` bus on ``channel`` with CAN FD enabled by default.

    Frames sent by other sockets on the same interface are received (vcan loops them back to every
    socket); frames sent on this bus itself are not, unless ``receive_own_messages=True``.
    """
    return can.Bus(interface="socketcan", channel=channel, fd=fd, **kwargs)


def link_info(ifname: str) -> dict:
    """``ip -details -json link show dev IFNAME`` as a dict, with ``kind`` added (e.g. ``vcan``).

    Raises RuntimeError when the interface does not exist.
    """
    r = subprocess.run(
        ["ip", "-details", "-json", "link", "show", "dev", ifname],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        raise RuntimeError(f"ip link show {ifname}: {r.stderr.strip() or r.returncode}")
    info = json.loads(r.stdout)[0]
    info["kind"] = info.get("linkinfo", {}).get("info_kind", "")
    return info


def set_rcvbuf(bus: can.BusABC, nbytes: int = 8 << 20) -> int:
    """Enlarge a socketcan bus's receive buffer (forced past rmem_max when root); returns the size."""
    sock = getattr(bus, "socket", None)
    if sock is None:
        return 0
    for opt in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, nbytes)
            break
        except OSError:
            continue
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)

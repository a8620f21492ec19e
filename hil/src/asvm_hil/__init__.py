"""CAN-in-the-loop harness helpers for the A-SVM motion library.

Bus backends are chosen by the environment (one test body, several backends): the harness entry
point ``hil/run`` sets ``HIL_ARM_BUS`` / ``HIL_BASE_BUS`` to SocketCAN interfaces that exist either
on the host kernel or inside the QEMU guest; tests never know which.
"""

from .env import HilConfig, config
from .buses import open_bus, link_info
from .recorder import BusRecorder, read_log
from .binaries import find_binary, repo_root
from .programs import Program, Robot, asvm, clock_mode, describe_timing, read_json, start, timing

__all__ = [
    "HilConfig",
    "config",
    "open_bus",
    "link_info",
    "BusRecorder",
    "read_log",
    "find_binary",
    "repo_root",
    "Program",
    "Robot",
    "asvm",
    "read_json",
    "start",
    "timing",
    "clock_mode",
    "describe_timing",
]

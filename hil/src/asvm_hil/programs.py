"""Starting and stopping the project's programs on the buses: ``asvm-firmware``, ``asvm-servos``
and ``asvm flash``, each with its status file, frame trace and output kept in the test's folder.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from .binaries import find_binary


def clock_mode() -> str:
    """The clock the programs run on: ``host`` (a real kernel: ``HIL_BACKEND=host``), or in the
    VM (``HIL_BACKEND=vm``) ``HIL_VM_CLOCK``: ``icount`` (the default: QEMU ``-icount
    shift=0,sleep=off``, guest time advances with executed instructions, so host stalls are
    invisible to the guest) or ``realtime`` (plain TCG, the guest clock follows the host's wall
    clock and runs on while the emulated CPU stalls)."""
    if os.environ.get("HIL_BACKEND", "host") != "vm":
        return "host"
    return os.environ.get("HIL_VM_CLOCK") or "icount"


def timing() -> dict:
    """The programs' timing thresholds for this backend and clock.

    ``real`` (the protocol's values): stale feedback after 3 cycles, feedback must echo the last
    command, drive watchdog 5 ms, object pose stale after 50 ms, flash acknowledgement 50 ms,
    heartbeat consumers 250 ms. Used on a real kernel (clock ``host``) and in the VM with the
    ``icount`` clock: there guest time is counted in executed instructions, a host stall stops
    the guest's CPU and its clock together, so every program in the guest sees the same
    consistent time and the protocol's reactions are exact, whatever else runs on the host.

    ``emulated`` (widened): only for the VM's ``realtime`` clock, where the guest's wall clock
    runs on while a vCPU thread has lost its host core (stalls of ~20 ms at the 99th percentile,
    up to ~200 ms): stale 250 cycles, feedback echoing any of the last 100 commands is fresh,
    watchdog 500 ms, pose 1 s, ack 500 ms, heartbeat consumers 5 s; the fault tests then assert
    the reaction against the configured value. ``HIL_TIMING=real|emulated`` overrides the choice.
    The exact reactions are also asserted in simulated time by the lock-step tests
    (firmware-sim/tests/node_lockstep.rs).
    """
    clock = clock_mode()
    mode = os.environ.get("HIL_TIMING") or ("emulated" if clock == "realtime" else "real")
    if mode == "real":
        t = {"mode": "real", "stale_cycles": 3, "feedback_lag": 0, "watchdog_ms": 5, "pose_timeout_ms": 50,
             "ack_timeout_ms": 50, "heartbeat_consumer_ms": 250, "slack_ms": 20}
    elif mode == "emulated":
        t = {"mode": "emulated", "stale_cycles": 250, "feedback_lag": 100, "watchdog_ms": 500,
             "pose_timeout_ms": 1000, "ack_timeout_ms": 500, "heartbeat_consumer_ms": 5000, "slack_ms": 1000}
    else:
        raise ValueError(f"HIL_TIMING must be real or emulated, not {mode!r}")
    t["clock"] = clock
    return t


def describe_timing() -> str:
    """One line: the clock and the thresholds in force (``hil/run`` prints it at the start)."""
    t = timing()
    return (f"clock={t['clock']} timing={t['mode']}: stale feedback after {t['stale_cycles']} cycles, "
            f"feedback lag {t['feedback_lag']}, drive watchdog {t['watchdog_ms']} ms, "
            f"object pose {t['pose_timeout_ms']} ms, flash ack {t['ack_timeout_ms']} ms, "
            f"heartbeat consumers {t['heartbeat_consumer_ms']} ms, "
            f"{'SCHED_FIFO ' + str(rt_priority()) if rt_priority() else 'normal scheduling'}")


def asvm(*args, cwd=None, check=True, timeout=600):
    """Runs the ``asvm`` CLI; returns the CompletedProcess (text)."""
    return subprocess.run([str(find_binary("asvm")), *map(str, args)], cwd=cwd, check=check,
                          capture_output=True, text=True, timeout=timeout)


def read_json(path: Path, wait_s: float = 0.0):
    """The JSON object in ``path`` (None if absent or half-written), polling up to ``wait_s``."""
    end = time.monotonic() + wait_s
    while True:
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            if time.monotonic() >= end:
                return None
            time.sleep(0.05)


@dataclass
class Program:
    """One running program with its artifact files."""

    name: str
    proc: subprocess.Popen
    status: Path
    trace: Path
    stdout: Path
    stderr: Path
    result: dict | None = None

    def status_now(self, wait_s: float = 2.0):
        return read_json(self.status, wait_s)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig=signal.SIGTERM, timeout=20.0) -> dict | None:
        """Signals the program and returns the JSON it printed on exit (None if killed hard)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        text = self.stdout.read_text() if self.stdout.exists() else ""
        lines = [ln for ln in text.splitlines() if ln.startswith("{")]
        self.result = json.loads(lines[-1]) if lines else None
        return self.result


def rt_priority() -> int:
    """The SCHED_FIFO priority the 1 kHz programs run at (0 = normal scheduling).

    ``HIL_RT_PRIO``, by default 50 in the VM and 0 elsewhere. The guest is the controller
    machine: one vCPU shared by the firmware, the drives and the Python harness, and a Python
    step of a few ms (opening a bus, starting a subprocess) would otherwise delay the drives'
    answers past the protocol's 3-cycle limit; a robot controller runs its control loop at
    real-time priority for the same reason. On a host, ``HIL_RT_PRIO=50`` (as root) does the same.
    """
    default = "50" if os.environ.get("HIL_BACKEND") == "vm" else "0"
    value = os.environ.get("HIL_RT_PRIO") or default
    try:
        prio = int(value)
    except ValueError:
        raise ValueError(f"HIL_RT_PRIO must be 0..99, not {value!r}") from None
    if not 0 <= prio <= 99:
        raise ValueError(f"HIL_RT_PRIO must be 0..99, not {prio}")
    return prio


def start(name: str, args: list, out_dir: Path, tag: str | None = None, trace: bool = False) -> Program:
    """Starts ``name`` with ``args`` plus a ``--status`` file (and with ``trace``, a ``--trace``
    file: one JSON line per frame sent, which costs CPU time) in ``out_dir``, at the real-time
    priority of :func:`rt_priority` (``chrt -f``) when it is not 0."""
    tag = tag or name
    status, trace_path = out_dir / f"{tag}-status.json", out_dir / f"{tag}-trace.jsonl"
    stdout, stderr = out_dir / f"{tag}.out", out_dir / f"{tag}.err"
    cmd = [str(find_binary(name)), *map(str, args), "--status", str(status)]
    prio = rt_priority()
    if prio:
        chrt = shutil.which("chrt")
        if chrt is None:
            raise FileNotFoundError("chrt (util-linux) not found, needed for HIL_RT_PRIO")
        cmd = [chrt, "-f", str(prio), *cmd]
    if trace:
        cmd += ["--trace", str(trace_path)]
    (out_dir / f"{tag}.cmd").write_text(" ".join(cmd) + "\n")
    proc = subprocess.Popen(cmd, stdout=stdout.open("w"), stderr=stderr.open("w"),
                            stdin=subprocess.DEVNULL, env={**os.environ, "RUST_BACKTRACE": "1"})
    return Program(tag, proc, status, trace_path, stdout, stderr)


@dataclass
class Robot:
    """The firmware + servos pair on the two buses, with the model's grasp points."""

    firmware: Program
    servos: Program
    grasps: list = field(default_factory=list)

    def distances(self):
        """Distances (m) from the flange to every grasp point, from the servos' status."""
        st = self.servos.status_now()
        if not st:
            return None
        ee, p = st["ee"], st["object"]
        r = st["object_rotation"]  # column-major 3x3 (nalgebra)
        out = []
        for g in self.grasps:
            w = [p[i] + sum(r[j * 3 + i] * g[j] for j in range(3)) for i in range(3)]
            out.append(math.dist(ee, w))
        return out

    def wait_reach(self, tol=0.005, timeout=60.0):
        """Waits until the flange is within ``tol`` of a grasp point; returns (index, seconds)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            d = self.distances()
            if d and min(d) < tol:
                return d.index(min(d)), time.monotonic() - t0
            if not (self.firmware.alive() and self.servos.alive()):
                raise AssertionError(f"a program exited: firmware {self.firmware.proc.poll()}, "
                                     f"servos {self.servos.proc.poll()}")
            time.sleep(0.1)
        return None, time.monotonic() - t0

    def wait_firmware(self, pred, timeout=20.0):
        """Waits until ``pred(status)`` holds for the firmware's status; returns it (or None)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            st = self.firmware.status_now()
            if st and pred(st):
                return st
            time.sleep(0.05)
        return None

    def stop(self):
        fw = self.firmware.stop()
        sv = self.servos.stop()
        return fw, sv

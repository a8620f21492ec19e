"""The real programs on real kernel sockets: ``asvm-firmware`` and ``asvm-servos`` on vcan0/vcan1,
``asvm flash`` over the base bus, python-can as the harness and cantools with the project's DBC
as the independent decoder.

One flash directory with the built-in pitcher model (signed, flashed over the bus by
``asvm flash``) is made once per session; each test copies it, starts the two programs, acts on
the buses and checks both what the programs report (status JSON, exit statistics) and what the
bus carried (the candump log). The fault reactions are asserted with the protocol's timing (3
cycles, 5 ms, the next cycle) on a real kernel and in the VM on its instruction-counting clock
(``asvm_hil.timing()``); real-time figures are reported, and asserted only on a real kernel.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import statistics
import subprocess
import time
from pathlib import Path

import cantools
import can
import pytest

from asvm_hil import Robot, asvm, read_log, repo_root, start, timing

from conftest import NO_FEEDBACK, copy_back

T = timing()
pytestmark = pytest.mark.can_filters(NO_FEEDBACK)

DBC = repo_root() / "docs" / "asvm.dbc"
ARM_CMD, BASE_CMD, ESTOP, NMT = 0x010, 0x011, 0x000, 0x001
EMCY_CONTROLLER = 0x081
FEEDBACK_A3 = 0x193


@pytest.fixture(scope="session")
def db():
    return cantools.database.load_file(str(DBC))


@pytest.fixture(scope="session")
def model_kit(hil_config, can_interfaces):
    """The pitcher model, a key pair, and a flash directory holding the signed model (flashed
    over the bus with ``asvm flash`` into a firmware that started empty)."""
    d = (hil_config.work_dir or hil_config.results_dir) / "kit"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    model = d / "pitcher.asvm"
    if os.environ.get("HIL_MODEL"):  # made on the host by hil/run
        shutil.copyfile(os.environ["HIL_MODEL"], model)
    else:
        asvm("robot-model", "-o", model)
    asvm("keygen", "-o", d / "key")
    info = json.loads(asvm("inspect", model, "--json").stdout)
    grasps = [c["attractor"] for c in info["classes"]]
    flash = d / "flash"
    fw = start("asvm-firmware", ["--arm-bus", hil_config.arm_bus, "--base-bus", hil_config.base_bus,
                                 "--flash-dir", flash, "--trusted-key", d / "key.pub"], d, "firmware-empty")
    try:
        st = fw.status_now(wait_s=20)
        assert st and st["phase"] == "NoModel", st
        t0 = time.monotonic()
        r = asvm("flash", model, "--bus", hil_config.base_bus, "--key", d / "key",
                 "--ack-timeout-ms", T["ack_timeout_ms"], check=False, timeout=300)
        flash_s = time.monotonic() - t0
        (d / "flash.out").write_text(r.stdout + r.stderr)
        assert r.returncode == 0, r.stderr
        assert "activated" in r.stdout, r.stdout
        st = fw.status_now()
    finally:
        result = fw.stop()
    assert result and result["status"]["active_slot"] in ("A", "B"), result
    yield {"model": model, "key": d / "key", "pub": d / "key.pub", "flash": flash, "grasps": grasps,
           "flash_s": flash_s, "model_bytes": model.stat().st_size}
    copy_back(d, hil_config.results_dir / "kit")


def robot(kit, hil_config, out: Path, servo_args=(), fw_args=(), trace=False, watchdog_ms=None) -> Robot:
    flash = out / "flash"
    shutil.rmtree(flash, ignore_errors=True)
    shutil.copytree(kit["flash"], flash)
    fw = start("asvm-firmware", ["--arm-bus", hil_config.arm_bus, "--base-bus", hil_config.base_bus,
                                 "--flash-dir", flash, "--trusted-key", kit["pub"],
                                 "--stale-cycles", T["stale_cycles"], "--pose-timeout-ms", T["pose_timeout_ms"],
                                 "--feedback-lag", T["feedback_lag"],
                                 "--heartbeat-consumer-ms", T["heartbeat_consumer_ms"],
                                 *fw_args], out, "firmware", trace)
    sv = start("asvm-servos", ["--arm-bus", hil_config.arm_bus, "--base-bus", hil_config.base_bus,
                               "--watchdog-ms", watchdog_ms or T["watchdog_ms"],
                               "--heartbeat-consumer-ms", T["heartbeat_consumer_ms"], *servo_args], out, "servos", trace)
    return Robot(fw, sv, kit["grasps"])


def frames(log: Path):
    return read_log(log)


def test_flash_over_the_bus_then_the_closed_loop_reaches_a_grasp_point(
        model_kit, hil_config, result_dir, can_log, hil_metric):
    hil_metric("flash transfer (asvm flash, pitcher model)", model_kit["flash_s"], "s")
    hil_metric("flashed model size", model_kit["model_bytes"], "B")
    r = robot(model_kit, hil_config, result_dir, ["--seed", "3"])
    try:
        st = r.wait_firmware(lambda s: s["phase"] == "Running", timeout=30)
        assert st, f"never running: {r.firmware.status_now()}"
        reached, secs = r.wait_reach(timeout=150)
        assert reached is not None, f"no grasp point reached: distances {r.distances()}"
        hil_metric(f"reach time ({T['clock']} clock)", secs, "s")
    finally:
        fw, sv = r.stop()
    can_log.stop()
    assert fw and sv, "both programs print their statistics on exit"
    assert fw["status"]["fault"] is None, fw
    for name in ("latency_us", "period_us", "work_us"):
        for q in ("p50", "p99", "max"):
            hil_metric(f"firmware {name} {q}", fw[name][q], "µs")
    hil_metric("firmware ticks run", fw["ticks"], "")
    hil_metric("firmware late ticks", fw["late"], "")
    hil_metric("firmware missed ticks", fw["missed"], "")

    # Timing from the bus: the command frames' kernel timestamps.
    t_cmd = [m.timestamp for m in frames(can_log.path) if m.arbitration_id == ARM_CMD]
    periods = sorted((b - a) * 1e3 for a, b in zip(t_cmd, t_cmd[1:]))
    assert len(periods) > 500, f"only {len(periods)} command periods recorded"
    p50, p99, pmax = periods[len(periods) // 2], periods[int(len(periods) * 0.99)], periods[-1]
    over2 = sum(p > 2.0 for p in periods)
    hil_metric("ArmCommand period p50 (bus)", p50, "ms")
    hil_metric("ArmCommand period p99 (bus)", p99, "ms")
    hil_metric("ArmCommand period max (bus)", pmax, "ms")
    hil_metric("ArmCommand periods > 2 ms", over2, f"of {len(periods)}")
    mean_rate = (len(t_cmd) - 1) / (t_cmd[-1] - t_cmd[0])
    hil_metric("ArmCommand mean rate (bus)", mean_rate, "Hz")
    # A real kernel must keep the 1 kHz schedule. Under emulation these are the emulated
    # machine's figures (its clock: T["clock"]), reported with the host's load, not asserted.
    if T["clock"] == "host":
        assert 0.8 <= p50 <= 1.1, p50
        assert mean_rate > 900, mean_rate


@pytest.mark.can_filters(None)
def test_every_frame_decodes_with_the_dbc_and_matches_what_the_programs_sent(
        model_kit, hil_config, result_dir, can_log, db, hil_metric):
    """Every frame on the bus (all of them recorded here) decodes with cantools from the DBC, and
    its physical values are those the sending program says it sent (its ``--trace``)."""
    # Tracing every frame and recording all 12 000 frames/s overloads the emulated CPU, so the
    # programs may fall into a (correct) stale-feedback fault here; the frames they exchange are
    # what this test checks, in whatever phase.
    r = robot(model_kit, hil_config, result_dir, ["--seed", "3"], trace=True)
    try:
        st = r.wait_firmware(lambda s: s["stats"]["cycles"] > 500, timeout=30)
        assert st, f"the firmware did not run: {r.firmware.status_now()}"
        time.sleep(3.0)
    finally:
        r.stop()
    can_log.stop()
    traced = {}
    for p in (r.firmware.trace, r.servos.trace):
        for line in p.read_text().splitlines():
            rec = json.loads(line)
            traced.setdefault((rec["id"], rec["data"]), rec)
    checked, unmatched, names = 0, 0, set()
    for m in frames(can_log.path):
        msg = db.get_message_by_frame_id(m.arbitration_id)
        assert msg.is_fd and m.is_fd, hex(m.arbitration_id)
        decoded = msg.decode(bytes(m.data), decode_choices=False, scaling=True)
        rec = traced.get((m.arbitration_id, bytes(m.data).hex()))
        if rec is None:
            unmatched += 1  # sent after the trace was flushed at the stop
            continue
        assert rec["name"] == msg.name
        for sig, value in rec["signals"].items():
            scale = msg.get_signal_by_name(sig).scale
            assert abs(decoded[sig] - value) <= abs(scale) / 2 + 1e-12, (msg.name, sig, decoded[sig], value)
        checked += 1
        names.add(msg.name)
    hil_metric("frames decoded with the DBC and matched to the programs' traces", checked, "")
    hil_metric("message types seen", len(names), "")
    assert checked > 1000 and unmatched <= 0.01 * checked, (checked, unmatched)
    for required in ("ArmCommand", "BaseCommand", "FeedbackA1", "FeedbackYaw", "ObjectPose",
                     "HeartbeatController", "HeartbeatA1"):
        assert required in names, (required, sorted(names))


def test_object_moved_mid_reach_reaches_the_new_regions_grasp_point(model_kit, hil_config, result_dir, can_log):
    r = robot(model_kit, hil_config, result_dir, ["--scenario", "moved", "--seed", "2", "--event-ms", "1500"])
    try:
        reached, _ = r.wait_reach(timeout=150)
        st = r.servos.status_now()
        fw = r.firmware.status_now()
        assert reached is not None, f"distances {r.distances()}"
        # The object did move (by the scenario's 0.05, 0.2 m offset) before the reach, and the
        # grasp point reached is that of the region the controller is in after the move.
        assert abs(st["object"][1] - 0.4) < 1e-6, st["object"]
        assert fw["fault"] is None
        assert fw["winner"] == reached, (fw["winner"], reached)
    finally:
        r.stop()


def _running(r: Robot):
    st = r.wait_firmware(lambda s: s["phase"] == "Running", timeout=30)
    assert st, f"never running: {r.firmware.status_now()}"
    time.sleep(1.0)


@pytest.mark.can_filters(NO_FEEDBACK + [{"can_id": FEEDBACK_A3, "can_mask": 0x7FF}])
def test_servo_that_stops_answering_stops_every_joint_within_three_cycles(
        model_kit, hil_config, result_dir, can_log, db, hil_metric):
    r = robot(model_kit, hil_config, result_dir, ["--seed", "4", "--fail", "silent:A3@4000"])
    try:
        st = r.wait_firmware(lambda s: s["fault"] is not None, timeout=60)
        assert st and st["fault"] == "FeedbackStale", st
        time.sleep(1.0)
    finally:
        r.stop()
    can_log.stop()
    log = frames(can_log.path)
    last_a3 = max(i for i, m in enumerate(log) if m.arbitration_id == FEEDBACK_A3)
    emcy = next(i for i, m in enumerate(log) if m.arbitration_id == EMCY_CONTROLLER and m.channel == hil_config.arm_bus)
    e = db.decode_message(EMCY_CONTROLLER, bytes(log[emcy].data), decode_choices=False)
    assert e["ErrorCode"] == 0xFF01 and e["Detail"] == 1 << 2, e
    cmds_between = [m for m in log[last_a3:emcy] if m.arbitration_id == ARM_CMD]
    hil_metric(f"commands between the last A3 feedback and the EMCY (stale after {T['stale_cycles']})",
               len(cmds_between), "")
    # The stop starts with the command sent with the EMCY (same cycle), after the configured stale
    # count of cycles without A3: +1 for the command already on the bus when the last feedback
    # arrived, +1 if that feedback arrived while a cycle was running (read only by the next one).
    assert len(cmds_between) <= T["stale_cycles"] + 2, len(cmds_between)
    # From the EMCY on, every command's velocities scale down together and end at zero with
    # quick stop.
    after = [db.decode_message(ARM_CMD, bytes(m.data), decode_choices=False)
             for m in log[emcy:] if m.arbitration_id == ARM_CMD]
    assert after, "commands keep flowing after the fault"
    final = after[-1]
    assert all(final[f"A{i}_Velocity"] == 0 for i in range(1, 8)), final
    assert all(final[f"A{i}_Control"] == 0x2 for i in range(1, 8)), final


def test_killed_firmware_trips_every_drive_watchdog(model_kit, hil_config, result_dir, can_log, db, hil_metric):
    r = robot(model_kit, hil_config, result_dir, ["--seed", "5"])
    try:
        _running(r)
        r.firmware.proc.kill()
        r.firmware.proc.wait()
        time.sleep(1.5 + T["watchdog_ms"] / 1000)
        st = r.servos.status_now()
    finally:
        r.stop()
    can_log.stop()
    assert all(f == "CommandTimeout" for f in st["drive_fault"]), st["drive_fault"]
    log = frames(can_log.path)
    t_last = max(m.timestamp for m in log if m.arbitration_id == ARM_CMD)
    trips = {}
    for m in log:
        if 0x091 <= m.arbitration_id <= 0x0A3 and m.arbitration_id != EMCY_CONTROLLER:
            e = db.decode_message(m.arbitration_id, bytes(m.data), decode_choices=False)
            if e["ErrorCode"] == 0x8250:
                trips.setdefault(m.arbitration_id, m.timestamp)
    assert len(trips) == 10, sorted(hex(i) for i in trips)
    worst = max(trips.values()) - t_last
    hil_metric(f"drive watchdog trip after the last command (worst of 10, watchdog {T['watchdog_ms']} ms)",
               worst * 1e3, "ms")
    assert worst * 1e3 >= T["watchdog_ms"] * 0.9, worst  # not before the watchdog time
    assert worst * 1e3 < T["watchdog_ms"] + T["slack_ms"], worst  # the drives' 1 ms tick, EMCYs in turn


def test_estop_frame_stops_the_next_cycle(model_kit, hil_config, result_dir, can_log, db, bus_factory, hil_metric):
    r = robot(model_kit, hil_config, result_dir, ["--seed", "6"])
    try:
        _running(r)
        bus = bus_factory(hil_config.arm_bus)
        msg = db.get_message_by_name("EStop")
        bus.send(can.Message(arbitration_id=ESTOP, is_extended_id=False, is_fd=True, bitrate_switch=True,
                             data=msg.encode({"Action": 1, "Source": 0x7F})))
        st = r.wait_firmware(lambda s: s["fault"] is not None, timeout=10)
        assert st and "EStop" in str(st["fault"]), st
        time.sleep(0.5)
    finally:
        r.stop()
    can_log.stop()
    log = frames(can_log.path)
    i_stop = next(i for i, m in enumerate(log) if m.arbitration_id == ESTOP)
    i_emcy = next(i for i, m in enumerate(log)
                  if m.arbitration_id == EMCY_CONTROLLER and m.channel == hil_config.arm_bus and i > i_stop)
    n = sum(1 for m in log[i_stop:i_emcy] if m.arbitration_id == ARM_CMD)
    hil_metric("commands between the E-stop frame and the controller's EMCY", n, "")
    # The stop starts in the next cycle, the first that reads the frame; on the arm bus its EMCY
    # follows that cycle's command: 1 command in between if the frame arrived while the firmware
    # slept, 2 if it arrived while a cycle was running (between its read and its send).
    assert 1 <= n <= 2, n
    e = db.decode_message(EMCY_CONTROLLER, bytes(log[i_emcy].data), decode_choices=False)
    assert e["ErrorCode"] == 0x9000


def test_garbage_frames_are_counted_and_the_loop_is_unaffected(
        model_kit, hil_config, result_dir, can_log, bus_factory, hil_metric):
    r = robot(model_kit, hil_config, result_dir, ["--seed", "3"])
    try:
        _running(r)
        bus = bus_factory(hil_config.arm_bus)
        last_cmd = []
        for k in range(200):
            bus.send(can.Message(arbitration_id=0x345, is_extended_id=False, is_fd=True, data=bytes(8)))
            bus.send(can.Message(arbitration_id=0x192, is_extended_id=False, is_fd=True, data=bytes(5)))
            time.sleep(0.002)
        reached, _ = r.wait_reach(timeout=150)
        st = r.firmware.status_now()
    finally:
        r.stop()
    assert reached is not None
    assert st["fault"] is None
    s = st["stats"]
    hil_metric("garbage counted: unknown ids", s["rx_unknown_id"], "")
    hil_metric("garbage counted: bad lengths", s["rx_bad_length"], "")
    assert s["rx_unknown_id"] >= 150 and s["rx_bad_length"] >= 150, s


def test_link_down_is_a_fault_and_recovers_after_up_and_reset(
        model_kit, hil_config, result_dir, can_log, db, hil_metric):
    r = robot(model_kit, hil_config, result_dir, ["--seed", "3"])
    ip = shutil.which("ip") or "/sbin/ip"
    try:
        _running(r)
        subprocess.run([ip, "link", "set", hil_config.arm_bus, "down"], check=True)
        st = r.wait_firmware(lambda s: s["fault"] is not None, timeout=10)
        time.sleep(0.3)
        subprocess.run([ip, "link", "set", hil_config.arm_bus, "up"], check=True)
        assert st and "NetworkDown" in str(st["fault"]), st
        assert r.firmware.alive() and r.servos.alive(), "no crash"
        time.sleep(0.5)
        nmt = db.get_message_by_name("Nmt")
        for ch in hil_config.buses:
            with can.Bus(interface="socketcan", channel=ch, fd=True) as b:
                b.send(can.Message(arbitration_id=NMT, is_extended_id=False, is_fd=True, bitrate_switch=True,
                                   data=nmt.encode({"Command": 0x90, "Target": 0})))
        st = r.wait_firmware(lambda s: s["phase"] == "Running", timeout=20)
        assert st, f"no recovery: {r.firmware.status_now()}"
        # Running again: the drives are enabled and follow the commands (the flange moves).
        ee0 = r.servos.status_now()["ee"]
        time.sleep(2.0)
        sv = r.servos.status_now()
        assert all(s == "OperationEnabled" for s in sv["drive_state"]), sv["drive_state"]
        d = r.distances()
        assert math.dist(ee0, sv["ee"]) > 1e-3 or min(d) < 0.005, (ee0, sv["ee"], d)
        assert r.firmware.status_now()["fault"] is None
    finally:
        subprocess.run([ip, "link", "set", hil_config.arm_bus, "up"], check=False)
        r.stop()


@pytest.mark.parametrize("kind", ["unsigned", "corrupted", "truncated"])
def test_bad_flash_is_refused_and_the_old_model_keeps_running(
        model_kit, hil_config, result_dir, can_log, kind):
    r = robot(model_kit, hil_config, result_dir, ["--seed", "1"])
    try:
        _running(r)
        before = r.firmware.status_now()
        model = model_kit["model"].read_bytes()
        bad = result_dir / f"{kind}.asvm"
        if kind == "unsigned":
            bad.write_bytes(model)
            expect = "BadSignature"
        elif kind == "corrupted":
            signed = result_dir / "signed.asvm"
            asvm("sign", model_kit["model"], "--key", model_kit["key"], "-o", signed)
            data = bytearray(signed.read_bytes())
            data[len(data) // 2] ^= 0x40
            bad.write_bytes(bytes(data))
            expect = "BadSignature"
        else:
            signed = result_dir / "signed.asvm"
            asvm("sign", model_kit["model"], "--key", model_kit["key"], "-o", signed)
            bad.write_bytes(signed.read_bytes()[:-100])
            expect = "BadLength"
        res = asvm("flash", bad, "--bus", hil_config.base_bus, "--ack-timeout-ms", T["ack_timeout_ms"],
                   check=False, timeout=300)
        assert res.returncode != 0
        assert expect in res.stderr, res.stderr
        after = r.firmware.status_now()
        assert after["active_slot"] == before["active_slot"]
        assert after["phase"] == "Running" and after["fault"] is None, after
        assert after["stats"]["model_switches"] == 0
    finally:
        r.stop()


def test_flash_while_running_switches_at_a_cycle_boundary(model_kit, hil_config, result_dir, can_log, db, hil_metric):
    # The firmware checks a flashed model (CRC, SHA-512/Ed25519, decode into the standby bank) in
    # bounded slices between control steps and switches by a pointer flip at a cycle boundary, so
    # the drives keep the protocol's watchdog (T["watchdog_ms"]) through the whole flash, and no
    # command period near the switch may reach two cycles. (Before the sliced check, the checking
    # and the switching cycles took 5-7 ms of guest time under the icount clock: 5.3-6.1 ms
    # periods, with the drives' watchdog widened to 20 ms for this test.)
    r = robot(model_kit, hil_config, result_dir, ["--seed", "1"], watchdog_ms=T["watchdog_ms"])
    try:
        _running(r)
        before = r.firmware.status_now()
        res = asvm("flash", model_kit["model"], "--bus", hil_config.base_bus, "--key", model_kit["key"],
                   "--ack-timeout-ms", T["ack_timeout_ms"], check=False, timeout=300)
        assert res.returncode == 0, res.stderr
        after = r.firmware.status_now(wait_s=1)
        time.sleep(0.3)
        after = r.firmware.status_now()
        assert after["stats"]["model_switches"] == 1
        assert after["active_slot"] != before["active_slot"]
        assert after["phase"] == "Running" and after["fault"] is None
        reached, _ = r.wait_reach(timeout=150)
        assert reached is not None
    finally:
        fw, _ = r.stop()
    can_log.stop()
    # No missed cycle at the switch: around the FlashStatus that reports the activation, the
    # commands' Seq advances by one from frame to frame.
    log = read_log(can_log.path)
    status = db.get_message_by_name("FlashStatus")
    i_act = next(i for i, m in enumerate(log) if m.arbitration_id == status.frame_id
                 and status.decode(bytes(m.data), decode_choices=False)["Phase"] == 4)
    window = [m for m in log[max(0, i_act - 400):i_act + 400] if m.arbitration_id == ARM_CMD]
    seqs = [int.from_bytes(m.data[:2], "little") for m in window]
    gaps = [(b - a) % 65536 for a, b in zip(seqs, seqs[1:])]
    assert len(gaps) > 20 and all(g == 1 for g in gaps), sorted(set(gaps))
    periods = [(b.timestamp - a.timestamp) * 1e3 for a, b in zip(window, window[1:])]
    hil_metric("largest command period around the model switch", max(periods), "ms")
    # Guest time under icount is counted in executed instructions, so there the bound is exact;
    # on a real kernel's clock it is the drives' watchdog (a stall beyond it faults the run anyway).
    bound = 1.9 if T["clock"] == "icount" else T["watchdog_ms"]
    assert max(periods) < bound, f"largest command period near the switch {max(periods):.2f} ms >= {bound} ms"

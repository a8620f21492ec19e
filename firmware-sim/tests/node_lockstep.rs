//! The firmware node, the drive rig and the object tracker in lock step on the in-process buses
//! (simulated time, no sleeps): the closed loop reaches a grasp point, and every fault of
//! `docs/can-protocol.md` §6 gets its reaction within the stated number of cycles.

#[path = "../firmware/tests/ctl_common/mod.rs"]
mod ctl_common;
#[path = "../firmware/tests/flash_support/mod.rs"]
mod flash_support;
mod node_support;

use asvm_firmware::can::cia402::DriveState;
use asvm_firmware::can::codes::{FaultCode, NmtCommand};
use asvm_firmware::can::message::Message;
use asvm_firmware::can::msg::estop::{EStopAction, EStopRepr};
use asvm_firmware::can::msg::nmt::NmtRepr;
use asvm_firmware::can::{Bus, Joint, Node};
use asvm_firmware::controller::State;
use asvm_firmware::node::Phase;
use firmware_sim::plant::{ObjectSim, Scenario, SceneConfig};
use firmware_sim::DriveFaults;
use node_support::*;

fn static_start(seed: u64) -> asvm_firmware::robot::JointVector<f64> {
    start_q(seed, &ObjectSim::new(Scenario::Static, SceneConfig::default()))
}

fn reach(b: &mut Bench, max: u64) -> Option<u64> {
    b.run_until(max, |b| b.nearest_grasp(0.0).0 < 0.005)
}

/// Cycle index of the first command whose velocities are not those of the running DS, i.e. the
/// stop: (index into `commands()`, the commands).
fn controller_emcys(b: &Bench) -> Vec<(u64, FaultCode, u32)> {
    b.emcys()
        .into_iter()
        .filter(|(_, bus, e)| *bus == Bus::Arm && e.node == Node::Controller)
        .map(|(t, _, e)| (t, e.fault, e.detail))
        .collect()
}

/// Every command from index `from` on scales one reference command by one common factor
/// (within the 1e-4 quantisation), and the factors do not increase: the coordinated stop.
/// The factor is read off the fastest joint; each command is rounded to 1e-4 on the wire, so a
/// joint may differ from the common factor by 1e-4 plus the factor's own rounding error.
/// Returns the cycles until every command is zero.
fn assert_coordinated_stop(cmds: &[(u64, u16, [f64; 10], [u8; 10])], from: usize) -> usize {
    let reference = cmds[from - 1].2;
    let lead = (0..10).max_by(|&a, &b| reference[a].abs().total_cmp(&reference[b].abs())).unwrap();
    assert!(reference[lead].abs() > 0.01, "the robot was not moving: {reference:?}");
    let df = 1e-4 / reference[lead].abs();
    let mut last_f = 1.0;
    for (t, _, v, _) in &cmds[from..] {
        let f = v[lead] / reference[lead];
        for i in 0..10 {
            let expect = reference[i] * f;
            let tol = 1e-4 + reference[i].abs() * df;
            assert!((v[i] - expect).abs() <= tol, "t {t}: joint {i} {} vs common factor {f} ({expect})", v[i]);
        }
        assert!(f <= last_f + df, "t {t}: factor rose {last_f} → {f}");
        last_f = f.min(last_f);
    }
    let zero_at = cmds[from..].iter().position(|c| c.2.iter().all(|v| *v == 0.0)).expect("the stop ends at zero");
    // The ramp lasts 0.2 s, longer if a joint's acceleration limit needs it (ControlLoop docs).
    let accel = asvm_firmware::robot::RobotParams::<f64>::lwr4_omnirob().limits.acceleration;
    let need = (0..10).map(|i| reference[i].abs() / accel[i]).fold(0.2, f64::max);
    assert!(zero_at as f64 <= need * 1000.0 + 2.0, "ramp took {zero_at} cycles, limit {need} s");
    zero_at
}

#[test]
fn closed_loop_reaches_a_grasp_point() {
    for seed in [1, 2, 3] {
        let arm = TestBus::new();
        let base = TestBus::new();
        let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(seed));
        let n = reach(&mut b, 10_000);
        let d = b.nearest_grasp(0.0).0;
        assert!(n.is_some(), "seed {seed}: {d} m left, phase {:?}, fault {:?}", b.fw.phase(), b.fw.fault());
        assert_eq!(b.fw.fault(), None);
        // The drives went through the CiA 402 start-up and follow the commands.
        for j in Joint::ALL {
            assert_eq!(b.rig.drive_state(j), DriveState::OperationEnabled, "{j:?}");
        }
        // Every cycle sent one command per bus, Seq advancing by one.
        let cmds = b.commands();
        assert!(cmds.windows(2).all(|w| w[1].1 == w[0].1.wrapping_add(1)));
        eprintln!("seed {seed}: reached in {} cycles ({d:.4} m), {:?}", n.unwrap(), b.fw.stats());
    }
}

#[test]
fn without_a_model_nothing_moves() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_support::Flash::new(), Scenario::Static, static_start(1));
    let q0 = b.rig.servos.q;
    b.run(500);
    assert_eq!(b.fw.phase(), Phase::NoModel);
    assert!(b.commands().iter().all(|c| c.2.iter().all(|v| *v == 0.0)));
    assert_eq!(b.rig.servos.q, q0);
}

#[test]
fn stale_joint_stops_every_joint_within_three_cycles() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(2));
    b.run_to_running(300);
    let silent_from = b.now();
    b.rig.set_faults(DriveFaults { silent_mask: 1 << Joint::A3.index(), silent_from, ..Default::default() });
    let first_missing = b.commands().len(); // this cycle's command is the first one A3 ignores
    b.run(400);
    let cmds = b.commands();
    // The first command that is part of the stop ramp: the controller state left Running.
    let emcy = controller_emcys(&b);
    assert_eq!(emcy.len(), 1, "{emcy:?}");
    let (t_emcy, code, detail) = emcy[0];
    assert_eq!(code, FaultCode::FeedbackStale);
    assert_eq!(detail, 1 << Joint::A3.index());
    let stop_cycle = cmds.iter().position(|c| c.0 == t_emcy).unwrap();
    assert!(
        stop_cycle - first_missing <= 3,
        "stop began {} cycles after the first missing feedback",
        stop_cycle - first_missing
    );
    let zero_at = assert_coordinated_stop(&cmds, stop_cycle);
    eprintln!("stop ramp: {zero_at} cycles");
    let last = cmds.last().unwrap();
    assert!(last.3.iter().all(|cw| *cw == 0x2), "quick stop controlwords {:?}", last.3);
    assert_eq!(b.fw.controller_state(), State::Fault);
    assert_eq!(b.fw.fault(), Some(FaultCode::FeedbackStale));
}

#[test]
fn stuck_sequence_echo_is_stale_feedback() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(3));
    b.run_to_running(200);
    let from = b.commands().len();
    b.rig.set_faults(DriveFaults {
        stuck_seq_mask: 1 << Joint::Yaw.index(),
        stuck_from: b.now(),
        ..Default::default()
    });
    b.run(50);
    let emcy = controller_emcys(&b);
    assert_eq!(emcy.len(), 1, "{emcy:?}");
    assert_eq!((emcy[0].1, emcy[0].2), (FaultCode::FeedbackStale, 1 << Joint::Yaw.index()));
    let stop_cycle = b.commands().iter().position(|c| c.0 == emcy[0].0).unwrap();
    assert!(stop_cycle - from <= 4, "{} cycles", stop_cycle - from);
}

#[test]
fn killed_firmware_trips_every_drive_watchdog_within_its_timeout() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(4));
    b.run_to_running(300);
    let last_cmd_us = b.commands().last().unwrap().0;
    b.firmware_alive = false;
    b.run(20);
    let trips: Vec<_> = b.emcys().into_iter().filter(|(_, _, e)| e.fault == FaultCode::CommandTimeout).collect();
    assert_eq!(trips.len(), 10, "{trips:?}");
    for (t, _, e) in &trips {
        // Last command at t_last + 0.1 ms; the watchdog fires on the first tick more than 5 ms later.
        assert!(*t - last_cmd_us <= 6_000, "{:?} tripped {} µs after the last command", e.node, t - last_cmd_us);
    }
    for j in Joint::ALL {
        assert_eq!(b.rig.drive_fault(j), FaultCode::CommandTimeout);
        assert!(matches!(b.rig.drive_state(j), DriveState::FaultReactionActive | DriveState::Fault));
    }
    // The drives ramp to zero on their own.
    b.run(1000);
    assert!(b.rig.servos.qdot.iter().all(|v| v.abs() < 1e-3), "{:?}", b.rig.servos.qdot);
    assert!(Joint::ALL.iter().all(|j| b.rig.drive_state(*j) == DriveState::Fault));
}

#[test]
fn estop_stops_the_next_cycle_and_needs_release_and_reset() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(5));
    b.run_to_running(300);
    let estop = Message::EStop(EStopRepr::new(EStopAction::Engage, 0x7F).unwrap());
    b.host_send(Bus::Arm, &estop);
    b.host_send(Bus::Base, &estop);
    let sent_at = b.commands().len();
    b.run(400);
    let emcy = controller_emcys(&b);
    assert_eq!(emcy[0].1, FaultCode::EStop);
    let cmds = b.commands();
    let stop_cycle = cmds.iter().position(|c| c.0 == emcy[0].0).unwrap();
    assert_eq!(stop_cycle, sent_at, "the stop starts in the cycle after the frame");
    assert_coordinated_stop(&cmds, stop_cycle);
    assert!(Joint::ALL.iter().all(|j| b.rig.drive_fault(*j) == FaultCode::EStop));
    // A fault reset without release changes nothing.
    let reset = Message::Nmt(NmtRepr { command: NmtCommand::FaultReset, target: None });
    b.host_send(Bus::Arm, &reset);
    b.host_send(Bus::Base, &reset);
    b.run(50);
    assert_eq!(b.fw.fault(), Some(FaultCode::EStop));
    // Release + reset: the drives come back through the CiA 402 start-up and the reach resumes.
    let release = Message::EStop(EStopRepr::new(EStopAction::Release, 0x7F).unwrap());
    b.host_send(Bus::Arm, &release);
    b.host_send(Bus::Base, &release);
    b.run(5);
    b.host_send(Bus::Arm, &reset);
    b.host_send(Bus::Base, &reset);
    let n = reach(&mut b, 10_000);
    assert!(n.is_some(), "no recovery: {:?} {:?}", b.fw.phase(), b.fw.fault());
    assert!(controller_emcys(&b).iter().any(|e| e.1 == FaultCode::None), "no error-reset EMCY");
}

#[test]
fn garbage_is_counted_and_ignored() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(1));
    b.rig.set_faults(DriveFaults { garbage_every: 1, ..Default::default() });
    assert!(reach(&mut b, 10_000).is_some(), "{:?} {:?}", b.fw.phase(), b.fw.fault());
    let s = b.fw.stats();
    assert_eq!(b.fw.fault(), None);
    assert!(s.rx_unknown_id > 100 && s.rx_bad_length > 100 && s.rx_duplicate_feedback > 100, "{s:?}");
}

#[test]
fn network_down_is_a_fault_and_recovers_after_up_and_reset() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(2));
    b.run_to_running(300);
    arm.set_down(true);
    b.run(30);
    arm.set_down(false);
    assert_eq!(b.fw.fault(), Some(FaultCode::NetworkDown));
    b.run(300);
    // The drives tripped their watchdogs while the controller could not reach them.
    assert!(Joint::ARM.iter().all(|j| b.rig.drive_fault(*j) == FaultCode::CommandTimeout));
    let reset = Message::Nmt(NmtRepr { command: NmtCommand::FaultReset, target: None });
    b.host_send(Bus::Arm, &reset);
    b.host_send(Bus::Base, &reset);
    let n = reach(&mut b, 10_000);
    assert!(n.is_some(), "no recovery: {:?} {:?}", b.fw.phase(), b.fw.fault());
    assert!(b.fw.stats().tx_errors > 0);
}

#[test]
fn enobufs_is_a_transmit_overrun_fault() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(3));
    b.run_to_running(300);
    // A budget of 1 ns per window: every frame is refused with ENOBUFS.
    base.set_budget(Some(firmware_sim::Budget {
        rates: asvm_firmware::can::busload::BitRates::FD_1M_5M,
        window_ns: 1,
    }));
    b.run(5);
    assert_eq!(b.fw.fault(), Some(FaultCode::TxOverrun));
    assert_eq!(b.fw.controller_state(), State::Stopping);
}

#[test]
fn lost_object_pose_stops_the_reach() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(4));
    b.run_to_running(300);
    b.rig.set_tracker_lost(true);
    let from = b.commands().len();
    b.run(100);
    let emcy = controller_emcys(&b);
    assert_eq!(emcy[0].1, FaultCode::ObjectPoseLost);
    let stop_cycle = b.commands().iter().position(|c| c.0 == emcy[0].0).unwrap();
    // The tracker sends every 10 ms: the first invalid pose arrives within 10 cycles, and the
    // stop begins in the cycle that reads it.
    assert!(stop_cycle - from <= 11, "{} cycles", stop_cycle - from);
}

#[test]
fn drives_that_boot_after_the_firmware_are_started_by_their_heartbeat() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(1));
    b.rig_alive = false;
    b.run(300); // the firmware's NMT Start at boot is lost
    assert_eq!(b.fw.phase(), Phase::Enabling);
    b.rig_alive = true;
    assert!(reach(&mut b, 10_000).is_some(), "{:?} {:?}", b.fw.phase(), b.fw.fault());
    assert_eq!(b.fw.fault(), None);
}

#[test]
fn a_drive_heartbeat_lost_for_250_ms_is_a_fault() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(2));
    b.run_to_running(300);
    let from = b.now();
    b.rig.set_faults(DriveFaults {
        no_heartbeat_mask: 1 << Joint::A5.index(),
        no_heartbeat_from: from,
        ..Default::default()
    });
    b.run(500);
    let last_hb = b
        .log
        .iter()
        .filter(|s| matches!(s.msg, Some(Message::Heartbeat(h)) if h.node == Node::Drive(Joint::A5)))
        .map(|s| s.t_us)
        .max()
        .unwrap();
    let emcy = controller_emcys(&b);
    assert_eq!(emcy.len(), 1, "{emcy:?}");
    assert_eq!((emcy[0].1, emcy[0].2), (FaultCode::HeartbeatLost, 1 << Joint::A5.index()));
    let after = emcy[0].0 - last_hb;
    // Consumer time 250 ms: the first cycle more than 250 ms after the last heartbeat.
    assert!(after > 250_000 && after <= 252_000, "{after} µs after the last heartbeat");
    assert_eq!(b.fw.controller_state(), State::Fault);
}

#[test]
fn drives_in_pre_operational_lose_the_controller_heartbeat() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = Bench::new(&arm, &base, flash_with(&test_image(0.0)), Scenario::Static, static_start(3));
    b.run_to_running(100);
    // Pre-operational: the drives ignore the cyclic commands (no watchdog), then the controller dies.
    let preop = Message::Nmt(NmtRepr { command: NmtCommand::EnterPreOperational, target: None });
    b.host_send(Bus::Arm, &preop);
    b.host_send(Bus::Base, &preop);
    b.run(1);
    b.firmware_alive = false;
    let last_hb = b
        .log
        .iter()
        .filter(|s| matches!(s.msg, Some(Message::Heartbeat(h)) if h.node == Node::Controller))
        .map(|s| s.t_us)
        .max()
        .unwrap();
    b.run(400);
    let lost: Vec<_> = b.emcys().into_iter().filter(|(_, _, e)| e.fault == FaultCode::HeartbeatLost).collect();
    assert_eq!(lost.len(), 10, "{lost:?}");
    for (t, _, e) in &lost {
        let after = t - last_hb;
        // The bench logs frames at the cycle start; the drives saw the heartbeat 0.1 ms into its
        // cycle and check at 0.5 ms: the first check more than 250 ms later is in the cycle
        // 250 ms after.
        assert!((250_000..=252_000).contains(&after), "{:?}: {after} µs", e.node);
    }
    assert!(Joint::ALL.iter().all(|j| b.rig.drive_fault(*j) == FaultCode::HeartbeatLost));
}

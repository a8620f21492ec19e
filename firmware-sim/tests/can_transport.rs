//! The in-process bus and the fault injector: delivery to every other endpoint in order, counted
//! overflow, ENETDOWN, the bus-time budget (ENOBUFS), and a lock-step controller + 7 drives cycle
//! over the real protocol messages.

use asvm_firmware::can::busload::{frame_time_ns, layout, BitRates, FrameFormat, Stuffing};
use asvm_firmware::can::cia402::{DriveCommand, DriveState, StatusWord};
use asvm_firmware::can::codes::FaultCode;
use asvm_firmware::can::msg::command::{AxisCommand, CommandRepr};
use asvm_firmware::can::msg::feedback::{self, FeedbackRepr};
use asvm_firmware::can::units::{CmdVelocity, Effort, FbVelocity, Position};
use asvm_firmware::can::{decode_frame, encode, BusError, CanBus, CanFrame, Joint, Message};
use firmware_sim::{Budget, FaultConfig, FaultInjector, SimBus};

fn frame(id: u16, tag: u8) -> CanFrame {
    CanFrame::new_fd(id, &[tag; 12]).unwrap()
}

#[test]
fn every_other_endpoint_receives_every_frame_in_order() {
    let bus: SimBus<4, 16> = SimBus::new();
    let mut a = bus.attach().unwrap();
    let mut b = bus.attach().unwrap();
    let mut c = bus.attach().unwrap();
    a.transmit(&frame(0x10, 1)).unwrap();
    b.transmit(&frame(0x20, 2)).unwrap();
    a.transmit(&frame(0x30, 3)).unwrap();
    let drain = |e: &mut dyn CanBus| {
        let mut v = Vec::new();
        while let Some(f) = e.receive().unwrap() {
            v.push(f.id());
        }
        v
    };
    assert_eq!(drain(&mut a), vec![0x20]);
    assert_eq!(drain(&mut b), vec![0x10, 0x30]);
    assert_eq!(drain(&mut c), vec![0x10, 0x20, 0x30]);
    assert_eq!(bus.stats(0).unwrap().tx_frames, 2);
    assert_eq!(bus.stats(2).unwrap().rx_frames, 3);
    // a late joiner sees only later frames; the bus is full after NODES endpoints
    let mut d = bus.attach().unwrap();
    assert!(bus.attach().is_none());
    c.transmit(&frame(0x40, 4)).unwrap();
    assert_eq!(drain(&mut d), vec![0x40]);
}

#[test]
fn receive_queue_overflow_is_counted_and_reported_once() {
    let bus: SimBus<2, 4> = SimBus::new();
    let mut tx = bus.attach().unwrap();
    let mut rx = bus.attach().unwrap();
    for i in 0..6 {
        assert_eq!(tx.transmit(&frame(0x100 + i, i as u8)), Ok(()));
    }
    assert_eq!(rx.stats().rx_lost, 2);
    assert_eq!(bus.pending(1), 4);
    assert_eq!(rx.receive(), Err(BusError::Overrun));
    let ids: Vec<u16> = std::iter::from_fn(|| rx.receive().unwrap()).map(|f| f.id()).collect();
    assert_eq!(ids, vec![0x100, 0x101, 0x102, 0x103], "the oldest frames are kept");
    assert_eq!(rx.receive(), Ok(None));
}

#[test]
fn a_down_bus_fails_every_call_with_network_down() {
    let bus: SimBus<2, 4> = SimBus::new();
    let mut a = bus.attach().unwrap();
    let mut b = bus.attach().unwrap();
    bus.set_down(true);
    assert_eq!(a.transmit(&frame(1, 0)), Err(BusError::NetworkDown));
    assert_eq!(b.receive(), Err(BusError::NetworkDown));
    assert_eq!(a.stats().tx_refused, 1);
    bus.set_down(false);
    assert_eq!(a.transmit(&frame(1, 0)), Ok(()));
    assert_eq!(b.receive().unwrap().map(|f| f.id()), Some(1));
}

#[test]
fn bus_time_budget_refuses_frames_that_do_not_fit_with_enobufs() {
    let bus: SimBus<2, 64> = SimBus::new();
    bus.set_budget(Some(Budget { rates: BitRates::FD_1M_5M, window_ns: 1_000_000 }));
    let mut a = bus.attach().unwrap();
    let _b = bus.attach().unwrap();
    let big = CanFrame::new_fd(0x7C3, &[0xAA; 64]).unwrap();
    let t = frame_time_ns(FrameFormat::FdBrs, 64, BitRates::FD_1M_5M, Stuffing::WorstCase);
    assert_eq!(t, 168_800);
    let fits = (1_000_000 / t) as usize; // 5
    for _ in 0..fits {
        a.transmit(&big).unwrap();
    }
    assert_eq!(a.transmit(&big), Err(BusError::NoBuffers));
    assert_eq!(a.stats().tx_refused, 1);
    assert_eq!(bus.begin_window(), fits as u64 * t);
    a.transmit(&big).unwrap(); // a new window has room again
}

/// A minimal simulated drive: integrates the commanded velocity, answers every command.
struct Drive {
    joint: Joint,
    position: f64,
    last_seq: Option<u16>,
}

impl Drive {
    fn on_frame(&mut self, f: &CanFrame) -> Option<CanFrame> {
        let Ok(Message::ArmCommand(cmd)) = decode_frame(f) else {
            return None;
        };
        let axis = cmd.axis(self.joint)?;
        if let Some(last) = self.last_seq {
            let ahead = cmd.seq.wrapping_sub(last);
            if ahead == 0 || ahead > 0x7FFF {
                return None; // not advancing: ignored (and the watchdog is not refreshed)
            }
        }
        self.last_seq = Some(cmd.seq);
        let enabled = axis.control.command() == DriveCommand::EnableOperation;
        let v = if enabled { axis.velocity.to_si() } else { 0.0 };
        self.position += v * 1e-3;
        let fb = FeedbackRepr {
            joint: self.joint,
            position: Position::from_si(self.position).unwrap(),
            velocity: FbVelocity::from_si(v).unwrap(),
            effort: Effort::ZERO,
            status: StatusWord::new(
                if enabled { DriveState::OperationEnabled } else { DriveState::SwitchedOn },
                StatusWord::VOLTAGE_ENABLED | StatusWord::REMOTE,
            ),
            cmd_seq: cmd.seq as u8,
            fault: FaultCode::None,
        };
        Some(encode(&fb.into()))
    }
}

#[test]
fn lock_step_controller_and_seven_drives() {
    let bus: SimBus<8, 16> = SimBus::new();
    let mut controller = bus.attach().unwrap();
    let mut endpoints: Vec<_> = (0..7).map(|_| bus.attach().unwrap()).collect();
    let mut drives: Vec<Drive> =
        Joint::ARM.iter().map(|&joint| Drive { joint, position: 0.0, last_seq: None }).collect();

    let cycles = 100u16;
    let start = 0xFFC0u16; // wraps through 0 during the run
    let mut expected_bus_ns = None;
    for k in 0..cycles {
        let seq = start.wrapping_add(k);
        let axes = core::array::from_fn(|i| AxisCommand {
            velocity: CmdVelocity::from_si(0.1 * (i as f64 + 1.0)).unwrap(),
            control: DriveCommand::EnableOperation.controlword(),
        });
        controller.transmit(&encode(&CommandRepr::<7> { seq, axes }.into())).unwrap();
        for (ep, drive) in endpoints.iter_mut().zip(&mut drives) {
            while let Some(f) = ep.receive().unwrap() {
                if let Some(reply) = drive.on_frame(&f) {
                    ep.transmit(&reply).unwrap();
                }
            }
        }
        let mut seen = [false; 7];
        while let Some(f) = controller.receive().unwrap() {
            let Message::Feedback(fb) = decode_frame(&f).unwrap() else { panic!("{f:?}") };
            assert_eq!(f.id(), feedback::id_of(fb.joint));
            assert_eq!(fb.cmd_seq, seq as u8, "fresh feedback echoes this cycle's command");
            seen[fb.joint.slot()] = true;
        }
        assert_eq!(seen, [true; 7], "cycle {k}");
        // the simulated bus time of one cycle equals the layout's command + 7 feedback frames
        let used = bus.begin_window();
        let per_cycle = |f: &asvm_firmware::can::busload::Flow| {
            frame_time_ns(f.format, f.len, BitRates::FD_1M_5M, Stuffing::WorstCase) * u64::from(f.count)
        };
        let cyclic: u64 = layout::ARM_FLOWS.iter().filter(|f| f.per_second == 1000).map(per_cycle).sum();
        assert_eq!(used, cyclic);
        expected_bus_ns.get_or_insert(used);
    }
    for d in &drives {
        let v = 0.1 * (d.joint.slot() as f64 + 1.0);
        assert!((d.position - v * f64::from(cycles) * 1e-3).abs() < 1e-9, "{:?}", d.joint);
    }
    // a repeated (non-advancing) command is ignored by the drives
    let axes = [AxisCommand::default(); 7];
    let last = start.wrapping_add(cycles - 1);
    controller.transmit(&encode(&CommandRepr::<7> { seq: last, axes }.into())).unwrap();
    for (ep, drive) in endpoints.iter_mut().zip(&mut drives) {
        let f = ep.receive().unwrap().unwrap();
        assert!(drive.on_frame(&f).is_none());
    }
    println!("arm bus time per cycle (worst case): {} ns", expected_bus_ns.unwrap());
}

#[test]
fn fault_injector_is_deterministic_and_counts() {
    let run = |seed| {
        let bus: SimBus<2, 256> = SimBus::new();
        let a = bus.attach().unwrap();
        let b = bus.attach().unwrap();
        let cfg =
            FaultConfig { drop_tx_ppm: 100_000, enobufs_tx_ppm: 50_000, drop_rx_ppm: 100_000, corrupt_rx_ppm: 200_000 };
        let mut tx = FaultInjector::new(a, seed, cfg);
        let mut rx = FaultInjector::new(b, seed ^ 0x55, cfg);
        let mut refused = 0;
        for i in 0..200u16 {
            if tx.transmit(&frame(0x100 + (i % 16), i as u8)) == Err(BusError::NoBuffers) {
                refused += 1;
            }
        }
        let mut got = Vec::new();
        while let Some(f) = rx.receive().unwrap() {
            got.push(f);
        }
        let corrupted = got.iter().filter(|f| f.data().iter().any(|&x| x != f.data()[11])).count();
        (tx.stats(), rx.stats(), refused, got.len(), corrupted)
    };
    let (txs, rxs, refused, received, _) = run(7);
    assert_eq!(run(7), run(7), "same seed, same faults");
    assert_ne!(run(7).3, run(8).3, "another seed, other faults");
    assert_eq!(txs.tx_refused, refused);
    assert_eq!(200 - txs.tx_refused - txs.tx_dropped - rxs.rx_dropped, received as u64);
    assert!(txs.tx_dropped > 0 && txs.tx_refused > 0 && rxs.rx_dropped > 0 && rxs.rx_corrupted > 0);

    // always-corrupt: every received frame differs from the sent one in exactly one bit
    let bus: SimBus<2, 8> = SimBus::new();
    let mut a = bus.attach().unwrap();
    let mut rx = FaultInjector::new(
        bus.attach().unwrap(),
        1,
        FaultConfig { corrupt_rx_ppm: 1_000_000, ..FaultConfig::default() },
    );
    let sent = frame(0x193, 0x5A);
    a.transmit(&sent).unwrap();
    let got = rx.receive().unwrap().unwrap();
    let flipped: u32 = sent.data().iter().zip(got.data()).map(|(x, y)| (x ^ y).count_ones()).sum();
    assert_eq!(flipped, 1);
}

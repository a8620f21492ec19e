//! The lock-step bench of the `node_*` tests: the firmware node, the drive rig with the object
//! tracker, a flash host and a bus monitor on two in-process buses, in simulated time.
#![allow(dead_code)]

use asvm_firmware::can::message::{decode_frame, encode, Message};
use asvm_firmware::can::msg::emcy::EmcyRepr;
use asvm_firmware::can::{Bus, CanBus, CanFrame};
use asvm_firmware::controller::ControllerConfig;
use asvm_firmware::node::{Firmware, FirmwareConfig, ModelBank};
use asvm_firmware::robot::{forward_kinematics, IkConfig, JointVector, RobotParams};
use asvm_firmware::time::{Duration, Instant};
use firmware_sim::plant::{
    controller_params, random_start, ObjectSim, Scenario, SceneConfig, ServoConfig, Servos, SplitMix,
};
use firmware_sim::{DriveRig, RigConfig};
use firmware_sim::{Endpoint, SimBus};
use nalgebra::Vector3;

use crate::ctl_common::{self, TestModel, GRASPS};
use crate::flash_support::{self, sign, trusted, Flash, SLOT};

/// Endpoints per bus: firmware, rig, host, monitor.
pub type TestBus = SimBus<4, 512>;
/// The store type of the bench firmware (the firmware's standard profile).
pub type TestStore = flash_support::Store;
/// The bench firmware.
pub type TestFirmware = Firmware<
    Flash,
    { asvm_core::profile::MAX_CLASSES },
    { asvm_core::profile::MAX_CENTRES },
    { asvm_core::profile::MAX_COMPONENTS },
>;
/// The firmware's model type.
pub type FwModel = asvm_core::profile::Standard<f32, 3>;

/// The signed image of the hand-made test model (grasp points moved by `shift` along y).
pub fn test_image(shift: f32) -> Vec<u8> {
    let mut m = ctl_common::model();
    for c in m.classes.iter_mut() {
        c.attractor[1] += shift;
        let mut cs: Vec<_> = c.centres().to_vec();
        for x in cs.iter_mut() {
            x.x[1] += shift;
        }
        c.set_centres(&cs).unwrap();
    }
    let mut out = vec![0u8; TestModel::MAX_BYTES];
    let n = m.to_bytes(&mut out).unwrap();
    out.truncate(n);
    sign(&out)
}

/// A device that already holds `image`, activated.
pub fn flash_with(image: &[u8]) -> Flash {
    let mut scratch = vec![0u8; SLOT];
    let mut store = Box::new(TestStore::boot(Flash::new(), trusted(), &mut scratch, &mut *flash_support::standby()));
    let mut rx = asvm_firmware::flash::FlashReceiver::new();
    let st = flash_support::transfer(&mut store, &mut rx, image, &mut scratch);
    assert_eq!(st.reason, asvm_firmware::can::msg::flash::FlashReason::Ok, "{st:?}");
    store.into_flash()
}

/// One frame seen by the monitor: time (µs), bus, decoded message (None if it did not decode).
#[derive(Clone, Debug)]
pub struct Seen {
    pub t_us: u64,
    pub bus: Bus,
    pub frame: CanFrame,
    pub msg: Option<Message>,
}

/// The bench: everything but the buses (which the endpoints borrow).
pub struct Bench<'b> {
    pub fw: Box<TestFirmware>,
    pub bank_a: Box<FwModel>,
    pub bank_b: Box<FwModel>,
    pub active: Option<usize>,
    pub rig: DriveRig,
    pub scratch: Vec<u8>,
    pub fw_arm: Endpoint<'b, 4, 512>,
    pub fw_base: Endpoint<'b, 4, 512>,
    pub rig_arm: Endpoint<'b, 4, 512>,
    pub rig_base: Endpoint<'b, 4, 512>,
    pub host_base: Endpoint<'b, 4, 512>,
    pub host_arm: Endpoint<'b, 4, 512>,
    pub mon_arm: Endpoint<'b, 4, 512>,
    pub mon_base: Endpoint<'b, 4, 512>,
    pub log: Vec<Seen>,
    pub k: u64,
    /// Whether the firmware runs (false = killed).
    pub firmware_alive: bool,
    /// Whether the drives run (false = not powered yet: their frames are lost).
    pub rig_alive: bool,
}

/// The start of the bench runs: flange 0.3–0.5 m from the object, seeded.
pub fn start_q(seed: u64, object: &ObjectSim) -> JointVector<f64> {
    let params = RobotParams::<f64>::lwr4_omnirob();
    let mut rng = SplitMix(seed);
    random_start(&params, &mut rng, &object.position, object.scene.table_z, (0.3, 0.5), 0.6).expect("start")
}

impl<'b> Bench<'b> {
    /// Firmware booted from `flash`, rig at `q0`, object in `scenario`.
    pub fn new(arm: &'b TestBus, base: &'b TestBus, flash: Flash, scenario: Scenario, q0: JointVector<f64>) -> Self {
        let mut scratch = vec![0u8; SLOT];
        let mut bank_a = FwModel::boxed();
        let mut bank_b = FwModel::boxed();
        // Boot decodes the running model into `bank_a`; the firmware takes it as it is.
        let store = TestStore::boot(flash, trusted(), &mut scratch, &mut *bank_a);
        let booted = store.active_slot().map(|_| 0);
        let params = RobotParams::<f64>::lwr4_omnirob();
        let (fw, active) = {
            let mut bank = ModelBank::with_active(&mut bank_a, &mut bank_b, booted);
            let fw = Box::new(Firmware::new(
                FirmwareConfig::default(),
                controller_params(&params),
                IkConfig::lwr4_omnirob(),
                ControllerConfig::default(),
                store,
                &mut bank,
                &mut scratch,
            ));
            (fw, bank.active_index())
        };
        let scene = SceneConfig::default();
        let rig = DriveRig::new(
            RigConfig::default(),
            Servos::new(ServoConfig::default(), params, q0),
            ObjectSim::new(scenario, scene),
        );
        Bench {
            fw,
            bank_a,
            bank_b,
            active,
            rig,
            scratch,
            fw_arm: arm.attach().unwrap(),
            fw_base: base.attach().unwrap(),
            rig_arm: arm.attach().unwrap(),
            rig_base: base.attach().unwrap(),
            host_base: base.attach().unwrap(),
            host_arm: arm.attach().unwrap(),
            mon_arm: arm.attach().unwrap(),
            mon_base: base.attach().unwrap(),
            log: Vec::new(),
            k: 0,
            firmware_alive: true,
            rig_alive: true,
        }
    }

    /// The current time: cycle k starts at k ms.
    pub fn now(&self) -> Instant {
        Instant::from_millis(self.k)
    }

    /// One 1 ms cycle: firmware, drives answer, physics, monitor. Returns the frames the
    /// host endpoint on the base bus received this cycle.
    pub fn cycle(&mut self) -> Vec<Message> {
        let t = self.now();
        if self.firmware_alive {
            let mut bank = ModelBank::with_active(&mut self.bank_a, &mut self.bank_b, self.active);
            self.fw.cycle(t, &mut self.fw_arm, &mut self.fw_base, &mut bank, &mut self.scratch);
            self.active = bank.active_index();
        }
        if !self.rig_alive {
            while let Ok(Some(_)) = self.rig_arm.receive() {}
            while let Ok(Some(_)) = self.rig_base.receive() {}
        }
        // The firmware's frames are on the bus: the drives answer at once.
        while let Ok(Some(f)) = self.rig_arm.receive() {
            self.rig.on_frame(t + Duration::from_micros(100), Bus::Arm, &f, &mut self.rig_arm);
        }
        while let Ok(Some(f)) = self.rig_base.receive() {
            self.rig.on_frame(t + Duration::from_micros(100), Bus::Base, &f, &mut self.rig_base);
        }
        if self.rig_alive {
            self.rig.tick(t + Duration::from_micros(500), &mut self.rig_arm, &mut self.rig_base);
        }
        let mut host = Vec::new();
        while let Ok(Some(f)) = self.host_base.receive() {
            if let Ok(m) = decode_frame(&f) {
                host.push(m);
            }
        }
        while let Ok(Some(_)) = self.host_arm.receive() {}
        for (bus, ep) in [(Bus::Arm, &mut self.mon_arm), (Bus::Base, &mut self.mon_base)] {
            while let Ok(Some(f)) = ep.receive() {
                self.log.push(Seen { t_us: t.as_micros(), bus, frame: f, msg: decode_frame(&f).ok() });
            }
        }
        self.k += 1;
        host
    }

    /// Sends `msg` from the host side on `bus`.
    pub fn host_send(&mut self, bus: Bus, msg: &Message) {
        let f = encode(msg);
        let ep = if bus == Bus::Arm { &mut self.host_arm } else { &mut self.host_base };
        ep.transmit(&f).unwrap();
    }

    /// Runs `n` cycles.
    pub fn run(&mut self, n: u64) {
        for _ in 0..n {
            self.cycle();
        }
    }

    /// Runs until `pred` holds (checked after each cycle) or `max` cycles; returns the cycles run
    /// or None.
    pub fn run_until(&mut self, max: u64, mut pred: impl FnMut(&Self) -> bool) -> Option<u64> {
        for i in 0..max {
            self.cycle();
            if pred(self) {
                return Some(i + 1);
            }
        }
        None
    }

    /// The flange's distance to the nearest grasp point (world) and that grasp's index, with the
    /// grasp points of the model shifted by `shift` along the object's y.
    pub fn nearest_grasp(&self, shift: f32) -> (f64, usize) {
        let params = RobotParams::<f64>::lwr4_omnirob();
        let ee = forward_kinematics(&params, &self.rig.servos.q).position;
        let mut best = (f64::INFINITY, 0);
        for (m, g) in GRASPS.iter().enumerate() {
            let p = Vector3::new(g[0] as f64, (g[1] + shift) as f64, g[2] as f64);
            let d = (ee - self.rig.object.to_world(&p)).norm();
            if d < best.0 {
                best = (d, m);
            }
        }
        best
    }

    /// Every EMCY seen, with time and bus.
    pub fn emcys(&self) -> Vec<(u64, Bus, EmcyRepr)> {
        self.log
            .iter()
            .filter_map(|s| match s.msg {
                Some(Message::Emcy(e)) => Some((s.t_us, s.bus, e)),
                _ => None,
            })
            .collect()
    }

    /// The arm and base velocity commands of every cycle, in joint order, with their `Seq`.
    pub fn commands(&self) -> Vec<(u64, u16, [f64; 10], [u8; 10])> {
        let mut out: Vec<(u64, u16, [f64; 10], [u8; 10])> = Vec::new();
        for s in &self.log {
            match s.msg {
                Some(Message::ArmCommand(c)) => {
                    let mut v = [0.0; 10];
                    let mut cw = [0u8; 10];
                    for i in 0..7 {
                        v[i] = c.axes[i].velocity.to_si();
                        cw[i] = c.axes[i].control.bits();
                    }
                    out.push((s.t_us, c.seq, v, cw));
                }
                Some(Message::BaseCommand(c)) => {
                    if let Some(last) = out.last_mut().filter(|l| l.1 == c.seq) {
                        for i in 0..3 {
                            last.2[7 + i] = c.axes[i].velocity.to_si();
                            last.3[7 + i] = c.axes[i].control.bits();
                        }
                    }
                }
                _ => {}
            }
        }
        out
    }
}

impl Bench<'_> {
    /// Runs until the controller is running and the flange is moving (after `settle` more
    /// cycles); panics if it never starts.
    pub fn run_to_running(&mut self, settle: u64) {
        let n = self.run_until(200, |b| b.fw.controller_state() == asvm_firmware::controller::State::Running);
        assert!(n.is_some(), "never started: phase {:?} fault {:?}", self.fw.phase(), self.fw.fault());
        self.run(settle);
        assert_eq!(self.fw.controller_state(), asvm_firmware::controller::State::Running);
    }

    /// Sends `image` with the flash host, lock-step, while the loop runs; returns the outcome and
    /// the cycles it took (gives up after `max` cycles).
    pub fn flash(
        &mut self,
        image: &[u8],
        action: asvm_firmware::can::msg::flash::FlashAction,
        stop_after_frames: Option<u32>,
        max: u64,
    ) -> (Option<asvm_firmware::node::FlashOutcome>, u64) {
        use asvm_firmware::node::{FlashSender, SenderStep};
        let mut sender = FlashSender::new(image, action);
        let mut status = None;
        for i in 0..max {
            match sender.step(self.now(), status.as_ref()) {
                SenderStep::Send(m) => {
                    if stop_after_frames.is_some_and(|n| sender.stats().frames > n) {
                        // The host dies mid-transfer: nothing more is sent.
                    } else {
                        self.host_send(Bus::Base, &m);
                    }
                }
                SenderStep::Wait => {}
                SenderStep::Done(o) => return (Some(o), i),
            }
            status = None;
            for m in self.cycle() {
                if let Message::FlashStatus(s) = m {
                    status = Some(s);
                }
            }
        }
        (None, max)
    }
}

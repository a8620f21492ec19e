//! The firmware as one CAN node: what `asvm-firmware` runs at 1 kHz and a microcontroller would.
//!
//! [`Firmware::cycle`] is one control cycle (`docs/can-protocol.md` §5-7):
//! 1. at the cycle boundary, switch to a verified model waiting for activation: one metadata
//!    write, and the standby half of the [`ModelBank`], into which the verification decoded the
//!    model, becomes the active one;
//! 2. drain both buses: feedback (fresh if its `CmdSeq` echoes the last command), drive EMCY,
//!    object pose, E-stop, NMT addressed to the controller, flash frames; frames that do not
//!    decode are counted by kind and ignored;
//! 3. the flash session's timeout ([`FlashReceiver::poll`]); a flash frame received is held for
//!    step 7 (one at a time: another one in the meantime is dropped, and the host resends it);
//! 4. the faults of §6: stale feedback (3 cycles), a drive fault, E-stop, a stale or invalid object
//!    pose while running, ENOBUFS / ENETDOWN: coordinated stop of every joint, FAULT latched,
//!    EMCY with the code and detail; NMT fault reset clears it once the cause is gone;
//! 5. the controller step ([`ControlLoop`]) with the active model; the drives are brought to
//!    Operation enabled through the controlwords first;
//! 6. `ArmCommand` and `BaseCommand` with the next `Seq`, heartbeats every 100 ms;
//! 7. after the commands are out, the flash work: the held flash frame (its status goes out), or
//!    else a slice of the verification of a received image ([`FlashReceiver::work`], at most
//!    [`FirmwareConfig::flash_budget`] work units: read-back and CRC, SHA-512 and Ed25519, the
//!    model decoded into the standby half of the bank); only in a cycle with no other extra work
//!    (no heartbeat sent, no frame received beyond the feedback and the pose), or after
//!    [`FLASH_MAX_WAIT`] cycles of waiting, so that a flash adds to no cycle that is already long.
//!
//! Time is the `now` argument (an [`Instant`]), the buses and the flash are arguments or owned
//! values: nothing here reads a clock, sleeps or allocates.

use asvm_core::{Budget, Model};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use crate::can::cia402::{ControlWord, DriveCommand, DriveState};
use crate::can::codes::{ErrorRegister, FaultCode, NmtCommand, NmtState};
use crate::can::message::{decode_frame, encode, Message};
use crate::can::msg::command::{ArmCommandRepr, BaseCommandRepr};
use crate::can::msg::emcy::EmcyRepr;
use crate::can::msg::estop::EStopAction;
use crate::can::msg::feedback::FeedbackRepr;
use crate::can::msg::flash::FlashReason;
use crate::can::msg::heartbeat::HeartbeatRepr;
use crate::can::msg::nmt::NmtRepr;
use crate::can::units::{CmdVelocity, PoseCoord, QuatComponent};
use crate::can::{Bus, BusError, CanBus, DecodeError, Joint, Node};
use crate::controller::{ControlLoop, ControllerConfig, FaultReason, JointFeedback, ObjectPose, Real, State};
use crate::flash::{FlashReceiver, FlashStorage, ModelStore, Profile};
use crate::robot::{IkConfig, JointVector, RobotParams, DOF};
use crate::time::{Duration, Instant};

use super::send;

/// An NMT fault reset stays pending this many cycles, waiting for its cause to be gone.
pub const RESET_WINDOW_CYCLES: u16 = 100;

/// Most cycles pending flash work (a received flash frame, a slice of the check) waits for a
/// cycle with no other extra work before it runs in any cycle.
pub const FLASH_MAX_WAIT: u8 = 4;

/// Settings of the firmware node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirmwareConfig {
    /// Start the controller by itself once the drives are enabled, a model runs and the object
    /// pose is known (default true); otherwise an NMT `Start` addressed to the controller does.
    pub autostart: bool,
    /// The object pose is stale after this long (default 50 ms).
    pub pose_timeout: Duration,
    /// Heartbeat period (default 100 ms).
    pub heartbeat_period: Duration,
    /// Heartbeat consumer time (default 250 ms): a drive whose heartbeat was seen once and is
    /// older than this is `HeartbeatLost` (coordinated stop, FAULT).
    pub heartbeat_consumer: Duration,
    /// Most frames read per bus and cycle (default 256); the rest wait for the next cycle. A
    /// bound on the cycle's work under a flood; it must exceed what a cycle normally brings.
    pub max_rx_per_cycle: usize,
    /// Feedback echoing one of the last `1 + feedback_lag` commands counts as fresh (default 0:
    /// only the last command's, as the protocol says). Only for links slower than the protocol's
    /// timing, e.g. an emulated machine.
    pub feedback_lag: u8,
    /// Work units per cycle for the check of a flashed image ([`Budget`]: about one Cortex-M4F
    /// instruction each; default 4,000: on the emulated M4 the flash then adds at most ~4,500
    /// instructions to a cycle, see BENCHMARKS.md). A 25 kB image takes about 2 s to check, the
    /// largest standard-profile image about 12 s.
    pub flash_budget: u32,
}

impl Default for FirmwareConfig {
    fn default() -> Self {
        Self {
            autostart: true,
            pose_timeout: Duration::from_millis(50),
            heartbeat_period: Duration::from_millis(100),
            heartbeat_consumer: Duration::from_millis(250),
            max_rx_per_cycle: 256,
            feedback_lag: 0,
            flash_budget: 4_000,
        }
    }
}

/// Counters, for the cycle statistics the program prints and the tests check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FirmwareStats {
    /// Cycles run.
    pub cycles: u64,
    /// Frames received (both buses).
    pub rx_frames: u64,
    /// Frames with an identifier of no protocol message.
    pub rx_unknown_id: u64,
    /// Frames of a known message with the wrong length.
    pub rx_bad_length: u64,
    /// Other frames that did not decode (range, reserved bits).
    pub rx_bad_contents: u64,
    /// Feedback frames whose `CmdSeq` did not echo the last command (late or repeated).
    pub rx_stale_feedback: u64,
    /// Valid messages the firmware does not act on: drive EMCY (the feedback carries the fault
    /// every cycle), heartbeats of nodes that are not this bus's drives, other nodes' traffic,
    /// messages on the wrong bus. (A drive's heartbeat is used: the consumer timeout, NMT start.)
    pub rx_ignored: u64,
    /// Feedback frames repeating one already received this cycle (a repeated sequence number).
    pub rx_duplicate_feedback: u64,
    /// Receive overruns reported by the transport.
    pub rx_overruns: u64,
    /// Transmit errors.
    pub tx_errors: u32,
    /// Frames sent.
    pub tx_frames: u64,
    /// EMCY frames sent.
    pub emcy_sent: u32,
    /// Flash frames handled.
    pub flash_frames: u64,
    /// Flash frames dropped because one was already handled in the cycle.
    pub flash_deferred: u64,
    /// Model switches at a cycle boundary.
    pub model_switches: u32,
}

/// Where the node is in its start-up and operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// No valid model in flash: the robot must not move; the drives are held disabled.
    NoModel,
    /// Bringing the drives to Operation enabled, waiting for every drive and the object pose.
    Enabling,
    /// Drives enabled, controller idle (not started).
    Ready,
    /// The controller follows the model (or ramps down in its coordinated stop).
    Running,
    /// A fault is latched; commands are zero and quick stop until NMT fault reset.
    Fault,
}

/// The two model buffers: the active one the controller runs, and the standby one a flashed model
/// is decoded into before the switch. Borrowed so that the edge decides where they live (`Box` on
/// Linux, a `static` on a microcontroller).
pub struct ModelBank<'a, const M: usize, const S: usize, const K: usize> {
    slots: [&'a mut Model<Real, 3, M, S, K>; 2],
    active: Option<usize>,
}

impl<'a, const M: usize, const S: usize, const K: usize> ModelBank<'a, M, S, K> {
    /// Two buffers, none active.
    pub fn new(a: &'a mut Model<Real, 3, M, S, K>, b: &'a mut Model<Real, 3, M, S, K>) -> Self {
        Self { slots: [a, b], active: None }
    }

    /// Two buffers of which `active` (0 or 1) holds the running model: the bank of the previous
    /// cycle, rebuilt from its parts (see [`ModelBank::active_index`]).
    pub fn with_active(
        a: &'a mut Model<Real, 3, M, S, K>,
        b: &'a mut Model<Real, 3, M, S, K>,
        active: Option<usize>,
    ) -> Self {
        Self { slots: [a, b], active: active.filter(|i| *i < 2) }
    }

    /// Which buffer is active.
    #[must_use]
    pub fn active_index(&self) -> Option<usize> {
        self.active
    }

    /// The active model.
    #[must_use]
    pub fn active(&self) -> Option<&Model<Real, 3, M, S, K>> {
        self.active.map(|i| &*self.slots[i])
    }

    fn standby_index(&self) -> usize {
        match self.active {
            Some(i) => 1 - i,
            None => 0,
        }
    }

    /// The standby buffer (the one not running), where a flashed model is decoded.
    pub fn standby_mut(&mut self) -> &mut Model<Real, 3, M, S, K> {
        let i = self.standby_index();
        self.slots[i]
    }

    /// Makes the standby buffer the active one (the switch: nothing is copied or decoded).
    pub fn activate_standby(&mut self) {
        self.active = Some(self.standby_index());
    }

    /// Decodes `file` into the standby buffer ([`Model::read_into`]) and makes it active.
    ///
    /// # Errors
    /// Any [`asvm_core::FormatError`]; the active model is kept.
    pub fn load(&mut self, file: &[u8]) -> Result<(), asvm_core::FormatError> {
        self.standby_mut().read_into(file)?;
        self.activate_standby();
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct JointIn {
    feedback: Option<FeedbackRepr>,
    fresh: bool,
    faulted: bool,
}

/// The firmware node over flash `F`, for models with capacities `M`, `S`, `K`.
pub struct Firmware<F: FlashStorage, const M: usize, const S: usize, const K: usize> {
    config: FirmwareConfig,
    ctl: ControlLoop,
    store: ModelStore<F, Profile<Real, 3, M, S, K>>,
    flash_rx: FlashReceiver,
    stats: FirmwareStats,
    /// The `now` of the first cycle: the node's own clock (controller, heartbeats, flash) counts
    /// from it.
    start: Option<Instant>,
    seq: u16,
    sent_any: bool,
    joints: [JointIn; DOF],
    pose: Option<(ObjectPose, Instant)>,
    pose_valid: bool,
    estop: bool,
    estop_released: bool,
    /// The latched fault (its detail went out with its EMCY).
    latched: Option<FaultCode>,
    start_request: bool,
    stop_request: bool,
    /// Cycles left in which an NMT fault reset still applies (it waits up to
    /// [`RESET_WINDOW_CYCLES`] for the cause to be gone, e.g. the drives' first fresh answers).
    reset_request: u16,
    emcy_counter: u8,
    hb_counter: u8,
    /// When the next heartbeat is due (the node's clock).
    next_hb: Instant,
    transport_ok: bool,
    tx_failed: bool,
    has_model: bool,
    now: Instant,
    flash_pending: Option<Message>,
    /// Cycles the pending flash work has waited for a quiet cycle (step 7).
    flash_waited: u8,
    /// A frame other than feedback, the object pose or a flash frame was received this cycle.
    extra_rx: bool,
    last_winner: Option<usize>,
    /// Drives whose heartbeat says boot-up or pre-operational: they get an NMT Start.
    nmt_start_mask: u16,
    /// When each drive's heartbeat was last seen (the caller's clock).
    drive_hb: [Option<Instant>; DOF],
}

fn joint_mask(mask_of: impl Fn(usize) -> bool) -> u32 {
    (0..DOF).filter(|&i| mask_of(i)).fold(0, |m, i| m | (1 << i))
}

impl<F: FlashStorage, const M: usize, const S: usize, const K: usize> Firmware<F, M, S, K> {
    /// The node after boot: `store` from [`ModelStore::boot`]. If the bank has no active model
    /// and the store has one, the bank gets it (decoded from the store with `scratch` holding a
    /// whole image); a bank whose active buffer already holds the store's model (the one
    /// [`ModelStore::boot`] decoded into) is taken as it is.
    pub fn new(
        config: FirmwareConfig,
        params: RobotParams<Real>,
        ik: IkConfig<Real>,
        ctl_config: ControllerConfig,
        mut store: ModelStore<F, Profile<Real, 3, M, S, K>>,
        bank: &mut ModelBank<'_, M, S, K>,
        scratch: &mut [u8],
    ) -> Self {
        let mut latched = None;
        if bank.active().is_none() {
            if let Some(file) = store.active_model_file(scratch) {
                if bank.load(file).is_err() {
                    latched = Some(FaultCode::ModelFault);
                }
            }
        }
        Self {
            config,
            ctl: ControlLoop::new(params, ik, ctl_config),
            store,
            flash_rx: FlashReceiver::new(),
            stats: FirmwareStats::default(),
            start: None,
            seq: 0,
            sent_any: false,
            joints: [JointIn { feedback: None, fresh: false, faulted: false }; DOF],
            pose: None,
            pose_valid: false,
            estop: false,
            estop_released: false,
            latched,
            start_request: false,
            stop_request: false,
            reset_request: 0,
            emcy_counter: 0,
            hb_counter: 0,
            next_hb: Instant::ZERO,
            transport_ok: true,
            tx_failed: false,
            has_model: bank.active().is_some(),
            now: Instant::ZERO,
            flash_pending: None,
            flash_waited: 0,
            extra_rx: false,
            last_winner: None,
            nmt_start_mask: 0,
            drive_hb: [None; DOF],
        }
    }

    /// Counters.
    #[must_use]
    pub fn stats(&self) -> FirmwareStats {
        self.stats
    }

    /// The controller's state.
    #[must_use]
    pub fn controller_state(&self) -> State {
        self.ctl.state()
    }

    /// The latched fault code, if any.
    #[must_use]
    pub fn fault(&self) -> Option<FaultCode> {
        self.latched
    }

    /// The winning class of the last running cycle.
    #[must_use]
    pub fn winner(&self) -> Option<usize> {
        self.last_winner
    }

    /// The sequence number of the last command sent.
    #[must_use]
    pub fn seq(&self) -> u16 {
        self.seq
    }

    /// Where a model flash is (Idle, Receiving, Verifying, Verified, Activated).
    #[must_use]
    pub fn flash_phase(&self) -> crate::can::msg::flash::FlashPhase {
        self.flash_rx.phase()
    }

    /// The model store (active slot, metadata).
    pub fn store(&self) -> &ModelStore<F, Profile<Real, 3, M, S, K>> {
        &self.store
    }

    /// The store, for the edge (e.g. to hand the flash back on shutdown).
    pub fn into_store(self) -> ModelStore<F, Profile<Real, 3, M, S, K>> {
        self.store
    }

    /// The node's phase.
    #[must_use]
    pub fn phase(&self) -> Phase {
        if self.latched.is_some() || self.ctl.state() == State::Fault {
            Phase::Fault
        } else if !self.has_model {
            Phase::NoModel
        } else if matches!(self.ctl.state(), State::Running | State::Stopping) {
            Phase::Running
        } else if self.drives_enabled() {
            Phase::Ready
        } else {
            Phase::Enabling
        }
    }

    fn drives_enabled(&self) -> bool {
        self.joints.iter().all(|j| {
            j.feedback.is_some_and(|f| f.status.state() == DriveState::OperationEnabled && f.fault == FaultCode::None)
        })
    }

    /// The controller's next EMCY (`FaultCode::None` = error reset).
    fn next_emcy(&mut self, fault: FaultCode, detail: u32) -> EmcyRepr {
        self.emcy_counter = self.emcy_counter.wrapping_add(1);
        EmcyRepr {
            node: Node::Controller,
            fault,
            error_register: fault.error_register(),
            counter: self.emcy_counter,
            detail,
        }
    }

    /// Latches `code` unless a fault is latched already; returns the EMCY of the transition.
    fn record(&mut self, code: FaultCode, detail: u32) -> Option<EmcyRepr> {
        if self.latched.is_some() {
            return None;
        }
        self.latched = Some(code);
        Some(self.next_emcy(code, detail))
    }

    /// A fault found by the node: the controller's coordinated stop, and the latch.
    fn latch(&mut self, code: FaultCode, detail: u32, ctl_now: Instant, reason: FaultReason) -> Option<EmcyRepr> {
        self.ctl.fault_stop(ctl_now, reason);
        self.record(code, detail)
    }

    /// One control cycle at `now` (any monotonic clock, e.g. a 1 kHz timer's count in µs: the
    /// same clock on every call) on the two buses, with the models in `bank` and `scratch` (a
    /// whole image) for the flash checks. Both must be the same on every cycle: a flashed image
    /// is checked in `scratch` and decoded into the bank's standby buffer over many cycles.
    pub fn cycle<A: CanBus + ?Sized, B: CanBus + ?Sized>(
        &mut self,
        now: Instant,
        arm: &mut A,
        base: &mut B,
        bank: &mut ModelBank<'_, M, S, K>,
        scratch: &mut [u8],
    ) {
        let t0 = *self.start.get_or_insert(now);
        // The node's clock: time since the first cycle.
        let rel = Instant::ZERO + now.saturating_duration_since(t0);
        // The controller's clock starts at one cycle so that the first step is "after" nothing.
        let ctl_now = rel + self.ctl.config().period;
        self.now = now;
        self.stats.cycles += 1;
        let tx_failed_before = core::mem::replace(&mut self.tx_failed, false);
        let mut emcy: Option<EmcyRepr> = None;

        // 1. Model switch at the cycle boundary: the verification decoded the model into the
        // standby buffer; one metadata write, then the buffers trade places.
        if self.flash_rx.activation_pending() {
            if let Some(status) = self.flash_rx.activate(&mut self.store) {
                if status.reason == FlashReason::Ok {
                    bank.activate_standby();
                    self.stats.model_switches += 1;
                }
                self.transmit(base, Bus::Base, &Message::FlashStatus(status), ctl_now, &mut emcy);
            }
        }

        // 2. Receive.
        self.extra_rx = false;
        for j in &mut self.joints {
            j.fresh = false;
        }
        let expected = self.seq as u8;
        self.receive(arm, Bus::Arm, expected, ctl_now, &mut emcy);
        self.receive(base, Bus::Base, expected, ctl_now, &mut emcy);

        // 3. Flash: the session timeout (a received flash frame waits for step 7).
        if let Some(status) = self.flash_rx.poll(&self.store, rel) {
            self.transmit(base, Bus::Base, &Message::FlashStatus(status), ctl_now, &mut emcy);
        }

        // 4. Faults and requests.
        let online = self.joints.iter().all(|j| j.feedback.is_some());
        if self.estop {
            emcy = emcy.or(self.latch(FaultCode::EStop, 0, ctl_now, FaultReason::EStop));
        }
        let newly_faulted = joint_mask(|i| self.joints[i].faulted);
        if newly_faulted != 0 {
            let first = (0..DOF).find(|&i| newly_faulted & (1 << i) != 0).unwrap_or(0);
            let code = self.joints[first].feedback.map_or(FaultCode::Generic, |f| f.fault);
            let code = if code == FaultCode::None { FaultCode::Generic } else { code };
            emcy = emcy.or(self.latch(code, newly_faulted, ctl_now, FaultReason::DriveFault(first)));
            for j in &mut self.joints {
                j.faulted = false;
            }
        }
        let lost = joint_mask(|i| {
            self.drive_hb[i].is_some_and(|t| now.saturating_duration_since(t) > self.config.heartbeat_consumer)
        });
        if lost != 0 {
            let first = (0..DOF).find(|&i| lost & (1 << i) != 0).unwrap_or(0);
            emcy = emcy.or(self.latch(FaultCode::HeartbeatLost, lost, ctl_now, FaultReason::DriveFault(first)));
        }
        let pose_fresh = self.pose_valid
            && self.pose.is_some_and(|(_, t)| now.saturating_duration_since(t) <= self.config.pose_timeout);
        if self.ctl.state() == State::Running && !pose_fresh {
            emcy = emcy.or(self.latch(FaultCode::ObjectPoseLost, 0, ctl_now, FaultReason::ObjectPoseLost));
        }
        if self.reset_request > 0 {
            self.reset_request -= 1;
            let all_fresh = self.joints.iter().all(|j| j.fresh);
            let estop_ok = !self.estop || self.estop_released;
            if !estop_ok {
                // An E-stop not yet released refuses the reset outright: only a reset after the
                // release clears it.
                self.reset_request = 0;
            }
            if self.latched.is_some() && all_fresh && estop_ok && self.transport_ok && !tx_failed_before {
                // The ramp must have ended (Fault); a reset during it waits for a later one.
                if self.ctl.reset() || self.ctl.state() == State::Idle {
                    self.reset_request = 0;
                    self.latched = None;
                    self.estop = false;
                    self.estop_released = false;
                    emcy = emcy.or(Some(self.next_emcy(FaultCode::None, 0)));
                }
            }
        }
        let model_ok = bank.active().is_some();
        if self.stop_request {
            self.stop_request = false;
            self.start_request = false;
            self.ctl.request_stop(ctl_now);
        }
        if self.ctl.state() == State::Idle
            && self.latched.is_none()
            && model_ok
            && pose_fresh
            && self.drives_enabled()
            && (self.config.autostart || self.start_request)
        {
            self.start_request = false;
            self.ctl.start();
        }

        // 5. Controller.
        let mut fb = JointFeedback { q: JointVector::zeros(), fresh: [true; DOF] };
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(f) = j.feedback {
                fb.q[i] = f.position.to_f32();
            }
            // Before every joint has answered once nothing can be stale: nothing runs yet.
            fb.fresh[i] = j.fresh || !online || !self.sent_any;
        }
        let object =
            self.pose.map_or(ObjectPose { rotation: Rotation3::identity(), position: Vector3::zeros() }, |(p, _)| p);
        // Without a model the robot must not move: the commands stay zero.
        let qdot = match bank.active() {
            Some(model) => {
                let out = self.ctl.step(model, ctl_now, &fb, &object);
                self.last_winner = match out.state {
                    State::Running => out.winner.or(self.last_winner),
                    _ => None,
                };
                out.qdot
            }
            None => JointVector::zeros(),
        };
        if self.latched.is_none() {
            if let Some(reason) = self.ctl.fault() {
                let (code, detail) = match reason {
                    FaultReason::StaleFeedback(_) => {
                        let (stale, limit) = (self.ctl.stale_counts(), self.ctl.config().stale_cycles);
                        (FaultCode::FeedbackStale, joint_mask(|i| stale[i] >= limit))
                    }
                    FaultReason::EStop => (FaultCode::EStop, 0),
                    _ => (FaultCode::ModelFault, 0),
                };
                emcy = emcy.or(self.record(code, detail));
            }
        }

        // 6. Commands, NMT start, EMCY, heartbeats.
        if !self.sent_any {
            // The first cycle: the NMT master starts every drive.
            let start = Message::Nmt(NmtRepr { command: NmtCommand::Start, target: None });
            self.transmit(arm, Bus::Arm, &start, ctl_now, &mut emcy);
            self.transmit(base, Bus::Base, &start, ctl_now, &mut emcy);
        }
        self.has_model = bank.active().is_some();
        for j in Joint::ALL {
            if self.nmt_start_mask & (1 << j.index()) != 0 {
                let start = Message::Nmt(NmtRepr { command: NmtCommand::Start, target: Some(Node::Drive(j)) });
                match j.bus() {
                    Bus::Arm => self.transmit(arm, Bus::Arm, &start, ctl_now, &mut emcy),
                    Bus::Base => self.transmit(base, Bus::Base, &start, ctl_now, &mut emcy),
                }
            }
        }
        self.nmt_start_mask = 0;
        let phase = self.phase();
        self.seq = if self.sent_any { self.seq.wrapping_add(1) } else { 1 };
        self.sent_any = true;
        let control = |i: usize| -> ControlWord {
            let state = self.joints[i].feedback.map(|f| f.status.state());
            let cmd = match (phase, state) {
                (Phase::Fault, _) if matches!(self.ctl.state(), State::Fault) => DriveCommand::QuickStop,
                (Phase::NoModel, _) => DriveCommand::Shutdown,
                (_, Some(DriveState::SwitchOnDisabled)) => DriveCommand::Shutdown,
                (_, Some(DriveState::ReadyToSwitchOn)) => DriveCommand::SwitchOn,
                (_, Some(DriveState::QuickStopActive)) => DriveCommand::DisableVoltage,
                _ => DriveCommand::EnableOperation,
            };
            cmd.controlword()
        };
        let mut arm_cmd = ArmCommandRepr::uniform(self.seq, ControlWord::default());
        for (k, j) in Joint::ARM.iter().enumerate() {
            arm_cmd.axes[k].control = control(j.index());
            arm_cmd.axes[k].velocity = CmdVelocity::saturating_from_f32(qdot[j.index()]);
        }
        let mut base_cmd = BaseCommandRepr::uniform(self.seq, ControlWord::default());
        for (k, j) in Joint::BASE.iter().enumerate() {
            base_cmd.axes[k].control = control(j.index());
            base_cmd.axes[k].velocity = CmdVelocity::saturating_from_f32(qdot[j.index()]);
        }
        self.transmit(arm, Bus::Arm, &Message::ArmCommand(arm_cmd), ctl_now, &mut emcy);
        self.transmit(base, Bus::Base, &Message::BaseCommand(base_cmd), ctl_now, &mut emcy);
        if let Some(e) = emcy {
            self.stats.emcy_sent += 1;
            self.transmit(arm, Bus::Arm, &Message::Emcy(e), ctl_now, &mut None);
            self.transmit(base, Bus::Base, &Message::Emcy(e), ctl_now, &mut None);
        }
        let heartbeat = rel >= self.next_hb;
        if heartbeat {
            self.next_hb = rel + self.config.heartbeat_period;
            self.hb_counter = self.hb_counter.wrapping_add(1);
            let hb = Message::Heartbeat(HeartbeatRepr {
                node: Node::Controller,
                state: if self.hb_counter == 1 { NmtState::BootUp } else { NmtState::Operational },
                counter: self.hb_counter,
                error_register: self.latched.map_or(ErrorRegister::EMPTY, FaultCode::error_register),
            });
            self.transmit(arm, Bus::Arm, &hb, ctl_now, &mut None);
            self.transmit(base, Bus::Base, &hb, ctl_now, &mut None);
        }

        // 7. Flash work, the commands being out: the flash frame received, or else a slice of the
        // verification of a received image. Only in a cycle with no other extra work (no
        // heartbeat sent, no frame received beyond the feedback and the pose), so that no cycle
        // adds both; after FLASH_MAX_WAIT cycles of waiting, in any cycle (a bus that is never
        // quiet delays a flash, it cannot stop it).
        let flash_work = self.flash_pending.is_some() || self.flash_rx.verifying();
        if flash_work && ((!heartbeat && !self.extra_rx) || self.flash_waited >= FLASH_MAX_WAIT) {
            self.flash_waited = 0;
            if let Some(msg) = self.flash_pending.take() {
                self.stats.flash_frames += 1;
                if let Some(status) = self.flash_rx.on_message(&mut self.store, &msg, rel) {
                    self.transmit(base, Bus::Base, &Message::FlashStatus(status), ctl_now, &mut None);
                }
            } else {
                let mut budget = Budget::new(self.config.flash_budget);
                if let Some(status) = self.flash_rx.work(&mut self.store, scratch, bank.standby_mut(), &mut budget) {
                    self.transmit(base, Bus::Base, &Message::FlashStatus(status), ctl_now, &mut None);
                }
            }
        } else if flash_work {
            self.flash_waited += 1;
        }
    }

    fn transmit<T: CanBus + ?Sized>(
        &mut self,
        bus: &mut T,
        which: Bus,
        msg: &Message,
        ctl_now: Instant,
        emcy: &mut Option<EmcyRepr>,
    ) {
        self.stats.tx_frames += 1;
        match send(bus, &encode(msg), &mut self.stats.tx_errors) {
            Ok(()) => {}
            Err(e) => {
                let code = if e == BusError::NetworkDown { FaultCode::NetworkDown } else { FaultCode::TxOverrun };
                self.tx_failed = true;
                let detail = which as u32 | (self.stats.tx_errors << 8);
                if let Some(x) = self.latch(code, detail, ctl_now, FaultReason::Transport) {
                    *emcy = emcy.or(Some(x));
                }
            }
        }
    }

    fn receive<T: CanBus + ?Sized>(
        &mut self,
        bus: &mut T,
        which: Bus,
        expected: u8,
        ctl_now: Instant,
        emcy: &mut Option<EmcyRepr>,
    ) {
        let mut ok = true;
        for _ in 0..self.config.max_rx_per_cycle {
            let frame = match bus.receive() {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(BusError::Overrun) => {
                    self.stats.rx_overruns += 1;
                    continue;
                }
                Err(e) => {
                    ok = false;
                    let code = if e == BusError::NetworkDown { FaultCode::NetworkDown } else { FaultCode::TxOverrun };
                    if let Some(x) = self.latch(code, which as u32, ctl_now, FaultReason::Transport) {
                        *emcy = emcy.or(Some(x));
                    }
                    break;
                }
            };
            self.stats.rx_frames += 1;
            let decoded = decode_frame(&frame);
            if !matches!(
                decoded,
                Ok(Message::Feedback(_)
                    | Message::ObjectPose(_)
                    | Message::FlashBegin(_)
                    | Message::FlashData(_)
                    | Message::FlashEnd(_))
            ) {
                self.extra_rx = true;
            }
            match decoded {
                Ok(msg) => self.on_message(msg, which, expected),
                Err(DecodeError::UnknownId { .. }) => self.stats.rx_unknown_id += 1,
                Err(DecodeError::Length { .. }) => self.stats.rx_bad_length += 1,
                Err(_) => self.stats.rx_bad_contents += 1,
            }
        }
        // The transport is healthy again once both buses read without error in a cycle.
        if which == Bus::Arm {
            self.transport_ok = ok;
        } else {
            self.transport_ok &= ok;
        }
    }

    fn on_message(&mut self, msg: Message, which: Bus, expected: u8) {
        match msg {
            Message::Feedback(f) if f.joint.bus() == which => {
                let j = &mut self.joints[f.joint.index()];
                let was_faulted = j.feedback.is_some_and(|p| p.fault != FaultCode::None || is_fault_state(p));
                let is_faulted = f.fault != FaultCode::None || is_fault_state(f);
                if is_faulted && !was_faulted {
                    j.faulted = true;
                }
                let echo_ok = expected.wrapping_sub(f.cmd_seq) <= self.config.feedback_lag;
                if f.cmd_seq == expected && self.sent_any && j.fresh {
                    self.stats.rx_duplicate_feedback += 1;
                } else if echo_ok && self.sent_any {
                    j.fresh = true;
                } else {
                    self.stats.rx_stale_feedback += 1;
                }
                j.feedback = Some(f);
            }
            Message::ObjectPose(p) => {
                self.pose_valid = p.valid;
                if p.valid {
                    // In single precision from the raw integers (f64 is soft float on an M4F).
                    let [x, y, z] = p.position().map(|c| c.raw() as Real / PoseCoord::RAW_PER_UNIT as Real);
                    let q = p.orientation().map(|c| Real::from(c.raw()));
                    // Renormalised, the identity if (near) zero, as `orientation_unit` does.
                    let half = 0.5 * QuatComponent::RAW_PER_UNIT as Real;
                    let rotation = if q.iter().map(|c| c * c).sum::<Real>() > half * half {
                        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
                            .to_rotation_matrix()
                    } else {
                        Rotation3::identity()
                    };
                    self.pose = Some((ObjectPose { rotation, position: Vector3::new(x, y, z) }, self.now));
                }
            }
            Message::Heartbeat(h) => match h.node {
                Node::Drive(j) if j.bus() == which => {
                    self.drive_hb[j.index()] = Some(self.now);
                    // The NMT master starts a drive that (re)booted or fell back to pre-operational.
                    if matches!(h.state, NmtState::BootUp | NmtState::PreOperational) {
                        self.nmt_start_mask |= 1 << j.index();
                    }
                }
                _ => self.stats.rx_ignored += 1,
            },
            Message::EStop(e) => match e.action {
                EStopAction::Engage => {
                    self.estop = true;
                    self.estop_released = false;
                }
                EStopAction::Release => self.estop_released = true,
            },
            Message::Nmt(n) if matches!(n.target, None | Some(Node::Controller)) => match n.command {
                NmtCommand::FaultReset => self.reset_request = RESET_WINDOW_CYCLES,
                NmtCommand::Start => self.start_request = true,
                NmtCommand::Stop | NmtCommand::QuickStop | NmtCommand::EnterPreOperational => self.stop_request = true,
                NmtCommand::ResetNode | NmtCommand::ResetCommunication => {}
            },
            Message::FlashBegin(_) | Message::FlashData(_) | Message::FlashEnd(_) if which == Bus::Base => {
                if self.flash_pending.is_some() {
                    self.stats.flash_deferred += 1;
                } else {
                    self.flash_pending = Some(msg);
                }
            }
            _ => self.stats.rx_ignored += 1,
        }
    }
}

fn is_fault_state(f: FeedbackRepr) -> bool {
    matches!(f.status.state(), DriveState::Fault | DriveState::FaultReactionActive)
}

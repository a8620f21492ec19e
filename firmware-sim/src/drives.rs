//! The ten simulated joint drives and the object tracker, as CAN nodes (`docs/can-protocol.md`
//! §5-6): what `asvm-servos` runs, and what lock-step tests run against the firmware.
//!
//! Each drive has the packed CiA 402 state machine (controlword nibble of the cyclic command in,
//! statusword out), NMT states, the 5 ms command watchdog (only an *advancing* `Seq` refreshes
//! it), the quick-stop ramp, E-stop latch, fault reset, EMCY on every fault transition and a
//! 100 ms heartbeat. A command frame is answered at once by every drive of its bus with a feedback
//! frame sampled at that instant. [`DriveRig::tick`] advances the servo physics
//! ([`Servos`]), the object ([`ObjectSim`]) and sends the object pose every
//! 10 ms. [`DriveFaults`] injects the faults real drives have: a joint that stops answering, a
//! stuck echoed sequence number, garbage frames.

use crate::plant::{ObjectSim, Scenario, Servos, SplitMix};
use asvm_firmware::can::cia402::{ControlWord, DriveCommand, DriveState, StatusWord};
use asvm_firmware::can::codes::{ErrorRegister, FaultCode, NmtCommand, NmtState};
use asvm_firmware::can::message::{decode_frame, encode, Message};
use asvm_firmware::can::msg::emcy::EmcyRepr;
use asvm_firmware::can::msg::estop::EStopAction;
use asvm_firmware::can::msg::feedback::FeedbackRepr;
use asvm_firmware::can::msg::heartbeat::HeartbeatRepr;
use asvm_firmware::can::msg::pose::ObjectPoseRepr;
use asvm_firmware::can::units::{Effort, FbVelocity, Position};
use asvm_firmware::can::{Bus, CanBus, CanFrame, Joint, Node};
use asvm_firmware::robot::{JointVector, DOF};
use asvm_firmware::time::{Duration, Instant};

use asvm_firmware::node::send;

/// Settings of the rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigConfig {
    /// Command watchdog (default 5 ms).
    pub watchdog: Duration,
    /// Heartbeat period (default 100 ms).
    pub heartbeat_period: Duration,
    /// Object pose period (default 10 ms).
    pub pose_period: Duration,
    /// Quick-stop deceleration of the arm joints (rad/s², default 10).
    pub quick_stop_arm: f64,
    /// Quick-stop deceleration of the base axes (m/s² or rad/s², default 2).
    pub quick_stop_base: f64,
    /// Below this speed a ramp counts as finished (default 1e-3).
    pub stopped_speed: f64,
    /// Heartbeat consumer time of the controller's heartbeat (default 250 ms): once seen, a
    /// controller heartbeat older than this is `HeartbeatLost` (quick stop + fault) in
    /// Pre-operational and Operational.
    pub heartbeat_consumer: Duration,
}

impl Default for RigConfig {
    fn default() -> Self {
        Self {
            watchdog: Duration::from_millis(5),
            heartbeat_period: Duration::from_millis(100),
            pose_period: Duration::from_millis(10),
            quick_stop_arm: 10.0,
            quick_stop_base: 2.0,
            stopped_speed: 1e-3,
            heartbeat_consumer: Duration::from_millis(250),
        }
    }
}

/// Faults to inject (all off by default). Times are on the rig's clock: the time since its first
/// [`DriveRig::on_frame`] or [`DriveRig::tick`], from [`Instant::ZERO`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriveFaults {
    /// Joints (bit i = [`Joint::from_index`]`(i)`) that stop answering entirely from `silent_from`.
    pub silent_mask: u16,
    /// When the silent joints go quiet.
    pub silent_from: Instant,
    /// Joints whose feedback echoes a stuck `CmdSeq` (the first one they echoed) from
    /// `stuck_from`: the controller must see it as stale.
    pub stuck_seq_mask: u16,
    /// When the echoed sequence number gets stuck.
    pub stuck_from: Instant,
    /// Send one garbage frame (unknown id, wrong length or a repeated feedback) every this many
    /// ticks (0 = never).
    pub garbage_every: u32,
    /// Joints that keep answering commands but send no heartbeat from `no_heartbeat_from`.
    pub no_heartbeat_mask: u16,
    /// When their heartbeats stop.
    pub no_heartbeat_from: Instant,
}

impl DriveFaults {
    /// Parses a `--fail` value: `silent:J[@MS]`, `stuck-seq:J[@MS]` (J a joint name such as `A3`
    /// or `Yaw`, MS the start in ms), `no-heartbeat:J[@MS]`, `garbage[:EVERY]`.
    #[must_use]
    pub fn parse_into(mut self, spec: &str) -> Option<Self> {
        let (kind, rest) = spec.split_once(':').unwrap_or((spec, ""));
        let (arg, at) = rest.split_once('@').unwrap_or((rest, "0"));
        // Checked: a start whose µs do not fit is refused, not saturated.
        let at = Instant::from_micros(at.parse::<u64>().ok()?.checked_mul(1000)?);
        let joint = || Joint::ALL.iter().find(|j| j.name().eq_ignore_ascii_case(arg)).copied();
        match kind {
            "silent" => {
                self.silent_mask |= 1 << joint()?.index();
                self.silent_from = at;
            }
            "stuck-seq" => {
                self.stuck_seq_mask |= 1 << joint()?.index();
                self.stuck_from = at;
            }
            "no-heartbeat" => {
                self.no_heartbeat_mask |= 1 << joint()?.index();
                self.no_heartbeat_from = at;
            }
            "garbage" => self.garbage_every = if arg.is_empty() { 10 } else { arg.parse().ok().filter(|n| *n > 0)? },
            _ => return None,
        }
        Some(self)
    }
}

/// Counters of the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RigStats {
    /// Command frames accepted (per bus frame, not per drive).
    pub commands: u64,
    /// Command frames ignored because `Seq` did not advance.
    pub stale_commands: u64,
    /// Frames that did not decode.
    pub refused: u64,
    /// Frames sent.
    pub sent: u64,
    /// Transmit errors.
    pub tx_errors: u32,
    /// Garbage frames injected.
    pub garbage: u64,
    /// Command-watchdog trips.
    pub watchdog_trips: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Drive {
    joint: Joint,
    nmt: NmtState,
    state: DriveState,
    last_seq: Option<u16>,
    /// When the last advancing command was accepted (the rig's clock).
    last_valid: Option<Instant>,
    target: f64,
    /// Ramp velocity while quick-stopping or in fault reaction.
    ramp: Option<f64>,
    fault: FaultCode,
    estop_latched: bool,
    estop_released: bool,
    watchdog_tripped: bool,
    internal_limit: bool,
    emcy_counter: u8,
    hb_counter: u8,
    /// The `CmdSeq` a stuck drive keeps echoing.
    stuck_echo: Option<u8>,
    boot_sent: bool,
}

impl Drive {
    fn new(joint: Joint) -> Self {
        Drive {
            joint,
            nmt: NmtState::PreOperational,
            state: DriveState::SwitchOnDisabled,
            last_seq: None,
            last_valid: None,
            target: 0.0,
            ramp: None,
            fault: FaultCode::None,
            estop_latched: false,
            estop_released: false,
            watchdog_tripped: false,
            internal_limit: false,
            emcy_counter: 0,
            hb_counter: 0,
            stuck_echo: None,
            boot_sent: false,
        }
    }

    fn statusword(&self) -> StatusWord {
        let mut flags = StatusWord::REMOTE;
        if !matches!(self.state, DriveState::SwitchOnDisabled | DriveState::NotReadyToSwitchOn) {
            flags |= StatusWord::VOLTAGE_ENABLED;
        }
        if self.ramp == Some(0.0) || (self.state == DriveState::OperationEnabled && self.target == 0.0) {
            flags |= StatusWord::TARGET_REACHED;
        }
        if self.internal_limit {
            flags |= StatusWord::INTERNAL_LIMIT;
        }
        if self.estop_latched {
            flags |= StatusWord::ESTOP_LATCHED;
        }
        if self.watchdog_tripped {
            flags |= StatusWord::WATCHDOG_TRIPPED;
        }
        StatusWord::new(self.state, flags)
    }

    fn error_register(&self) -> ErrorRegister {
        self.fault.error_register()
    }

    /// Any state → fault reaction (ramp), latching `code`; returns the EMCY to send (first
    /// fault only).
    fn raise(&mut self, code: FaultCode, detail: u32, qdot: f64) -> Option<EmcyRepr> {
        if self.fault != FaultCode::None {
            return None;
        }
        self.fault = code;
        self.state = DriveState::FaultReactionActive;
        self.ramp = Some(qdot);
        self.emcy_counter = self.emcy_counter.wrapping_add(1);
        Some(EmcyRepr {
            node: Node::Drive(self.joint),
            fault: code,
            error_register: self.error_register(),
            counter: self.emcy_counter,
            detail,
        })
    }

    fn quick_stop(&mut self, qdot: f64) {
        if self.state == DriveState::OperationEnabled {
            self.state = DriveState::QuickStopActive;
            self.ramp = Some(qdot);
        }
    }

    /// Applies the controlword of an accepted command.
    fn control(&mut self, cw: ControlWord, velocity: f64, qdot: f64) {
        use DriveState as S;
        let cmd = cw.command();
        self.state = match (self.state, cmd) {
            (S::Fault | S::FaultReactionActive | S::NotReadyToSwitchOn, _) => self.state,
            (S::QuickStopActive, DriveCommand::DisableVoltage) => S::SwitchOnDisabled,
            (S::QuickStopActive, _) => S::QuickStopActive,
            (_, DriveCommand::DisableVoltage) => S::SwitchOnDisabled,
            (S::OperationEnabled, DriveCommand::QuickStop) => {
                self.ramp = Some(qdot);
                S::QuickStopActive
            }
            (_, DriveCommand::QuickStop) => S::SwitchOnDisabled,
            (S::SwitchOnDisabled, DriveCommand::Shutdown) => S::ReadyToSwitchOn,
            (S::ReadyToSwitchOn, DriveCommand::SwitchOn | DriveCommand::EnableOperation) => S::SwitchedOn,
            (S::SwitchedOn, DriveCommand::EnableOperation) => S::OperationEnabled,
            (S::OperationEnabled | S::SwitchedOn, DriveCommand::Shutdown) => S::ReadyToSwitchOn,
            (S::OperationEnabled, DriveCommand::SwitchOn) => S::SwitchedOn,
            (s, _) => s,
        };
        if self.state == S::QuickStopActive && self.ramp.is_none() {
            self.ramp = Some(qdot);
        }
        // Leaving a quick stop ends its ramp: otherwise the drive, enabled again, would keep
        // following the finished ramp's 0 instead of its commands.
        if self.state == S::SwitchOnDisabled {
            self.ramp = None;
        }
        self.target = if self.state == S::OperationEnabled { velocity } else { 0.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quick stop that is not a fault (the controller's, after a transport fault), then the
    /// enable sequence again: the drive follows its commands, not the ended ramp.
    #[test]
    fn a_drive_enabled_again_after_a_quick_stop_follows_its_commands() {
        let mut d = Drive::new(Joint::ALL[3]);
        for cmd in [DriveCommand::Shutdown, DriveCommand::SwitchOn, DriveCommand::EnableOperation] {
            d.control(cmd.controlword(), 0.0, 0.0);
        }
        assert_eq!(d.state, DriveState::OperationEnabled);
        d.control(DriveCommand::QuickStop.controlword(), 0.0, 0.4);
        assert_eq!((d.state, d.ramp), (DriveState::QuickStopActive, Some(0.4)));
        d.ramp = Some(0.0); // the ramp has run down
        for cmd in [DriveCommand::DisableVoltage, DriveCommand::Shutdown, DriveCommand::SwitchOn] {
            d.control(cmd.controlword(), 0.3, 0.0);
        }
        d.control(DriveCommand::EnableOperation.controlword(), 0.3, 0.0);
        assert_eq!(d.state, DriveState::OperationEnabled);
        assert_eq!((d.ramp, d.target), (None, 0.3));
    }
}

/// The ten drives, their servo physics, the object and its tracker.
#[derive(Debug, Clone)]
pub struct DriveRig {
    config: RigConfig,
    drives: [Drive; DOF],
    /// Servo physics (true joint state).
    pub servos: Servos,
    /// The object.
    pub object: ObjectSim,
    faults: DriveFaults,
    stats: RigStats,
    /// The `now` of the first call: the rig's clock counts from it.
    start: Option<Instant>,
    last_tick: Option<Instant>,
    next_pose: Instant,
    next_hb: Instant,
    pose_seq: u16,
    pushed: bool,
    ticks: u64,
    rng: SplitMix,
    last_feedback: Option<CanFrame>,
    tracker_lost: bool,
    /// When the controller's heartbeat was last seen, per bus (arm, base).
    controller_hb: [Option<Instant>; 2],
}

impl DriveRig {
    /// Drives in Pre-operational / Switch-on disabled, servos at rest as given.
    #[must_use]
    pub fn new(config: RigConfig, servos: Servos, object: ObjectSim) -> Self {
        Self {
            config,
            drives: core::array::from_fn(|i| Drive::new(Joint::ALL[i])),
            servos,
            object,
            faults: DriveFaults::default(),
            stats: RigStats::default(),
            start: None,
            last_tick: None,
            next_pose: Instant::ZERO,
            next_hb: Instant::ZERO,
            pose_seq: 0,
            pushed: false,
            ticks: 0,
            rng: SplitMix(0x5EED),
            last_feedback: None,
            tracker_lost: false,
            controller_hb: [None; 2],
        }
    }

    /// Injects `faults` from now on.
    pub fn set_faults(&mut self, faults: DriveFaults) {
        self.faults = faults;
    }

    /// The tracker reports the object as lost (`Valid = 0`) while `lost`.
    pub fn set_tracker_lost(&mut self, lost: bool) {
        self.tracker_lost = lost;
    }

    /// Counters.
    #[must_use]
    pub fn stats(&self) -> RigStats {
        self.stats
    }

    /// Drive state of `joint`.
    #[must_use]
    pub fn drive_state(&self, joint: Joint) -> DriveState {
        self.drives[joint.index()].state
    }

    /// NMT state of `joint`.
    #[must_use]
    pub fn nmt_state(&self, joint: Joint) -> NmtState {
        self.drives[joint.index()].nmt
    }

    /// Latched fault of `joint`.
    #[must_use]
    pub fn drive_fault(&self, joint: Joint) -> FaultCode {
        self.drives[joint.index()].fault
    }

    /// The velocity each drive is currently driving its joint toward (after ramps).
    #[must_use]
    pub fn effective_command(&self) -> JointVector<f64> {
        JointVector::from_fn(|i, _| {
            let d = &self.drives[i];
            match d.ramp {
                Some(v) => v,
                None if d.state == DriveState::OperationEnabled => d.target,
                None => 0.0,
            }
        })
    }

    /// `now` on the rig's clock.
    fn rel(&mut self, now: Instant) -> Instant {
        let t0 = *self.start.get_or_insert(now);
        Instant::ZERO + now.saturating_duration_since(t0)
    }

    fn silent(&self, i: usize, rel: Instant) -> bool {
        self.faults.silent_mask & (1 << i) != 0 && rel >= self.faults.silent_from
    }

    /// Handles one frame received on `bus`; replies (feedback, EMCY) go out on `out`, the same bus.
    pub fn on_frame<B: CanBus + ?Sized>(&mut self, now: Instant, bus: Bus, frame: &CanFrame, out: &mut B) {
        let rel = self.rel(now);
        let Ok(msg) = decode_frame(frame) else {
            self.stats.refused += 1;
            return;
        };
        match msg {
            Message::ArmCommand(c) if bus == Bus::Arm => {
                let axes: [(Joint, ControlWord, f64); 7] =
                    core::array::from_fn(|i| (Joint::ARM[i], c.axes[i].control, c.axes[i].velocity.to_si()));
                self.on_command(rel, c.seq, &axes, out);
            }
            Message::BaseCommand(c) if bus == Bus::Base => {
                let axes: [(Joint, ControlWord, f64); 3] =
                    core::array::from_fn(|i| (Joint::BASE[i], c.axes[i].control, c.axes[i].velocity.to_si()));
                self.on_command(rel, c.seq, &axes, out);
            }
            Message::Nmt(n) => {
                for i in 0..DOF {
                    let d = &self.drives[i];
                    let addressed = match n.target {
                        None => true,
                        Some(Node::Drive(j)) => j == d.joint,
                        Some(_) => false,
                    };
                    if addressed && d.joint.bus() == bus && !self.silent(i, rel) {
                        self.on_nmt(i, rel, n.command, out);
                    }
                }
            }
            Message::Heartbeat(h) if h.node == Node::Controller => {
                self.controller_hb[bus as usize] = Some(rel);
            }
            Message::EStop(e) => {
                for i in 0..DOF {
                    if self.drives[i].joint.bus() != bus {
                        continue;
                    }
                    let qdot = self.servos.qdot[i];
                    let d = &mut self.drives[i];
                    match e.action {
                        EStopAction::Engage => {
                            d.estop_latched = true;
                            d.estop_released = false;
                            if let Some(emcy) = d.raise(FaultCode::EStop, u32::from(e.source()), qdot) {
                                if !self.silent(i, rel) {
                                    self.stats.sent += 1;
                                    let _ = send(out, &encode(&Message::Emcy(emcy)), &mut self.stats.tx_errors);
                                }
                            }
                        }
                        EStopAction::Release => d.estop_released = true,
                    }
                }
            }
            _ => {}
        }
    }

    fn on_command<B: CanBus + ?Sized, const N: usize>(
        &mut self,
        rel: Instant,
        seq: u16,
        axes: &[(Joint, ControlWord, f64); N],
        out: &mut B,
    ) {
        let mut accepted_any = false;
        let mut stale_any = false;
        for (joint, cw, velocity) in axes {
            let i = joint.index();
            if self.silent(i, rel) {
                continue;
            }
            let qdot = self.servos.qdot[i];
            let d = &mut self.drives[i];
            if d.nmt == NmtState::Stopped {
                continue;
            }
            let advances = d.last_seq.is_none_or(|last| (1..=0x7FFF).contains(&seq.wrapping_sub(last)));
            if d.nmt == NmtState::Operational && advances {
                d.last_seq = Some(seq);
                d.last_valid = Some(rel);
                accepted_any = true;
                let limit = self.servos.params.limits.velocity[i];
                d.internal_limit = velocity.abs() > limit;
                d.control(*cw, velocity.clamp(-limit, limit), qdot);
            } else if d.nmt == NmtState::Operational {
                stale_any = true;
            }
            // The command doubles as SYNC: sample and answer now.
            let echo = match d.stuck_echo {
                Some(e) => e,
                None => d.last_seq.map_or(0, |s| s as u8),
            };
            if self.faults.stuck_seq_mask & (1 << i) != 0 && rel >= self.faults.stuck_from && d.stuck_echo.is_none() {
                d.stuck_echo = Some(echo);
            }
            let q = self.servos.measured()[i];
            let v = self.servos.qdot[i];
            let fb = FeedbackRepr {
                joint: *joint,
                position: Position::saturating_from_si(q),
                velocity: FbVelocity::saturating_from_si(v),
                effort: Effort::saturating_from_si(2.0 * v),
                status: d.statusword(),
                cmd_seq: echo,
                fault: d.fault,
            };
            let frame = encode(&Message::Feedback(fb));
            if joint.bus() == Bus::Arm {
                self.last_feedback = Some(frame);
            }
            self.stats.sent += 1;
            let _ = send(out, &frame, &mut self.stats.tx_errors);
        }
        if accepted_any {
            self.stats.commands += 1;
        }
        if stale_any {
            self.stats.stale_commands += 1;
        }
    }

    fn on_nmt<B: CanBus + ?Sized>(&mut self, i: usize, rel: Instant, cmd: NmtCommand, out: &mut B) {
        let qdot = self.servos.qdot[i];
        let watchdog = self.config.watchdog;
        let d = &mut self.drives[i];
        match cmd {
            NmtCommand::Start => {
                if d.nmt != NmtState::Operational {
                    d.last_seq = None;
                    d.last_valid = None;
                }
                d.nmt = NmtState::Operational;
            }
            NmtCommand::Stop => {
                d.quick_stop(qdot);
                d.nmt = NmtState::Stopped;
            }
            NmtCommand::EnterPreOperational => {
                d.quick_stop(qdot);
                d.nmt = NmtState::PreOperational;
            }
            NmtCommand::QuickStop => d.quick_stop(qdot),
            NmtCommand::ResetCommunication | NmtCommand::ResetNode => {
                d.quick_stop(qdot);
                d.nmt = NmtState::PreOperational;
                d.last_seq = None;
                d.last_valid = None;
                d.boot_sent = false;
            }
            NmtCommand::FaultReset => {
                let commands_flow = d.last_valid.is_some_and(|t| rel.saturating_duration_since(t) < watchdog);
                let estop_ok = !d.estop_latched || d.estop_released;
                let stopped = d.state == DriveState::Fault;
                if stopped && estop_ok && (commands_flow || d.nmt != NmtState::Operational) {
                    d.state = DriveState::SwitchOnDisabled;
                    d.fault = FaultCode::None;
                    d.ramp = None;
                    d.target = 0.0;
                    d.estop_latched = false;
                    d.estop_released = false;
                    d.watchdog_tripped = false;
                    d.stuck_echo = None;
                    d.emcy_counter = d.emcy_counter.wrapping_add(1);
                    let emcy = EmcyRepr {
                        node: Node::Drive(d.joint),
                        fault: FaultCode::None,
                        error_register: ErrorRegister::EMPTY,
                        counter: d.emcy_counter,
                        detail: 0,
                    };
                    self.stats.sent += 1;
                    let _ = send(out, &encode(&Message::Emcy(emcy)), &mut self.stats.tx_errors);
                }
            }
        }
    }

    /// One physics tick at `now`: watchdogs, ramps, servo motion over the time since the last
    /// tick, the object, the tracker's pose frame (base bus), heartbeats and injected garbage.
    pub fn tick<A: CanBus, B: CanBus>(&mut self, now: Instant, arm: &mut A, base: &mut B) {
        let rel = self.rel(now);
        // The physics is in f64 seconds (the simulation, not the firmware).
        let dt = match self.last_tick {
            Some(t) => rel.saturating_duration_since(t).as_micros() as f64 * 1e-6,
            None => 0.0,
        };
        self.last_tick = Some(rel);
        self.ticks += 1;
        let t = rel.as_micros() as f64 * 1e-6;

        // Watchdogs: the command watchdog, then the heartbeat consumer.
        for i in 0..DOF {
            let qdot = self.servos.qdot[i];
            let silent = self.silent(i, rel);
            let d = &mut self.drives[i];
            let armed = d.nmt == NmtState::Operational
                && matches!(
                    d.state,
                    DriveState::OperationEnabled | DriveState::SwitchedOn | DriveState::QuickStopActive
                );
            // The controller's heartbeat on the drive's bus, once seen, is consumed too.
            let seen = self.controller_hb[d.joint.bus() as usize];
            let watching = matches!(d.nmt, NmtState::Operational | NmtState::PreOperational);
            let fault =
                if armed && d.last_valid.is_some_and(|t0| rel.saturating_duration_since(t0) > self.config.watchdog) {
                    d.watchdog_tripped = true;
                    self.stats.watchdog_trips += 1;
                    Some((FaultCode::CommandTimeout, u32::from(d.last_seq.unwrap_or(0))))
                } else if watching
                    && seen.is_some_and(|t| rel.saturating_duration_since(t) > self.config.heartbeat_consumer)
                {
                    Some((FaultCode::HeartbeatLost, u32::from(Node::Controller.node_id())))
                } else {
                    None
                };
            if let Some(emcy) = fault.and_then(|(code, detail)| d.raise(code, detail, qdot)) {
                if !silent {
                    let frame = encode(&Message::Emcy(emcy));
                    self.stats.sent += 1;
                    let bus: &mut dyn CanBus = if d.joint.bus() == Bus::Arm { arm } else { base };
                    let _ = send(bus, &frame, &mut self.stats.tx_errors);
                }
            }
        }

        // Ramps.
        for i in 0..DOF {
            let decel =
                if Joint::ALL[i].bus() == Bus::Arm { self.config.quick_stop_arm } else { self.config.quick_stop_base };
            let stopped_speed = self.config.stopped_speed;
            let qdot = self.servos.qdot[i];
            let d = &mut self.drives[i];
            if let Some(v) = d.ramp {
                let step = decel * dt;
                let next = if v.abs() <= step { 0.0 } else { v - step * v.signum() };
                d.ramp = Some(next);
                if next == 0.0 && qdot.abs() < stopped_speed && d.state == DriveState::FaultReactionActive {
                    d.state = DriveState::Fault;
                }
            }
        }

        // Physics.
        if dt > 0.0 {
            let cmd = self.effective_command();
            self.servos.step(&cmd, dt);
            self.object.advance(t, dt);
        }
        if self.object.scenario == Scenario::Pushed && !self.pushed && t >= self.object.scene.event_time {
            self.pushed = true;
            let l = self.servos.params.limits;
            let push = self.object.scene.push;
            for i in 0..DOF {
                let mut q = self.servos.q[i] + push[i];
                if l.position_limited[i] {
                    q = q.clamp(l.lower[i] + 0.02, l.upper[i] - 0.02);
                }
                self.servos.q[i] = q;
            }
        }

        // Tracker.
        if rel >= self.next_pose {
            self.next_pose = rel + self.config.pose_period;
            self.pose_seq = self.pose_seq.wrapping_add(1);
            let p = self.object.position;
            let q = nalgebra::UnitQuaternion::from_rotation_matrix(&self.object.rotation);
            let repr = if self.tracker_lost {
                Some(ObjectPoseRepr::lost(self.pose_seq))
            } else {
                ObjectPoseRepr::new(self.pose_seq, [p.x, p.y, p.z], [q.w, q.i, q.j, q.k])
            };
            if let Some(repr) = repr {
                self.stats.sent += 1;
                let _ = send(base, &encode(&Message::ObjectPose(repr)), &mut self.stats.tx_errors);
            }
        }

        // Heartbeats (a boot-up message first).
        if rel >= self.next_hb {
            self.next_hb = rel + self.config.heartbeat_period;
            for i in 0..DOF {
                let mute = self.faults.no_heartbeat_mask & (1 << i) != 0 && rel >= self.faults.no_heartbeat_from;
                if self.silent(i, rel) || mute {
                    continue;
                }
                let d = &mut self.drives[i];
                let state = if d.boot_sent { d.nmt } else { NmtState::BootUp };
                d.boot_sent = true;
                d.hb_counter = d.hb_counter.wrapping_add(1);
                let hb = HeartbeatRepr {
                    node: Node::Drive(d.joint),
                    state,
                    counter: d.hb_counter,
                    error_register: d.error_register(),
                };
                let frame = encode(&Message::Heartbeat(hb));
                self.stats.sent += 1;
                let bus: &mut dyn CanBus = if d.joint.bus() == Bus::Arm { arm } else { base };
                let _ = send(bus, &frame, &mut self.stats.tx_errors);
            }
        }

        // Garbage.
        if self.faults.garbage_every > 0 && self.ticks.is_multiple_of(u64::from(self.faults.garbage_every)) {
            let frame = self.garbage();
            self.stats.garbage += 1;
            let _ = send(arm, &frame, &mut self.stats.tx_errors);
        }
    }

    /// An unknown identifier, a known identifier with the wrong length, or a repeat of the last
    /// feedback frame (a repeated sequence number), in turn.
    fn garbage(&mut self) -> CanFrame {
        let r = self.rng.next_u64();
        let mut data = [0u8; 64];
        for (k, b) in data.iter_mut().enumerate() {
            *b = (r >> ((k % 8) * 8)) as u8;
        }
        match self.stats.garbage % 3 {
            0 => {
                // 0x300..0x37F is unused by the protocol.
                let id = 0x300 + (r % 0x80) as u16;
                CanFrame::new_fd(id, &data[..8]).unwrap_or(CanFrame::PLACEHOLDER)
            }
            1 => {
                let id = 0x191 + (r % 7) as u16;
                CanFrame::new_fd(id, &data[..5]).unwrap_or(CanFrame::PLACEHOLDER)
            }
            _ => self.last_feedback.unwrap_or(CanFrame::PLACEHOLDER),
        }
    }
}

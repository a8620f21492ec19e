//! Drive feedback (id 0x180 + node id, 12 bytes): one per drive and cycle, sent on reception of
//! the cyclic command (drive → controller).
//!
//! | bytes | signal | type | scale | meaning |
//! |---|---|---|---|---|
//! | 0..4 | `Position` | i32 | 1e-6 rad or m | measured position, latched at command reception |
//! | 4..6 | `Velocity` | i16 | 2e-4 rad/s or m/s | measured velocity, ±6.5534 |
//! | 6..8 | `Effort` | i16 | 0.02 N·m or N | measured torque / force, ±655.34 |
//! | 8..10 | `Statusword` | u16 | 1 | CiA 402 statusword (state bits must be a valid state) |
//! | 10 | `CmdSeq` | u8 | 1 | low byte of the `Seq` of the last accepted command |
//! | 11 | `Fault` | u8 | 1 | compact fault code, 0 = none ([`FaultCode`]) |
//!
//! The most negative value of `Position`, `Velocity` and `Effort` is reserved and refused.

use super::impl_message_repr;
use crate::can::bytes::{get_i16, get_i32, get_u16, get_u8, set_i16, set_i32, set_u16, set_u8};
use crate::can::cia402::StatusWord;
use crate::can::codes::FaultCode;
use crate::can::error::DecodeError;
use crate::can::ids::{Joint, FEEDBACK_BASE};
use crate::can::units::{Effort, FbVelocity, Position};

/// Data length in bytes.
pub const LEN: usize = 12;

/// Byte ranges.
pub mod field {
    use crate::can::bytes::Field;
    /// Position.
    pub const POSITION: Field = 0..4;
    /// Velocity.
    pub const VELOCITY: Field = 4..6;
    /// Effort.
    pub const EFFORT: Field = 6..8;
    /// CiA 402 statusword.
    pub const STATUSWORD: Field = 8..10;
    /// Echoed command sequence (low byte).
    pub const CMD_SEQ: Field = 10..11;
    /// Compact fault code.
    pub const FAULT: Field = 11..12;
}

/// The feedback identifier of `joint`.
#[must_use]
pub const fn id_of(joint: Joint) -> u16 {
    FEEDBACK_BASE + joint.node_id() as u16
}

/// The joint whose feedback uses identifier `id`.
#[must_use]
pub const fn joint_of(id: u16) -> Option<Joint> {
    if id <= FEEDBACK_BASE || id > FEEDBACK_BASE + 0x7F {
        return None;
    }
    Joint::from_node_id((id - FEEDBACK_BASE) as u8)
}

view!(
    /// Byte view of a feedback frame.
    FeedbackFrame,
    LEN
);

impl<T: AsRef<[u8]>> FeedbackFrame<T> {
    /// Raw `Position`.
    pub fn position(&self) -> i32 {
        get_i32(self.buffer.as_ref(), field::POSITION)
    }
    /// Raw `Velocity`.
    pub fn velocity(&self) -> i16 {
        get_i16(self.buffer.as_ref(), field::VELOCITY)
    }
    /// Raw `Effort`.
    pub fn effort(&self) -> i16 {
        get_i16(self.buffer.as_ref(), field::EFFORT)
    }
    /// Raw `Statusword`.
    pub fn statusword(&self) -> u16 {
        get_u16(self.buffer.as_ref(), field::STATUSWORD)
    }
    /// Raw `CmdSeq`.
    pub fn cmd_seq(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::CMD_SEQ)
    }
    /// Raw `Fault`.
    pub fn fault(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::FAULT)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> FeedbackFrame<T> {
    /// Set raw `Position`.
    pub fn set_position(&mut self, v: i32) {
        set_i32(self.buffer.as_mut(), field::POSITION, v)
    }
    /// Set raw `Velocity`.
    pub fn set_velocity(&mut self, v: i16) {
        set_i16(self.buffer.as_mut(), field::VELOCITY, v)
    }
    /// Set raw `Effort`.
    pub fn set_effort(&mut self, v: i16) {
        set_i16(self.buffer.as_mut(), field::EFFORT, v)
    }
    /// Set raw `Statusword`.
    pub fn set_statusword(&mut self, v: u16) {
        set_u16(self.buffer.as_mut(), field::STATUSWORD, v)
    }
    /// Set raw `CmdSeq`.
    pub fn set_cmd_seq(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::CMD_SEQ, v)
    }
    /// Set raw `Fault`.
    pub fn set_fault(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::FAULT, v)
    }
}

/// One drive's feedback.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FeedbackRepr {
    /// The sending drive (from the identifier).
    pub joint: Joint,
    /// Measured position.
    pub position: Position,
    /// Measured velocity.
    pub velocity: FbVelocity,
    /// Measured effort.
    pub effort: Effort,
    /// CiA 402 statusword.
    pub status: StatusWord,
    /// Low byte of the last accepted command's sequence number.
    pub cmd_seq: u8,
    /// Present fault, [`FaultCode::None`] if none.
    pub fault: FaultCode,
}

/// DBC message names, indexed by [`Joint::index`].
const NAMES: [&str; 10] = [
    "FeedbackA1",
    "FeedbackA2",
    "FeedbackA3",
    "FeedbackA4",
    "FeedbackA5",
    "FeedbackA6",
    "FeedbackA7",
    "FeedbackX",
    "FeedbackY",
    "FeedbackYaw",
];

impl FeedbackRepr {
    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &FeedbackFrame<T>) -> Result<Self, DecodeError> {
        let joint = joint_of(id).ok_or(DecodeError::WrongId { id })?;
        frame.check_len().map_err(|e| e.at(id))?;
        let range = |signal| DecodeError::OutOfRange { id, signal };
        Ok(FeedbackRepr {
            joint,
            position: Position::from_raw(frame.position()).ok_or(range("Position"))?,
            velocity: FbVelocity::from_raw(frame.velocity()).ok_or(range("Velocity"))?,
            effort: Effort::from_raw(frame.effort()).ok_or(range("Effort"))?,
            status: StatusWord::from_bits(frame.statusword()).ok_or(range("Statusword"))?,
            cmd_seq: frame.cmd_seq(),
            fault: FaultCode::from_compact(frame.fault()).ok_or(range("Fault"))?,
        })
    }

    /// Write into a view of at least [`LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut FeedbackFrame<T>) {
        frame.set_position(self.position.raw());
        frame.set_velocity(self.velocity.raw());
        frame.set_effort(self.effort.raw());
        frame.set_statusword(self.status.bits());
        frame.set_cmd_seq(self.cmd_seq);
        frame.set_fault(self.fault.compact());
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        id_of(self.joint)
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        NAMES[self.joint.index()]
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("Position", self.position.to_si());
        f("Velocity", self.velocity.to_si());
        f("Effort", self.effort.to_si());
        f("Statusword", f64::from(self.status.bits()));
        f("CmdSeq", f64::from(self.cmd_seq));
        f("Fault", f64::from(self.fault.compact()));
    }
}

impl_message_repr!(FeedbackRepr, FeedbackFrame);

//! Every message of the protocol as one enum, with the top-level [`decode`] dispatch on the
//! identifier and [`encode`] into a [`CanFrame`].
//!
//! A frame that [`decode`] accepts re-encodes to exactly the same bytes: the parsers refuse every
//! byte pattern that has no single meaning (reserved bits, reserved values, unknown codes).

use super::error::DecodeError;
use super::frame::{CanFrame, MAX_FD_LEN};
use super::ids;
use super::msg::command::{ArmCommandRepr, BaseCommandRepr};
use super::msg::emcy::{self, EmcyRepr};
use super::msg::estop::EStopRepr;
use super::msg::feedback::{self, FeedbackRepr};
use super::msg::flash::{FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashStatusRepr};
use super::msg::heartbeat::{self, HeartbeatRepr};
use super::msg::nmt::NmtRepr;
use super::msg::pose::ObjectPoseRepr;
use super::msg::MessageRepr;

/// Any message of the protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Message {
    /// E-stop (0x000).
    EStop(EStopRepr),
    /// NMT / drive-state command (0x001).
    Nmt(NmtRepr),
    /// Arm cyclic command and SYNC (0x010).
    ArmCommand(ArmCommandRepr),
    /// Base cyclic command and SYNC (0x011).
    BaseCommand(BaseCommandRepr),
    /// Emergency (0x080 + node).
    Emcy(EmcyRepr),
    /// Drive feedback (0x180 + node).
    Feedback(FeedbackRepr),
    /// Object pose (0x200).
    ObjectPose(ObjectPoseRepr),
    /// Heartbeat (0x700 + node).
    Heartbeat(HeartbeatRepr),
    /// Model flash: begin (0x7C1).
    FlashBegin(FlashBeginRepr),
    /// Model flash: data segment (0x7C3).
    FlashData(FlashDataRepr),
    /// Model flash: end / commit / abort (0x7C2).
    FlashEnd(FlashEndRepr),
    /// Model flash: status / ack (0x7C0).
    FlashStatus(FlashStatusRepr),
}

macro_rules! each {
    ($self:expr, $m:ident => $body:expr) => {
        match $self {
            Message::EStop($m) => $body,
            Message::Nmt($m) => $body,
            Message::ArmCommand($m) => $body,
            Message::BaseCommand($m) => $body,
            Message::Emcy($m) => $body,
            Message::Feedback($m) => $body,
            Message::ObjectPose($m) => $body,
            Message::Heartbeat($m) => $body,
            Message::FlashBegin($m) => $body,
            Message::FlashData($m) => $body,
            Message::FlashEnd($m) => $body,
            Message::FlashStatus($m) => $body,
        }
    };
}

impl Message {
    /// The CAN identifier.
    #[must_use]
    pub fn id(&self) -> u16 {
        each!(self, m => MessageRepr::id(m))
    }

    /// The data length in bytes.
    #[must_use]
    pub fn len(&self) -> usize {
        each!(self, m => MessageRepr::buffer_len(m))
    }

    /// Always false: every message has data bytes.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The message's name in `docs/asvm.dbc` (e.g. `FeedbackA3`).
    #[must_use]
    pub fn name(&self) -> &'static str {
        each!(self, m => MessageRepr::name(m))
    }

    /// Call `f(signal name, physical value)` for every DBC signal, in DBC order. Physical values
    /// are `raw * factor` as cantools computes them (enums and flags as their numbers).
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        each!(self, m => MessageRepr::visit_signals(m, f))
    }

    /// Write the data bytes into `buf` (at least [`Message::len`] bytes; the rest is untouched).
    /// Returns the number of bytes written, or `None` if `buf` is too short.
    pub fn encode_into(&self, buf: &mut [u8]) -> Option<usize> {
        let len = self.len();
        let out = buf.get_mut(..len)?;
        out.iter_mut().for_each(|b| *b = 0);
        each!(self, m => MessageRepr::encode_into(m, out));
        Some(len)
    }
}

/// Decode the data bytes of a frame with identifier `id`.
///
/// # Errors
/// [`DecodeError::UnknownId`] for an identifier the protocol does not define, otherwise the
/// message parser's error (length, range, reserved bits). Never panics.
pub fn decode(id: u16, data: &[u8]) -> Result<Message, DecodeError> {
    Ok(match id {
        ids::ESTOP => Message::EStop(EStopRepr::decode(id, data)?),
        ids::NMT => Message::Nmt(NmtRepr::decode(id, data)?),
        ids::ARM_COMMAND => Message::ArmCommand(ArmCommandRepr::decode(id, data)?),
        ids::BASE_COMMAND => Message::BaseCommand(BaseCommandRepr::decode(id, data)?),
        ids::OBJECT_POSE => Message::ObjectPose(ObjectPoseRepr::decode(id, data)?),
        ids::FLASH_STATUS => Message::FlashStatus(FlashStatusRepr::decode(id, data)?),
        ids::FLASH_BEGIN => Message::FlashBegin(FlashBeginRepr::decode(id, data)?),
        ids::FLASH_END => Message::FlashEnd(FlashEndRepr::decode(id, data)?),
        ids::FLASH_DATA => Message::FlashData(FlashDataRepr::decode(id, data)?),
        _ if emcy::node_of(id).is_some() => Message::Emcy(EmcyRepr::decode(id, data)?),
        _ if feedback::joint_of(id).is_some() => Message::Feedback(FeedbackRepr::decode(id, data)?),
        _ if heartbeat::node_of(id).is_some() => Message::Heartbeat(HeartbeatRepr::decode(id, data)?),
        _ => return Err(DecodeError::UnknownId { id }),
    })
}

/// Decode a frame. The FD flag is not checked: a classic frame with the right length is
/// accepted as well.
///
/// # Errors
/// As [`decode`].
pub fn decode_frame(frame: &CanFrame) -> Result<Message, DecodeError> {
    decode(frame.id(), frame.data())
}

/// Encode a message as a CAN FD frame with bit-rate switching (every message of the protocol is
/// sent as CAN FD with BRS).
#[must_use]
pub fn encode(msg: &Message) -> CanFrame {
    let mut buf = [0u8; MAX_FD_LEN];
    let len = msg.encode_into(&mut buf).unwrap_or(0);
    // Every message length is a valid CAN FD length and every identifier is 11-bit, so this
    // cannot fail; the fallback keeps the function total.
    CanFrame::new_fd(msg.id(), buf.get(..len).unwrap_or(&[])).unwrap_or(CanFrame::PLACEHOLDER)
}

macro_rules! from_repr {
    ($($variant:ident($repr:ty)),*) => {
        $(impl From<$repr> for Message {
            fn from(m: $repr) -> Self {
                Message::$variant(m)
            }
        })*
    };
}
from_repr!(
    EStop(EStopRepr),
    Nmt(NmtRepr),
    ArmCommand(ArmCommandRepr),
    BaseCommand(BaseCommandRepr),
    Emcy(EmcyRepr),
    Feedback(FeedbackRepr),
    ObjectPose(ObjectPoseRepr),
    Heartbeat(HeartbeatRepr),
    FlashBegin(FlashBeginRepr),
    FlashData(FlashDataRepr),
    FlashEnd(FlashEndRepr),
    FlashStatus(FlashStatusRepr)
);

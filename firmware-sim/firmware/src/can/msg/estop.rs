//! E-stop (id 0x000, the highest priority): any node → all, on both buses.
//!
//! `Engage` makes every drive quick-stop and latch an E-stop fault, and the controller latch
//! FAULT; the source repeats it every 100 ms while the stop is asserted. `Release` only allows a
//! later NMT fault reset to clear the latch: it never restarts motion by itself.
//!
//! | bytes | signal | type | values |
//! |---|---|---|---|
//! | 0 | `Action` | u8 | 1 = engage, 2 = release |
//! | 1 | `Source` | u8 | node id of the sender, 1..=0x7F |

use super::impl_message_repr;
use crate::can::bytes::{get_u8, set_u8};
use crate::can::error::DecodeError;
use crate::can::ids::ESTOP;

/// Data length in bytes.
pub const LEN: usize = 2;

/// Byte ranges.
pub mod field {
    use crate::can::bytes::Field;
    /// Action.
    pub const ACTION: Field = 0..1;
    /// Source node id.
    pub const SOURCE: Field = 1..2;
}

/// What the E-stop frame asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EStopAction {
    /// 1: stop now and latch.
    Engage,
    /// 2: the stop condition is gone; a fault reset may now clear the latch.
    Release,
}

view!(
    /// Byte view of an E-stop frame.
    EStopFrame,
    LEN
);

impl<T: AsRef<[u8]>> EStopFrame<T> {
    /// Raw `Action`.
    pub fn action(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::ACTION)
    }
    /// Raw `Source`.
    pub fn source(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::SOURCE)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> EStopFrame<T> {
    /// Set raw `Action`.
    pub fn set_action(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::ACTION, v)
    }
    /// Set raw `Source`.
    pub fn set_source(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::SOURCE, v)
    }
}

/// An E-stop message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EStopRepr {
    /// Engage or release.
    pub action: EStopAction,
    source: u8,
}

impl EStopRepr {
    /// An E-stop from node `source` (1..=0x7F); `None` otherwise.
    #[must_use]
    pub const fn new(action: EStopAction, source: u8) -> Option<Self> {
        if source == 0 || source > 0x7F {
            None
        } else {
            Some(EStopRepr { action, source })
        }
    }

    /// Node id of the sender.
    #[must_use]
    pub const fn source(&self) -> u8 {
        self.source
    }

    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &EStopFrame<T>) -> Result<Self, DecodeError> {
        if id != ESTOP {
            return Err(DecodeError::WrongId { id });
        }
        frame.check_len().map_err(|e| e.at(id))?;
        let action = match frame.action() {
            1 => EStopAction::Engage,
            2 => EStopAction::Release,
            _ => return Err(DecodeError::OutOfRange { id, signal: "Action" }),
        };
        EStopRepr::new(action, frame.source()).ok_or(DecodeError::OutOfRange { id, signal: "Source" })
    }

    /// Write into a view of at least [`LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut EStopFrame<T>) {
        frame.set_action(match self.action {
            EStopAction::Engage => 1,
            EStopAction::Release => 2,
        });
        frame.set_source(self.source);
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        ESTOP
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        "EStop"
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        let action = match self.action {
            EStopAction::Engage => 1.0,
            EStopAction::Release => 2.0,
        };
        f("Action", action);
        f("Source", f64::from(self.source));
    }
}

impl_message_repr!(EStopRepr, EStopFrame);

//! Emergency (id 0x080 + node id, 8 bytes, CiA 301 layout): sent by the controller or a drive on
//! every fault transition: once when a fault appears (its code) and once when the last fault is
//! cleared (code 0x0000, "error reset").
//!
//! | bytes | signal | type | meaning |
//! |---|---|---|---|
//! | 0..2 | `ErrorCode` | u16 | CiA 301 / 402 error code ([`FaultCode::emcy_code`]); unknown codes are refused |
//! | 2 | `ErrorRegister` | u8 | CiA 301 error register (object 1001h) after the transition; bit 6 must be 0 |
//! | 3 | `Counter` | u8 | EMCY counter of the sender, +1 per EMCY (wraps) |
//! | 4..8 | `Detail` | u32 | manufacturer specific: see `docs/can-protocol.md` (e.g. the stale-joint mask) |

use super::impl_message_repr;
use crate::can::bytes::{get_u16, get_u32, get_u8, set_u16, set_u32, set_u8};
use crate::can::codes::{ErrorRegister, FaultCode};
use crate::can::error::DecodeError;
use crate::can::ids::{Node, EMCY_BASE};

/// Data length in bytes.
pub const LEN: usize = 8;

/// Byte ranges.
pub mod field {
    use crate::can::bytes::Field;
    /// Error code.
    pub const ERROR_CODE: Field = 0..2;
    /// Error register.
    pub const ERROR_REGISTER: Field = 2..3;
    /// EMCY counter.
    pub const COUNTER: Field = 3..4;
    /// Manufacturer-specific detail.
    pub const DETAIL: Field = 4..8;
}

/// The EMCY identifier of `node`.
#[must_use]
pub const fn id_of(node: Node) -> u16 {
    EMCY_BASE + node.node_id() as u16
}

/// The node whose EMCY uses identifier `id`.
#[must_use]
pub const fn node_of(id: u16) -> Option<Node> {
    if id <= EMCY_BASE || id > EMCY_BASE + 0x7F {
        return None;
    }
    Node::from_node_id((id - EMCY_BASE) as u8)
}

view!(
    /// Byte view of an EMCY frame.
    EmcyFrame,
    LEN
);

impl<T: AsRef<[u8]>> EmcyFrame<T> {
    /// Raw `ErrorCode`.
    pub fn error_code(&self) -> u16 {
        get_u16(self.buffer.as_ref(), field::ERROR_CODE)
    }
    /// Raw `ErrorRegister`.
    pub fn error_register(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::ERROR_REGISTER)
    }
    /// Raw `Counter`.
    pub fn counter(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::COUNTER)
    }
    /// Raw `Detail`.
    pub fn detail(&self) -> u32 {
        get_u32(self.buffer.as_ref(), field::DETAIL)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> EmcyFrame<T> {
    /// Set raw `ErrorCode`.
    pub fn set_error_code(&mut self, v: u16) {
        set_u16(self.buffer.as_mut(), field::ERROR_CODE, v)
    }
    /// Set raw `ErrorRegister`.
    pub fn set_error_register(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::ERROR_REGISTER, v)
    }
    /// Set raw `Counter`.
    pub fn set_counter(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::COUNTER, v)
    }
    /// Set raw `Detail`.
    pub fn set_detail(&mut self, v: u32) {
        set_u32(self.buffer.as_mut(), field::DETAIL, v)
    }
}

/// An emergency message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EmcyRepr {
    /// The sender (from the identifier).
    pub node: Node,
    /// The fault that appeared, or [`FaultCode::None`] when the faults were cleared.
    pub fault: FaultCode,
    /// The sender's error register after the transition.
    pub error_register: ErrorRegister,
    /// EMCY counter.
    pub counter: u8,
    /// Manufacturer-specific detail.
    pub detail: u32,
}

impl EmcyRepr {
    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &EmcyFrame<T>) -> Result<Self, DecodeError> {
        let node = node_of(id).ok_or(DecodeError::WrongId { id })?;
        frame.check_len().map_err(|e| e.at(id))?;
        Ok(EmcyRepr {
            node,
            fault: FaultCode::from_emcy_code(frame.error_code())
                .ok_or(DecodeError::OutOfRange { id, signal: "ErrorCode" })?,
            error_register: ErrorRegister::from_bits(frame.error_register())
                .ok_or(DecodeError::OutOfRange { id, signal: "ErrorRegister" })?,
            counter: frame.counter(),
            detail: frame.detail(),
        })
    }

    /// Write into a view of at least [`LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut EmcyFrame<T>) {
        frame.set_error_code(self.fault.emcy_code());
        frame.set_error_register(self.error_register.bits());
        frame.set_counter(self.counter);
        frame.set_detail(self.detail);
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        id_of(self.node)
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        match self.node {
            Node::Controller => "EmcyController",
            Node::Drive(j) => {
                ["EmcyA1", "EmcyA2", "EmcyA3", "EmcyA4", "EmcyA5", "EmcyA6", "EmcyA7", "EmcyX", "EmcyY", "EmcyYaw"]
                    [j.index()]
            }
        }
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("ErrorCode", f64::from(self.fault.emcy_code()));
        f("ErrorRegister", f64::from(self.error_register.bits()));
        f("Counter", f64::from(self.counter));
        f("Detail", f64::from(self.detail));
    }
}

impl_message_repr!(EmcyRepr, EmcyFrame);

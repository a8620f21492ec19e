//! Heartbeat (id 0x700 + node id, 3 bytes): every node every 100 ms (the controller on both
//! buses). CiA 301's one-byte heartbeat plus a counter and the error register.
//!
//! | bytes | signal | type | meaning |
//! |---|---|---|---|
//! | 0 | `State` | u8 | NMT state: 0x00 boot-up, 0x04 stopped, 0x05 operational, 0x7F pre-operational |
//! | 1 | `Counter` | u8 | +1 per heartbeat (wraps): a repeated value means a stuck sender |
//! | 2 | `ErrorRegister` | u8 | CiA 301 error register; nonzero while a fault is latched; bit 6 must be 0 |

use super::impl_message_repr;
use crate::can::bytes::{get_u8, set_u8};
use crate::can::codes::{ErrorRegister, NmtState};
use crate::can::error::DecodeError;
use crate::can::ids::{Node, HEARTBEAT_BASE};

/// Data length in bytes.
pub const LEN: usize = 3;

/// Byte ranges.
pub mod field {
    use crate::can::bytes::Field;
    /// NMT state.
    pub const STATE: Field = 0..1;
    /// Heartbeat counter.
    pub const COUNTER: Field = 1..2;
    /// Error register.
    pub const ERROR_REGISTER: Field = 2..3;
}

/// The heartbeat identifier of `node`.
#[must_use]
pub const fn id_of(node: Node) -> u16 {
    HEARTBEAT_BASE + node.node_id() as u16
}

/// The node whose heartbeat uses identifier `id`.
#[must_use]
pub const fn node_of(id: u16) -> Option<Node> {
    if id <= HEARTBEAT_BASE || id > HEARTBEAT_BASE + 0x7F {
        return None;
    }
    Node::from_node_id((id - HEARTBEAT_BASE) as u8)
}

view!(
    /// Byte view of a heartbeat frame.
    HeartbeatFrame,
    LEN
);

impl<T: AsRef<[u8]>> HeartbeatFrame<T> {
    /// Raw `State`.
    pub fn state(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::STATE)
    }
    /// Raw `Counter`.
    pub fn counter(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::COUNTER)
    }
    /// Raw `ErrorRegister`.
    pub fn error_register(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::ERROR_REGISTER)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> HeartbeatFrame<T> {
    /// Set raw `State`.
    pub fn set_state(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::STATE, v)
    }
    /// Set raw `Counter`.
    pub fn set_counter(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::COUNTER, v)
    }
    /// Set raw `ErrorRegister`.
    pub fn set_error_register(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::ERROR_REGISTER, v)
    }
}

/// A heartbeat.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct HeartbeatRepr {
    /// The sender (from the identifier).
    pub node: Node,
    /// NMT state.
    pub state: NmtState,
    /// Heartbeat counter.
    pub counter: u8,
    /// Error register.
    pub error_register: ErrorRegister,
}

impl HeartbeatRepr {
    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &HeartbeatFrame<T>) -> Result<Self, DecodeError> {
        let node = node_of(id).ok_or(DecodeError::WrongId { id })?;
        frame.check_len().map_err(|e| e.at(id))?;
        Ok(HeartbeatRepr {
            node,
            state: NmtState::from_u8(frame.state()).ok_or(DecodeError::OutOfRange { id, signal: "State" })?,
            counter: frame.counter(),
            error_register: ErrorRegister::from_bits(frame.error_register())
                .ok_or(DecodeError::OutOfRange { id, signal: "ErrorRegister" })?,
        })
    }

    /// Write into a view of at least [`LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut HeartbeatFrame<T>) {
        frame.set_state(self.state.to_u8());
        frame.set_counter(self.counter);
        frame.set_error_register(self.error_register.bits());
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
            Node::Controller => "HeartbeatController",
            Node::Drive(j) => [
                "HeartbeatA1",
                "HeartbeatA2",
                "HeartbeatA3",
                "HeartbeatA4",
                "HeartbeatA5",
                "HeartbeatA6",
                "HeartbeatA7",
                "HeartbeatX",
                "HeartbeatY",
                "HeartbeatYaw",
            ][j.index()],
        }
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("State", f64::from(self.state.to_u8()));
        f("Counter", f64::from(self.counter));
        f("ErrorRegister", f64::from(self.error_register.bits()));
    }
}

impl_message_repr!(HeartbeatRepr, HeartbeatFrame);

//! NMT / drive-state command (id 0x001): controller or host → drives or controller, both buses.
//!
//! CiA 301 NMT layout (command specifier, then node id, 0 = all nodes) with two drive-state
//! commands added: fault reset and quick stop.
//!
//! | bytes | signal | type | values |
//! |---|---|---|---|
//! | 0 | `Command` | u8 | 0x01 start, 0x02 stop, 0x80 pre-operational, 0x81 reset node, 0x82 reset communication, 0x90 fault reset, 0x91 quick stop |
//! | 1 | `Target` | u8 | 0 = all nodes, or the node id of the controller or a drive |

use super::impl_message_repr;
use crate::can::bytes::{get_u8, set_u8};
use crate::can::codes::NmtCommand;
use crate::can::error::DecodeError;
use crate::can::ids::{Node, NMT};

/// Data length in bytes.
pub const LEN: usize = 2;

/// Byte ranges.
pub mod field {
    use crate::can::bytes::Field;
    /// Command specifier.
    pub const COMMAND: Field = 0..1;
    /// Target node id (0 = all).
    pub const TARGET: Field = 1..2;
}

view!(
    /// Byte view of an NMT frame.
    NmtFrame,
    LEN
);

impl<T: AsRef<[u8]>> NmtFrame<T> {
    /// Raw `Command`.
    pub fn command(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::COMMAND)
    }
    /// Raw `Target`.
    pub fn target(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::TARGET)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> NmtFrame<T> {
    /// Set raw `Command`.
    pub fn set_command(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::COMMAND, v)
    }
    /// Set raw `Target`.
    pub fn set_target(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::TARGET, v)
    }
}

/// An NMT / drive-state command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct NmtRepr {
    /// What to do.
    pub command: NmtCommand,
    /// Whom: `None` = every node on the bus.
    pub target: Option<Node>,
}

impl NmtRepr {
    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &NmtFrame<T>) -> Result<Self, DecodeError> {
        if id != NMT {
            return Err(DecodeError::WrongId { id });
        }
        frame.check_len().map_err(|e| e.at(id))?;
        let command = NmtCommand::from_u8(frame.command()).ok_or(DecodeError::OutOfRange { id, signal: "Command" })?;
        let target = match frame.target() {
            0 => None,
            n => Some(Node::from_node_id(n).ok_or(DecodeError::OutOfRange { id, signal: "Target" })?),
        };
        Ok(NmtRepr { command, target })
    }

    /// Write into a view of at least [`LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut NmtFrame<T>) {
        frame.set_command(self.command.to_u8());
        frame.set_target(self.target.map_or(0, Node::node_id));
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        NMT
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        "Nmt"
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("Command", f64::from(self.command.to_u8()));
        f("Target", f64::from(self.target.map_or(0, Node::node_id)));
    }
}

impl_message_repr!(NmtRepr, NmtFrame);

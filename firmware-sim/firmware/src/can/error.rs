//! Why a frame was refused.
//!
//! Every parser returns one of these instead of panicking or guessing. `signal` names are the
//! DBC signal names of `docs/asvm.dbc`, so a refusal can be looked up in the wire contract.

use core::fmt;

/// A frame that is not a valid message of this protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DecodeError {
    /// The identifier belongs to no message of the protocol (or is not an 11-bit identifier).
    UnknownId {
        /// The identifier received.
        id: u16,
    },
    /// A message parser was given another message's identifier.
    WrongId {
        /// The identifier received.
        id: u16,
    },
    /// The data length is not the message's fixed length.
    Length {
        /// The identifier received.
        id: u16,
        /// The message's length in bytes.
        expected: usize,
        /// The length received.
        actual: usize,
    },
    /// A signal holds a value outside its documented range or set of values.
    OutOfRange {
        /// The identifier received.
        id: u16,
        /// The DBC signal name.
        signal: &'static str,
    },
    /// Reserved bits or padding bytes are not zero.
    Reserved {
        /// The identifier received.
        id: u16,
    },
}

impl DecodeError {
    /// The identifier of the refused frame.
    #[must_use]
    pub const fn id(&self) -> u16 {
        match *self {
            DecodeError::UnknownId { id }
            | DecodeError::WrongId { id }
            | DecodeError::Length { id, .. }
            | DecodeError::OutOfRange { id, .. }
            | DecodeError::Reserved { id } => id,
        }
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::UnknownId { id } => write!(f, "unknown CAN id 0x{id:03X}"),
            DecodeError::WrongId { id } => write!(f, "CAN id 0x{id:03X} is not this message"),
            DecodeError::Length { id, expected, actual } => {
                write!(f, "CAN id 0x{id:03X}: length {actual}, expected {expected}")
            }
            DecodeError::OutOfRange { id, signal } => {
                write!(f, "CAN id 0x{id:03X}: signal {signal} out of range")
            }
            DecodeError::Reserved { id } => write!(f, "CAN id 0x{id:03X}: reserved bits set"),
        }
    }
}

impl core::error::Error for DecodeError {}

/// A buffer whose length is not the message's fixed length (from a view's `check_len`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LengthError {
    /// The message's length in bytes.
    pub expected: usize,
    /// The buffer's length.
    pub actual: usize,
}

impl LengthError {
    /// The same error as a [`DecodeError`] for the frame with identifier `id`.
    #[must_use]
    pub const fn at(self, id: u16) -> DecodeError {
        DecodeError::Length { id, expected: self.expected, actual: self.actual }
    }
}

/// Ok if `actual == expected`.
pub(crate) const fn check_exact(actual: usize, expected: usize) -> Result<(), LengthError> {
    if actual == expected {
        Ok(())
    } else {
        Err(LengthError { expected, actual })
    }
}

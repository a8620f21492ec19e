//! One module per message: a byte view and a validated `Repr` for each.
//!
//! The pattern is smoltcp's `wire`: `XFrame<T: AsRef<[u8]>>` wraps the data bytes of a frame
//! (`new_unchecked`, `new_checked`, `check_len`, raw getters and setters, byte ranges named in
//! `mod field`), and a small `Copy` `XRepr` holds the meaning with `parse(id, &frame)`,
//! `emit(&mut frame)` and `buffer_len()`. Parsing checks the identifier, the exact length, every
//! value's range and that reserved bits are zero, and never panics; emitting cannot fail because a
//! `Repr` can only hold valid values. All multi-byte fields are little-endian.
//!
//! [`MessageRepr`] gives every `Repr` the same face so that [`crate::can::Message`] can dispatch.

use super::error::DecodeError;

/// Define a byte view type with the common constructors.
macro_rules! view {
    ($(#[$meta:meta])* $name:ident, $len:expr) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub struct $name<T: AsRef<[u8]>> {
            buffer: T,
        }

        impl<T: AsRef<[u8]>> $name<T> {
            /// Wrap a buffer without checking its length. Accessors never panic: on a short
            /// buffer they read zeros and setters write nothing.
            pub const fn new_unchecked(buffer: T) -> Self {
                Self { buffer }
            }

            /// Wrap a buffer after [`Self::check_len`].
            pub fn new_checked(buffer: T) -> Result<Self, $crate::can::error::LengthError> {
                let frame = Self::new_unchecked(buffer);
                frame.check_len()?;
                Ok(frame)
            }

            /// Ok if the buffer has exactly the message's length.
            pub fn check_len(&self) -> Result<(), $crate::can::error::LengthError> {
                $crate::can::error::check_exact(self.buffer.as_ref().len(), $len)
            }

            /// The wrapped buffer.
            pub fn into_inner(self) -> T {
                self.buffer
            }
        }
    };
}

pub mod command;
pub mod emcy;
pub mod estop;
pub mod feedback;
pub mod flash;
pub mod heartbeat;
pub mod nmt;
pub mod pose;

/// The common face of every message `Repr`.
pub trait MessageRepr: Sized + Copy {
    /// The message's name in `docs/asvm.dbc`.
    fn name(&self) -> &'static str;
    /// The CAN identifier.
    fn id(&self) -> u16;
    /// The data length in bytes.
    fn buffer_len(&self) -> usize;
    /// Check the length, then parse (the identifier is checked too).
    fn decode(id: u16, data: &[u8]) -> Result<Self, DecodeError>;
    /// Write the message into `buf[..buffer_len()]` (bytes past a short buffer are dropped).
    fn encode_into(&self, buf: &mut [u8]);
    /// Call `f(signal name, physical value)` for every DBC signal of the message, in DBC order.
    fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64));
}

/// Implement [`MessageRepr`] for a `Repr` whose view is `$view` (`parse(id, &view)`, `emit`).
macro_rules! impl_message_repr {
    ($repr:ty, $view:ident) => {
        impl $crate::can::msg::MessageRepr for $repr {
            fn name(&self) -> &'static str {
                <$repr>::name(self)
            }
            fn id(&self) -> u16 {
                <$repr>::id(self)
            }
            fn buffer_len(&self) -> usize {
                <$repr>::buffer_len(self)
            }
            fn decode(id: u16, data: &[u8]) -> Result<Self, $crate::can::error::DecodeError> {
                let frame = $view::new_checked(data).map_err(|e| e.at(id))?;
                <$repr>::parse(id, &frame)
            }
            fn encode_into(&self, buf: &mut [u8]) {
                let mut frame = $view::new_unchecked(buf);
                self.emit(&mut frame);
            }
            fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
                <$repr>::visit_signals(self, f)
            }
        }
    };
}
pub(crate) use impl_message_repr;

//! The packed cyclic command, one per bus and 1 ms cycle (controller → all drives of the bus).
//!
//! It doubles as SYNC: each drive applies its velocity on reception, latches its measurements and
//! answers with its feedback frame, echoing the low byte of `Seq`. The sequence number advances
//! by one per cycle (wrapping at 2^16); the drive's command watchdog only accepts a command whose
//! `Seq` is ahead of the last accepted one (`1 <= seq - last <= 0x7FFF`, wrapping).
//!
//! Layout for `N` axes (`N` = 7 on the arm bus, id 0x010, 20 bytes; `N` = 3 on the base bus, id
//! 0x011, 12 bytes):
//!
//! | bytes | signal | type | scale | meaning |
//! |---|---|---|---|---|
//! | 0..2 | `Seq` | u16 | 1 | cycle sequence number |
//! | 2+2i..4+2i | `<joint>_Velocity` | i16 | 1e-4 rad/s or m/s | velocity command of axis i, ±3.2767 (-32768 reserved) |
//! | 2+2N + i/2, low nibble for even i, high for odd | `<joint>_Control` | u4 | 1 | CiA 402 controlword bits 0..3 |
//! | rest | – | – | – | reserved, zero (padding to the CAN FD length) |

use super::impl_message_repr;
use crate::can::bytes::{all_zero, get_i16, get_u16, get_u8, set_i16, set_u16, set_u8, zero};
use crate::can::cia402::ControlWord;
use crate::can::error::{DecodeError, LengthError};
use crate::can::frame::fd_padded_len;
use crate::can::ids::{Joint, ARM_COMMAND, BASE_COMMAND};
use crate::can::units::CmdVelocity;

/// Bytes used by `n` axes before padding: sequence, velocities, control nibbles.
#[must_use]
pub const fn used_len(n: usize) -> usize {
    2 + 2 * n + n.div_ceil(2)
}

/// Data length of the command frame for `n` axes (padded to a CAN FD length).
#[must_use]
pub const fn frame_len(n: usize) -> usize {
    match fd_padded_len(used_len(n)) {
        Some(l) => l,
        None => 64,
    }
}

/// Data length of the arm command (7 axes): 20 bytes.
pub const ARM_LEN: usize = frame_len(7);
/// Data length of the base command (3 axes): 12 bytes.
pub const BASE_LEN: usize = frame_len(3);
const _: () = assert!(ARM_LEN == 20 && BASE_LEN == 12);

/// Byte ranges (those that depend on the axis count are functions).
pub mod field {
    use crate::can::bytes::Field;
    /// Cycle sequence number.
    pub const SEQ: Field = 0..2;
    /// Velocity command of axis `i`.
    #[must_use]
    pub const fn velocity(i: usize) -> Field {
        2 + 2 * i..4 + 2 * i
    }
    /// The byte holding the control nibble of axis `i` of `n` (low nibble for even `i`).
    #[must_use]
    pub const fn control(n: usize, i: usize) -> Field {
        let b = 2 + 2 * n + i / 2;
        b..b + 1
    }
}

view!(
    /// Byte view of an arm command frame (7 axes).
    ArmCommandFrame,
    ARM_LEN
);
view!(
    /// Byte view of a base command frame (3 axes).
    BaseCommandFrame,
    BASE_LEN
);

macro_rules! command_accessors {
    ($view:ident, $n:expr) => {
        impl<T: AsRef<[u8]>> $view<T> {
            /// Number of axes.
            pub const AXES: usize = $n;
            /// Raw `Seq`.
            pub fn seq(&self) -> u16 {
                get_u16(self.buffer.as_ref(), field::SEQ)
            }
            /// Raw velocity of axis `i` (0 if `i` is out of range).
            pub fn velocity(&self, i: usize) -> i16 {
                if i >= $n {
                    return 0;
                }
                get_i16(self.buffer.as_ref(), field::velocity(i))
            }
            /// Control nibble of axis `i` (0 if `i` is out of range).
            pub fn control(&self, i: usize) -> u8 {
                if i >= $n {
                    return 0;
                }
                let b = get_u8(self.buffer.as_ref(), field::control($n, i));
                if i % 2 == 0 {
                    b & 0x0F
                } else {
                    b >> 4
                }
            }
            /// True if the unused high nibble (odd axis counts) and padding bytes are zero.
            pub fn reserved_is_zero(&self) -> bool {
                let buf = self.buffer.as_ref();
                let last = field::control($n, $n - 1);
                let nibble_ok = $n % 2 == 0 || get_u8(buf, last.clone()) >> 4 == 0;
                nibble_ok && all_zero(buf, last.end..buf.len())
            }
        }

        impl<T: AsRef<[u8]> + AsMut<[u8]>> $view<T> {
            /// Set raw `Seq`.
            pub fn set_seq(&mut self, v: u16) {
                set_u16(self.buffer.as_mut(), field::SEQ, v)
            }
            /// Set raw velocity of axis `i` (ignored if out of range).
            pub fn set_velocity(&mut self, i: usize, v: i16) {
                if i < $n {
                    set_i16(self.buffer.as_mut(), field::velocity(i), v)
                }
            }
            /// Set the control nibble of axis `i` (low 4 bits of `v`; ignored if out of range).
            pub fn set_control(&mut self, i: usize, v: u8) {
                if i >= $n {
                    return;
                }
                let f = field::control($n, i);
                let old = get_u8(self.buffer.as_ref(), f.clone());
                let new = if i % 2 == 0 { (old & 0xF0) | (v & 0x0F) } else { (old & 0x0F) | ((v & 0x0F) << 4) };
                set_u8(self.buffer.as_mut(), f, new)
            }
            /// Zero the unused high nibble and the padding bytes.
            pub fn clear_reserved(&mut self) {
                let last = field::control($n, $n - 1);
                if $n % 2 == 1 {
                    let b = get_u8(self.buffer.as_ref(), last.clone());
                    set_u8(self.buffer.as_mut(), last.clone(), b & 0x0F);
                }
                let len = self.buffer.as_ref().len();
                zero(self.buffer.as_mut(), last.end..len);
            }
        }
    };
}
command_accessors!(ArmCommandFrame, 7);
command_accessors!(BaseCommandFrame, 3);

/// Velocity and controlword of one axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct AxisCommand {
    /// Commanded velocity (rad/s or m/s).
    pub velocity: CmdVelocity,
    /// CiA 402 controlword bits 0..=3.
    pub control: ControlWord,
}

/// The cyclic command of one bus with `N` axes (7: [`ArmCommandRepr`], 3: [`BaseCommandRepr`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CommandRepr<const N: usize> {
    /// Cycle sequence number.
    pub seq: u16,
    /// Per axis, in [`Joint::ARM`] or [`Joint::BASE`] order.
    pub axes: [AxisCommand; N],
}

/// The arm bus command (id 0x010).
pub type ArmCommandRepr = CommandRepr<7>;
/// The base bus command (id 0x011).
pub type BaseCommandRepr = CommandRepr<3>;

/// DBC signal names of the velocities, indexed by [`Joint::index`].
const VELOCITY_NAMES: [&str; 10] = [
    "A1_Velocity",
    "A2_Velocity",
    "A3_Velocity",
    "A4_Velocity",
    "A5_Velocity",
    "A6_Velocity",
    "A7_Velocity",
    "X_Velocity",
    "Y_Velocity",
    "Yaw_Velocity",
];
/// DBC signal names of the control nibbles, indexed by [`Joint::index`].
const CONTROL_NAMES: [&str; 10] = [
    "A1_Control",
    "A2_Control",
    "A3_Control",
    "A4_Control",
    "A5_Control",
    "A6_Control",
    "A7_Control",
    "X_Control",
    "Y_Control",
    "Yaw_Control",
];

macro_rules! command_repr {
    ($n:expr, $view:ident, $id:expr, $name:expr, $joints:expr) => {
        impl CommandRepr<$n> {
            /// The joints of the axes, in frame order.
            pub const JOINTS: [Joint; $n] = $joints;
            /// CAN identifier.
            pub const ID: u16 = $id;
            /// Data length.
            pub const LEN: usize = frame_len($n);

            /// All axes at zero velocity with the same controlword.
            #[must_use]
            pub const fn uniform(seq: u16, control: ControlWord) -> Self {
                CommandRepr { seq, axes: [AxisCommand { velocity: CmdVelocity::ZERO, control }; $n] }
            }

            /// The command of `joint` (`None` if it is not on this bus).
            #[must_use]
            pub fn axis(&self, joint: Joint) -> Option<&AxisCommand> {
                Self::JOINTS.iter().position(|j| *j == joint).and_then(|i| self.axes.get(i))
            }

            /// Parse and validate.
            pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &$view<T>) -> Result<Self, DecodeError> {
                if id != $id {
                    return Err(DecodeError::WrongId { id });
                }
                frame.check_len().map_err(|e: LengthError| e.at(id))?;
                let mut axes = [AxisCommand::default(); $n];
                for ((i, axis), joint) in axes.iter_mut().enumerate().zip(Self::JOINTS) {
                    axis.velocity = CmdVelocity::from_raw(frame.velocity(i))
                        .ok_or(DecodeError::OutOfRange { id, signal: VELOCITY_NAMES[joint.index()] })?;
                    axis.control = ControlWord::from_bits(frame.control(i))
                        .ok_or(DecodeError::OutOfRange { id, signal: CONTROL_NAMES[joint.index()] })?;
                }
                if !frame.reserved_is_zero() {
                    return Err(DecodeError::Reserved { id });
                }
                Ok(CommandRepr { seq: frame.seq(), axes })
            }

            /// Write into a view of at least [`Self::LEN`] bytes (padding is zeroed).
            pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut $view<T>) {
                frame.set_seq(self.seq);
                for (i, axis) in self.axes.iter().enumerate() {
                    frame.set_velocity(i, axis.velocity.raw());
                    frame.set_control(i, axis.control.bits());
                }
                frame.clear_reserved();
            }

            /// Data length.
            #[must_use]
            pub const fn buffer_len(&self) -> usize {
                Self::LEN
            }
            /// CAN identifier.
            #[must_use]
            pub const fn id(&self) -> u16 {
                $id
            }
            /// DBC message name.
            #[must_use]
            pub const fn name(&self) -> &'static str {
                $name
            }
            /// Signals in DBC order.
            pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
                f("Seq", f64::from(self.seq));
                for (axis, joint) in self.axes.iter().zip(Self::JOINTS) {
                    f(VELOCITY_NAMES[joint.index()], axis.velocity.to_si());
                }
                for (axis, joint) in self.axes.iter().zip(Self::JOINTS) {
                    f(CONTROL_NAMES[joint.index()], f64::from(axis.control.bits()));
                }
            }
        }

        impl_message_repr!(CommandRepr<$n>, $view);
    };
}
command_repr!(7, ArmCommandFrame, ARM_COMMAND, "ArmCommand", Joint::ARM);
command_repr!(3, BaseCommandFrame, BASE_COMMAND, "BaseCommand", Joint::BASE);

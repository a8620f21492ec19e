//! Object pose (id 0x200, 24 bytes, ~100 Hz, base bus): object tracker → controller. The pose of
//! the object (the pitcher) in the world frame.
//!
//! | bytes | signal | type | scale | meaning |
//! |---|---|---|---|---|
//! | 0..2 | `Seq` | u16 | 1 | measurement sequence number (+1 per measurement, wraps) |
//! | 2, bit 0 | `Valid` | bit | 1 | 1 = the object is tracked; 0 = lost (pose fields unspecified) |
//! | 2 bits 1..8, 3 | – | – | – | reserved, zero |
//! | 4..8, 8..12, 12..16 | `X`, `Y`, `Z` | i32 | 1e-6 m | position (1 µm, ±2147 m) |
//! | 16..18 .. 22..24 | `Qw`, `Qx`, `Qy`, `Qz` | i16 | 1/32767 | unit quaternion (w, x, y, z), ±1 |
//!
//! A valid pose must have a quaternion norm within 1% of 1 (checked in integers) and no reserved
//! (most negative) raw values; an invalid pose is accepted with any contents but those reserved
//! values.

use super::impl_message_repr;
use crate::can::bytes::{all_zero, get_i16, get_i32, get_u16, get_u8, set_i16, set_i32, set_u16, set_u8, zero};
use crate::can::error::DecodeError;
use crate::can::ids::OBJECT_POSE;
use crate::can::units::{PoseCoord, QuatComponent};

/// Data length in bytes.
pub const LEN: usize = 24;

/// Byte ranges.
pub mod field {
    use crate::can::bytes::Field;
    /// Sequence number.
    pub const SEQ: Field = 0..2;
    /// Flags (bit 0: valid).
    pub const FLAGS: Field = 2..3;
    /// Reserved byte.
    pub const RESERVED: Field = 3..4;
    /// Position coordinate `i` (x, y, z).
    #[must_use]
    pub const fn position(i: usize) -> Field {
        4 + 4 * i..8 + 4 * i
    }
    /// Quaternion component `i` (w, x, y, z).
    #[must_use]
    pub const fn quat(i: usize) -> Field {
        16 + 2 * i..18 + 2 * i
    }
}

const FLAG_VALID: u8 = 0x01;
/// |q|² bounds for a valid pose: within ±2% of 32767² (that is, |q| within about 1% of 1).
const NORM2_MIN: i64 = 32_767 * 32_767 * 98 / 100;
const NORM2_MAX: i64 = 32_767 * 32_767 * 102 / 100;

view!(
    /// Byte view of an object-pose frame.
    ObjectPoseFrame,
    LEN
);

impl<T: AsRef<[u8]>> ObjectPoseFrame<T> {
    /// Raw `Seq`.
    pub fn seq(&self) -> u16 {
        get_u16(self.buffer.as_ref(), field::SEQ)
    }
    /// Raw flags byte.
    pub fn flags(&self) -> u8 {
        get_u8(self.buffer.as_ref(), field::FLAGS)
    }
    /// Raw position coordinate `i` (0 = x, 1 = y, 2 = z; 0 if out of range).
    pub fn position(&self, i: usize) -> i32 {
        if i >= 3 {
            return 0;
        }
        get_i32(self.buffer.as_ref(), field::position(i))
    }
    /// Raw quaternion component `i` (0 = w, 1 = x, 2 = y, 3 = z; 0 if out of range).
    pub fn quat(&self, i: usize) -> i16 {
        if i >= 4 {
            return 0;
        }
        get_i16(self.buffer.as_ref(), field::quat(i))
    }
    /// True if the reserved flag bits and byte are zero.
    pub fn reserved_is_zero(&self) -> bool {
        self.flags() & !FLAG_VALID == 0 && all_zero(self.buffer.as_ref(), field::RESERVED)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> ObjectPoseFrame<T> {
    /// Set raw `Seq`.
    pub fn set_seq(&mut self, v: u16) {
        set_u16(self.buffer.as_mut(), field::SEQ, v)
    }
    /// Set the flags byte.
    pub fn set_flags(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), field::FLAGS, v)
    }
    /// Set raw position coordinate `i` (ignored if out of range).
    pub fn set_position(&mut self, i: usize, v: i32) {
        if i < 3 {
            set_i32(self.buffer.as_mut(), field::position(i), v)
        }
    }
    /// Set raw quaternion component `i` (ignored if out of range).
    pub fn set_quat(&mut self, i: usize, v: i16) {
        if i < 4 {
            set_i16(self.buffer.as_mut(), field::quat(i), v)
        }
    }
    /// Zero the reserved byte.
    pub fn clear_reserved(&mut self) {
        zero(self.buffer.as_mut(), field::RESERVED)
    }
}

/// The object's pose in the world frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ObjectPoseRepr {
    /// Measurement sequence number.
    pub seq: u16,
    /// True if the object is tracked.
    pub valid: bool,
    position: [PoseCoord; 3],
    orientation: [QuatComponent; 4],
}

const POSITION_NAMES: [&str; 3] = ["X", "Y", "Z"];
const QUAT_NAMES: [&str; 4] = ["Qw", "Qx", "Qy", "Qz"];

fn norm2(q: &[QuatComponent; 4]) -> i64 {
    q.iter().map(|c| i64::from(c.raw()) * i64::from(c.raw())).sum()
}

impl ObjectPoseRepr {
    /// A valid pose: position in m, quaternion (w, x, y, z) of any nonzero norm (it is
    /// normalised). `None` if a value is NaN or out of range or the quaternion is (near) zero.
    #[must_use]
    pub fn new(seq: u16, position_m: [f64; 3], quat_wxyz: [f64; 4]) -> Option<Self> {
        let n = libm::sqrt(quat_wxyz.iter().map(|c| c * c).sum::<f64>());
        if n.is_nan() || n <= 1e-9 || !n.is_finite() {
            return None;
        }
        let mut position = [PoseCoord::ZERO; 3];
        for (dst, v) in position.iter_mut().zip(position_m) {
            *dst = PoseCoord::from_si(v)?;
        }
        let mut orientation = [QuatComponent::ZERO; 4];
        for (dst, v) in orientation.iter_mut().zip(quat_wxyz) {
            *dst = QuatComponent::from_si(v / n)?;
        }
        Some(ObjectPoseRepr { seq, valid: true, position, orientation })
    }

    /// "Object lost": not valid, pose fields zero.
    #[must_use]
    pub const fn lost(seq: u16) -> Self {
        ObjectPoseRepr { seq, valid: false, position: [PoseCoord::ZERO; 3], orientation: [QuatComponent::ZERO; 4] }
    }

    /// Position (x, y, z).
    #[must_use]
    pub const fn position(&self) -> [PoseCoord; 3] {
        self.position
    }

    /// Position in m.
    #[must_use]
    pub fn position_m(&self) -> [f64; 3] {
        self.position.map(PoseCoord::to_si)
    }

    /// Orientation quaternion (w, x, y, z).
    #[must_use]
    pub const fn orientation(&self) -> [QuatComponent; 4] {
        self.orientation
    }

    /// Orientation quaternion (w, x, y, z), renormalised to unit length (identity if invalid).
    #[must_use]
    pub fn orientation_unit(&self) -> [f64; 4] {
        let q = self.orientation.map(QuatComponent::to_si);
        let n = libm::sqrt(q.iter().map(|c| c * c).sum::<f64>());
        if n > 0.5 {
            q.map(|c| c / n)
        } else {
            [1.0, 0.0, 0.0, 0.0]
        }
    }

    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &ObjectPoseFrame<T>) -> Result<Self, DecodeError> {
        if id != OBJECT_POSE {
            return Err(DecodeError::WrongId { id });
        }
        frame.check_len().map_err(|e| e.at(id))?;
        if !frame.reserved_is_zero() {
            return Err(DecodeError::Reserved { id });
        }
        let mut position = [PoseCoord::ZERO; 3];
        for (i, (dst, name)) in position.iter_mut().zip(POSITION_NAMES).enumerate() {
            *dst = PoseCoord::from_raw(frame.position(i)).ok_or(DecodeError::OutOfRange { id, signal: name })?;
        }
        let mut orientation = [QuatComponent::ZERO; 4];
        for (i, (dst, name)) in orientation.iter_mut().zip(QUAT_NAMES).enumerate() {
            *dst = QuatComponent::from_raw(frame.quat(i)).ok_or(DecodeError::OutOfRange { id, signal: name })?;
        }
        let valid = frame.flags() & FLAG_VALID != 0;
        if valid && !(NORM2_MIN..=NORM2_MAX).contains(&norm2(&orientation)) {
            return Err(DecodeError::OutOfRange { id, signal: "Qw,Qx,Qy,Qz" });
        }
        Ok(ObjectPoseRepr { seq: frame.seq(), valid, position, orientation })
    }

    /// Write into a view of at least [`LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut ObjectPoseFrame<T>) {
        frame.set_seq(self.seq);
        frame.set_flags(if self.valid { FLAG_VALID } else { 0 });
        frame.clear_reserved();
        for (i, p) in self.position.iter().enumerate() {
            frame.set_position(i, p.raw());
        }
        for (i, q) in self.orientation.iter().enumerate() {
            frame.set_quat(i, q.raw());
        }
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        OBJECT_POSE
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        "ObjectPose"
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("Seq", f64::from(self.seq));
        f("Valid", if self.valid { 1.0 } else { 0.0 });
        for (p, name) in self.position.iter().zip(POSITION_NAMES) {
            f(name, p.to_si());
        }
        for (q, name) in self.orientation.iter().zip(QUAT_NAMES) {
            f(name, q.to_si());
        }
    }
}

impl_message_repr!(ObjectPoseRepr, ObjectPoseFrame);

//! The CAN frame that every layer above passes around: a standard 11-bit identifier, up to 64
//! data bytes, and the CAN FD / bit-rate-switch flags.
//!
//! [`CanFrame`] is `Copy`, fixed size (no allocation) and always valid: the identifier is at most
//! `0x7FF`, the length is a length a real controller can send (0..=8 for classic frames, one of
//! 0..=8, 12, 16, 20, 24, 32, 48, 64 for CAN FD) and bytes past the length are zero, so the derived
//! equality compares what is on the wire. It implements [`embedded_can::Frame`].

use core::fmt;

use embedded_can::{Id, StandardId};

/// Most data bytes of a CAN FD frame.
pub const MAX_FD_LEN: usize = 64;
/// Most data bytes of a classic CAN frame.
pub const MAX_CLASSIC_LEN: usize = 8;
/// Largest standard (11-bit) identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// The data length that a CAN FD DLC code (0..=15) stands for (ISO 11898-1:2015, table 5).
/// Codes above 15 are masked to their low 4 bits, as a controller's DLC register would.
#[must_use]
pub const fn dlc_to_len(dlc: u8) -> usize {
    match dlc & 0x0F {
        d @ 0..=8 => d as usize,
        9 => 12,
        10 => 16,
        11 => 20,
        12 => 24,
        13 => 32,
        14 => 48,
        _ => 64,
    }
}

/// The DLC code of a CAN FD data length, or `None` if a frame cannot have that length.
#[must_use]
pub const fn len_to_dlc(len: usize) -> Option<u8> {
    match len {
        0..=8 => Some(len as u8),
        12 => Some(9),
        16 => Some(10),
        20 => Some(11),
        24 => Some(12),
        32 => Some(13),
        48 => Some(14),
        64 => Some(15),
        _ => None,
    }
}

/// The smallest CAN FD data length that holds `len` bytes (`None` past 64). A CAN FD frame
/// whose payload is not one of the FD lengths is padded to this length.
#[must_use]
pub const fn fd_padded_len(len: usize) -> Option<usize> {
    match len {
        0..=8 => Some(len),
        9..=12 => Some(12),
        13..=16 => Some(16),
        17..=20 => Some(20),
        21..=24 => Some(24),
        25..=32 => Some(32),
        33..=48 => Some(48),
        49..=64 => Some(64),
        _ => None,
    }
}

const FLAG_FD: u8 = 0b01;
const FLAG_BRS: u8 = 0b10;

/// A standard-identifier CAN or CAN FD data frame (no remote frames: CAN FD has none and the
/// protocol uses none).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: u16,
    len: u8,
    flags: u8,
    data: [u8; MAX_FD_LEN],
}

impl CanFrame {
    /// An empty classic frame with identifier 0: the fallback of total functions.
    pub const PLACEHOLDER: CanFrame = CanFrame { id: 0, len: 0, flags: 0, data: [0; MAX_FD_LEN] };

    /// A CAN FD frame with bit-rate switching. `data` is padded with zero bytes to the next CAN FD
    /// length ([`fd_padded_len`]). `None` if `id > 0x7FF` or `data` is longer than 64 bytes.
    #[must_use]
    pub fn new_fd(id: u16, data: &[u8]) -> Option<Self> {
        let len = fd_padded_len(data.len())?;
        Self::build(id, data, len, FLAG_FD | FLAG_BRS)
    }

    /// A classic CAN data frame. `None` if `id > 0x7FF` or `data` is longer than 8 bytes.
    #[must_use]
    pub fn new_classic(id: u16, data: &[u8]) -> Option<Self> {
        if data.len() > MAX_CLASSIC_LEN {
            return None;
        }
        Self::build(id, data, data.len(), 0)
    }

    fn build(id: u16, data: &[u8], len: usize, flags: u8) -> Option<Self> {
        if id > MAX_STANDARD_ID || len > MAX_FD_LEN || data.len() > len {
            return None;
        }
        let mut buf = [0u8; MAX_FD_LEN];
        for (dst, src) in buf.iter_mut().zip(data) {
            *dst = *src;
        }
        Some(CanFrame { id, len: len as u8, flags, data: buf })
    }

    /// The same frame with bit-rate switching on or off (CAN FD frames only; a classic frame is
    /// returned unchanged).
    #[must_use]
    pub const fn with_brs(mut self, brs: bool) -> Self {
        if self.flags & FLAG_FD != 0 {
            self.flags = if brs { FLAG_FD | FLAG_BRS } else { FLAG_FD };
        }
        self
    }

    /// The 11-bit identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        self.id
    }

    /// The data bytes (`len()` of them, padding included).
    #[must_use]
    pub fn data(&self) -> &[u8] {
        self.data.get(..self.len as usize).unwrap_or(&[])
    }

    /// Number of data bytes.
    #[must_use]
    pub const fn len(&self) -> usize {
        self.len as usize
    }

    /// True for a frame without data bytes.
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The DLC code of the frame (0..=15).
    #[must_use]
    pub const fn dlc_code(&self) -> u8 {
        match len_to_dlc(self.len as usize) {
            Some(d) => d,
            None => 0, // unreachable: constructors only make valid lengths
        }
    }

    /// True for a CAN FD frame (FDF bit set).
    #[must_use]
    pub const fn is_fd(&self) -> bool {
        self.flags & FLAG_FD != 0
    }

    /// True if the data phase of this CAN FD frame uses the data bit rate (BRS bit set).
    #[must_use]
    pub const fn is_brs(&self) -> bool {
        self.flags & FLAG_BRS != 0
    }

    /// Flip one data bit (for fault injection). Bits past the frame's length are left alone.
    pub fn flip_bit(&mut self, bit: usize) {
        let byte = bit / 8;
        if byte < self.len as usize {
            if let Some(b) = self.data.get_mut(byte) {
                *b ^= 1 << (bit % 8);
            }
        }
    }
}

impl CanFrame {
    /// The frame as one `candump -L` log line (python-can's `LogReader` reads these):
    /// `(seconds.micros) iface 193##1<hex data>` for CAN FD (the digit is the flags nibble, 1 =
    /// BRS), `193#<hex data>` for classic frames.
    #[must_use]
    pub const fn candump<'a>(&'a self, timestamp_us: u64, iface: &'a str) -> Candump<'a> {
        Candump { frame: self, timestamp_us, iface }
    }

    fn write_id_and_data(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:03X}", self.id)?;
        if self.is_fd() {
            write!(f, "##{:X}", if self.is_brs() { 1 } else { 0 })?;
        } else {
            f.write_str("#")?;
        }
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// A frame formatted as a `candump -L` line (see [`CanFrame::candump`]).
#[derive(Clone, Copy, Debug)]
pub struct Candump<'a> {
    frame: &'a CanFrame,
    timestamp_us: u64,
    iface: &'a str,
}

impl fmt::Display for Candump<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}.{:06}) {} ", self.timestamp_us / 1_000_000, self.timestamp_us % 1_000_000, self.iface)?;
        self.frame.write_id_and_data(f)
    }
}

impl fmt::Debug for CanFrame {
    /// candump style: `193##1<data>` (CAN FD, BRS) or `193#<data>` (classic).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write_id_and_data(f)
    }
}

impl embedded_can::Frame for CanFrame {
    /// A classic frame for up to 8 bytes, otherwise a CAN FD frame with BRS (padded to the next FD
    /// length). Extended identifiers are not supported: `None`.
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            Id::Standard(sid) if data.len() <= MAX_CLASSIC_LEN => Self::new_classic(sid.as_raw(), data),
            Id::Standard(sid) => Self::new_fd(sid.as_raw(), data),
            Id::Extended(_) => None,
        }
    }

    /// Remote frames are not supported: always `None`.
    fn new_remote(_id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        None
    }

    fn is_extended(&self) -> bool {
        false
    }

    fn is_remote_frame(&self) -> bool {
        false
    }

    fn id(&self) -> Id {
        Id::Standard(StandardId::new(self.id).unwrap_or(StandardId::ZERO))
    }

    /// The number of data bytes (as socketcan's FD frames report it), not the DLC code; see
    /// [`CanFrame::dlc_code`] for that.
    fn dlc(&self) -> usize {
        self.len()
    }

    fn data(&self) -> &[u8] {
        CanFrame::data(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dlc_table_round_trips() {
        for dlc in 0..16u8 {
            assert_eq!(len_to_dlc(dlc_to_len(dlc)), Some(dlc));
        }
        assert_eq!(len_to_dlc(9), None);
        assert_eq!(fd_padded_len(9), Some(12));
        assert_eq!(fd_padded_len(65), None);
    }

    #[test]
    fn fd_frames_are_padded_and_classic_limited() {
        let f = CanFrame::new_fd(0x123, &[1; 10]).unwrap();
        assert_eq!(f.len(), 12);
        assert_eq!(&f.data()[10..], &[0, 0]);
        assert!(f.is_fd() && f.is_brs());
        assert_eq!(f.dlc_code(), 9);
        assert!(CanFrame::new_classic(0x123, &[0; 9]).is_none());
        assert!(CanFrame::new_fd(0x800, &[]).is_none());
        assert!(CanFrame::new_fd(0x7FF, &[0; 65]).is_none());
    }

    #[test]
    fn candump_lines() {
        extern crate std;
        use std::format;
        let f = CanFrame::new_fd(0x193, &[0xAB, 0x01]).unwrap();
        assert_eq!(format!("{}", f.candump(1_700_000_000_123_456, "vcan0")), "(1700000000.123456) vcan0 193##1AB01");
        let c = CanFrame::new_classic(0x7, &[]).unwrap();
        assert_eq!(format!("{}", c.candump(5, "can1")), "(0.000005) can1 007#");
        assert_eq!(format!("{f:?}"), "193##1AB01");
    }
}

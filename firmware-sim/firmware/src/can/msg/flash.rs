//! Model flash over CAN (base bus): begin, data segments, end/commit (host → controller) and the
//! status/ack reply (controller → host). The transfer protocol (stop-and-wait, one segment per
//! control cycle at most, resume, timeouts, slot switching) is in `docs/can-protocol.md`.
//!
//! `FlashBegin` (0x7C1, 12 bytes):
//!
//! | bytes | signal | type | meaning |
//! |---|---|---|---|
//! | 0..4 | `ImageSize` | u32 | image size in bytes, ≥ 1 |
//! | 4..8 | `ImageCrc` | u32 | CRC-32/ISO-HDLC of the whole image |
//! | 8 | `Slot` | u8 | 0 = the inactive slot, 1 = slot A, 2 = slot B |
//! | 9, bit 0 | `Resume` | bit | 1 = continue an interrupted transfer of the same image |
//! | 9 bits 1..8 | – | – | reserved, zero |
//! | 10..12 | `FormatVersion` | u16 | model format version of the image, ≥ 1 |
//!
//! `FlashData` (0x7C3, 64 bytes): `Seq` u16 (segment index from 0), `Len` u8 (1..=61 payload
//! bytes), `Data00`..`Data60` (payload; bytes past `Len` must be zero). Every segment but the last
//! carries exactly 61 bytes.
//!
//! `FlashEnd` (0x7C2, 8 bytes): `SegmentCount` u16, `ImageCrc` u32 (repeated from begin),
//! `Action` u8 (0 = verify only, 1 = verify and activate at the next cycle boundary, 2 = abort),
//! byte 7 reserved, zero.
//!
//! `FlashStatus` (0x7C0, 5 bytes): `Reason` u8 ([`FlashReason`]), `Phase` u8 ([`FlashPhase`]),
//! `NextSeq` u16 (next segment expected), `ActiveSlot` u8 (0 = no valid model, 1 = A, 2 = B).

use super::impl_message_repr;
use crate::can::bytes::{all_zero, get_u16, get_u32, get_u8, set_u16, set_u32, set_u8, zero};
use crate::can::error::DecodeError;
use crate::can::ids::{FLASH_BEGIN, FLASH_DATA, FLASH_END, FLASH_STATUS};

/// Payload bytes per data segment.
pub const SEGMENT_PAYLOAD: usize = 61;
/// Largest image: 65535 segments of 61 bytes (3.99 MB), so that the segment count fits a u16.
pub const MAX_IMAGE_SIZE: u32 = SEGMENT_PAYLOAD as u32 * 65_535;

/// CRC-32/ISO-HDLC (the zlib / Ethernet CRC: reflected polynomial 0xEDB88320, init and final XOR
/// 0xFFFFFFFF; check value of "123456789" = 0xCBF43926), computed incrementally so the firmware can
/// fold in each segment as it arrives: the workspace's one CRC-32, [`asvm_core::crc::Crc32`], the
/// same CRC as the model file's.
pub use asvm_core::crc::Crc32;

/// One of the two model slots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Slot {
    /// Slot A (wire value 1).
    A,
    /// Slot B (wire value 2).
    B,
}

const fn slot_to_u8(s: Option<Slot>) -> u8 {
    match s {
        None => 0,
        Some(Slot::A) => 1,
        Some(Slot::B) => 2,
    }
}

const fn slot_from_u8(v: u8) -> Option<Option<Slot>> {
    match v {
        0 => Some(None),
        1 => Some(Some(Slot::A)),
        2 => Some(Some(Slot::B)),
        _ => None,
    }
}

macro_rules! u8_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $value:expr,)* }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vmeta])* $variant,)*
        }
        impl $name {
            /// Every value, in wire order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)*];
            /// Wire value.
            #[must_use]
            pub const fn to_u8(self) -> u8 {
                match self { $($name::$variant => $value,)* }
            }
            /// From the wire value.
            #[must_use]
            pub const fn from_u8(v: u8) -> Option<Self> {
                match v { $($value => Some($name::$variant),)* _ => None }
            }
        }
    };
}

u8_enum!(
    /// What the host asks for at the end of a transfer.
    FlashAction {
        /// 0: verify the image in the inactive slot, keep the running model.
        VerifyOnly = 0,
        /// 1: verify, then switch to it at the next control-cycle boundary.
        VerifyAndActivate = 1,
        /// 2: abandon the transfer; the running model stays.
        Abort = 2,
    }
);

u8_enum!(
    /// Why the controller answered as it did (`Reason` of `FlashStatus`).
    FlashReason {
        /// 0: accepted.
        Ok = 0,
        /// 1: segment out of order (`NextSeq` says which one is expected).
        BadSequence = 1,
        /// 2: the image's CRC-32 differs from the announced one.
        BadCrc = 2,
        /// 3: the model header is malformed (magic, lengths), or begin/end disagree.
        BadHeader = 3,
        /// 4: the model format version is not supported by this firmware.
        UnsupportedVersion = 4,
        /// 5: the image, or the model's dimensions/support-vector count, exceed the capacity.
        OverCapacity = 5,
        /// 6: the signature does not verify against the trusted key.
        BadSignature = 6,
        /// 7: the model's base dynamical system fails the stability check.
        UnstableModel = 7,
        /// 8: another transfer or a verification is in progress.
        Busy = 8,
        /// 9: data or end without a begin.
        NotInProgress = 9,
        /// 10: segment length or segment count inconsistent with the image size.
        BadLength = 10,
        /// 11: the transfer stalled (no flash frame for 1 s) and was dropped.
        Timeout = 11,
        /// 12: the host aborted the transfer.
        Aborted = 12,
        /// 13: the requested slot is the active one, or does not exist.
        BadSlot = 13,
        /// 14: the model's dimensions do not match this robot (state or joint count).
        BadDimensions = 14,
        /// 15: writing the slot failed.
        WriteFailed = 15,
    }
);

u8_enum!(
    /// Where the transfer is (`Phase` of `FlashStatus`).
    FlashPhase {
        /// 0: no transfer in progress.
        Idle = 0,
        /// 1: receiving segments.
        Receiving = 1,
        /// 2: checking the image.
        Verifying = 2,
        /// 3: the image passed every check and waits in the inactive slot.
        Verified = 3,
        /// 4: the image is the active model (switched at a cycle boundary).
        Activated = 4,
    }
);

// ---------------------------------------------------------------------------------------------
// FlashBegin

/// Byte ranges of `FlashBegin`.
pub mod begin_field {
    use crate::can::bytes::Field;
    /// Image size.
    pub const IMAGE_SIZE: Field = 0..4;
    /// Image CRC-32.
    pub const IMAGE_CRC: Field = 4..8;
    /// Target slot.
    pub const SLOT: Field = 8..9;
    /// Flags (bit 0: resume).
    pub const FLAGS: Field = 9..10;
    /// Model format version.
    pub const FORMAT_VERSION: Field = 10..12;
}
/// Data length of `FlashBegin`.
pub const BEGIN_LEN: usize = 12;

view!(
    /// Byte view of a `FlashBegin` frame.
    FlashBeginFrame,
    BEGIN_LEN
);

impl<T: AsRef<[u8]>> FlashBeginFrame<T> {
    /// Raw `ImageSize`.
    pub fn image_size(&self) -> u32 {
        get_u32(self.buffer.as_ref(), begin_field::IMAGE_SIZE)
    }
    /// Raw `ImageCrc`.
    pub fn image_crc(&self) -> u32 {
        get_u32(self.buffer.as_ref(), begin_field::IMAGE_CRC)
    }
    /// Raw `Slot`.
    pub fn slot(&self) -> u8 {
        get_u8(self.buffer.as_ref(), begin_field::SLOT)
    }
    /// Raw flags byte.
    pub fn flags(&self) -> u8 {
        get_u8(self.buffer.as_ref(), begin_field::FLAGS)
    }
    /// Raw `FormatVersion`.
    pub fn format_version(&self) -> u16 {
        get_u16(self.buffer.as_ref(), begin_field::FORMAT_VERSION)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> FlashBeginFrame<T> {
    /// Set raw `ImageSize`.
    pub fn set_image_size(&mut self, v: u32) {
        set_u32(self.buffer.as_mut(), begin_field::IMAGE_SIZE, v)
    }
    /// Set raw `ImageCrc`.
    pub fn set_image_crc(&mut self, v: u32) {
        set_u32(self.buffer.as_mut(), begin_field::IMAGE_CRC, v)
    }
    /// Set raw `Slot`.
    pub fn set_slot(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), begin_field::SLOT, v)
    }
    /// Set the flags byte.
    pub fn set_flags(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), begin_field::FLAGS, v)
    }
    /// Set raw `FormatVersion`.
    pub fn set_format_version(&mut self, v: u16) {
        set_u16(self.buffer.as_mut(), begin_field::FORMAT_VERSION, v)
    }
}

/// Start (or resume) a model transfer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FlashBeginRepr {
    /// Image size in bytes, 1..=[`MAX_IMAGE_SIZE`].
    pub image_size: u32,
    /// CRC-32/ISO-HDLC of the image ([`Crc32`]).
    pub image_crc: u32,
    /// Target slot; `None` = whichever is inactive.
    pub slot: Option<Slot>,
    /// Continue an interrupted transfer of the same image (same size and CRC).
    pub resume: bool,
    /// Model format version of the image, ≥ 1.
    pub format_version: u16,
}

impl FlashBeginRepr {
    /// Number of data segments for this image.
    #[must_use]
    pub const fn segment_count(&self) -> u32 {
        self.image_size.div_ceil(SEGMENT_PAYLOAD as u32)
    }

    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &FlashBeginFrame<T>) -> Result<Self, DecodeError> {
        if id != FLASH_BEGIN {
            return Err(DecodeError::WrongId { id });
        }
        frame.check_len().map_err(|e| e.at(id))?;
        let image_size = frame.image_size();
        if image_size == 0 || image_size > MAX_IMAGE_SIZE {
            return Err(DecodeError::OutOfRange { id, signal: "ImageSize" });
        }
        let slot = slot_from_u8(frame.slot()).ok_or(DecodeError::OutOfRange { id, signal: "Slot" })?;
        if frame.flags() & !1 != 0 {
            return Err(DecodeError::Reserved { id });
        }
        let format_version = frame.format_version();
        if format_version == 0 {
            return Err(DecodeError::OutOfRange { id, signal: "FormatVersion" });
        }
        Ok(FlashBeginRepr {
            image_size,
            image_crc: frame.image_crc(),
            slot,
            resume: frame.flags() & 1 != 0,
            format_version,
        })
    }

    /// Write into a view of at least [`BEGIN_LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut FlashBeginFrame<T>) {
        frame.set_image_size(self.image_size);
        frame.set_image_crc(self.image_crc);
        frame.set_slot(slot_to_u8(self.slot));
        frame.set_flags(u8::from(self.resume));
        frame.set_format_version(self.format_version);
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        BEGIN_LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        FLASH_BEGIN
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        "FlashBegin"
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("ImageSize", f64::from(self.image_size));
        f("ImageCrc", f64::from(self.image_crc));
        f("Slot", f64::from(slot_to_u8(self.slot)));
        f("Resume", f64::from(u8::from(self.resume)));
        f("FormatVersion", f64::from(self.format_version));
    }
}

impl_message_repr!(FlashBeginRepr, FlashBeginFrame);

// ---------------------------------------------------------------------------------------------
// FlashData

/// Byte ranges of `FlashData`.
pub mod data_field {
    use crate::can::bytes::Field;
    /// Segment index.
    pub const SEQ: Field = 0..2;
    /// Payload length.
    pub const LEN: Field = 2..3;
    /// Payload (61 bytes).
    pub const PAYLOAD: Field = 3..64;
}
/// Data length of `FlashData`.
pub const DATA_LEN: usize = 64;

view!(
    /// Byte view of a `FlashData` frame.
    FlashDataFrame,
    DATA_LEN
);

impl<T: AsRef<[u8]>> FlashDataFrame<T> {
    /// Raw `Seq`.
    pub fn seq(&self) -> u16 {
        get_u16(self.buffer.as_ref(), data_field::SEQ)
    }
    /// Raw `Len`.
    pub fn payload_len(&self) -> u8 {
        get_u8(self.buffer.as_ref(), data_field::LEN)
    }
    /// The 61 payload bytes (padding included; empty if the buffer is short).
    pub fn payload(&self) -> &[u8] {
        self.buffer.as_ref().get(data_field::PAYLOAD).unwrap_or(&[])
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> FlashDataFrame<T> {
    /// Set raw `Seq`.
    pub fn set_seq(&mut self, v: u16) {
        set_u16(self.buffer.as_mut(), data_field::SEQ, v)
    }
    /// Set raw `Len`.
    pub fn set_payload_len(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), data_field::LEN, v)
    }
    /// The 61 payload bytes, writable (empty if the buffer is short).
    pub fn payload_mut(&mut self) -> &mut [u8] {
        self.buffer.as_mut().get_mut(data_field::PAYLOAD).unwrap_or(&mut [])
    }
}

/// One segment of the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FlashDataRepr {
    seq: u16,
    len: u8,
    payload: [u8; SEGMENT_PAYLOAD],
}

impl FlashDataRepr {
    /// Segment `seq` carrying `data` (1..=61 bytes); `None` otherwise.
    #[must_use]
    pub fn new(seq: u16, data: &[u8]) -> Option<Self> {
        if data.is_empty() || data.len() > SEGMENT_PAYLOAD {
            return None;
        }
        let mut payload = [0u8; SEGMENT_PAYLOAD];
        for (d, s) in payload.iter_mut().zip(data) {
            *d = *s;
        }
        Some(FlashDataRepr { seq, len: data.len() as u8, payload })
    }

    /// Segment index.
    #[must_use]
    pub const fn seq(&self) -> u16 {
        self.seq
    }

    /// The payload bytes.
    #[must_use]
    pub fn data(&self) -> &[u8] {
        self.payload.get(..usize::from(self.len)).unwrap_or(&[])
    }

    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &FlashDataFrame<T>) -> Result<Self, DecodeError> {
        if id != FLASH_DATA {
            return Err(DecodeError::WrongId { id });
        }
        frame.check_len().map_err(|e| e.at(id))?;
        let len = frame.payload_len();
        if len == 0 || usize::from(len) > SEGMENT_PAYLOAD {
            return Err(DecodeError::OutOfRange { id, signal: "Len" });
        }
        let payload = frame.payload();
        if !all_zero(payload, usize::from(len)..SEGMENT_PAYLOAD) {
            return Err(DecodeError::Reserved { id });
        }
        FlashDataRepr::new(frame.seq(), payload.get(..usize::from(len)).unwrap_or(&[]))
            .ok_or(DecodeError::OutOfRange { id, signal: "Len" })
    }

    /// Write into a view of at least [`DATA_LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut FlashDataFrame<T>) {
        frame.set_seq(self.seq);
        frame.set_payload_len(self.len);
        let out = frame.payload_mut();
        zero(out, 0..SEGMENT_PAYLOAD);
        for (d, s) in out.iter_mut().zip(self.data()) {
            *d = *s;
        }
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        DATA_LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        FLASH_DATA
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        "FlashData"
    }
    /// Signals in DBC order (`Seq`, `Len`, `Data00`..`Data60`).
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("Seq", f64::from(self.seq));
        f("Len", f64::from(self.len));
        for (b, name) in self.payload.iter().zip(DATA_NAMES) {
            f(name, f64::from(*b));
        }
    }
}

impl_message_repr!(FlashDataRepr, FlashDataFrame);

/// DBC signal names of the payload bytes.
pub const DATA_NAMES: [&str; SEGMENT_PAYLOAD] = [
    "Data00", "Data01", "Data02", "Data03", "Data04", "Data05", "Data06", "Data07", "Data08", "Data09", "Data10",
    "Data11", "Data12", "Data13", "Data14", "Data15", "Data16", "Data17", "Data18", "Data19", "Data20", "Data21",
    "Data22", "Data23", "Data24", "Data25", "Data26", "Data27", "Data28", "Data29", "Data30", "Data31", "Data32",
    "Data33", "Data34", "Data35", "Data36", "Data37", "Data38", "Data39", "Data40", "Data41", "Data42", "Data43",
    "Data44", "Data45", "Data46", "Data47", "Data48", "Data49", "Data50", "Data51", "Data52", "Data53", "Data54",
    "Data55", "Data56", "Data57", "Data58", "Data59", "Data60",
];

// ---------------------------------------------------------------------------------------------
// FlashEnd

/// Byte ranges of `FlashEnd`.
pub mod end_field {
    use crate::can::bytes::Field;
    /// Segment count.
    pub const SEGMENT_COUNT: Field = 0..2;
    /// Image CRC-32.
    pub const IMAGE_CRC: Field = 2..6;
    /// Action.
    pub const ACTION: Field = 6..7;
    /// Reserved.
    pub const RESERVED: Field = 7..8;
}
/// Data length of `FlashEnd`.
pub const END_LEN: usize = 8;

view!(
    /// Byte view of a `FlashEnd` frame.
    FlashEndFrame,
    END_LEN
);

impl<T: AsRef<[u8]>> FlashEndFrame<T> {
    /// Raw `SegmentCount`.
    pub fn segment_count(&self) -> u16 {
        get_u16(self.buffer.as_ref(), end_field::SEGMENT_COUNT)
    }
    /// Raw `ImageCrc`.
    pub fn image_crc(&self) -> u32 {
        get_u32(self.buffer.as_ref(), end_field::IMAGE_CRC)
    }
    /// Raw `Action`.
    pub fn action(&self) -> u8 {
        get_u8(self.buffer.as_ref(), end_field::ACTION)
    }
    /// True if the reserved byte is zero.
    pub fn reserved_is_zero(&self) -> bool {
        all_zero(self.buffer.as_ref(), end_field::RESERVED)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> FlashEndFrame<T> {
    /// Set raw `SegmentCount`.
    pub fn set_segment_count(&mut self, v: u16) {
        set_u16(self.buffer.as_mut(), end_field::SEGMENT_COUNT, v)
    }
    /// Set raw `ImageCrc`.
    pub fn set_image_crc(&mut self, v: u32) {
        set_u32(self.buffer.as_mut(), end_field::IMAGE_CRC, v)
    }
    /// Set raw `Action`.
    pub fn set_action(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), end_field::ACTION, v)
    }
    /// Zero the reserved byte.
    pub fn clear_reserved(&mut self) {
        zero(self.buffer.as_mut(), end_field::RESERVED)
    }
}

/// End of a transfer: verify, activate or abort.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FlashEndRepr {
    /// Number of segments sent (the firmware checks it against the image size).
    pub segment_count: u16,
    /// CRC-32 of the image, repeated from `FlashBegin`.
    pub image_crc: u32,
    /// Verify, activate or abort.
    pub action: FlashAction,
}

impl FlashEndRepr {
    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &FlashEndFrame<T>) -> Result<Self, DecodeError> {
        if id != FLASH_END {
            return Err(DecodeError::WrongId { id });
        }
        frame.check_len().map_err(|e| e.at(id))?;
        let action = FlashAction::from_u8(frame.action()).ok_or(DecodeError::OutOfRange { id, signal: "Action" })?;
        if !frame.reserved_is_zero() {
            return Err(DecodeError::Reserved { id });
        }
        Ok(FlashEndRepr { segment_count: frame.segment_count(), image_crc: frame.image_crc(), action })
    }

    /// Write into a view of at least [`END_LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut FlashEndFrame<T>) {
        frame.set_segment_count(self.segment_count);
        frame.set_image_crc(self.image_crc);
        frame.set_action(self.action.to_u8());
        frame.clear_reserved();
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        END_LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        FLASH_END
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        "FlashEnd"
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("SegmentCount", f64::from(self.segment_count));
        f("ImageCrc", f64::from(self.image_crc));
        f("Action", f64::from(self.action.to_u8()));
    }
}

impl_message_repr!(FlashEndRepr, FlashEndFrame);

// ---------------------------------------------------------------------------------------------
// FlashStatus

/// Byte ranges of `FlashStatus`.
pub mod status_field {
    use crate::can::bytes::Field;
    /// Reason code.
    pub const REASON: Field = 0..1;
    /// Phase.
    pub const PHASE: Field = 1..2;
    /// Next expected segment.
    pub const NEXT_SEQ: Field = 2..4;
    /// Active slot.
    pub const ACTIVE_SLOT: Field = 4..5;
}
/// Data length of `FlashStatus`.
pub const STATUS_LEN: usize = 5;

view!(
    /// Byte view of a `FlashStatus` frame.
    FlashStatusFrame,
    STATUS_LEN
);

impl<T: AsRef<[u8]>> FlashStatusFrame<T> {
    /// Raw `Reason`.
    pub fn reason(&self) -> u8 {
        get_u8(self.buffer.as_ref(), status_field::REASON)
    }
    /// Raw `Phase`.
    pub fn phase(&self) -> u8 {
        get_u8(self.buffer.as_ref(), status_field::PHASE)
    }
    /// Raw `NextSeq`.
    pub fn next_seq(&self) -> u16 {
        get_u16(self.buffer.as_ref(), status_field::NEXT_SEQ)
    }
    /// Raw `ActiveSlot`.
    pub fn active_slot(&self) -> u8 {
        get_u8(self.buffer.as_ref(), status_field::ACTIVE_SLOT)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> FlashStatusFrame<T> {
    /// Set raw `Reason`.
    pub fn set_reason(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), status_field::REASON, v)
    }
    /// Set raw `Phase`.
    pub fn set_phase(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), status_field::PHASE, v)
    }
    /// Set raw `NextSeq`.
    pub fn set_next_seq(&mut self, v: u16) {
        set_u16(self.buffer.as_mut(), status_field::NEXT_SEQ, v)
    }
    /// Set raw `ActiveSlot`.
    pub fn set_active_slot(&mut self, v: u8) {
        set_u8(self.buffer.as_mut(), status_field::ACTIVE_SLOT, v)
    }
}

/// The controller's answer to every flash frame (and unsolicited on a timeout).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FlashStatusRepr {
    /// Why.
    pub reason: FlashReason,
    /// Where the transfer is.
    pub phase: FlashPhase,
    /// Next segment index expected.
    pub next_seq: u16,
    /// The slot the running model is in; `None` = no valid model.
    pub active_slot: Option<Slot>,
}

impl FlashStatusRepr {
    /// Parse and validate.
    pub fn parse<T: AsRef<[u8]>>(id: u16, frame: &FlashStatusFrame<T>) -> Result<Self, DecodeError> {
        if id != FLASH_STATUS {
            return Err(DecodeError::WrongId { id });
        }
        frame.check_len().map_err(|e| e.at(id))?;
        Ok(FlashStatusRepr {
            reason: FlashReason::from_u8(frame.reason()).ok_or(DecodeError::OutOfRange { id, signal: "Reason" })?,
            phase: FlashPhase::from_u8(frame.phase()).ok_or(DecodeError::OutOfRange { id, signal: "Phase" })?,
            next_seq: frame.next_seq(),
            active_slot: slot_from_u8(frame.active_slot())
                .ok_or(DecodeError::OutOfRange { id, signal: "ActiveSlot" })?,
        })
    }

    /// Write into a view of at least [`STATUS_LEN`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut FlashStatusFrame<T>) {
        frame.set_reason(self.reason.to_u8());
        frame.set_phase(self.phase.to_u8());
        frame.set_next_seq(self.next_seq);
        frame.set_active_slot(slot_to_u8(self.active_slot));
    }

    /// Data length.
    #[must_use]
    pub const fn buffer_len(&self) -> usize {
        STATUS_LEN
    }
    /// CAN identifier.
    #[must_use]
    pub const fn id(&self) -> u16 {
        FLASH_STATUS
    }
    /// DBC message name.
    #[must_use]
    pub const fn name(&self) -> &'static str {
        "FlashStatus"
    }
    /// Signals in DBC order.
    pub fn visit_signals(&self, f: &mut dyn FnMut(&'static str, f64)) {
        f("Reason", f64::from(self.reason.to_u8()));
        f("Phase", f64::from(self.phase.to_u8()));
        f("NextSeq", f64::from(self.next_seq));
        f("ActiveSlot", f64::from(slot_to_u8(self.active_slot)));
    }
}

impl_message_repr!(FlashStatusRepr, FlashStatusFrame);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_check_value() {
        assert_eq!(Crc32::of(b"123456789"), 0xCBF4_3926);
        let mut c = Crc32::new();
        c.update(b"1234");
        c.update(b"56789");
        assert_eq!(c.finish(), 0xCBF4_3926);
        assert_eq!(Crc32::of(b""), 0);
    }
}

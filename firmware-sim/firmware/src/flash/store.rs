//! The two-slot model store (MCUboot-style): per slot an image region and a metadata page whose
//! records are written *after* the image, so that the slot that runs is always one whose image was
//! completely written and verified.
//!
//! Metadata page of a slot (all integers little-endian; erased bytes are `0xFF`):
//!
//! ```text
//! offset size  "written" record (written once the image is in place and verified)
//!      0    4  magic "ASVW"
//!      4    1  record version = 1
//!      5    3  reserved, zero
//!      8    4  generation (u32; the newest image has the highest)
//!     12    4  image length in bytes (signed image: model file + signature trailer)
//!     16    4  CRC-32/ISO-HDLC of the image
//!     20    8  reserved, zero
//!     28    4  CRC-32 of bytes 0..28
//!              "confirmed" record (the activation: ONE write into the erased rest of the page)
//!     32    4  magic "ASVC"
//!     36    4  generation (equal to the written record's)
//!     40    4  image CRC (equal to the written record's)
//!     44    4  CRC-32 of bytes 32..44
//! ```
//!
//! A slot is *empty* without a valid written record, *written* with one, *confirmed* with both.
//! At boot the store runs the newest confirmed slot whose image verifies (CRC, signature, every
//! model check, decoding the model into the caller's model) and falls back to the other
//! confirmed slot.

use core::marker::PhantomData;

use super::image::{verify_image, ModelProfile, TrustedKey};
use super::storage::{FlashStorage, Region};
use crate::can::msg::flash::{Crc32, FlashReason, Slot};

/// Offset of the confirmed record in the metadata page.
pub const CONFIRM_OFFSET: usize = 32;
/// Bytes of the metadata records (the metadata page must be at least this long).
pub const META_LEN: usize = 48;

const WRITTEN_MAGIC: [u8; 4] = *b"ASVW";
const CONFIRM_MAGIC: [u8; 4] = *b"ASVC";
const RECORD_VERSION: u8 = 1;

/// The state of a slot's metadata.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SlotState {
    /// No valid written record (erased, torn, garbage, or being written).
    Empty,
    /// An image was written and verified, not (yet) activated.
    Written,
    /// The image was activated.
    Confirmed,
}

/// A slot's metadata as read from flash.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlotMeta {
    /// Empty, written or confirmed.
    pub state: SlotState,
    /// Generation (meaningless when empty).
    pub generation: u32,
    /// Image length in bytes.
    pub len: u32,
    /// CRC-32 of the image.
    pub crc: u32,
}

impl SlotMeta {
    const EMPTY: SlotMeta = SlotMeta { state: SlotState::Empty, generation: 0, len: 0, crc: 0 };

    /// Parses the metadata page's first [`META_LEN`] bytes; never panics.
    #[must_use]
    pub fn parse(page: &[u8; META_LEN]) -> SlotMeta {
        let u32_at = |o: usize| u32::from_le_bytes([page[o], page[o + 1], page[o + 2], page[o + 3]]);
        let w = &page[..32];
        if w[..4] != WRITTEN_MAGIC
            || w[4] != RECORD_VERSION
            || w[5..8] != [0; 3]
            || w[20..28] != [0; 8]
            || Crc32::of(&w[..28]) != u32_at(28)
        {
            return SlotMeta::EMPTY;
        }
        let (generation, len, crc) = (u32_at(8), u32_at(12), u32_at(16));
        let c = &page[CONFIRM_OFFSET..META_LEN];
        let confirmed = c[..4] == CONFIRM_MAGIC
            && u32_at(36) == generation
            && u32_at(40) == crc
            && Crc32::of(&c[..12]) == u32_at(44);
        SlotMeta { state: if confirmed { SlotState::Confirmed } else { SlotState::Written }, generation, len, crc }
    }

    /// The written record (32 bytes).
    #[must_use]
    pub fn written_record(generation: u32, len: u32, crc: u32) -> [u8; 32] {
        let mut r = [0u8; 32];
        r[..4].copy_from_slice(&WRITTEN_MAGIC);
        r[4] = RECORD_VERSION;
        r[8..12].copy_from_slice(&generation.to_le_bytes());
        r[12..16].copy_from_slice(&len.to_le_bytes());
        r[16..20].copy_from_slice(&crc.to_le_bytes());
        let c = Crc32::of(&r[..28]);
        r[28..32].copy_from_slice(&c.to_le_bytes());
        r
    }

    /// The confirmed record (16 bytes).
    #[must_use]
    pub fn confirm_record(generation: u32, crc: u32) -> [u8; 16] {
        let mut r = [0u8; 16];
        r[..4].copy_from_slice(&CONFIRM_MAGIC);
        r[4..8].copy_from_slice(&generation.to_le_bytes());
        r[8..12].copy_from_slice(&crc.to_le_bytes());
        let c = Crc32::of(&r[..12]);
        r[12..16].copy_from_slice(&c.to_le_bytes());
        r
    }
}

const fn idx(slot: Slot) -> usize {
    match slot {
        Slot::A => 0,
        Slot::B => 1,
    }
}

/// The other slot.
#[must_use]
pub const fn other(slot: Slot) -> Slot {
    match slot {
        Slot::A => Slot::B,
        Slot::B => Slot::A,
    }
}

/// The two-slot store over a flash device `F`, accepting models of profile `P` signed by one
/// trusted key.
pub struct ModelStore<F, P> {
    flash: F,
    key: TrustedKey,
    meta: [SlotMeta; 2],
    rejected: [Option<FlashReason>; 2],
    active: Option<Slot>,
    top_generation: u32,
    /// The slot being written and how many of its pages are erased.
    erasing: Option<(Slot, usize)>,
    _profile: PhantomData<P>,
}

impl<F: FlashStorage, P: ModelProfile> ModelStore<F, P> {
    /// Boot selection: reads both slots' metadata and runs the newest confirmed slot whose image
    /// verifies completely; the other confirmed slot is the fallback. The check decodes the
    /// model: afterwards `model` holds the running one, if one runs. `scratch` must
    /// hold a whole image (a slot whose image is longer is refused with `OverCapacity`). Never
    /// panics, whatever the flash holds.
    pub fn boot(flash: F, key: TrustedKey, scratch: &mut [u8], model: &mut P::Model) -> Self {
        let mut s = ModelStore {
            flash,
            key,
            meta: [SlotMeta::EMPTY; 2],
            rejected: [None; 2],
            active: None,
            top_generation: 0,
            erasing: None,
            _profile: PhantomData,
        };
        for slot in [Slot::A, Slot::B] {
            let mut page = [0u8; META_LEN];
            let m = if s.flash.region_len(Region::Meta(slot)) >= META_LEN
                && s.flash.read(Region::Meta(slot), 0, &mut page).is_ok()
            {
                SlotMeta::parse(&page)
            } else {
                SlotMeta::EMPTY
            };
            if m.state != SlotState::Empty {
                s.top_generation = s.top_generation.max(m.generation);
            }
            s.meta[idx(slot)] = m;
        }
        let (a, b) = (s.meta[0], s.meta[1]);
        let order = if b.generation > a.generation { [Slot::B, Slot::A] } else { [Slot::A, Slot::B] };
        for slot in order {
            if s.meta[idx(slot)].state != SlotState::Confirmed {
                continue;
            }
            match s.verify_slot(slot, scratch, model) {
                Ok(()) => {
                    s.active = Some(slot);
                    break;
                }
                Err(r) => s.rejected[idx(slot)] = Some(r),
            }
        }
        s
    }

    /// Reads a slot's image into `scratch` and checks its CRC against the metadata, its signature
    /// and the model, decoding the model into `model`.
    pub fn verify_slot(&mut self, slot: Slot, scratch: &mut [u8], model: &mut P::Model) -> Result<(), FlashReason> {
        let m = self.meta[idx(slot)];
        let image = self.read_image(slot, scratch)?;
        if Crc32::of(image) != m.crc {
            return Err(FlashReason::BadCrc);
        }
        verify_image::<P>(image, &self.key, model).map(drop)
    }

    /// The slot of the running model; `None` = no valid model.
    #[must_use]
    pub fn active_slot(&self) -> Option<Slot> {
        self.active
    }

    /// The slot a new image goes to: the one not running (A if none runs).
    #[must_use]
    pub fn inactive_slot(&self) -> Slot {
        self.active.map_or(Slot::A, other)
    }

    /// A slot's metadata.
    #[must_use]
    pub fn slot_meta(&self, slot: Slot) -> SlotMeta {
        self.meta[idx(slot)]
    }

    /// Why boot refused a confirmed slot, if it did.
    #[must_use]
    pub fn boot_rejection(&self, slot: Slot) -> Option<FlashReason> {
        self.rejected[idx(slot)]
    }

    /// The trusted key.
    #[must_use]
    pub fn key(&self) -> &TrustedKey {
        &self.key
    }

    /// Largest image a slot holds.
    #[must_use]
    pub fn slot_capacity(&self) -> usize {
        self.flash.region_len(Region::Image(Slot::A)).min(self.flash.region_len(Region::Image(Slot::B)))
    }

    /// Reads a written or confirmed slot's image (its metadata length) into `scratch`.
    pub fn read_image<'a>(&mut self, slot: Slot, scratch: &'a mut [u8]) -> Result<&'a [u8], FlashReason> {
        let m = self.meta[idx(slot)];
        if m.state == SlotState::Empty {
            return Err(FlashReason::NotInProgress);
        }
        let len = m.len as usize;
        if len > self.flash.region_len(Region::Image(slot)) || len > scratch.len() {
            return Err(FlashReason::OverCapacity);
        }
        let buf = &mut scratch[..len];
        self.flash.read(Region::Image(slot), 0, buf).map_err(|_| FlashReason::WriteFailed)?;
        Ok(buf)
    }

    /// The running model's signed image, read into `scratch` (`None` if no model runs).
    pub fn active_image<'a>(&mut self, scratch: &'a mut [u8]) -> Option<&'a [u8]> {
        let slot = self.active?;
        self.read_image(slot, scratch).ok()
    }

    /// The running model's model file (the signed image without its signature trailer), for
    /// `Model::read_into`.
    pub fn active_model_file<'a>(&mut self, scratch: &'a mut [u8]) -> Option<&'a [u8]> {
        let image = self.active_image(scratch)?;
        super::image::split_signed(image).map(|(m, _)| m)
    }

    /// The flash device.
    pub fn flash(&self) -> &F {
        &self.flash
    }

    /// The flash device, mutable (tests corrupt it; nothing else should write to it).
    pub fn flash_mut(&mut self) -> &mut F {
        &mut self.flash
    }

    /// Gives the flash device back (e.g. to "reboot" it in a test).
    pub fn into_flash(self) -> F {
        self.flash
    }

    // --- used by the receiver -------------------------------------------------------------

    /// Starts writing `slot`: erases its metadata first, so that it is no boot candidate while
    /// its image changes. Refuses the active slot.
    pub(crate) fn begin_write(&mut self, slot: Slot) -> Result<(), FlashReason> {
        if Some(slot) == self.active {
            return Err(FlashReason::BadSlot);
        }
        self.erasing = None;
        let region = Region::Meta(slot);
        let pages = self.flash.region_len(region).div_ceil(self.flash.page_size().max(1));
        self.meta[idx(slot)] = SlotMeta::EMPTY;
        for p in 0..pages {
            self.flash.erase_page(region, p).map_err(|_| FlashReason::WriteFailed)?;
        }
        self.erasing = Some((slot, 0));
        Ok(())
    }

    /// Programs image bytes at `offset` of the slot being written, erasing pages as the write
    /// reaches them (writes must come in increasing offset order).
    pub(crate) fn write_image(&mut self, slot: Slot, offset: usize, data: &[u8]) -> Result<(), FlashReason> {
        let Some((s, mut erased)) = self.erasing else { return Err(FlashReason::WriteFailed) };
        if s != slot || Some(slot) == self.active {
            return Err(FlashReason::BadSlot);
        }
        let region = Region::Image(slot);
        let end = offset.checked_add(data.len()).ok_or(FlashReason::OverCapacity)?;
        if end > self.flash.region_len(region) {
            return Err(FlashReason::OverCapacity);
        }
        let page = self.flash.page_size().max(1);
        let needed = end.div_ceil(page);
        while erased < needed {
            let r = self.flash.erase_page(region, erased);
            if r.is_err() {
                self.erasing = Some((slot, erased));
                return Err(FlashReason::WriteFailed);
            }
            erased += 1;
        }
        self.erasing = Some((slot, erased));
        self.flash.write(region, offset, data).map_err(|_| FlashReason::WriteFailed)
    }

    /// Reads raw bytes of a slot's image region.
    pub(crate) fn read_raw(&mut self, slot: Slot, offset: usize, buf: &mut [u8]) -> Result<(), FlashReason> {
        self.flash.read(Region::Image(slot), offset, buf).map_err(|_| FlashReason::WriteFailed)
    }

    /// Writes the slot's written record (after the image is in place and verified).
    pub(crate) fn commit_written(&mut self, slot: Slot, len: u32, crc: u32) -> Result<u32, FlashReason> {
        if Some(slot) == self.active {
            return Err(FlashReason::BadSlot);
        }
        let generation = self.top_generation.checked_add(1).ok_or(FlashReason::WriteFailed)?;
        let rec = SlotMeta::written_record(generation, len, crc);
        self.erasing = None;
        self.flash.write(Region::Meta(slot), 0, &rec).map_err(|_| FlashReason::WriteFailed)?;
        self.top_generation = generation;
        self.meta[idx(slot)] = SlotMeta { state: SlotState::Written, generation, len, crc };
        Ok(generation)
    }

    /// Activation, first half: issues ONE write, of the confirmed record. From the moment it is
    /// on flash, boot picks this slot; before, the old one. [`Self::confirmed`] says when it is.
    pub(crate) fn confirm(&mut self, slot: Slot) -> Result<(), FlashReason> {
        let m = self.meta[idx(slot)];
        if m.state != SlotState::Written {
            return Err(FlashReason::NotInProgress);
        }
        let rec = SlotMeta::confirm_record(m.generation, m.crc);
        self.flash.write(Region::Meta(slot), CONFIRM_OFFSET, &rec).map_err(|_| FlashReason::WriteFailed)
    }

    /// Activation, second half: `Ok(true)` once the confirm record issued by [`Self::confirm`]
    /// is on flash ([`FlashStorage::flushed`]), and only then is `slot` the active one;
    /// `Ok(false)` while the device still queues it; `WriteFailed` if it failed.
    pub(crate) fn confirmed(&mut self, slot: Slot) -> Result<bool, FlashReason> {
        if !self.flash.flushed().map_err(|_| FlashReason::WriteFailed)? {
            return Ok(false);
        }
        self.meta[idx(slot)].state = SlotState::Confirmed;
        self.active = Some(slot);
        Ok(true)
    }
}

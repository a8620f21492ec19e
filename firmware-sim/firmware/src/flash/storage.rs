//! The flash the model store lives in: two image regions and two metadata regions, erased and
//! written in fixed-size pages. Every `erase_page` and every `write` call is one *write step*: the
//! unit a power cut can interrupt. [`MemFlash`] is an in-memory device for tests with power-cut
//! injection; `asvm_linux::FileFlash` keeps the regions in files.

use crate::can::msg::flash::Slot;

/// The erased value of a flash byte (NOR flash erases to all ones).
pub const ERASED: u8 = 0xFF;

/// A region of the flash device.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Region {
    /// The image area of a slot (the signed model image).
    Image(Slot),
    /// The metadata (trailer) page of a slot.
    Meta(Slot),
}

/// Why a flash operation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StorageError {
    /// Offset, length or page index outside the region.
    OutOfRange,
    /// Power was cut (the test device is dead until it "reboots").
    PowerCut,
    /// The underlying device (or file) reported an error.
    Device,
}

impl core::fmt::Display for StorageError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            StorageError::OutOfRange => "flash access out of range",
            StorageError::PowerCut => "power cut",
            StorageError::Device => "flash device error",
        })
    }
}

/// Page-erasable flash holding the two model slots.
///
/// Semantics the store relies on (those of NOR flash): `erase_page` sets a page to [`ERASED`];
/// `write` may only be used on erased bytes (a write can only clear bits); each call is atomic or
/// lost as a whole, except that a power cut may *tear* the call in progress (part of it applied).
/// The store protects every record with a CRC, so a torn write reads back as invalid.
pub trait FlashStorage {
    /// Erase granularity in bytes.
    fn page_size(&self) -> usize;
    /// Length of a region in bytes (a multiple of [`page_size`](Self::page_size); the metadata
    /// region is at least one page of at least 64 bytes).
    fn region_len(&self, region: Region) -> usize;
    /// Erase page `page` of `region` (one write step).
    fn erase_page(&mut self, region: Region, page: usize) -> Result<(), StorageError>;
    /// Program `data` at `offset` of `region` (one write step).
    fn write(&mut self, region: Region, offset: usize, data: &[u8]) -> Result<(), StorageError>;
    /// Read `buf.len()` bytes at `offset` of `region`.
    fn read(&mut self, region: Region, offset: usize, buf: &mut [u8]) -> Result<(), StorageError>;
    /// Whether every erase and write issued so far is on the flash: `false` while a device
    /// that queues them (a board that programs from a lower-priority context, so that the
    /// control loop never waits for a page erase) still has some to carry out; an error if a
    /// queued one failed. The store reports an activation only once its confirm record is
    /// flushed. The default, for devices whose calls complete before they return: `Ok(true)`.
    fn flushed(&mut self) -> Result<bool, StorageError> {
        Ok(true)
    }
}

const fn slot_index(slot: Slot) -> usize {
    match slot {
        Slot::A => 0,
        Slot::B => 1,
    }
}

/// In-memory flash: `SLOT` bytes per image region, one `PAGE`-byte metadata page per slot.
///
/// Power-cut injection: [`cut_power_after`](Self::cut_power_after)`(k)` lets `k` more write steps
/// happen; the next one fails with [`StorageError::PowerCut`] (applying half of itself if
/// [`set_torn`](Self::set_torn) is on) and every write step after it fails too, until
/// [`reboot`](Self::reboot). The contents survive, as flash does.
#[derive(Clone, Debug)]
pub struct MemFlash<const SLOT: usize, const PAGE: usize> {
    image: [[u8; SLOT]; 2],
    meta: [[u8; PAGE]; 2],
    steps: usize,
    budget: Option<usize>,
    torn: bool,
    dead: bool,
}

impl<const SLOT: usize, const PAGE: usize> Default for MemFlash<SLOT, PAGE> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const SLOT: usize, const PAGE: usize> MemFlash<SLOT, PAGE> {
    /// An erased device.
    #[must_use]
    pub const fn new() -> Self {
        MemFlash {
            image: [[ERASED; SLOT]; 2],
            meta: [[ERASED; PAGE]; 2],
            steps: 0,
            budget: None,
            torn: false,
            dead: false,
        }
    }

    /// Write steps performed so far (erases and writes that took effect).
    #[must_use]
    pub const fn steps(&self) -> usize {
        self.steps
    }

    /// Allow `k` more write steps, then cut the power.
    pub fn cut_power_after(&mut self, k: usize) {
        self.budget = Some(k);
    }

    /// Whether the write step that meets the power cut is half applied (torn) or lost whole.
    pub fn set_torn(&mut self, torn: bool) {
        self.torn = torn;
    }

    /// True once the power has been cut.
    #[must_use]
    pub const fn is_dead(&self) -> bool {
        self.dead
    }

    /// Power back on: writes work again, no cut is scheduled. Contents are kept.
    pub fn reboot(&mut self) {
        self.dead = false;
        self.budget = None;
    }

    /// Raw bytes of a region (for tests that corrupt the device).
    pub fn raw_mut(&mut self, region: Region) -> &mut [u8] {
        match region {
            Region::Image(s) => &mut self.image[slot_index(s)][..],
            Region::Meta(s) => &mut self.meta[slot_index(s)][..],
        }
    }

    fn bytes(&mut self, region: Region) -> &mut [u8] {
        self.raw_mut(region)
    }

    /// Returns how many bytes of the step may be applied (all unless power is cut now).
    fn step(&mut self, len: usize) -> Result<usize, StorageError> {
        if self.dead {
            return Err(StorageError::PowerCut);
        }
        match self.budget {
            Some(0) => {
                self.dead = true;
                Ok(if self.torn { len / 2 } else { 0 })
            }
            Some(ref mut b) => {
                *b -= 1;
                self.steps += 1;
                Ok(len)
            }
            None => {
                self.steps += 1;
                Ok(len)
            }
        }
    }
}

impl<const SLOT: usize, const PAGE: usize> FlashStorage for MemFlash<SLOT, PAGE> {
    fn page_size(&self) -> usize {
        PAGE
    }

    fn region_len(&self, region: Region) -> usize {
        match region {
            Region::Image(_) => SLOT - SLOT % PAGE.max(1),
            Region::Meta(_) => PAGE,
        }
    }

    fn erase_page(&mut self, region: Region, page: usize) -> Result<(), StorageError> {
        let start = page.checked_mul(PAGE).ok_or(StorageError::OutOfRange)?;
        let end = start.checked_add(PAGE).ok_or(StorageError::OutOfRange)?;
        if end > self.region_len(region) {
            return Err(StorageError::OutOfRange);
        }
        let n = self.step(PAGE)?;
        self.bytes(region)[start..start + n].fill(ERASED);
        if self.dead {
            return Err(StorageError::PowerCut);
        }
        Ok(())
    }

    fn write(&mut self, region: Region, offset: usize, data: &[u8]) -> Result<(), StorageError> {
        let end = offset.checked_add(data.len()).ok_or(StorageError::OutOfRange)?;
        if end > self.region_len(region) {
            return Err(StorageError::OutOfRange);
        }
        let n = self.step(data.len())?;
        for (d, s) in self.bytes(region)[offset..end].iter_mut().zip(&data[..n]) {
            *d &= *s; // NOR: programming only clears bits
        }
        if self.dead {
            return Err(StorageError::PowerCut);
        }
        Ok(())
    }

    fn read(&mut self, region: Region, offset: usize, buf: &mut [u8]) -> Result<(), StorageError> {
        let end = offset.checked_add(buf.len()).ok_or(StorageError::OutOfRange)?;
        if end > self.region_len(region) {
            return Err(StorageError::OutOfRange);
        }
        buf.copy_from_slice(&self.bytes(region)[offset..end]);
        Ok(())
    }
}

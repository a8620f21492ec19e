//! The model store's flash on the STM32G4: [`QueuedFlash`], the
//! [`FlashStorage`] the store calls from the 1 kHz control interrupt, and [`OpQueue::run_one`],
//! the worker that carries its operations out in thread mode.
//!
//! Two facts of the chip shape it:
//!
//! - **64-bit programming.** The G4 programs one double word (8 bytes and their ECC byte) at a
//!   time, each once after an erase (a second program of a non-erased double word fails with
//!   PROGERR). The store writes at any offset and length (61-byte flash segments, 32- and 16-byte
//!   metadata records), so the adapter combines writes: a double word is programmed when all its
//!   bytes are written, or when a write elsewhere, or any operation on another region, shows that
//!   the rest will not come (then its unwritten bytes are programmed as `0xFF`, the erased value:
//!   NOR semantics, they still read as erased). The one partly written double word waits in RAM
//!   ([`QueuedFlash`]'s pending double word) and reads see it. Consecutive writes therefore
//!   program every double word once; a write into a double word that was already programmed
//!   fails (`StorageError::Device`), which the store's writes never do (image writes are
//!   contiguous and increasing, the records aligned).
//! - **Slow operations.** A page erase takes up to 24.5 ms, a double word up to 91 µs (STM32G474
//!   datasheet, flash characteristics): far longer than the control cycle's budget. So
//!   `erase_page` and `write` only queue page erases and double-word programs ([`Op`]) and return;
//!   the worker, at the lowest priority (thread mode, preempted by every interrupt), carries them
//!   out in order on the [`DwDevice`]. Reads ([`FlashRead`]) return the flash as it will be: the
//!   device's bytes with the queued operations and the pending double word applied. A failed
//!   operation drops every later one (so no metadata record is programmed after a failed image
//!   write) and the store's next call returns `StorageError::Device`.
//!
//! Power cuts: the queue is lost with the RAM, which is the same as a cut after the last
//! operation carried out; the store's records are written after the image and protected by their
//! CRCs, as on any flash that a cut interrupts.

use core::cell::RefCell;

use asvm_firmware::flash::storage::ERASED;
use asvm_firmware::flash::{FlashStorage, Region, StorageError};
use critical_section::Mutex;
use heapless::{Deque, Vec};

use crate::layout::{region_span, DOUBLE_WORD, PAGE};

/// One flash operation, at an offset from the model area's start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// Erase the page starting at this offset.
    Erase(u32),
    /// Program the double word at this (8-aligned) offset.
    Program(u32, [u8; DOUBLE_WORD]),
}

/// Why the device refused an operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceError {
    /// The erase failed (a flash status error).
    Erase,
    /// The program failed (PROGERR, PGAERR, WRPERR, ...).
    Program,
    /// The double word read back differs from what was programmed.
    Verify,
    /// A read met an uncorrectable ECC error.
    Ecc,
    /// Offset or length outside the model area.
    Range,
}

/// Erase and program, for the worker.
pub trait DwDevice {
    /// Erases the page at `offset` (a multiple of [`PAGE`]).
    ///
    /// # Errors
    /// What the flash controller reports.
    fn erase_page(&mut self, offset: u32) -> Result<(), DeviceError>;
    /// Programs the double word at `offset` (a multiple of [`DOUBLE_WORD`]) and reads it back.
    ///
    /// # Errors
    /// What the flash controller reports, or [`DeviceError::Verify`].
    fn program(&mut self, offset: u32, data: &[u8; DOUBLE_WORD]) -> Result<(), DeviceError>;
}

/// Reads of the model area, for the control side.
pub trait FlashRead {
    /// Reads `buf.len()` bytes at `offset`.
    ///
    /// # Errors
    /// [`DeviceError::Ecc`] or [`DeviceError::Range`].
    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<(), DeviceError>;
}

/// Counters of the queue, for the diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct QueueStats {
    /// Operations carried out.
    pub done: u32,
    /// Operations that failed.
    pub failed: u32,
    /// Operations waiting now (the one in progress included).
    pub queued: u32,
}

struct Inner<const N: usize> {
    ops: Deque<Op, N>,
    failure: Option<DeviceError>,
    stats: QueueStats,
}

/// The operations between the control side and the worker, in a critical section (held only
/// to copy an operation in or out, never while the flash works).
pub struct OpQueue<const N: usize> {
    inner: Mutex<RefCell<Inner<N>>>,
}

impl<const N: usize> Default for OpQueue<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> OpQueue<N> {
    /// Empty.
    #[must_use]
    pub const fn new() -> Self {
        OpQueue {
            inner: Mutex::new(RefCell::new(Inner {
                ops: Deque::new(),
                failure: None,
                stats: QueueStats { done: 0, failed: 0, queued: 0 },
            })),
        }
    }

    fn with<R>(&self, f: impl FnOnce(&mut Inner<N>) -> R) -> R {
        critical_section::with(|cs| f(&mut self.inner.borrow_ref_mut(cs)))
    }

    /// True when no operation waits or runs: the flash is idle and reading bank 2 does not stall.
    #[must_use]
    pub fn is_idle(&self) -> bool {
        self.with(|q| q.ops.is_empty())
    }

    /// Counters.
    #[must_use]
    pub fn stats(&self) -> QueueStats {
        self.with(|q| QueueStats { queued: q.ops.len() as u32, ..q.stats })
    }

    /// Queues all of `ops` or none (false: not enough room, or a failure not yet reported).
    fn push_all(&self, ops: &[Op]) -> bool {
        self.with(|q| {
            if q.failure.is_some() || N - q.ops.len() < ops.len() {
                return false;
            }
            for op in ops {
                // Room was checked above.
                let _ = q.ops.push_back(*op);
            }
            true
        })
    }

    fn take_failure(&self) -> Option<DeviceError> {
        self.with(|q| q.failure.take())
    }

    /// Applies the queued operations, in order, to `buf` holding the device's bytes at `offset`.
    /// The operation in progress may have completed already: applying it again changes nothing
    /// (an erase sets, a program clears the same bits).
    fn overlay(&self, offset: u32, buf: &mut [u8]) {
        self.with(|q| {
            for op in q.ops.iter() {
                match *op {
                    Op::Erase(page) => apply(offset, buf, page, &[ERASED; PAGE], |_, _| ERASED),
                    Op::Program(at, data) => apply(offset, buf, at, &data, |b, d| b & d),
                }
            }
        });
    }

    /// The worker's step: carries out the oldest operation on `dev` (outside the critical
    /// section), then removes it; a failure drops every queued operation and is kept for the
    /// control side's next call. Returns false if there was nothing to do.
    pub fn run_one<D: DwDevice + ?Sized>(&self, dev: &mut D) -> bool {
        let Some(op) = self.with(|q| q.ops.front().copied()) else { return false };
        let result = match op {
            Op::Erase(page) => dev.erase_page(page),
            Op::Program(at, data) => dev.program(at, &data),
        };
        self.with(|q| {
            q.ops.pop_front();
            match result {
                Ok(()) => q.stats.done += 1,
                Err(e) => {
                    q.stats.failed += 1;
                    q.failure = Some(e);
                    q.ops.clear();
                }
            }
        });
        true
    }
}

/// `buf` holds the bytes at `offset`; `op_bytes` lie at `at`: combines the overlap with `f`.
fn apply(offset: u32, buf: &mut [u8], at: u32, op_bytes: &[u8], f: impl Fn(u8, u8) -> u8) {
    let (start, end) = (offset as usize, offset as usize + buf.len());
    let (op_start, op_end) = (at as usize, at as usize + op_bytes.len());
    for i in start.max(op_start)..end.min(op_end) {
        buf[i - start] = f(buf[i - start], op_bytes[i - op_start]);
    }
}

/// The partly written double word: its bytes so far (`0xFF` where nothing was written yet).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Pending {
    region: Region,
    at: u32,
    bytes: [u8; DOUBLE_WORD],
}

/// Counters of the adapter, for the diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AdapterStats {
    /// Reads while operations were queued (on the chip such a read waits for the one in progress).
    pub busy_reads: u32,
    /// Calls refused because the queue had no room for their operations.
    pub queue_full: u32,
    /// Device failures reported to the store.
    pub failures: u32,
}

/// The store's [`FlashStorage`] over the model area (`crate::layout`): queues the operations on
/// `queue` for the worker, reads through `reader`. `N` bounds the operations queued at once: a
/// call needs one entry per double word it completes (9 for a 61-byte segment), plus one per
/// page it erases, so a write longer than about `8 × (N − 2)` bytes is refused whole.
pub struct QueuedFlash<'q, R, const N: usize> {
    queue: &'q OpQueue<N>,
    reader: R,
    pending: Option<Pending>,
    stats: AdapterStats,
}

impl<'q, R: FlashRead, const N: usize> QueuedFlash<'q, R, N> {
    /// The adapter; `queue` is shared with the worker.
    pub const fn new(queue: &'q OpQueue<N>, reader: R) -> Self {
        QueuedFlash { queue, reader, pending: None, stats: AdapterStats { busy_reads: 0, queue_full: 0, failures: 0 } }
    }

    /// Counters.
    #[must_use]
    pub fn stats(&self) -> AdapterStats {
        self.stats
    }

    /// The byte range of `len` bytes at `offset` of `region`, from the model area's start.
    fn span(region: Region, offset: usize, len: usize) -> Result<(u32, u32), StorageError> {
        let (base, region_len) = region_span(region);
        let end = offset.checked_add(len).ok_or(StorageError::OutOfRange)?;
        if end > region_len {
            return Err(StorageError::OutOfRange);
        }
        Ok(((base + offset) as u32, (base + end) as u32))
    }

    /// Reports a failure of the worker once: the pending double word is dropped with it.
    fn check(&mut self) -> Result<(), StorageError> {
        if self.queue.take_failure().is_some() {
            self.pending = None;
            self.stats.failures += 1;
            return Err(StorageError::Device);
        }
        Ok(())
    }

    /// Queues `ops` and makes `pending` the pending double word, or changes nothing.
    fn commit(&mut self, ops: &[Op], pending: Option<Pending>) -> Result<(), StorageError> {
        if !self.queue.push_all(ops) {
            self.stats.queue_full += 1;
            return Err(StorageError::Device);
        }
        self.pending = pending;
        Ok(())
    }
}

const fn dw_floor(x: u32) -> u32 {
    x & !(DOUBLE_WORD as u32 - 1)
}

impl<R: FlashRead, const N: usize> FlashStorage for QueuedFlash<'_, R, N> {
    fn page_size(&self) -> usize {
        PAGE
    }

    fn region_len(&self, region: Region) -> usize {
        region_span(region).1
    }

    fn erase_page(&mut self, region: Region, page: usize) -> Result<(), StorageError> {
        let offset = page.checked_mul(PAGE).ok_or(StorageError::OutOfRange)?;
        let (start, end) = Self::span(region, offset, PAGE)?;
        self.check()?;
        let mut ops: Vec<Op, 2> = Vec::new();
        let mut pending = self.pending;
        if let Some(p) = pending {
            if p.region != region {
                // The last write of another region ends here: its double word is complete.
                let _ = ops.push(Op::Program(p.at, p.bytes));
                pending = None;
            } else if (start..end).contains(&p.at) {
                // Erased with its page: what was written there is gone, as on the device.
                pending = None;
            }
            // Another page of the same region: the pending double word stays (erasing one page
            // before the write that completes the previous page's last double word is the
            // store's order).
        }
        let _ = ops.push(Op::Erase(start));
        self.commit(&ops, pending)
    }

    fn write(&mut self, region: Region, offset: usize, data: &[u8]) -> Result<(), StorageError> {
        let (start, end) = Self::span(region, offset, data.len())?;
        self.check()?;
        if data.is_empty() {
            return Ok(());
        }
        let (first, last) = (dw_floor(start), dw_floor(end - 1));
        let mut ops: Vec<Op, N> = Vec::new();
        let mut pending = self.pending;
        if let Some(p) = pending {
            if p.region != region || p.at < first || p.at > last {
                // This write does not continue the pending double word: it is complete as it is.
                ops.push(Op::Program(p.at, p.bytes)).map_err(|_| StorageError::Device)?;
                pending = None;
            }
        }
        let mut at = first;
        while at <= last {
            let mut bytes = match pending {
                Some(p) if p.at == at => p.bytes,
                _ => [ERASED; DOUBLE_WORD],
            };
            let mut full = true;
            for (i, b) in bytes.iter_mut().enumerate() {
                let a = at + i as u32;
                if (start..end).contains(&a) {
                    *b &= data[(a - start) as usize];
                } else if a >= end {
                    full = false;
                }
            }
            if full || at != last {
                // Complete, or its start lies before the write (written earlier or not at all).
                if ops.push(Op::Program(at, bytes)).is_err() {
                    self.stats.queue_full += 1;
                    return Err(StorageError::Device);
                }
                pending = None;
            } else {
                pending = Some(Pending { region, at, bytes });
            }
            at += DOUBLE_WORD as u32;
        }
        self.commit(&ops, pending)
    }

    fn read(&mut self, region: Region, offset: usize, buf: &mut [u8]) -> Result<(), StorageError> {
        let (start, _) = Self::span(region, offset, buf.len())?;
        self.check()?;
        if !self.queue.is_idle() {
            self.stats.busy_reads += 1;
        }
        self.reader.read(start, buf).map_err(|_| StorageError::Device)?;
        self.queue.overlay(start, buf);
        if let Some(p) = self.pending {
            apply(start, buf, p.at, &p.bytes, |b, d| b & d);
        }
        Ok(())
    }

    /// True once every operation issued is on the flash. A pending double word is queued as it
    /// is first (its unwritten bytes stay erased): the store asks after its last write of a
    /// flash, the confirm record, which nothing completes later.
    fn flushed(&mut self) -> Result<bool, StorageError> {
        self.check()?;
        if let Some(p) = self.pending {
            if !self.queue.push_all(&[Op::Program(p.at, p.bytes)]) {
                // Full, or the worker has just failed: the next call tells which.
                return Ok(false);
            }
            self.pending = None;
        }
        // Idle may also mean a failure emptied the queue: read it before the failure.
        let idle = self.queue.is_idle();
        self.check()?;
        Ok(idle)
    }
}

#[cfg(test)]
mod tests;

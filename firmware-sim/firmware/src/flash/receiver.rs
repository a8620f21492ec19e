//! The controller side of the flash transfer (`docs/can-protocol.md` §7, `docs/model-flash.md`):
//! consumes `FlashBegin` / `FlashData` / `FlashEnd` one frame at a time, writes each segment to
//! the inactive slot as it arrives, verifies the complete image and stages it; the controller
//! switches to it with [`FlashReceiver::activate`] between two control cycles. Every answer is a
//! [`FlashStatusRepr`]; the running model is never touched by a refused or interrupted transfer.
//!
//! The verification after `FlashEnd` (reading the image back from flash with its CRC, the
//! Ed25519 signature, the decode of the model with every check into the standby model) is
//! long: [`FlashReceiver::on_message`] answers the end with phase Verifying and
//! [`FlashReceiver::work`], called once per control cycle with a [`Budget`], does it in slices;
//! when it is done it returns the result to send. [`FlashReceiver::on_end`] does it all in one
//! call (for tools and tests).
//!
//! Time is the caller's [`Instant`] (the firmware passes its clock since its first cycle). The
//! session timeout counts whole milliseconds of that clock: a frame at 0.999 ms and a poll at
//! 1000.000 ms are 1000 ms apart.

use asvm_core::Budget;

use super::image::{check_prefix, ImageCheck, ModelProfile};
use super::storage::FlashStorage;
use super::store::{ModelStore, SlotState};
use crate::can::message::Message;
use crate::can::msg::flash::{
    Crc32, FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashPhase, FlashReason, FlashStatusRepr, Slot,
    SEGMENT_PAYLOAD,
};
use crate::time::{Duration, Instant};

/// A transfer is dropped after this long without a flash frame (counted in whole milliseconds
/// of the clock, see the module docs).
pub const SESSION_TIMEOUT: Duration = Duration::from_secs(1);

/// Work units per byte read back from flash (the copy and its CRC-32).
pub const READ_BYTE_COST: u32 = 9;
/// Most bytes read back per flash read.
const READ_CHUNK: usize = 512;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Session {
    slot: Slot,
    size: u32,
    announced_crc: u32,
    next_seq: u16,
    crc: Crc32,
    /// When the last flash frame of the session arrived.
    last: Instant,
}

/// The time from `last` to `now` in whole milliseconds of the clock (each instant rounded down
/// to its millisecond first): the receiver's resolution.
const fn elapsed_ms(now: Instant, last: Instant) -> Duration {
    Duration::from_millis(now.as_millis().saturating_sub(last.as_millis()))
}

impl Session {
    fn segments(&self) -> u32 {
        self.size.div_ceil(SEGMENT_PAYLOAD as u32)
    }
    fn segment_len(&self, seq: u16) -> usize {
        let start = usize::from(seq) * SEGMENT_PAYLOAD;
        (self.size as usize).saturating_sub(start).min(SEGMENT_PAYLOAD)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Idle,
    Receiving(Session),
    /// The image is complete and being checked ([`FlashReceiver::work`]).
    Verifying {
        slot: Slot,
        size: u32,
        crc: u32,
        activate: bool,
    },
    /// Verified and written to `slot`; `activate` = waiting for the cycle boundary;
    /// `confirming` = its confirm record is issued, not yet on flash.
    Verified {
        slot: Slot,
        size: u32,
        crc: u32,
        activate: bool,
        confirming: bool,
    },
    Activated,
}

/// The flash-transfer state machine. Holds no flash itself: every call takes the store.
#[derive(Clone, Debug)]
pub struct FlashReceiver {
    state: State,
    /// The check of the image being verified: bytes read back from flash into the scratch
    /// buffer and their CRC, then the signature and the model.
    read: usize,
    read_crc: Crc32,
    check: ImageCheck,
}

impl Default for FlashReceiver {
    fn default() -> Self {
        Self::new()
    }
}

impl FlashReceiver {
    /// Idle.
    #[must_use]
    pub const fn new() -> Self {
        FlashReceiver { state: State::Idle, read: 0, read_crc: Crc32::new(), check: ImageCheck::new() }
    }

    /// The current phase.
    #[must_use]
    pub fn phase(&self) -> FlashPhase {
        match self.state {
            State::Idle => FlashPhase::Idle,
            State::Receiving(_) => FlashPhase::Receiving,
            State::Verifying { .. } => FlashPhase::Verifying,
            State::Verified { .. } => FlashPhase::Verified,
            State::Activated => FlashPhase::Activated,
        }
    }

    /// Next segment expected (0 when not receiving).
    #[must_use]
    pub fn next_seq(&self) -> u16 {
        match self.state {
            State::Receiving(s) => s.next_seq,
            _ => 0,
        }
    }

    /// The slot holding a verified image waiting for activation, if any.
    #[must_use]
    pub fn staged_slot(&self) -> Option<Slot> {
        match self.state {
            State::Verified { slot, activate: true, .. } => Some(slot),
            _ => None,
        }
    }

    /// True while a received image is being checked ([`work`](Self::work) has work to do).
    #[must_use]
    pub fn verifying(&self) -> bool {
        matches!(self.state, State::Verifying { .. })
    }

    /// True if the controller should call [`activate`](Self::activate) at the next cycle boundary.
    #[must_use]
    pub fn activation_pending(&self) -> bool {
        self.staged_slot().is_some()
    }

    fn status<F: FlashStorage, P: ModelProfile>(
        &self,
        store: &ModelStore<F, P>,
        reason: FlashReason,
    ) -> FlashStatusRepr {
        FlashStatusRepr { reason, phase: self.phase(), next_seq: self.next_seq(), active_slot: store.active_slot() }
    }

    /// Drops any transfer (keeps a staged activation) and answers `reason`, phase Idle.
    fn refuse<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &ModelStore<F, P>,
        reason: FlashReason,
    ) -> FlashStatusRepr {
        self.state = State::Idle;
        self.status(store, reason)
    }

    /// Handles any decoded CAN message; `None` for messages that are not flash requests. A
    /// `FlashEnd` that completes a transfer starts its verification ([`begin_end`](Self::begin_end)):
    /// [`work`](Self::work) then carries it out.
    pub fn on_message<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &mut ModelStore<F, P>,
        msg: &Message,
        now: Instant,
    ) -> Option<FlashStatusRepr> {
        Some(match msg {
            Message::FlashBegin(b) => self.on_begin(store, b, now),
            Message::FlashData(d) => self.on_data(store, d, now),
            Message::FlashEnd(e) => self.begin_end(store, e, now),
            _ => return None,
        })
    }

    /// `FlashBegin`.
    pub fn on_begin<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &mut ModelStore<F, P>,
        b: &FlashBeginRepr,
        now: Instant,
    ) -> FlashStatusRepr {
        match self.state {
            State::Receiving(mut s) => {
                let same = b.resume
                    && b.image_size == s.size
                    && b.image_crc == s.announced_crc
                    && b.slot.is_none_or(|x| x == s.slot);
                if !same {
                    return self.status(store, FlashReason::Busy);
                }
                s.last = now;
                self.state = State::Receiving(s);
                return self.status(store, FlashReason::Ok);
            }
            State::Verified { activate: true, .. } | State::Verifying { .. } => {
                return self.status(store, FlashReason::Busy)
            }
            _ => {}
        }
        if b.format_version != asvm_core::format::FORMAT_VERSION {
            return self.refuse(store, FlashReason::UnsupportedVersion);
        }
        let slot = b.slot.unwrap_or_else(|| store.inactive_slot());
        if Some(slot) == store.active_slot() {
            return self.refuse(store, FlashReason::BadSlot);
        }
        if b.image_size == 0 || b.image_size as usize > store.slot_capacity() {
            return self.refuse(store, FlashReason::OverCapacity);
        }
        if let Err(r) = store.begin_write(slot) {
            return self.refuse(store, r);
        }
        self.state = State::Receiving(Session {
            slot,
            size: b.image_size,
            announced_crc: b.image_crc,
            next_seq: 0,
            crc: Crc32::new(),
            last: now,
        });
        self.status(store, FlashReason::Ok)
    }

    /// `FlashData`.
    pub fn on_data<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &mut ModelStore<F, P>,
        d: &FlashDataRepr,
        now: Instant,
    ) -> FlashStatusRepr {
        let State::Receiving(mut s) = self.state else {
            return self.status(store, FlashReason::NotInProgress);
        };
        s.last = now;
        self.state = State::Receiving(s);
        let data = d.data();
        let seq = d.seq();
        if u32::from(seq) >= s.segments() {
            return self.status(store, FlashReason::BadLength);
        }
        if seq > s.next_seq {
            return self.status(store, FlashReason::BadSequence);
        }
        let offset = usize::from(seq) * SEGMENT_PAYLOAD;
        if data.len() != s.segment_len(seq) {
            return self.status(store, FlashReason::BadLength);
        }
        if seq < s.next_seq {
            // A retry after a lost answer: not written again. Same bytes → Ok; different bytes
            // are a protocol error.
            let mut old = [0u8; SEGMENT_PAYLOAD];
            let old = &mut old[..data.len()];
            return match store.read_raw(s.slot, offset, old) {
                Ok(()) if old == data => self.status(store, FlashReason::Ok),
                Ok(()) => self.status(store, FlashReason::BadSequence),
                Err(r) => self.refuse(store, r),
            };
        }
        if seq == 0 {
            if let Err(r) = check_prefix::<P>(data, s.size as usize) {
                return self.refuse(store, r);
            }
        }
        if let Err(r) = store.write_image(s.slot, offset, data) {
            return self.refuse(store, r);
        }
        s.crc.update(data);
        s.next_seq += 1;
        self.state = State::Receiving(s);
        self.status(store, FlashReason::Ok)
    }

    /// `FlashEnd`, verified in one call: [`begin_end`](Self::begin_end), then [`work`](Self::work)
    /// without a budget (`scratch` must hold a whole image; the model is decoded into `standby`).
    /// The answer is the result: `Ok` with phase Verified, or the refusal.
    pub fn on_end<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &mut ModelStore<F, P>,
        e: &FlashEndRepr,
        scratch: &mut [u8],
        standby: &mut P::Model,
        now: Instant,
    ) -> FlashStatusRepr {
        let st = self.begin_end(store, e, now);
        if st.reason != FlashReason::Ok || !self.verifying() {
            return st;
        }
        loop {
            if let Some(st) = self.work(store, scratch, standby, &mut Budget::unlimited()) {
                return st;
            }
        }
    }

    /// `FlashEnd`: the checks of the transfer itself (action, CRC and segment count against the
    /// begin, the CRC of the segments received); then the image's verification starts and the
    /// answer is `Ok`, phase Verifying. During the verification an end with the same CRC and
    /// count is answered the same way (it may change the action), an `Abort` stops it.
    pub fn begin_end<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &mut ModelStore<F, P>,
        e: &FlashEndRepr,
        now: Instant,
    ) -> FlashStatusRepr {
        let s = match self.state {
            State::Receiving(s) => s,
            State::Verifying { slot, size, crc, .. } => {
                let count = size.div_ceil(SEGMENT_PAYLOAD as u32);
                return match e.action {
                    FlashAction::Abort => self.refuse(store, FlashReason::Aborted),
                    _ if e.image_crc != crc || u32::from(e.segment_count) != count => {
                        self.status(store, FlashReason::BadHeader)
                    }
                    action => {
                        let activate = action == FlashAction::VerifyAndActivate;
                        self.state = State::Verifying { slot, size, crc, activate };
                        self.status(store, FlashReason::Ok)
                    }
                };
            }
            State::Verified { slot, size, crc, .. } => {
                // A verified image may be activated (or discarded) by a second end.
                let count = size.div_ceil(SEGMENT_PAYLOAD as u32);
                return match e.action {
                    FlashAction::Abort => self.refuse(store, FlashReason::Aborted),
                    _ if e.image_crc != crc || u32::from(e.segment_count) != count => {
                        self.status(store, FlashReason::BadHeader)
                    }
                    FlashAction::VerifyAndActivate => {
                        self.state = State::Verified { slot, size, crc, activate: true, confirming: false };
                        self.status(store, FlashReason::Ok)
                    }
                    FlashAction::VerifyOnly => self.status(store, FlashReason::Ok),
                };
            }
            _ => return self.status(store, FlashReason::NotInProgress),
        };
        let _ = now;
        if e.action == FlashAction::Abort {
            return self.refuse(store, FlashReason::Aborted);
        }
        if e.image_crc != s.announced_crc {
            return self.refuse(store, FlashReason::BadHeader);
        }
        if u32::from(e.segment_count) != s.segments() || u32::from(s.next_seq) != s.segments() {
            return self.refuse(store, FlashReason::BadLength);
        }
        if s.crc.finish() != s.announced_crc {
            return self.refuse(store, FlashReason::BadCrc);
        }
        self.state = State::Verifying {
            slot: s.slot,
            size: s.size,
            crc: s.announced_crc,
            activate: e.action == FlashAction::VerifyAndActivate,
        };
        self.read = 0;
        self.read_crc = Crc32::new();
        self.check.restart();
        self.status(store, FlashReason::Ok)
    }

    /// Advances the verification of the received image as far as `budget` allows: reads it back
    /// from flash into `scratch` (which must hold a whole image and be the same buffer on every
    /// call) checking its CRC, then [`ImageCheck`] (signature, then the model decoded with every
    /// check into `standby`, the same model on every call), then writes the slot's written
    /// record. Returns the status to send once it is done: `Ok`, phase Verified (with
    /// `VerifyAndActivate` the switch is then pending), or the refusal. `None` while work is
    /// left, and when nothing is being verified.
    pub fn work<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &mut ModelStore<F, P>,
        scratch: &mut [u8],
        standby: &mut P::Model,
        budget: &mut Budget,
    ) -> Option<FlashStatusRepr> {
        let State::Verifying { slot, size, crc, activate } = self.state else { return None };
        let len = size as usize;
        let result = 'run: {
            let Some(image) = scratch.get_mut(..len) else { break 'run Err(FlashReason::OverCapacity) };
            while self.read < len {
                let n = budget.items(READ_BYTE_COST, (len - self.read).min(READ_CHUNK));
                if n == 0 {
                    return None;
                }
                let chunk = &mut image[self.read..self.read + n];
                if let Err(r) = store.read_raw(slot, self.read, chunk) {
                    break 'run Err(r);
                }
                self.read_crc.update(chunk);
                self.read += n;
                if self.read == len && self.read_crc.finish() != crc {
                    // The flash does not hold what was sent.
                    break 'run Err(FlashReason::WriteFailed);
                }
            }
            match self.check.step::<P>(image, store.key(), standby, budget)? {
                Ok(_) => store.commit_written(slot, size, crc).map(drop),
                Err(r) => Err(r),
            }
        };
        Some(match result {
            Ok(()) => {
                self.state = State::Verified { slot, size, crc, activate, confirming: false };
                self.status(store, FlashReason::Ok)
            }
            Err(r) => self.refuse(store, r),
        })
    }

    /// Call once per control cycle: drops a stalled transfer after [`SESSION_TIMEOUT`] and
    /// returns the unsolicited `Timeout` status to send.
    pub fn poll<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &ModelStore<F, P>,
        now: Instant,
    ) -> Option<FlashStatusRepr> {
        match self.state {
            State::Receiving(s) if elapsed_ms(now, s.last) >= SESSION_TIMEOUT => {
                Some(self.refuse(store, FlashReason::Timeout))
            }
            _ => None,
        }
    }

    /// At a cycle boundary: switches the store to the staged image with one metadata write.
    /// Returns the status to send (`Ok`, phase Activated, the new `ActiveSlot`), or `None` if
    /// nothing is staged, or while a device that queues its writes has not yet put the record on
    /// flash ([`FlashStorage::flushed`]: the next boundary asks again, and only then is the new
    /// slot active). On a write failure the old model stays active (`WriteFailed`). After
    /// `Ok` the controller swaps in the new model (see [`ModelStore::active_model_file`]).
    pub fn activate<F: FlashStorage, P: ModelProfile>(
        &mut self,
        store: &mut ModelStore<F, P>,
    ) -> Option<FlashStatusRepr> {
        let slot = self.staged_slot()?;
        if let State::Verified { confirming: confirming @ false, .. } = &mut self.state {
            if store.slot_meta(slot).state != SlotState::Written {
                return Some(self.refuse(store, FlashReason::NotInProgress));
            }
            if let Err(r) = store.confirm(slot) {
                return Some(self.refuse(store, r));
            }
            *confirming = true;
        }
        match store.confirmed(slot) {
            Ok(true) => {
                self.state = State::Activated;
                Some(self.status(store, FlashReason::Ok))
            }
            // The device still queues the record: the next cycle boundary asks again.
            Ok(false) => None,
            Err(r) => Some(self.refuse(store, r)),
        }
    }
}

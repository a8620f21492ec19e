//! A flash device that queues its writes (a board programs from a lower-priority context, so the
//! control loop never waits for a page erase): the activation is reported, and the new slot is
//! active, only once the confirm record is on flash (`FlashStorage::flushed`); a queued write
//! that fails keeps the old model.

mod flash_support;
use flash_support::*;

use asvm_firmware::can::msg::flash::{FlashAction, FlashReason, Slot};
use asvm_firmware::flash::{FlashReceiver, FlashStorage, ModelStore, Region, StandardProfile, StorageError};

/// The test device behind a queue: every erase or write leaves `queue` polls of
/// [`FlashStorage::flushed`] answering `false`; then `Ok(true)`, or the failure if `fail`.
struct Queued {
    inner: Flash,
    queue: u32,
    pending: u32,
    fail: bool,
    polls: u32,
}

impl FlashStorage for Queued {
    fn page_size(&self) -> usize {
        self.inner.page_size()
    }
    fn region_len(&self, region: Region) -> usize {
        self.inner.region_len(region)
    }
    fn erase_page(&mut self, region: Region, page: usize) -> Result<(), StorageError> {
        self.pending = self.queue;
        self.inner.erase_page(region, page)
    }
    fn write(&mut self, region: Region, offset: usize, data: &[u8]) -> Result<(), StorageError> {
        self.pending = self.queue;
        self.inner.write(region, offset, data)
    }
    fn read(&mut self, region: Region, offset: usize, buf: &mut [u8]) -> Result<(), StorageError> {
        self.inner.read(region, offset, buf)
    }
    fn flushed(&mut self) -> Result<bool, StorageError> {
        self.polls += 1;
        if self.pending > 0 {
            self.pending -= 1;
            return Ok(false);
        }
        if self.fail {
            return Err(StorageError::Device);
        }
        Ok(true)
    }
}

/// A store on a queued device running `old` (slot A), with `new` received, verified and staged
/// for activation.
fn staged(queue: u32, fail: bool, scratch: &mut [u8]) -> (Box<ModelStore<Queued, StandardProfile>>, FlashReceiver) {
    let old = sign(&std_model(2, 10, 1));
    let new = sign(&std_model(2, 12, 2));
    let mut plain = boot(Flash::new(), scratch);
    assert_eq!(transfer(&mut plain, &mut FlashReceiver::new(), &old, scratch).reason, FlashReason::Ok);
    let dev = Queued { inner: plain.flash().clone(), queue, pending: 0, fail, polls: 0 };
    let mut store = Box::new(ModelStore::boot(dev, trusted(), scratch, &mut *standby()));
    assert_eq!(store.active_slot(), Some(Slot::A));
    let mut rx = FlashReceiver::new();
    assert_eq!(rx.on_begin(&mut *store, &begin_for(&new), ms(0)).reason, FlashReason::Ok);
    for seq in 0..new.len().div_ceil(asvm_firmware::can::msg::flash::SEGMENT_PAYLOAD) {
        assert_eq!(rx.on_data(&mut *store, &segment(&new, seq), ms(1)).reason, FlashReason::Ok);
    }
    let end = end_for(&new, FlashAction::VerifyAndActivate);
    assert_eq!(rx.on_end(&mut *store, &end, scratch, &mut *standby(), ms(2)).reason, FlashReason::Ok);
    assert!(rx.activation_pending());
    (store, rx)
}

#[test]
fn the_activation_waits_until_the_confirm_record_is_on_flash() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let (mut store, mut rx) = staged(3, false, &mut scratch);
        for boundary in 0..3 {
            assert!(rx.activate(&mut *store).is_none(), "boundary {boundary}: the record is still queued");
            assert_eq!(store.active_slot(), Some(Slot::A), "the old model until the record is on flash");
            assert!(rx.activation_pending());
        }
        let st = rx.activate(&mut *store).expect("the record is on flash");
        assert_eq!((st.reason, st.active_slot), (FlashReason::Ok, Some(Slot::B)));
        assert_eq!(store.active_slot(), Some(Slot::B));
        assert!(!rx.activation_pending());
        // One confirm record was issued, however many boundaries it took.
        assert_eq!(store.flash().polls, 4);
        // And it is what a reboot finds.
        let rebooted = ModelStore::<Flash, StandardProfile>::boot(
            store.flash().inner.clone(),
            trusted(),
            &mut scratch,
            &mut *standby(),
        );
        assert_eq!(rebooted.active_slot(), Some(Slot::B));
    });
}

#[test]
fn a_queued_confirm_write_that_fails_keeps_the_old_model() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let (mut store, mut rx) = staged(1, true, &mut scratch);
        assert!(rx.activate(&mut *store).is_none());
        let st = rx.activate(&mut *store).expect("the failure is reported");
        assert_eq!(st.reason, FlashReason::WriteFailed);
        assert_eq!(store.active_slot(), Some(Slot::A));
        assert!(!rx.activation_pending());
    });
}

#[test]
fn a_device_that_completes_its_calls_activates_at_the_first_boundary() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let (mut store, mut rx) = staged(0, false, &mut scratch);
        let st = rx.activate(&mut *store).expect("activated at once");
        assert_eq!((st.reason, st.active_slot), (FlashReason::Ok, Some(Slot::B)));
    });
}

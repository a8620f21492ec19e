//! The adapter against a model of the G4's flash (double words programmed once after an erase)
//! and against the firmware's byte-NOR `MemFlash`; then the firmware's own store and receiver on
//! it: a whole transfer with the worker lagging behind, a reboot, a device failure.

use std::cell::RefCell;

use asvm_core::rng::SplitMix;
use asvm_core::{BaseDs, Centre, Class};
use asvm_firmware::can::msg::flash::{
    Crc32, FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashPhase, FlashReason, Slot, SEGMENT_PAYLOAD,
};
use asvm_firmware::flash::{FlashReceiver, FlashStorage, MemFlash, ModelStore, Region, SlotState, TrustedKey};
use ed25519_compact::{KeyPair, Seed};

use super::*;
use crate::layout::MODEL_AREA_LEN;
use crate::profile::{BoardModel, BoardProfile, MAX_IMAGE, SLOT_LEN};

/// The G4's rules: erase a page to 0xFF; program an erased, aligned double word once.
struct SimG4 {
    mem: std::vec::Vec<u8>,
    erases: usize,
    programs: usize,
    /// Fail the operation with this index (counting erases and programs from 0).
    fail_at: Option<usize>,
}

impl SimG4 {
    fn new() -> RefCell<Self> {
        RefCell::new(SimG4 { mem: vec![0xFF; MODEL_AREA_LEN], erases: 0, programs: 0, fail_at: None })
    }
    fn ops(&self) -> usize {
        self.erases + self.programs
    }
}

/// The worker's and the reader's handle on the one simulated device.
#[derive(Clone, Copy)]
struct Dev<'a>(&'a RefCell<SimG4>);

impl DwDevice for Dev<'_> {
    fn erase_page(&mut self, offset: u32) -> Result<(), DeviceError> {
        let mut d = self.0.borrow_mut();
        if d.fail_at == Some(d.ops()) {
            return Err(DeviceError::Erase);
        }
        let o = offset as usize;
        assert_eq!(o % PAGE, 0, "unaligned erase");
        d.mem[o..o + PAGE].fill(0xFF);
        d.erases += 1;
        Ok(())
    }
    fn program(&mut self, offset: u32, data: &[u8; DOUBLE_WORD]) -> Result<(), DeviceError> {
        let mut d = self.0.borrow_mut();
        if d.fail_at == Some(d.ops()) {
            return Err(DeviceError::Program);
        }
        let o = offset as usize;
        assert_eq!(o % DOUBLE_WORD, 0, "unaligned program");
        assert!(d.mem[o..o + DOUBLE_WORD].iter().all(|b| *b == 0xFF), "double word at {o:#x} programmed twice");
        d.mem[o..o + DOUBLE_WORD].copy_from_slice(data);
        d.programs += 1;
        Ok(())
    }
}

impl FlashRead for Dev<'_> {
    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<(), DeviceError> {
        let d = self.0.borrow();
        let o = offset as usize;
        buf.copy_from_slice(d.mem.get(o..o + buf.len()).ok_or(DeviceError::Range)?);
        Ok(())
    }
}

fn drain<const N: usize>(q: &OpQueue<N>, dev: Dev<'_>) {
    let mut d = dev;
    while q.run_one(&mut d) {}
}

const REGIONS: [Region; 4] =
    [Region::Image(Slot::A), Region::Image(Slot::B), Region::Meta(Slot::A), Region::Meta(Slot::B)];

#[test]
fn store_shaped_writes_program_every_double_word_once_and_read_back_as_byte_nor() {
    for seed in 0..40u64 {
        let mut rng = SplitMix::new(seed);
        let sim = SimG4::new();
        let dev = Dev(&sim);
        let queue: OpQueue<32> = OpQueue::new();
        let mut flash = QueuedFlash::new(&queue, dev);
        let mut reference: Box<MemFlash<SLOT_LEN, PAGE>> = Box::new(MemFlash::new());
        // Where the next contiguous write of each region goes, and how many pages are erased.
        let mut next = [0usize; 4];
        let mut erased = [0usize; 4];
        let mut last: Option<usize> = None;
        for _ in 0..600 {
            let r = rng.below(4);
            let region = REGIONS[r];
            let len = flash.region_len(region);
            let op = rng.below(10);
            if op <= 6 && last.is_some_and(|l| l != r) {
                // An operation on another region completes the last one's pending double word: the
                // store's next write there starts a fresh one (its writes never go back into a
                // double word already programmed).
                let l = last.unwrap_or(r);
                next[l] = next[l].next_multiple_of(DOUBLE_WORD);
            }
            if op <= 6 {
                last = Some(r);
                // Room for a segment's operations (the board's hold waits for an empty queue; here
                // operations stay queued, so that the reads below meet them).
                while queue.stats().queued > 32 - 10 {
                    queue.run_one(&mut Dev(&sim));
                }
            }
            match op {
                0 => {
                    // Start the region over: erase it page by page, as the store does.
                    for p in 0..len / PAGE {
                        if queue.stats().queued == 32 {
                            queue.run_one(&mut Dev(&sim));
                        }
                        flash.erase_page(region, p).unwrap();
                        reference.erase_page(region, p).unwrap();
                        if rng.below(3) == 0 {
                            queue.run_one(&mut Dev(&sim));
                        }
                    }
                    next[r] = 0;
                    erased[r] = len / PAGE;
                }
                1..=6 if erased[r] > 0 => {
                    // The next segment: contiguous, sometimes after a gap that starts a new double
                    // word (a record at its own offset).
                    let gap = if rng.below(8) == 0 { DOUBLE_WORD + rng.below(3) * DOUBLE_WORD } else { 0 };
                    let at = if gap > 0 { (next[r] + gap) & !(DOUBLE_WORD - 1) } else { next[r] };
                    let n = 1 + rng.below(SEGMENT_PAYLOAD);
                    if at + n > erased[r] * PAGE {
                        continue;
                    }
                    let data: std::vec::Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                    flash.write(region, at, &data).unwrap();
                    reference.write(region, at, &data).unwrap();
                    next[r] = at + n;
                }
                _ => {
                    let at = rng.below(len);
                    let n = 1 + rng.below((len - at).min(600));
                    let (mut got, mut want) = (vec![0u8; n], vec![0u8; n]);
                    flash.read(region, at, &mut got).unwrap();
                    reference.read(region, at, &mut want).unwrap();
                    assert_eq!(got, want, "seed {seed}: read of {region:?} at {at}+{n}");
                }
            }
            for _ in 0..rng.below(12) {
                queue.run_one(&mut Dev(&sim));
            }
        }
        // Every region read through the adapter, and the device itself once the queue is done
        // and the last double word is out (an erase of another region completes it).
        for region in REGIONS {
            let len = flash.region_len(region);
            let (mut got, mut want) = (vec![0u8; len], vec![0u8; len]);
            flash.read(region, 0, &mut got).unwrap();
            reference.read(region, 0, &mut want).unwrap();
            assert_eq!(got, want, "seed {seed}: {region:?}");
        }
        assert!(queue.stats().failed == 0 && flash.stats().queue_full == 0);
        drain(&queue, dev);
        let s = sim.borrow();
        for region in REGIONS {
            if let Some(p) = flash.pending.filter(|p| p.region == region) {
                // Still in RAM: the device has the double word erased.
                assert!(s.mem[p.at as usize..p.at as usize + DOUBLE_WORD].iter().all(|b| *b == 0xFF));
                continue;
            }
            let (base, len) = region_span(region);
            let mut want = vec![0u8; len];
            reference.read(region, 0, &mut want).unwrap();
            assert_eq!(&s.mem[base..base + len], &want[..], "seed {seed}: device bytes of {region:?}");
        }
    }
}

#[test]
fn a_full_queue_refuses_the_whole_call_and_changes_nothing() {
    let sim = SimG4::new();
    let queue: OpQueue<4> = OpQueue::new();
    let mut flash = QueuedFlash::new(&queue, Dev(&sim));
    let region = Region::Image(Slot::A);
    flash.erase_page(region, 0).unwrap();
    // 40 bytes = 5 double words: more than the 3 entries left.
    assert_eq!(flash.write(region, 0, &[1; 40]), Err(StorageError::Device));
    assert_eq!(flash.stats().queue_full, 1);
    assert_eq!(queue.stats().queued, 1, "only the erase is queued");
    drain(&queue, Dev(&sim));
    // Nothing of the refused write reached the flash or the pending word: it can be written now.
    flash.write(region, 0, &[1; 24]).unwrap();
    let mut buf = [0u8; 40];
    flash.read(region, 0, &mut buf).unwrap();
    assert_eq!(&buf[..24], &[1; 24]);
    assert_eq!(&buf[24..], &[0xFF; 16]);
}

#[test]
fn out_of_range_is_refused_before_anything_is_queued() {
    let sim = SimG4::new();
    let queue: OpQueue<8> = OpQueue::new();
    let mut flash = QueuedFlash::new(&queue, Dev(&sim));
    let meta = Region::Meta(Slot::B);
    assert_eq!(flash.erase_page(meta, 1), Err(StorageError::OutOfRange));
    assert_eq!(flash.write(meta, PAGE - 4, &[0; 8]), Err(StorageError::OutOfRange));
    assert_eq!(flash.read(meta, usize::MAX, &mut [0; 2]), Err(StorageError::OutOfRange));
    assert!(queue.is_idle());
}

/// A valid model file of the board's type: `classes` classes of `centres` centres.
fn model_file(classes: usize, centres: usize, variant: u32) -> std::vec::Vec<u8> {
    let mut model: Box<BoardModel> = BoardModel::boxed();
    model.epsilon = 0.05;
    model.fade_radius = 0.1;
    let v = variant as f32 * 0.01;
    for c in 0..classes {
        let mut a = [[0.0f32; 3]; 3];
        let mut p = [[0.0f32; 3]; 3];
        for i in 0..3 {
            a[i][i] = -1.0 - 0.1 * i as f32 - v;
            p[i][i] = 1.0;
        }
        let mut attractor = [0.0f32; 3];
        attractor[0] = c as f32;
        let base = BaseDs::linear(a, p).unwrap();
        let mut class = Class::new(&format!("c{c}"), attractor, 2.0 + v, 0.1 * c as f32 + v, [0.0; 3], base).unwrap();
        let cs: std::vec::Vec<Centre<f32, 3>> = (0..centres)
            .map(|j| {
                let mut x = attractor;
                x[0] += 0.05 * (j as f32 + 1.0);
                Centre::new(x, if j % 2 == 0 { 0.5 } else { -0.25 }, 0.1 + v, [-1.0, 0.0, 0.0])
            })
            .collect();
        class.set_centres(&cs).unwrap();
        model.push_class(class).unwrap();
    }
    let mut out = vec![0u8; BoardModel::MAX_BYTES];
    let n = model.to_bytes(&mut out).unwrap();
    out.truncate(n);
    out
}

fn keypair() -> KeyPair {
    KeyPair::from_seed(Seed::new([7; 32]))
}

fn signed(model: &[u8]) -> std::vec::Vec<u8> {
    let sig = keypair().sk.sign(model, None);
    let mut out = model.to_vec();
    out.extend_from_slice(b"ASIG");
    out.extend_from_slice(&sig[..]);
    out
}

type Store<'q, 'd> = ModelStore<QueuedFlash<'q, Dev<'d>, 32>, BoardProfile>;

fn boot<'q, 'd>(
    queue: &'q OpQueue<32>,
    sim: &'d RefCell<SimG4>,
    scratch: &mut [u8],
    model: &mut BoardModel,
) -> Store<'q, 'd> {
    ModelStore::boot(QueuedFlash::new(queue, Dev(sim)), TrustedKey::from_bytes(*keypair().pk), scratch, model)
}

/// Sends `image` as the board does: a flash frame only while the queue is idle (the base bus
/// holds it back otherwise, `crate::hold`), the worker doing at most `ops_per_cycle` operations
/// between two cycles, the check in slices. Returns the last status and the cycles it took.
fn transfer(
    store: &mut Store<'_, '_>,
    queue: &OpQueue<32>,
    sim: &RefCell<SimG4>,
    image: &[u8],
    scratch: &mut [u8],
    standby: &mut BoardModel,
    ops_per_cycle: usize,
) -> (asvm_firmware::can::msg::flash::FlashStatusRepr, usize) {
    let mut rx = FlashReceiver::new();
    let crc = Crc32::of(image);
    let segments = image.len().div_ceil(SEGMENT_PAYLOAD);
    let begin = FlashBeginRepr {
        image_size: image.len() as u32,
        image_crc: crc,
        slot: None,
        resume: false,
        format_version: asvm_core::format::FORMAT_VERSION,
    };
    let end = FlashEndRepr { segment_count: segments as u16, image_crc: crc, action: FlashAction::VerifyAndActivate };
    // Frames still to send: begin, the segments, end.
    let mut sent = 0usize;
    let mut last = None;
    for cycle in 0..200_000 {
        let now_ms = asvm_firmware::time::Instant::from_millis(cycle as u64);
        if rx.activation_pending() {
            // `None` while the confirm record waits in the queue (`FlashStorage::flushed`).
            if let Some(st) = rx.activate(store) {
                return (st, cycle);
            }
        }
        if sent <= segments + 1 && queue.is_idle() {
            let st = if sent == 0 {
                rx.on_begin(store, &begin, now_ms)
            } else if sent <= segments {
                let s = (sent - 1) * SEGMENT_PAYLOAD;
                let data =
                    FlashDataRepr::new((sent - 1) as u16, &image[s..(s + SEGMENT_PAYLOAD).min(image.len())]).unwrap();
                rx.on_data(store, &data, now_ms)
            } else {
                rx.begin_end(store, &end, now_ms)
            };
            if st.reason != FlashReason::Ok {
                return (st, cycle);
            }
            sent += 1;
        } else if rx.verifying() {
            let mut budget = asvm_core::Budget::new(4_000);
            if let Some(st) = rx.work(store, scratch, standby, &mut budget) {
                if st.reason != FlashReason::Ok {
                    return (st, cycle);
                }
                last = Some(st);
            }
        }
        let _ = rx.poll(store, now_ms);
        for _ in 0..ops_per_cycle {
            queue.run_one(&mut Dev(sim));
        }
    }
    panic!("the transfer did not end: {last:?}");
}

#[test]
fn a_whole_flash_through_the_queue_boots_after_a_reboot() {
    let image = signed(&model_file(3, 200, 1));
    assert!(image.len() > 8 * PAGE && image.len() <= MAX_IMAGE, "{} bytes: several pages", image.len());
    let sim = SimG4::new();
    let queue: OpQueue<32> = OpQueue::new();
    let mut scratch = vec![0u8; MAX_IMAGE];
    let mut standby = BoardModel::boxed();
    let mut store = boot(&queue, &sim, &mut scratch, &mut BoardModel::boxed());
    assert_eq!(store.active_slot(), None);
    // One operation per cycle: an erase or a double word per millisecond, slower than the real
    // chip's programming, so the queue is seldom idle and the frames wait.
    let (st, cycles) = transfer(&mut store, &queue, &sim, &image, &mut scratch, &mut standby, 1);
    assert_eq!((st.reason, st.phase, st.active_slot), (FlashReason::Ok, FlashPhase::Activated, Some(Slot::A)));
    assert!(cycles > image.len() / DOUBLE_WORD, "the frames waited for the flash ({cycles} cycles)");
    let stats = store.flash().stats();
    assert_eq!(stats.queue_full, 0);
    assert_eq!(stats.busy_reads, 0, "the check read the flash only while it was idle");
    // The device: the image programmed in whole double words, the confirmed record last, and
    // on the device when the activation was reported (nothing left to drain).
    assert!(queue.is_idle(), "activation reported with {} operations queued", queue.stats().queued);
    {
        let s = sim.borrow();
        assert_eq!(&s.mem[..image.len()], &image[..]);
        let pad = image.len().next_multiple_of(DOUBLE_WORD);
        assert!(s.mem[image.len()..pad].iter().all(|b| *b == 0xFF), "the last double word padded with 0xFF");
        assert_eq!(s.programs, pad / DOUBLE_WORD + 4 + 2, "image, written record, confirmed record");
    }
    // Reboot: a new store over the same device runs the new model.
    let queue2: OpQueue<32> = OpQueue::new();
    let mut booted = BoardModel::boxed();
    let mut store = boot(&queue2, &sim, &mut scratch, &mut booted);
    assert_eq!(store.active_slot(), Some(Slot::A));
    assert_eq!(store.slot_meta(Slot::A).state, SlotState::Confirmed);
    assert_eq!(store.active_image(&mut scratch), Some(&image[..]));
    assert_eq!(booted.classes.len(), 3);
    // A second flash goes to slot B while A runs.
    let image2 = signed(&model_file(2, 150, 2));
    let (st, _) = transfer(&mut store, &queue2, &sim, &image2, &mut scratch, &mut standby, 3);
    assert_eq!((st.reason, st.active_slot), (FlashReason::Ok, Some(Slot::B)));
    assert_eq!(standby.classes.len(), 2);
}

#[test]
fn a_device_failure_refuses_the_transfer_and_no_record_follows_it() {
    let image = signed(&model_file(3, 120, 3));
    let sim = SimG4::new();
    let queue: OpQueue<32> = OpQueue::new();
    let mut scratch = vec![0u8; MAX_IMAGE];
    let mut standby = BoardModel::boxed();
    let mut store = boot(&queue, &sim, &mut scratch, &mut BoardModel::boxed());
    // The meta erase, the first image page's erase, then the 100th program fails.
    sim.borrow_mut().fail_at = Some(102);
    let (st, _) = transfer(&mut store, &queue, &sim, &image, &mut scratch, &mut standby, 2);
    assert_eq!(st.reason, FlashReason::WriteFailed);
    assert_eq!(queue.stats().failed, 1);
    assert_eq!(store.flash().stats().failures, 1);
    drain(&queue, Dev(&sim));
    {
        let s = sim.borrow();
        assert_eq!(s.ops(), 102, "nothing ran after the failure");
        let (meta, _) = region_span(Region::Meta(Slot::A));
        assert!(s.mem[meta..meta + PAGE].iter().all(|b| *b == 0xFF), "no record written");
    }
    // The flash works again: the next transfer goes through.
    sim.borrow_mut().fail_at = None;
    let (st, _) = transfer(&mut store, &queue, &sim, &image, &mut scratch, &mut standby, 2);
    assert_eq!((st.reason, st.active_slot), (FlashReason::Ok, Some(Slot::A)));
}

//! Every bad image is refused with its reason code while the old model keeps running; segments
//! out of sequence or repeated with other bytes are refused, exact repeats are idempotent.

mod flash_support;
use flash_support::*;

use asvm_firmware::can::msg::flash::{
    Crc32, FlashAction, FlashBeginRepr, FlashDataRepr, FlashPhase, FlashReason, Slot,
};
use asvm_firmware::flash::{FlashReceiver, Region, SlotState};

/// `old` runs, in RAM and after a reboot.
fn assert_old_runs(store: Box<Store>, old: &[u8], scratch: &mut [u8]) {
    let mut store = store;
    assert_eq!(store.active_slot(), Some(Slot::A));
    assert_eq!(active_image(&mut store, scratch).as_deref(), Some(old));
    let mut store = boot(store.into_flash(), scratch);
    assert_eq!(store.active_slot(), Some(Slot::A));
    assert_eq!(active_image(&mut store, scratch).as_deref(), Some(old));
    assert_ne!(store.slot_meta(Slot::B).state, SlotState::Confirmed);
}

fn refused(image: &[u8], begin: FlashBeginRepr, want: FlashReason) {
    let mut scratch = vec![0u8; SLOT];
    let old = sign(&std_model(1, 4, 3));
    let mut store = running(&old, &mut scratch);
    let mut rx = FlashReceiver::new();
    let end = asvm_firmware::can::msg::flash::FlashEndRepr {
        segment_count: image.len().div_ceil(61) as u16,
        image_crc: begin.image_crc,
        action: FlashAction::VerifyAndActivate,
    };
    let st = transfer_with(&mut store, &mut rx, begin, image, end, &mut scratch);
    assert_eq!(st.reason, want, "{st:?}");
    assert_eq!(st.active_slot, Some(Slot::A));
    assert!(!rx.activation_pending());
    assert_eq!(rx.activate(&mut store), None);
    assert_old_runs(store, &old, &mut scratch);
}

fn refused_honest(image: &[u8], want: FlashReason) {
    refused(image, begin_for(image), want);
}

#[test]
fn a_good_image_is_accepted() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let new = sign(&std_model(2, 9, 4));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        // Verify only: staged, not switched.
        let st = transfer_with(
            &mut store,
            &mut rx,
            begin_for(&new),
            &new,
            end_for(&new, FlashAction::VerifyOnly),
            &mut scratch,
        );
        assert_eq!((st.reason, st.phase, st.active_slot), (FlashReason::Ok, FlashPhase::Verified, Some(Slot::A)));
        assert!(!rx.activation_pending());
        assert_eq!(store.slot_meta(Slot::B).state, SlotState::Written);
        // A second end asks for the switch; it happens at the cycle boundary.
        let st =
            rx.on_end(&mut store, &end_for(&new, FlashAction::VerifyAndActivate), &mut scratch, &mut *standby(), ms(5));
        assert_eq!((st.reason, st.phase, st.active_slot), (FlashReason::Ok, FlashPhase::Verified, Some(Slot::A)));
        assert_eq!(rx.on_begin(&mut store, &begin_for(&old), ms(6)).reason, FlashReason::Busy);
        let st = rx.activate(&mut store).unwrap();
        assert_eq!((st.reason, st.phase, st.active_slot), (FlashReason::Ok, FlashPhase::Activated, Some(Slot::B)));
        assert_eq!(active_image(&mut store, &mut scratch).unwrap(), new);
        let mut store = boot(store.into_flash(), &mut scratch);
        assert_eq!(active_image(&mut store, &mut scratch).unwrap(), new);
    });
}

#[test]
fn unsigned_and_badly_signed_images_are_refused() {
    on_default_stack(|| {
        let model = std_model(1, 5, 5);
        refused_honest(&model, FlashReason::BadSignature); // a bare model file
        refused_honest(&sign_with(&model, &other_keypair()), FlashReason::BadSignature);
        let mut bad_magic = sign(&model);
        bad_magic[model.len()] = b'X';
        refused_honest(&bad_magic, FlashReason::BadSignature);
        let mut bad_sig = sign(&model);
        let last = bad_sig.len() - 1;
        bad_sig[last] ^= 1;
        refused_honest(&bad_sig, FlashReason::BadSignature);
    });
}

#[test]
fn corrupted_images_are_refused() {
    on_default_stack(|| {
        let model = std_model(1, 5, 6);
        let good = sign(&model);
        // Flipped in transit: the announced CRC is the original's.
        let mut transit = good.clone();
        transit[40] ^= 0x01;
        refused(&transit, begin_for(&good), FlashReason::BadCrc);
        // Flipped in the file after signing, model CRC not fixed / fixed.
        refused_honest(&transit, FlashReason::BadSignature);
        let mut fixed = model.clone();
        fixed[40] ^= 0x01;
        fix_crc(&mut fixed);
        let mut fixed_img = fixed.clone();
        fixed_img.extend_from_slice(&good[model.len()..]);
        refused_honest(&fixed_img, FlashReason::BadSignature);
        // The end repeats another CRC than the begin.
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        let mut end = end_for(&good, FlashAction::VerifyAndActivate);
        end.image_crc ^= 1;
        let st = transfer_with(&mut store, &mut rx, begin_for(&good), &good, end, &mut scratch);
        assert_eq!(st.reason, FlashReason::BadHeader);
        assert_old_runs(store, &old, &mut scratch);
        // Garbage that is not a model at all.
        let junk: Vec<u8> = (0..300u32).map(|i| (i * 37 % 251) as u8).collect();
        refused_honest(&junk, FlashReason::BadHeader);
    });
}

#[test]
fn truncated_images_are_refused() {
    on_default_stack(|| {
        let good = sign(&std_model(1, 8, 7));
        refused_honest(&good[..good.len() - 10], FlashReason::BadLength);
        refused_honest(&good[..good.len() - 68 - 30], FlashReason::BadLength);
        refused_honest(&good[..10], FlashReason::BadLength);
        // The end comes before the last segment.
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(rx.on_begin(&mut store, &begin_for(&good), ms(0)).reason, FlashReason::Ok);
        let n = good.len().div_ceil(61);
        for seq in 0..n - 1 {
            assert_eq!(rx.on_data(&mut store, &segment(&good, seq), ms(1)).reason, FlashReason::Ok);
        }
        let mut end = end_for(&good, FlashAction::VerifyAndActivate);
        end.segment_count -= 1;
        assert_eq!(rx.on_end(&mut store, &end, &mut scratch, &mut *standby(), ms(2)).reason, FlashReason::BadLength);
        assert_eq!(rx.phase(), FlashPhase::Idle);
        assert_old_runs(store, &old, &mut scratch);
    });
}

#[test]
fn wrong_version_is_refused() {
    on_default_stack(|| {
        // Format version 1 (a model from before the curvature term) and one from the future.
        for version in [1u16, asvm_core::format::FORMAT_VERSION + 1] {
            let mut model = std_model(1, 5, 8);
            model[4..6].copy_from_slice(&version.to_le_bytes());
            fix_crc(&mut model);
            let img = sign(&model);
            refused_honest(&img, FlashReason::UnsupportedVersion); // caught when the header arrives
            let mut begin = begin_for(&img);
            begin.format_version = version;
            refused(&img, begin, FlashReason::UnsupportedVersion); // caught at the begin
        }
    });
}

#[test]
fn over_capacity_and_wrong_dimension_are_refused() {
    on_default_stack(|| {
        // Nine classes: the firmware holds eight.
        let nine = sign(&model_file::<3, 9, 2, 1>(9, 2, 1));
        refused_honest(&nine, FlashReason::OverCapacity);
        // A header claiming more classes than the body has (re-signed: only the header lies).
        let mut liar = std_model(2, 3, 1);
        liar[8] = 20;
        fix_crc(&mut liar);
        refused_honest(&sign(&liar), FlashReason::OverCapacity);
        let mut liar = std_model(2, 3, 1);
        liar[8] = 3;
        fix_crc(&mut liar);
        refused_honest(&sign(&liar), FlashReason::BadHeader);
        // A 2-D model on the 3-D firmware.
        refused_honest(&sign(&model_file::<2, 8, 8, 1>(1, 3, 1)), FlashReason::BadDimensions);
        // Larger than a slot.
        let mut begin = begin_for(&[0u8; 8]);
        begin.image_size = (SLOT + 1) as u32;
        refused(&[0u8; 8], begin, FlashReason::OverCapacity);
    });
}

#[test]
fn unstable_base_ds_is_refused() {
    on_default_stack(|| {
        let mut model = std_model(2, 5, 9);
        make_unstable(&mut model);
        refused_honest(&sign(&model), FlashReason::UnstableModel);
    });
}

#[test]
fn requests_for_the_active_slot_or_without_begin_are_refused() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let new = sign(&std_model(1, 6, 4));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(rx.on_data(&mut store, &segment(&new, 0), ms(0)).reason, FlashReason::NotInProgress);
        assert_eq!(
            rx.on_end(&mut store, &end_for(&new, FlashAction::VerifyOnly), &mut scratch, &mut *standby(), ms(0)).reason,
            FlashReason::NotInProgress
        );
        let mut begin = begin_for(&new);
        begin.slot = Some(Slot::A);
        assert_eq!(rx.on_begin(&mut store, &begin, ms(0)).reason, FlashReason::BadSlot);
        // Abort, and a stalled transfer times out.
        assert_eq!(rx.on_begin(&mut store, &begin_for(&new), ms(0)).reason, FlashReason::Ok);
        assert_eq!(rx.on_begin(&mut store, &begin_for(&old), ms(1)).reason, FlashReason::Busy);
        assert_eq!(rx.on_data(&mut store, &segment(&new, 0), ms(2)).reason, FlashReason::Ok);
        assert_eq!(rx.poll(&store, ms(500)), None);
        let st = rx.poll(&store, ms(1002)).unwrap();
        assert_eq!((st.reason, st.phase), (FlashReason::Timeout, FlashPhase::Idle));
        assert_eq!(rx.on_begin(&mut store, &begin_for(&new), ms(2000)).reason, FlashReason::Ok);
        let st = rx.on_end(&mut store, &end_for(&new, FlashAction::Abort), &mut scratch, &mut *standby(), ms(2001));
        assert_eq!((st.reason, st.phase), (FlashReason::Aborted, FlashPhase::Idle));
        assert_old_runs(store, &old, &mut scratch);
    });
}

/// The session timeout (1 s) counts whole milliseconds of `now`: each instant is taken at its
/// millisecond, so a frame at 0.999 ms and a poll at 1000.000 ms are 1000 ms apart; every flash
/// frame restarts it.
#[test]
fn the_session_times_out_after_one_second_of_whole_milliseconds() {
    use asvm_firmware::flash::receiver::SESSION_TIMEOUT;
    use asvm_firmware::time::{Duration, Instant};
    on_default_stack(|| {
        assert_eq!(SESSION_TIMEOUT, Duration::from_secs(1));
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let new = sign(&std_model(1, 6, 4));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        let us = Instant::from_micros;
        assert_eq!(rx.on_begin(&mut store, &begin_for(&new), us(999)).reason, FlashReason::Ok);
        assert_eq!(rx.poll(&store, us(999_999)), None, "999 ms of whole milliseconds");
        // 999,001 µs after the frame, but its millisecond is 0 and the poll's 1000.
        let st = rx.poll(&store, us(1_000_000)).expect("timed out");
        assert_eq!((st.reason, st.phase), (FlashReason::Timeout, FlashPhase::Idle));
        assert_eq!(rx.poll(&store, us(5_000_000)), None, "idle: nothing to drop");

        // A frame restarts the timeout, in its own millisecond.
        let t0 = Instant::from_millis(10_000);
        assert_eq!(rx.on_begin(&mut store, &begin_for(&new), t0).reason, FlashReason::Ok);
        let t1 = t0 + Duration::from_micros(600_500);
        assert_eq!(rx.on_data(&mut store, &segment(&new, 0), t1).reason, FlashReason::Ok);
        assert_eq!(rx.poll(&store, t0 + SESSION_TIMEOUT), None, "restarted by the segment");
        assert_eq!(rx.poll(&store, t1 + SESSION_TIMEOUT - Duration::from_micros(501)), None);
        let st = rx.poll(&store, t1 + SESSION_TIMEOUT - Duration::from_micros(500)).expect("timed out");
        assert_eq!((st.reason, st.phase, st.next_seq), (FlashReason::Timeout, FlashPhase::Idle, 0));
        // A clock that went back never times a session out.
        assert_eq!(rx.on_begin(&mut store, &begin_for(&new), t0).reason, FlashReason::Ok);
        assert_eq!(rx.poll(&store, Instant::ZERO), None);
        assert_old_runs(store, &old, &mut scratch);
    });
}

#[test]
fn out_of_sequence_and_duplicated_segments() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let new = sign(&std_model(2, 12, 4));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(rx.on_begin(&mut store, &begin_for(&new), ms(0)).reason, FlashReason::Ok);
        let n = new.len().div_ceil(61);
        // Skipping ahead: refused, nothing written, NextSeq says where to go on.
        let steps = store.flash().steps();
        let st = rx.on_data(&mut store, &segment(&new, 1), ms(1));
        assert_eq!((st.reason, st.next_seq), (FlashReason::BadSequence, 0));
        assert_eq!(store.flash().steps(), steps);
        for seq in 0..n {
            let st = rx.on_data(&mut store, &segment(&new, seq), ms(2));
            assert_eq!((st.reason, st.next_seq as usize), (FlashReason::Ok, seq + 1));
            // The same segment again (a lost answer): acknowledged, not written again.
            let steps = store.flash().steps();
            let st = rx.on_data(&mut store, &segment(&new, seq), ms(3));
            assert_eq!((st.reason, st.next_seq as usize), (FlashReason::Ok, seq + 1));
            assert_eq!(store.flash().steps(), steps);
            // An earlier seq with other bytes: refused.
            if seq > 0 {
                let s = segment(&new, seq - 1);
                let mut bytes = s.data().to_vec();
                bytes[0] ^= 0xFF;
                let st = rx.on_data(&mut store, &FlashDataRepr::new(s.seq(), &bytes).unwrap(), ms(4));
                assert_eq!((st.reason, st.next_seq as usize), (FlashReason::BadSequence, seq + 1));
            }
            // Far ahead and past the end: refused.
            let st = rx.on_data(&mut store, &FlashDataRepr::new((seq + 3) as u16, &[1; 61]).unwrap(), ms(5));
            assert!(matches!(st.reason, FlashReason::BadSequence | FlashReason::BadLength), "{st:?}");
            assert_eq!(st.next_seq as usize, seq + 1);
        }
        // A short segment where a full one is due.
        let st = rx.on_data(&mut store, &FlashDataRepr::new(n as u16, &[1; 3]).unwrap(), ms(6));
        assert_eq!(st.reason, FlashReason::BadLength);
        let st =
            rx.on_end(&mut store, &end_for(&new, FlashAction::VerifyAndActivate), &mut scratch, &mut *standby(), ms(7));
        assert_eq!(st.reason, FlashReason::Ok, "the image arrived intact despite the noise");
        let st = rx.activate(&mut store).unwrap();
        assert_eq!(st.active_slot, Some(Slot::B));
        assert_eq!(active_image(&mut store, &mut scratch).unwrap(), new);
        let _ = (Crc32::new(), Region::Meta(Slot::A));
    });
}

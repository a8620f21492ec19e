//! The check of a received image in slices (`FlashReceiver::begin_end`, then `work` with a
//! budget per call, as the firmware runs it between control cycles): the same verdict as the
//! check in one call for good and bad images, the model decoded into the standby model, the
//! protocol during the check (Busy, NotInProgress, a repeated end, Abort), and activation as a
//! flip of the decoded standby model.

mod flash_support;
use flash_support::*;

use asvm_core::profile::Standard;
use asvm_core::{Budget, Model};
use asvm_firmware::can::msg::flash::{FlashAction, FlashPhase, FlashReason, FlashStatusRepr, Slot};
use asvm_firmware::flash::{FlashReceiver, ImageCheck, SlotState, StandardProfile};

/// Sends `image` and its end; the first status that is not `Ok` (a refusal during the transfer),
/// or `None` once the check has started.
fn send(store: &mut Store, rx: &mut FlashReceiver, image: &[u8], action: FlashAction) -> Option<FlashStatusRepr> {
    let st = rx.on_begin(store, &begin_for(image), ms(0));
    if st.reason != FlashReason::Ok {
        return Some(st);
    }
    for seq in 0..image.len().div_ceil(61) {
        let st = rx.on_data(store, &segment(image, seq), ms(0));
        if st.reason != FlashReason::Ok {
            return Some(st);
        }
    }
    let st = rx.begin_end(store, &end_for(image, action), ms(0));
    if st.reason != FlashReason::Ok || st.phase != FlashPhase::Verifying {
        return Some(st);
    }
    assert!(rx.verifying());
    None
}

/// Runs the check with `units` per call; the final status and the calls it took.
fn check(
    store: &mut Store,
    rx: &mut FlashReceiver,
    scratch: &mut [u8],
    standby: &mut Standard<f32, 3>,
    units: u32,
) -> (FlashStatusRepr, usize) {
    for calls in 1..5_000_000 {
        if let Some(st) = rx.work(store, scratch, standby, &mut Budget::new(units)) {
            assert!(!rx.verifying());
            assert_eq!(rx.work(store, scratch, standby, &mut Budget::new(units)), None, "nothing left to do");
            return (st, calls);
        }
        assert!(rx.verifying());
    }
    panic!("the check never ended");
}

/// The verdict of the check in one call (`on_end`) for `image`, on a device running `old`.
fn verdict_in_one_call(old: &[u8], image: &[u8]) -> FlashReason {
    let mut scratch = vec![0u8; SLOT];
    let mut store = running(old, &mut scratch);
    let mut rx = FlashReceiver::new();
    transfer(&mut store, &mut rx, image, &mut scratch).reason
}

#[test]
fn sliced_and_whole_checks_agree() {
    on_default_stack(|| {
        let old = sign(&std_model(1, 4, 3));
        let model = std_model(3, 40, 5);
        let good = sign(&model);
        let mut unstable = std_model(2, 5, 9);
        make_unstable(&mut unstable);
        let mut flipped = good.clone();
        flipped[200] ^= 0x04; // after signing: the signature fails
        let mut bad_sig = good.clone();
        let last = bad_sig.len() - 1;
        bad_sig[last] ^= 1;
        let mut liar = std_model(2, 3, 1);
        liar[8] = 3; // the header says three classes, the body has two
        fix_crc(&mut liar);
        let cases: [(&str, Vec<u8>, FlashReason); 7] = [
            ("good", good.clone(), FlashReason::Ok),
            ("unstable", sign(&unstable), FlashReason::UnstableModel),
            ("corrupted after signing", flipped, FlashReason::BadSignature),
            ("signature bit", bad_sig, FlashReason::BadSignature),
            ("other key", sign_with(&model, &other_keypair()), FlashReason::BadSignature),
            ("header disagrees with body", sign(&liar), FlashReason::BadHeader),
            ("unsigned", model.clone(), FlashReason::BadSignature),
        ];
        for (what, image, want) in &cases {
            assert_eq!(verdict_in_one_call(&old, image), *want, "{what}, in one call");
            for units in [1, 4_000, 100_000] {
                let mut scratch = vec![0u8; SLOT];
                let mut store = running(&old, &mut scratch);
                let mut rx = FlashReceiver::new();
                let st = match send(&mut store, &mut rx, image, FlashAction::VerifyAndActivate) {
                    Some(st) => st,
                    None => {
                        let mut standby = standby();
                        let (st, calls) = check(&mut store, &mut rx, &mut scratch, &mut standby, units);
                        if units == 4_000 {
                            assert!(calls > 100, "{what}: {calls} slices of 4000 units");
                        }
                        if st.reason == FlashReason::Ok {
                            // The check decoded the model into the standby model.
                            let mut want_model = Standard::<f32, 3>::boxed();
                            want_model.read_into(&model).unwrap();
                            assert_eq!(*standby, *want_model);
                            assert_eq!(store.slot_meta(Slot::B).state, SlotState::Written);
                            assert!(rx.activation_pending());
                        }
                        st
                    }
                };
                assert_eq!(st.reason, *want, "{what}, {units} units per slice");
                assert_eq!(st.active_slot, Some(Slot::A), "{what}: the old model runs");
                if st.reason != FlashReason::Ok {
                    assert_eq!(st.phase, FlashPhase::Idle);
                    assert_eq!(store.active_slot(), Some(Slot::A));
                    assert_ne!(store.slot_meta(Slot::B).state, SlotState::Written);
                }
            }
        }
    });
}

#[test]
fn the_protocol_during_the_check() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let new = sign(&std_model(2, 30, 4));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(send(&mut store, &mut rx, &new, FlashAction::VerifyOnly), None);
        let mut standby = standby();
        for _ in 0..50 {
            assert_eq!(rx.work(&mut store, &mut scratch, &mut standby, &mut Budget::new(4_000)), None);
        }
        assert_eq!(rx.phase(), FlashPhase::Verifying);
        // Another transfer is busy; data is out of place; the end again is the poll.
        assert_eq!(rx.on_begin(&mut store, &begin_for(&old), ms(1)).reason, FlashReason::Busy);
        assert_eq!(rx.on_data(&mut store, &segment(&new, 0), ms(1)).reason, FlashReason::NotInProgress);
        let poll = rx.begin_end(&mut store, &end_for(&new, FlashAction::VerifyOnly), ms(1));
        assert_eq!((poll.reason, poll.phase), (FlashReason::Ok, FlashPhase::Verifying));
        let mut other = end_for(&new, FlashAction::VerifyOnly);
        other.image_crc ^= 1;
        assert_eq!(rx.begin_end(&mut store, &other, ms(1)).reason, FlashReason::BadHeader);
        assert!(rx.verifying(), "a mismatching end does not stop the check");
        // The last end asks for the switch: it is pending once the check is done.
        let poll = rx.begin_end(&mut store, &end_for(&new, FlashAction::VerifyAndActivate), ms(2));
        assert_eq!(poll.phase, FlashPhase::Verifying);
        let (st, _) = check(&mut store, &mut rx, &mut scratch, &mut standby, 4_000);
        assert_eq!((st.reason, st.phase, st.active_slot), (FlashReason::Ok, FlashPhase::Verified, Some(Slot::A)));
        assert_eq!(rx.staged_slot(), Some(Slot::B));
        let st = rx.activate(&mut store).unwrap();
        assert_eq!((st.reason, st.phase, st.active_slot), (FlashReason::Ok, FlashPhase::Activated, Some(Slot::B)));
        assert_eq!(active_image(&mut store, &mut scratch).unwrap(), new);
    });
}

#[test]
fn an_abort_during_the_check_keeps_the_old_model() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let new = sign(&std_model(2, 30, 4));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(send(&mut store, &mut rx, &new, FlashAction::VerifyAndActivate), None);
        let mut standby = standby();
        for _ in 0..200 {
            let _ = rx.work(&mut store, &mut scratch, &mut standby, &mut Budget::new(4_000));
        }
        let st = rx.begin_end(&mut store, &end_for(&new, FlashAction::Abort), ms(3));
        assert_eq!((st.reason, st.phase), (FlashReason::Aborted, FlashPhase::Idle));
        assert!(!rx.verifying() && !rx.activation_pending());
        assert_eq!(rx.work(&mut store, &mut scratch, &mut standby, &mut Budget::unlimited()), None);
        assert_eq!(rx.activate(&mut store), None);
        let mut store = boot(store.into_flash(), &mut scratch);
        assert_eq!(store.active_slot(), Some(Slot::A));
        assert_eq!(active_image(&mut store, &mut scratch).unwrap(), old);
    });
}

/// A scratch buffer smaller than the image refuses it (OverCapacity), as the check in one call.
#[test]
fn a_short_scratch_buffer_is_refused() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 3));
        let new = sign(&std_model(2, 30, 4));
        let mut store = running(&old, &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(send(&mut store, &mut rx, &new, FlashAction::VerifyAndActivate), None);
        let mut short = vec![0u8; new.len() - 1];
        let st = rx.work(&mut store, &mut short, &mut standby(), &mut Budget::new(4_000)).unwrap();
        assert_eq!((st.reason, st.phase), (FlashReason::OverCapacity, FlashPhase::Idle));
    });
}

/// `ImageCheck` on its own: the same result for any budget, and the model decoded.
#[test]
fn image_check_in_slices() {
    on_default_stack(|| {
        let model = std_model(2, 25, 6);
        let image = sign(&model);
        let mut want = Standard::<f32, 3>::boxed();
        want.read_into(&model).unwrap();
        for units in [0, 50, 3_000, 40_000] {
            let mut check = ImageCheck::new();
            let mut m: Box<Standard<f32, 3>> = Model::boxed();
            let r = loop {
                if let Some(r) = check.step::<StandardProfile>(&image, &trusted(), &mut m, &mut Budget::new(units)) {
                    break r;
                }
            };
            assert_eq!(r, Ok(model.len()), "{units} units");
            assert_eq!(*m, *want);
            // Restarted in place, on another image: refused as that one is.
            check.restart();
            let other = sign_with(&model, &other_keypair());
            let r = loop {
                if let Some(r) = check.step::<StandardProfile>(&other, &trusted(), &mut m, &mut Budget::new(units)) {
                    break r;
                }
            };
            assert_eq!(r, Err(FlashReason::BadSignature));
        }
    });
}

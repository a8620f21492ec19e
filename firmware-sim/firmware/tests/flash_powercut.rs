//! Power cut at EVERY write step of a transfer + activation: after the reboot the firmware runs
//! either the old model or the new one, byte for byte, never none and never a mix.

mod flash_support;
use flash_support::*;

use asvm_firmware::can::msg::flash::{FlashPhase, FlashReason, Slot};
use asvm_firmware::flash::{FlashReceiver, SlotState};

/// A device with `updates` signed models flashed and activated one after the other; returns it
/// with the image that runs.
fn device_with(images: &[Vec<u8>], scratch: &mut [u8]) -> Flash {
    let mut store = boot(Flash::new(), scratch);
    assert_eq!(store.active_slot(), None);
    for img in images {
        let mut rx = FlashReceiver::new();
        let st = transfer(&mut store, &mut rx, img, scratch);
        assert_eq!((st.reason, st.phase), (FlashReason::Ok, FlashPhase::Activated), "{st:?}");
    }
    store.into_flash()
}

fn power_cut_sweep(prior: usize, torn: bool) -> usize {
    let mut scratch = vec![0u8; SLOT];
    let olds: Vec<Vec<u8>> = (0..prior).map(|i| sign(&std_model(1, 6 + i, 10 + i as u32))).collect();
    let old = olds.last().unwrap().clone();
    let new = sign(&std_model(2, 40, 1));
    assert!(new.len() > 4 * PAGE, "the new image spans several pages");
    let base = device_with(&olds, &mut scratch);
    let old_slot = boot(base.clone(), &mut scratch).active_slot().unwrap();

    // The uninterrupted update, to count its write steps.
    let mut store = boot(base.clone(), &mut scratch);
    let mut rx = FlashReceiver::new();
    let st = transfer(&mut store, &mut rx, &new, &mut scratch);
    assert_eq!((st.reason, st.phase, st.active_slot), (FlashReason::Ok, FlashPhase::Activated, Some(other(old_slot))));
    let total = store.flash().steps() - base.steps();
    assert!(total > new.len() / 61, "every segment is a write step");

    let (mut saw_old, mut saw_new) = (0, 0);
    for k in 0..=total {
        let mut flash = base.clone();
        flash.set_torn(torn);
        flash.cut_power_after(k);
        let mut store = boot(flash, &mut scratch);
        let mut rx = FlashReceiver::new();
        let _ = transfer(&mut store, &mut rx, &new, &mut scratch);
        let mut flash = store.into_flash();
        assert_eq!(flash.is_dead(), k < total, "k = {k}");
        flash.reboot();
        let mut store = boot(flash, &mut scratch);
        let running = active_image(&mut store, &mut scratch).unwrap_or_else(|| panic!("k = {k}: no model"));
        assert_decodes(&mut store, &mut scratch);
        if running == new {
            saw_new += 1;
            // Only the last step (the one confirm write) switches.
            assert_eq!(k, total, "switched before the activation write");
        } else {
            assert_eq!(running, old, "k = {k}: neither old nor new");
            assert_eq!(store.active_slot(), Some(old_slot));
            saw_old += 1;
        }
        // The device recovers: the same update, uninterrupted, now succeeds.
        if k % 7 == 0 || k + 1 == total {
            let mut rx = FlashReceiver::new();
            let st = transfer(&mut store, &mut rx, &new, &mut scratch);
            assert_eq!(st.reason, FlashReason::Ok, "k = {k}: retry {st:?}");
            let mut again = boot(store.into_flash(), &mut scratch);
            assert_eq!(active_image(&mut again, &mut scratch).as_deref(), Some(&new[..]));
        }
    }
    assert_eq!((saw_old, saw_new), (total, 1));
    total
}

fn other(s: Slot) -> Slot {
    if s == Slot::A {
        Slot::B
    } else {
        Slot::A
    }
}

#[test]
fn power_cut_at_every_step_slot_a_to_b() {
    let steps = on_default_stack(|| power_cut_sweep(1, false));
    println!("power-cut sweep (A→B, lost writes): {steps} write steps, {} boots", steps + 1);
}

#[test]
fn power_cut_at_every_step_slot_b_to_a_torn_writes() {
    let steps = on_default_stack(|| power_cut_sweep(2, true));
    println!("power-cut sweep (B→A, torn writes): {steps} write steps, {} boots", steps + 1);
}

#[test]
fn first_model_on_an_empty_device_and_fallback_to_the_older_slot() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let a = sign(&std_model(1, 4, 1));
        let b = sign(&std_model(1, 5, 2));
        let flash = device_with(&[a.clone(), b.clone()], &mut scratch);
        let store = boot(flash, &mut scratch);
        assert_eq!(store.active_slot(), Some(Slot::B));
        assert_eq!(store.slot_meta(Slot::A).state, SlotState::Confirmed);
        assert!(store.slot_meta(Slot::B).generation > store.slot_meta(Slot::A).generation);
        // The newest image rots on flash: boot falls back to the older confirmed slot.
        let mut flash = store.into_flash();
        flash.raw_mut(asvm_firmware::flash::Region::Image(Slot::B))[100] ^= 0x10;
        let mut store = boot(flash, &mut scratch);
        assert_eq!(store.active_slot(), Some(Slot::A));
        assert_eq!(store.boot_rejection(Slot::B), Some(FlashReason::BadCrc));
        assert_eq!(active_image(&mut store, &mut scratch).unwrap(), a);
    });
}

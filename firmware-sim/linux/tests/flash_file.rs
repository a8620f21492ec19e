//! The file-backed flash: a transfer survives closing and reopening the directory.

#[path = "../../firmware/tests/flash_support/mod.rs"]
mod flash_support;
use flash_support::*;

use asvm_firmware::can::msg::flash::{FlashReason, Slot};
use asvm_firmware::flash::{FlashReceiver, ModelStore, StandardProfile};
use asvm_linux::FileFlash;

#[test]
fn file_flash_keeps_the_model_across_restarts() {
    on_default_stack(|| {
        let dir = std::env::temp_dir().join(format!("asvm-flash-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut scratch = vec![0u8; SLOT];
        let old = sign(&std_model(1, 4, 1));
        let new = sign(&std_model(2, 10, 2));
        for (img, slot) in [(&old, Slot::A), (&new, Slot::B)] {
            let flash = FileFlash::open(&dir, SLOT, PAGE).unwrap();
            let mut store = ModelStore::<_, StandardProfile>::boot(flash, trusted(), &mut scratch, &mut *standby());
            let mut rx = FlashReceiver::new();
            let st = transfer_into(&mut store, &mut rx, img, &mut scratch);
            assert_eq!((st, store.active_slot()), (FlashReason::Ok, Some(slot)));
        }
        for name in ["slot-a.bin", "slot-b.bin", "meta-a.bin", "meta-b.bin"] {
            assert!(dir.join(name).exists(), "{name}");
        }
        let flash = FileFlash::open(&dir, SLOT, PAGE).unwrap();
        let mut store = ModelStore::<_, StandardProfile>::boot(flash, trusted(), &mut scratch, &mut *standby());
        assert_eq!(store.active_slot(), Some(Slot::B));
        assert_eq!(store.active_image(&mut scratch).unwrap(), &new[..]);
        assert!(FileFlash::open(&dir, SLOT * 2, PAGE).is_err(), "a resized device is refused");
        std::fs::remove_dir_all(&dir).unwrap();
    });
}

/// The same lock-step driver as `flash_support::transfer`, for any flash device.
fn transfer_into<F: asvm_firmware::flash::FlashStorage>(
    store: &mut ModelStore<F, StandardProfile>,
    rx: &mut FlashReceiver,
    image: &[u8],
    scratch: &mut [u8],
) -> FlashReason {
    let st = rx.on_begin(store, &begin_for(image), ms(0));
    if st.reason != FlashReason::Ok {
        return st.reason;
    }
    for seq in 0..image.len().div_ceil(61) {
        let st = rx.on_data(store, &segment(image, seq), ms(0));
        if st.reason != FlashReason::Ok {
            return st.reason;
        }
    }
    let st = rx.on_end(
        store,
        &end_for(image, asvm_firmware::can::msg::flash::FlashAction::VerifyAndActivate),
        scratch,
        &mut *standby(),
        ms(0),
    );
    if st.reason != FlashReason::Ok {
        return st.reason;
    }
    rx.activate(store).map_or(FlashReason::NotInProgress, |s| s.reason)
}

//! The store never panics on garbage flash contents, and garbage never becomes the running model;
//! the receiver never panics on garbage frames.

mod flash_support;
use flash_support::*;

use asvm_firmware::can::msg::flash::{FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashReason, Slot};
use asvm_firmware::flash::{FlashReceiver, Region, SlotMeta};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

#[derive(Debug, Clone)]
struct Garbage {
    image: Vec<u8>,
    meta: Vec<u8>,
    /// Overwrite the metadata with a well-formed (CRC-correct) confirmed record of these values.
    forged: Option<(u32, u32, u32)>,
    offset: usize,
}

fn garbage() -> impl Strategy<Value = Garbage> {
    (
        proptest::collection::vec(any::<u8>(), 0..600),
        proptest::collection::vec(any::<u8>(), 0..PAGE),
        proptest::option::of((any::<u32>(), prop_oneof![any::<u32>(), 0u32..700], any::<u32>())),
        0usize..SLOT,
    )
        .prop_map(|(image, meta, forged, offset)| Garbage { image, meta, forged, offset })
}

fn apply(flash: &mut Flash, slot: Slot, g: &Garbage, image: &[u8]) {
    let img = flash.raw_mut(Region::Image(slot));
    let off = g.offset.min(SLOT - g.image.len());
    img[off..off + g.image.len()].copy_from_slice(&g.image);
    let meta = flash.raw_mut(Region::Meta(slot));
    meta[..g.meta.len()].copy_from_slice(&g.meta);
    if let Some((generation, len, crc)) = g.forged {
        // Sometimes forge a record that matches the real image's length and CRC.
        let (len, crc) = if len % 3 == 0 && !image.is_empty() {
            (image.len() as u32, asvm_firmware::can::msg::flash::Crc32::of(image))
        } else {
            (len, crc)
        };
        meta[..32].copy_from_slice(&SlotMeta::written_record(generation, len, crc));
        meta[32..48].copy_from_slice(&SlotMeta::confirm_record(generation, crc));
    }
}

#[test]
fn boot_survives_garbage_in_both_slots() {
    on_default_stack(|| {
        let mut runner = TestRunner::new(Config { cases: 256, failure_persistence: None, ..Config::default() });
        runner
            .run(&(garbage(), garbage()), |(ga, gb)| {
                let mut scratch = vec![0u8; SLOT];
                let mut flash = Flash::new();
                apply(&mut flash, Slot::A, &ga, &[]);
                apply(&mut flash, Slot::B, &gb, &[]);
                let mut store = boot(flash, &mut scratch);
                prop_assert_eq!(store.active_slot(), None);
                prop_assert!(store.active_image(&mut scratch).is_none());
                // A first model can still be flashed.
                let img = sign(&std_model(1, 3, 1));
                let mut rx = FlashReceiver::new();
                let st = transfer(&mut store, &mut rx, &img, &mut scratch);
                prop_assert_eq!(st.reason, FlashReason::Ok);
                let mut store = boot(store.into_flash(), &mut scratch);
                prop_assert_eq!(active_image(&mut store, &mut scratch), Some(img));
                Ok(())
            })
            .unwrap();
    });
}

#[test]
fn garbage_in_the_inactive_slot_never_displaces_the_good_model() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let good = sign(&std_model(1, 4, 2));
        let mut store = boot(Flash::new(), &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(transfer(&mut store, &mut rx, &good, &mut scratch).reason, FlashReason::Ok);
        let base = store.into_flash();
        // Also garbage over a *signed* image in B: only the forged record differs.
        let other_img = sign(&std_model(1, 5, 3));
        let mut runner = TestRunner::new(Config { cases: 256, failure_persistence: None, ..Config::default() });
        runner
            .run(&(garbage(), any::<bool>()), |(g, with_signed)| {
                let mut scratch = vec![0u8; SLOT];
                let mut flash = base.clone();
                let img: &[u8] = if with_signed {
                    flash.raw_mut(Region::Image(Slot::B))[..other_img.len()].copy_from_slice(&other_img);
                    &other_img
                } else {
                    &[]
                };
                let mut g = g;
                if with_signed {
                    g.image.clear(); // keep the signed image intact
                }
                apply(&mut flash, Slot::B, &g, img);
                let mut store = boot(flash, &mut scratch);
                let running = active_image(&mut store, &mut scratch);
                // Either the good model, or the intact signed image a forged record pointed at.
                prop_assert!(running.as_deref() == Some(&good[..]) || running.as_deref() == Some(&other_img[..]));
                Ok(())
            })
            .unwrap();
    });
}

#[test]
fn receiver_survives_garbage_frames() {
    on_default_stack(|| {
        let mut scratch = vec![0u8; SLOT];
        let good = sign(&std_model(1, 4, 2));
        let mut store = boot(Flash::new(), &mut scratch);
        let mut rx = FlashReceiver::new();
        assert_eq!(transfer(&mut store, &mut rx, &good, &mut scratch).reason, FlashReason::Ok);
        let base = store.into_flash();
        #[derive(Debug, Clone)]
        enum F {
            B(u32, u32, bool, u16),
            D(u16, Vec<u8>),
            E(u16, u32, u8),
        }
        let frame = prop_oneof![
            (0u32..2000, any::<u32>(), any::<bool>(), 0u16..3).prop_map(|(a, b, c, d)| F::B(a, b, c, d)),
            (0u16..40, proptest::collection::vec(any::<u8>(), 1..=61)).prop_map(|(s, d)| F::D(s, d)),
            (0u16..40, any::<u32>(), 0u8..3).prop_map(|(a, b, c)| F::E(a, b, c)),
        ];
        let mut runner = TestRunner::new(Config { cases: 128, failure_persistence: None, ..Config::default() });
        runner
            .run(&proptest::collection::vec(frame, 1..60), |frames| {
                let mut scratch = vec![0u8; SLOT];
                let mut store = boot(base.clone(), &mut scratch);
                let mut rx = FlashReceiver::new();
                for (k, f) in frames.iter().enumerate() {
                    let t = ms(k as u64);
                    let st = match f {
                        F::B(size, crc, resume, ver) => rx.on_begin(
                            &mut store,
                            &FlashBeginRepr {
                                image_size: size + 1,
                                image_crc: *crc,
                                slot: None,
                                resume: *resume,
                                format_version: *ver,
                            },
                            t,
                        ),
                        F::D(seq, d) => rx.on_data(&mut store, &FlashDataRepr::new(*seq, d).unwrap(), t),
                        F::E(n, crc, a) => rx.on_end(
                            &mut store,
                            &FlashEndRepr {
                                segment_count: *n,
                                image_crc: *crc,
                                action: FlashAction::from_u8(*a).unwrap(),
                            },
                            &mut scratch,
                            &mut *standby(),
                            t,
                        ),
                    };
                    prop_assert_eq!(st.active_slot, Some(Slot::A));
                    let _ = rx.activate(&mut store);
                    let _ = rx.poll(&store, ms(k as u64 * 100));
                }
                let mut store = boot(store.into_flash(), &mut scratch);
                prop_assert_eq!(active_image(&mut store, &mut scratch), Some(good.clone()));
                Ok(())
            })
            .unwrap();
    });
}

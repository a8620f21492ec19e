//! Shared helpers of the `flash_*` tests: hand-built signed models, a lock-step transfer driver.
#![allow(dead_code)]

use asvm_core::format::{crc32, HEADER_LEN};
use asvm_core::{BaseDs, Centre, Class, Model};
use asvm_firmware::can::msg::flash::{
    Crc32, FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashReason, FlashStatusRepr, SEGMENT_PAYLOAD,
};
use asvm_firmware::flash::{FlashReceiver, MemFlash, ModelStore, StandardProfile, TrustedKey};
use asvm_firmware::time::Instant;
use ed25519_compact::{KeyPair, Seed};

/// Slot size of the test device (bytes) and its page.
pub const SLOT: usize = 8192;
/// Page size of the test device.
pub const PAGE: usize = 256;
/// The test device.
pub type Flash = MemFlash<SLOT, PAGE>;
/// The firmware's store on it.
pub type Store = ModelStore<Flash, StandardProfile>;

/// `k` ms on the receiver's clock.
pub fn ms(k: u64) -> Instant {
    Instant::from_millis(k)
}

/// Runs `f` on a thread with Rust's default stack (2 MiB): the firmware's models
/// (`Standard<f32, 3>`, 367 kB) are decoded in place and never pass through the stack.
pub fn on_default_stack<R: Send + 'static>(f: impl FnOnce() -> R + Send + 'static) -> R {
    std::thread::Builder::new().spawn(f).unwrap().join().unwrap()
}

/// An empty model of the firmware's type, on the heap: the standby model a verification decodes
/// into.
pub fn standby() -> Box<asvm_core::profile::Standard<f32, 3>> {
    asvm_core::profile::Standard::<f32, 3>::boxed()
}

/// The signing key the firmware trusts in these tests.
pub fn keypair() -> KeyPair {
    KeyPair::from_seed(Seed::new([7; 32]))
}

/// Another key (not trusted).
pub fn other_keypair() -> KeyPair {
    KeyPair::from_seed(Seed::new([9; 32]))
}

/// The trusted public key.
pub fn trusted() -> TrustedKey {
    TrustedKey::from_bytes(*keypair().pk)
}

/// A valid model file of `classes` classes with `centres` centres each (stable linear base DS
/// A = −a·I, P = I); `variant` changes the numbers.
pub fn model_file<const N: usize, const M: usize, const S: usize, const K: usize>(
    classes: usize,
    centres: usize,
    variant: u32,
) -> Vec<u8> {
    let mut model: Box<Model<f32, N, M, S, K>> = Box::new(Model::new(0.05, 0.1));
    let v = variant as f32 * 0.01;
    for c in 0..classes {
        let mut a = [[0.0f32; N]; N];
        let mut p = [[0.0f32; N]; N];
        for i in 0..N {
            a[i][i] = -1.0 - 0.1 * i as f32 - v;
            p[i][i] = 1.0;
        }
        let mut attractor = [0.0f32; N];
        attractor[0] = c as f32;
        let base = BaseDs::linear(a, p).unwrap();
        let mut class = Class::new(&format!("c{c}"), attractor, 2.0 + v, 0.1 * c as f32 + v, [0.0; N], base).unwrap();
        let cs: Vec<Centre<f32, N>> = (0..centres)
            .map(|j| {
                let mut x = attractor;
                x[0] += 0.05 * (j as f32 + 1.0);
                let mut vel = [0.0f32; N];
                vel[0] = -1.0;
                Centre::new(x, if j % 2 == 0 { 0.5 } else { -0.25 }, 0.1 + v, vel)
            })
            .collect();
        class.set_centres(&cs).unwrap();
        model.push_class(class).unwrap();
    }
    let mut out = vec![0u8; Model::<f32, N, M, S, K>::MAX_BYTES];
    let n = model.to_bytes(&mut out).unwrap();
    out.truncate(n);
    out
}

/// A standard-profile (f32, N = 3) model file.
pub fn std_model(classes: usize, centres: usize, variant: u32) -> Vec<u8> {
    model_file::<3, 8, 64, 1>(classes, centres, variant)
}

/// Recomputes a model file's CRC after it was patched.
pub fn fix_crc(model: &mut [u8]) {
    let end = model.len() - 4;
    let c = crc32(&model[..end]);
    model[end..].copy_from_slice(&c.to_le_bytes());
}

/// Makes the last class's base DS unstable (A = +I on the diagonal) and fixes the CRC.
pub fn make_unstable(model: &mut [u8]) {
    let end = model.len() - 4; // the body ends with the last class's A (3×3 f32)
    let a = end - 36;
    for i in 0..3 {
        let o = a + (i * 3 + i) * 4;
        model[o..o + 4].copy_from_slice(&1.0f32.to_le_bytes());
    }
    fix_crc(model);
    assert!(HEADER_LEN < a);
}

/// The signed image: model ‖ "ASIG" ‖ Ed25519(model).
pub fn sign_with(model: &[u8], kp: &KeyPair) -> Vec<u8> {
    let sig = kp.sk.sign(model, None);
    let mut out = model.to_vec();
    out.extend_from_slice(b"ASIG");
    out.extend_from_slice(&sig[..]);
    out
}

/// Signed with the trusted key.
pub fn sign(model: &[u8]) -> Vec<u8> {
    sign_with(model, &keypair())
}

/// The begin frame of an honest transfer of `image`.
pub fn begin_for(image: &[u8]) -> FlashBeginRepr {
    FlashBeginRepr {
        image_size: image.len() as u32,
        image_crc: Crc32::of(image),
        slot: None,
        resume: false,
        format_version: asvm_core::format::FORMAT_VERSION,
    }
}

/// Segment `seq` of `image`.
pub fn segment(image: &[u8], seq: usize) -> FlashDataRepr {
    let start = seq * SEGMENT_PAYLOAD;
    let end = (start + SEGMENT_PAYLOAD).min(image.len());
    FlashDataRepr::new(seq as u16, &image[start..end]).unwrap()
}

/// The end frame of an honest transfer of `image`.
pub fn end_for(image: &[u8], action: FlashAction) -> FlashEndRepr {
    FlashEndRepr { segment_count: image.len().div_ceil(SEGMENT_PAYLOAD) as u16, image_crc: Crc32::of(image), action }
}

/// Sends `begin`, every segment of `image` and `end`, lock-step, stopping at the first refusal;
/// if the end is accepted and asks for activation, activates (the cycle boundary). Returns the
/// last status.
pub fn transfer_with(
    store: &mut Store,
    rx: &mut FlashReceiver,
    begin: FlashBeginRepr,
    image: &[u8],
    end: FlashEndRepr,
    scratch: &mut [u8],
) -> FlashStatusRepr {
    let st = rx.on_begin(store, &begin, ms(0));
    if st.reason != FlashReason::Ok {
        return st;
    }
    for seq in 0..image.len().div_ceil(SEGMENT_PAYLOAD) {
        let st = rx.on_data(store, &segment(image, seq), ms(seq as u64));
        if st.reason != FlashReason::Ok {
            return st;
        }
        assert_eq!(st.next_seq as usize, seq + 1);
    }
    let st = rx.on_end(store, &end, scratch, &mut *standby(), ms(0));
    if st.reason != FlashReason::Ok || !rx.activation_pending() {
        return st;
    }
    rx.activate(store).unwrap()
}

/// An honest transfer of `image` with verify-and-activate.
pub fn transfer(store: &mut Store, rx: &mut FlashReceiver, image: &[u8], scratch: &mut [u8]) -> FlashStatusRepr {
    transfer_with(store, rx, begin_for(image), image, end_for(image, FlashAction::VerifyAndActivate), scratch)
}

/// Boots a store from `flash`.
pub fn boot(flash: Flash, scratch: &mut [u8]) -> Box<Store> {
    Box::new(Store::boot(flash, trusted(), scratch, &mut *standby()))
}

/// A device running `old` in slot A (booted empty, then `old` flashed and switched to).
pub fn running(old: &[u8], scratch: &mut [u8]) -> Box<Store> {
    let mut store = boot(Flash::new(), scratch);
    let mut rx = FlashReceiver::new();
    let st = transfer(&mut store, &mut rx, old, scratch);
    assert_eq!((st.reason, st.active_slot), (FlashReason::Ok, Some(asvm_firmware::can::msg::flash::Slot::A)));
    store
}

/// The running image's bytes.
pub fn active_image(store: &mut Store, scratch: &mut [u8]) -> Option<Vec<u8>> {
    store.active_image(scratch).map(<[u8]>::to_vec)
}

/// Asserts the running model decodes as the firmware's model type.
pub fn assert_decodes(store: &mut Store, scratch: &mut [u8]) {
    let file = store.active_model_file(scratch).expect("a model runs");
    let m = standby().read_into(file);
    assert!(m.is_ok(), "running model does not decode: {:?}", m.err());
}

//! Like `parse_model`, but the input's length and CRC fields are repaired first, so mutations
//! reach the body decoder and the content checks instead of stopping at the CRC.
#![no_main]

use asvm_core::format::{crc32, field, CRC_LEN, HEADER_LEN};
use asvm_core::Model;
use libfuzzer_sys::fuzz_target;

type M = Model<f32, 3, 4, 64, 4>;

fuzz_target!(|data: &[u8]| {
    if data.len() < HEADER_LEN + CRC_LEN {
        return;
    }
    let mut b = data.to_vec();
    b[..4].copy_from_slice(b"ASVM");
    let body = (b.len() - HEADER_LEN - CRC_LEN) as u32;
    b[field::BODY_LEN].copy_from_slice(&body.to_le_bytes());
    let n = b.len() - CRC_LEN;
    let c = crc32(&b[..n]);
    b[n..].copy_from_slice(&c.to_le_bytes());
    if let Ok(m) = M::from_bytes(&b) {
        let e = m.evaluate(&[0.1, -0.2, 0.3]).expect("a parsed model evaluates");
        assert!(e.velocity.iter().chain(e.grad.iter()).all(|v| v.is_finite()));
        let mut buf = vec![0u8; M::MAX_BYTES];
        let n = m.to_bytes(&mut buf).expect("a parsed model re-encodes");
        assert_eq!(M::from_bytes(&buf[..n]).as_ref(), Ok(&m));
    }
});

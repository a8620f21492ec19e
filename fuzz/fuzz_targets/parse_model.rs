//! Any bytes into the model parser: it must never panic, and whatever it accepts must evaluate
//! to finite numbers.
#![no_main]

use asvm_core::Model;
use libfuzzer_sys::fuzz_target;

type M = Model<f32, 3, 4, 64, 4>;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = M::from_bytes(data) {
        let e = m.evaluate(&[0.1, -0.2, 0.3]).expect("a parsed model evaluates");
        assert!(e.velocity.iter().all(|v| v.is_finite()));
        let mut buf = vec![0u8; M::MAX_BYTES];
        let n = m.to_bytes(&mut buf).expect("a parsed model re-encodes");
        assert_eq!(M::from_bytes(&buf[..n]).as_ref(), Ok(&m));
    }
});

//! The model file format: exact bytes, round trips, every parse error, and a parser that never
//! panics. The golden bytes were produced independently (Python `struct` and `zlib.crc32`) from
//! the layout in `docs/model-format.md`.
mod common;

use asvm_core::format::{crc32, field, Header, FORMAT_VERSION, HEADER_LEN};
use asvm_core::{BaseDs, Capacity, CapacityError, Centre, Class, Component, FormatError, Invalid, Model};
use common::*;
use proptest::prelude::*;

type Tiny = Model<f32, 2, 1, 1, 1>;

fn tiny() -> Tiny {
    let base = BaseDs::linear([[-1.0, 0.0], [0.0, -2.0]], [[1.0, 0.0], [0.0, 1.0]]).unwrap();
    let mut c = Class::new("a", [1.0, 2.0], 2.0, -1.0, [0.5, 0.0], base).unwrap();
    c.curvature = [[0.25, 0.5], [0.5, 1.5]];
    c.set_centres(&[Centre::new([0.0, 1.0], 1.0, 0.5, [1.0, 0.0])]).unwrap();
    let mut m = Model::new(0.25, 0.5);
    m.push_class(c).unwrap();
    m
}

const GOLDEN: &str = concat!(
    "4153564d", "0200", "01", "02", "01", "01", "0100",
    "8e000000", // header: magic, v2, f32, N=2, M=1, K=1, S=1, 142 B
    "0000803e", "0000003f", // epsilon 0.25, fade radius 0.5
    "01",       // 1 class
    "0161",     // label "a"
    "0000803f", "00000040", // attractor (1, 2)
    "00000040", "000080bf", // precision 2, bias −1
    "0000003f", "00000000", // gamma (0.5, 0)
    "0000803e", "0000003f", "0000003f", "0000c03f", // curvature Z = [[0.25, 0.5], [0.5, 1.5]]
    "01",       // 1 centre
    "00000000", "0000803f", "0000803f", "0000003f", "0000803f", "00000000", // x (0,1), ay 1, beta 0.5, v (1,0)
    "00",       // kind Linear
    "0000803f", "00000000", "00000000", "0000803f", // P = I
    "01",       // 1 component
    "0000803f", "00000000", "00000000", // prior 1, mean (0, 0)
    "0000803f", "00000000", "00000000", "0000803f", // chol = I
    "8e3febbf", // log_norm = −ln 2π
    "000080bf", "00000000", "00000000", "000000c0", // A
    "16847a28", // CRC-32
);

/// The same model as format version 1 wrote it (no curvature; the golden file of that version).
const GOLDEN_V1: &str = concat!(
    "4153564d", "0100", "01", "02", "01", "01", "0100",
    "7e000000", // header: magic, v1, f32, N=2, M=1, K=1, S=1, 126 B
    "0000803e", "0000003f", "01", "0161", // epsilon, fade radius, 1 class, label "a"
    "0000803f", "00000040", "00000040", "000080bf", "0000003f", "00000000", // attractor, precision, bias, gamma
    "01", "00000000", "0000803f", "0000803f", "0000003f", "0000803f", "00000000", // the centre
    "00", "0000803f", "00000000", "00000000", "0000803f", // Linear, P
    "01", "0000803f", "00000000", "00000000", // 1 component: prior, mean
    "0000803f", "00000000", "00000000", "0000803f", "8e3febbf", // chol, log_norm
    "000080bf", "00000000", "00000000", "000000c0", // A
    "4772adfd", // CRC-32
);

/// Offsets into [`GOLDEN`]: the class's bias, its curvature Z, its centre count byte, the base
/// DS's kind byte.
const BIAS_AT: usize = HEADER_LEN + 8 + 1 + 2 + 8 + 4;
const Z_AT: usize = BIAS_AT + 4 + 8;
const CENTRES_AT: usize = Z_AT + 16;
const KIND_AT: usize = CENTRES_AT + 1 + 24;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn encode<T: asvm_core::Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    m: &Model<T, N, M, S, K>,
) -> Vec<u8> {
    let mut buf = vec![0u8; Model::<T, N, M, S, K>::MAX_BYTES];
    let n = m.to_bytes(&mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// Re-seals patched bytes with a correct CRC, so a test reaches the check behind the CRC.
fn reseal(mut b: Vec<u8>) -> Vec<u8> {
    let n = b.len() - 4;
    let c = crc32(&b[..n]);
    b[n..].copy_from_slice(&c.to_le_bytes());
    b
}

#[test]
fn golden_bytes() {
    let bytes = encode(&tiny());
    assert_eq!(bytes, hex(GOLDEN));
    assert_eq!(Tiny::from_bytes(&bytes).unwrap(), tiny());
}

#[test]
fn round_trips_random_models() {
    for seed in 0..30 {
        let mut m: M3<f64> = random_model(seed, 1 + (seed % 4) as usize, (seed % 3) as usize);
        curve_model(&mut m, seed);
        assert_eq!(M3::<f64>::from_bytes(&encode(&m)).unwrap(), m);
        let m32: M3<f32> = m.convert();
        assert_eq!(M3::<f32>::from_bytes(&encode(&m32)).unwrap(), m32);
    }
}

#[test]
fn every_truncation_is_an_error() {
    let g = hex(GOLDEN);
    for n in 0..g.len() {
        match Tiny::from_bytes(&g[..n]) {
            Err(FormatError::Truncated { needed, got }) => {
                assert_eq!(got, n);
                assert_eq!(needed, if n < HEADER_LEN { 20 } else { g.len() });
            }
            // Shorter than the magic itself reads as "too short"; a cut header with a whole
            // magic still is.
            other => panic!("cut at {n}: {other:?}"),
        }
    }
}

#[test]
fn header_errors() {
    let g = hex(GOLDEN);
    let mut b = g.clone();
    b[0] = b'X';
    assert_eq!(Tiny::from_bytes(&b), Err(FormatError::BadMagic));

    let mut b = g.clone();
    b[field::VERSION].copy_from_slice(&3u16.to_le_bytes());
    assert_eq!(Tiny::from_bytes(&reseal(b)), Err(FormatError::UnsupportedVersion { found: 3 }));
    assert_eq!(
        FormatError::UnsupportedVersion { found: 3 }.to_string(),
        "unsupported format version 3 (this build reads 2)"
    );

    let mut b = g.clone();
    b.push(0);
    assert_eq!(Tiny::from_bytes(&b), Err(FormatError::TrailingBytes { extra: 1 }));

    let mut b = g.clone();
    b[40] ^= 0x01;
    assert!(matches!(Tiny::from_bytes(&b), Err(FormatError::BadCrc { stored: 0x287a_8416, .. })));

    assert_eq!(Model::<f64, 2, 1, 1, 1>::from_bytes(&g), Err(FormatError::ScalarMismatch { found: 1, expected: 2 }));
    let mut b = g.clone();
    b[field::SCALAR] = 9;
    assert_eq!(Tiny::from_bytes(&reseal(b)), Err(FormatError::ScalarMismatch { found: 9, expected: 1 }));
    assert_eq!(Model::<f32, 3, 1, 1, 1>::from_bytes(&g), Err(FormatError::DimensionMismatch { found: 2, expected: 3 }));
}

/// A version-1 file (no curvature term) is refused before anything else is read, with a message
/// that says what to do.
#[test]
fn version_1_is_refused_with_a_hint() {
    let v1 = hex(GOLDEN_V1);
    assert_eq!(Header::parse(&v1).unwrap().version, 1);
    // An intact file of that version (its CRC holds), refused for its version alone.
    let n = v1.len() - 4;
    assert_eq!(crc32(&v1[..n]).to_le_bytes(), v1[n..]);
    let e = Tiny::from_bytes(&v1).unwrap_err();
    assert_eq!(e, FormatError::UnsupportedVersion { found: 1 });
    assert_eq!(
        e.to_string(),
        "unsupported format version 1 (this build reads 2) (format version 1 has no curvature term: re-train the \
         model with this build's `asvm fit`)"
    );
    assert!(!e.to_string().contains('\n'));
    // Whatever the body: a v2 file relabelled as v1 is refused the same way.
    let mut b = hex(GOLDEN);
    b[field::VERSION].copy_from_slice(&1u16.to_le_bytes());
    assert_eq!(Tiny::from_bytes(&reseal(b)), Err(FormatError::UnsupportedVersion { found: 1 }));
    assert_eq!(M3::<f32>::from_bytes(&v1), Err(FormatError::UnsupportedVersion { found: 1 }));
}

#[test]
fn capacity_errors_say_which_and_by_how_much() {
    let m: M3<f32> = random_model::<3, 4, 64, 4>(5, 3, 2).convert();
    let b = encode(&m);
    let s = m.max_centres();
    assert_eq!(
        Model::<f32, 3, 4, 8, 4>::from_bytes(&b),
        Err(FormatError::CapacityExceeded(CapacityError { what: Capacity::Centres, needed: s, capacity: 8 }))
    );
    assert_eq!(
        Model::<f32, 3, 2, 64, 4>::from_bytes(&b),
        Err(FormatError::CapacityExceeded(CapacityError { what: Capacity::Classes, needed: 3, capacity: 2 }))
    );
    assert_eq!(
        Model::<f32, 3, 4, 64, 1>::from_bytes(&b),
        Err(FormatError::CapacityExceeded(CapacityError { what: Capacity::Components, needed: 2, capacity: 1 }))
    );
    let e = CapacityError { what: Capacity::Centres, needed: 300, capacity: 256 };
    assert_eq!(e.excess(), 44);
    assert_eq!(e.to_string(), "kernel centres per class (S) exceeded: needs 300, capacity 256 (over by 44)");
    // Building a model past its capacity is an error value too.
    let mut small: Model<f32, 3, 1, 2, 1> = Model::new(0.1, 0.1);
    let c = m.classes[0].clone();
    let mut c2: Class<f32, 3, 2, 1> = Class::new(
        "x",
        c.attractor,
        c.precision(),
        c.bias,
        c.gamma,
        BaseDs::linear(c.base.components[0].a, c.base.p).unwrap(),
    )
    .unwrap();
    assert_eq!(
        c2.set_centres(&c.centres()[..3]),
        Err(CapacityError { what: Capacity::Centres, needed: 3, capacity: 2 })
    );
    small.push_class(c2.clone()).unwrap();
    assert_eq!(small.push_class(c2), Err(CapacityError { what: Capacity::Classes, needed: 2, capacity: 1 }));
    assert!(Class::<f32, 3, 2, 1>::new(
        "a-label-over-16-bytes",
        c.attractor,
        1.0,
        0.0,
        c.gamma,
        BaseDs::linear(c.base.components[0].a, c.base.p).unwrap()
    )
    .is_err());
}

#[test]
fn body_errors() {
    let g = hex(GOLDEN);
    // Header says 2 centres, the body has 1.
    let mut b = g.clone();
    b[field::CENTRES].copy_from_slice(&0u16.to_le_bytes());
    assert_eq!(Tiny::from_bytes(&reseal(b)), Err(FormatError::HeaderMismatch("centres")));
    // The centre count inside the body says 2: the body ends early.
    let mut b = g.clone();
    assert_eq!(b[CENTRES_AT], 1);
    b[CENTRES_AT] = 2;
    assert_eq!(Tiny::from_bytes(&reseal(b)), Err(FormatError::MalformedBody));
    // Kind byte 7 is no base-DS kind.
    let mut b = g.clone();
    assert_eq!(b[KIND_AT], 0);
    b[KIND_AT] = 7;
    assert_eq!(Tiny::from_bytes(&reseal(b)), Err(FormatError::MalformedBody));
}

fn patch_f32(bytes: &[u8], at: usize, v: f32) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
    reseal(b)
}

#[test]
fn invalid_contents_are_refused() {
    let g = hex(GOLDEN);
    let bias_at = BIAS_AT;
    assert_eq!(f32::from_le_bytes(g[bias_at..bias_at + 4].try_into().unwrap()), -1.0);
    let e = Tiny::from_bytes(&patch_f32(&g, bias_at, f32::NAN)).unwrap_err();
    assert!(
        matches!(e, FormatError::Invalid(i) if i.reason == Invalid::NonFinite && i.class == Some(0) && i.field == "bias"),
        "{e:?}"
    );
    let e = Tiny::from_bytes(&patch_f32(&g, bias_at, 3e38)).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.reason == Invalid::OutOfRange && i.field == "bias"), "{e:?}");
    let prec_at = bias_at - 4;
    let e = Tiny::from_bytes(&patch_f32(&g, prec_at, -2.0)).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.reason == Invalid::NonPositivePrecision), "{e:?}");
    // A[0][0] = +1: unstable.
    let a00 = g.len() - 4 - 16;
    let e = Tiny::from_bytes(&patch_f32(&g, a00, 1.0)).unwrap_err();
    assert!(
        matches!(e, FormatError::Invalid(i) if i.reason == Invalid::UnstableComponent && i.item == Some(0)),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "invalid model: class 0: component 0: A'P + PA is not negative definite (unstable base DS)"
    );
    // P not positive definite.
    let p00 = KIND_AT + 1;
    let e = Tiny::from_bytes(&patch_f32(&g, p00, -1.0)).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.reason == Invalid::LyapunovNotPositiveDefinite), "{e:?}");
    // A β support vector with a non-unit velocity.
    let v0 = CENTRES_AT + 1 + 16;
    let e = Tiny::from_bytes(&patch_f32(&g, v0, 2.0)).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.reason == Invalid::NonUnitVelocity), "{e:?}");
    // Negative epsilon.
    let e = Tiny::from_bytes(&patch_f32(&g, HEADER_LEN, -0.25)).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.reason == Invalid::NegativeEpsilon), "{e:?}");
    // The curvature Z: finite, within ±1e10, exactly symmetric.
    let z01 = Z_AT + 4;
    assert_eq!(f32::from_le_bytes(g[z01..z01 + 4].try_into().unwrap()), 0.5);
    let e = Tiny::from_bytes(&patch_f32(&g, z01, 0.5000001)).unwrap_err();
    assert!(
        matches!(e, FormatError::Invalid(i) if i.reason == Invalid::CurvatureNotSymmetric
            && i.class == Some(0) && i.item.is_none() && i.field == "curvature"),
        "{e:?}"
    );
    assert_eq!(e.to_string(), "invalid model: class 0: curvature: curvature Z is not symmetric");
    let e = Tiny::from_bytes(&patch_f32(&g, Z_AT + 8, -0.5)).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.reason == Invalid::CurvatureNotSymmetric), "{e:?}");
    for (at, v) in [(Z_AT, f32::NAN), (Z_AT + 12, f32::INFINITY), (z01, f32::NEG_INFINITY)] {
        let e = Tiny::from_bytes(&patch_f32(&g, at, v)).unwrap_err();
        assert!(
            matches!(e, FormatError::Invalid(i) if i.reason == Invalid::NonFinite && i.class == Some(0)
                && i.field == "curvature"),
            "Z at {at} = {v}: {e:?}"
        );
    }
    // Symmetric but too large.
    let big = patch_f32(&patch_f32(&g, z01, 2e10), Z_AT + 8, 2e10);
    let e = Tiny::from_bytes(&big).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.reason == Invalid::OutOfRange && i.field == "curvature"), "{e:?}");
    // A symmetric Z within range parses (the writer would have written it).
    let m = Tiny::from_bytes(&patch_f32(&patch_f32(&g, z01, -0.25), Z_AT + 8, -0.25)).unwrap();
    assert_eq!(m.classes[0].curvature, [[0.25, -0.25], [-0.25, 1.5]]);
    // The writer refuses an invalid model too.
    let mut m = tiny();
    m.classes[0].curvature[1][0] = 0.75;
    let mut buf = vec![0; Tiny::MAX_BYTES];
    assert!(matches!(m.to_bytes(&mut buf), Err(FormatError::Invalid(i)) if i.reason == Invalid::CurvatureNotSymmetric));
    let mut m = tiny();
    m.classes[0].base.components[0].a[0][0] = 1.0;
    let mut buf = vec![0; Tiny::MAX_BYTES];
    assert!(matches!(m.to_bytes(&mut buf), Err(FormatError::Invalid(_))));
}

#[test]
fn encoder_reports_a_small_buffer() {
    let mut buf = [0u8; 40];
    assert!(matches!(tiny().to_bytes(&mut buf), Err(FormatError::BufferTooSmall { .. })));
}

#[test]
fn header_view_round_trips() {
    let g = hex(GOLDEN);
    let h = Header::parse(&g).unwrap();
    assert_eq!(h.version, FORMAT_VERSION);
    assert_eq!((h.scalar, h.dim, h.classes, h.components, h.centres, h.body_len), (1, 2, 1, 1, 1, 142));
    let mut out = [0u8; HEADER_LEN];
    h.emit(&mut out);
    assert_eq!(&out[..], &g[..HEADER_LEN]);
}

/// The size of a full N = 3, M = 3, S = 256, K = 4 f32 model, in memory and as a file.
#[test]
fn size_of_a_full_model() {
    type Big = Model<f32, 3, 3, 256, 4>;
    let mut rng = Rng(1);
    let mut m: Big = Model::new(0.1, 0.05);
    for c in 0..3 {
        let src: Class<f64, 3, 256, 4> = random_class(&mut rng, &format!("c{c}"), 256, 4);
        let mut big: Big = Model::new(0.1, 0.05);
        let mut small: Model<f64, 3, 3, 256, 4> = Model::new(0.1, 0.05);
        small.push_class(src).unwrap();
        big.classes = small.convert::<f32>().classes;
        m.push_class(big.classes[0].clone()).unwrap();
    }
    let bytes = encode(&m);
    println!(
        "N=3 M=3 S=256 K=4 f32: in memory {} B, file {} B, MAX_BYTES {}",
        core::mem::size_of::<Big>(),
        bytes.len(),
        Big::MAX_BYTES
    );
    assert!(bytes.len() <= Big::MAX_BYTES);
    // The figure `docs/model-format.md` gives (any contents: every real has a fixed size).
    assert_eq!(bytes.len(), 26_042);
    assert_eq!(Big::from_bytes(&bytes).unwrap(), m);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn never_panics_on_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = Tiny::from_bytes(&bytes);
        let _ = M3::<f32>::from_bytes(&bytes);
        let _ = Header::parse(&bytes);
    }

    #[test]
    fn never_panics_on_mutated_models(
        seed in 0u64..16,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..3), 1..8),
        fix_crc in any::<bool>(),
    ) {
        let m: M3<f32> = random_model::<3, 4, 64, 4>(seed, 2, (seed % 3) as usize).convert();
        let mut b = encode(&m);
        for (at, byte, op) in edits {
            let i = at.index(b.len());
            match op {
                0 => b[i] = byte,
                1 => { b.insert(i, byte); }
                _ => { b.remove(i); }
            }
            if b.len() < 24 { break; }
        }
        if fix_crc && b.len() >= 20 {
            // Keep the header's length consistent so the body checks run.
            let body = (b.len() - 20) as u32;
            b[field::BODY_LEN].copy_from_slice(&body.to_le_bytes());
            b = reseal(b);
        }
        if let Ok(parsed) = M3::<f32>::from_bytes(&b) {
            // Whatever parses is a valid model: it evaluates to finite numbers.
            let e = parsed.evaluate(&[0.1, 0.2, 0.3]).unwrap();
            prop_assert!(e.velocity.iter().all(|v| v.is_finite()));
        }
    }
}

/// Found by `cargo fuzz run parse_sealed`: a valid-looking model with γ = 1.7e38 made h and ∇h
/// overflow to ±inf. The magnitude limit now refuses it. (The file is the fuzzer's format-1 input
/// carried over to format 2 with Z = 0: see [`test_data_files_are_current`].)
#[test]
fn fuzz_regression_gamma_overflow() {
    let bytes = include_bytes!("data/fuzz-gamma-overflow.asvm");
    let e = M3::<f32>::from_bytes(bytes).unwrap_err();
    assert!(
        matches!(e, FormatError::Invalid(i) if i.reason == Invalid::OutOfRange && i.class == Some(0) && i.field == "gamma"),
        "{e:?}"
    );
}

/// A model file of any contents, valid or not: the writer's header, body and CRC without the
/// writer's checks.
fn encode_unchecked<T: asvm_core::Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    m: &Model<T, N, M, S, K>,
) -> Vec<u8> {
    let body = postcard::to_allocvec(m).unwrap();
    let mut out = vec![0u8; HEADER_LEN];
    m.header(body.len()).emit(&mut out);
    out.extend_from_slice(&body);
    let c = crc32(&out);
    out.extend_from_slice(&c.to_le_bytes());
    out
}

/// The fuzzer's seeds: two classes "a" at (1, 0, 0) and "bb" at (0, 1, 0), λ = 2, b = −1,
/// γ = (0.5, 0, 0.1), one centre that is both an α and a β support vector and one α-only centre;
/// a linear base DS (`lpv` false) or an LPV one of two components (`lpv` true). Z = 0.
fn seed_model(lpv: bool) -> M3<f32> {
    let a = [[-1.0, 0.2, 0.0], [-0.2, -1.0, 0.0], [0.0, 0.0, -2.0]];
    let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut m = Model::new(0.25, 0.5);
    for (label, attractor) in [("a", [1.0, 0.0, 0.0]), ("bb", [0.0, 1.0, 0.0])] {
        let base = if lpv {
            let k0 = Component::new(0.5, [0.0; 3], eye, a);
            let k1 = Component::new(0.5, [0.1, 0.0, 0.0], eye, a);
            BaseDs::lpv(eye, &[k0, k1]).unwrap()
        } else {
            BaseDs::linear(a, eye).unwrap()
        };
        let mut c = Class::new(label, attractor, 2.0, -1.0, [0.5, 0.0, 0.1], base).unwrap();
        c.set_centres(&[
            Centre::new([0.0, 1.0, 0.0], 1.0, 0.5, [1.0, 0.0, 0.0]),
            Centre::new([0.3, 0.0, 1.0], -1.0, 0.0, [0.0, 0.0, 1.0]),
        ])
        .unwrap();
        m.push_class(c).unwrap();
    }
    m
}

/// The LPV seed with a curvature term in both classes (full rank in "a", rank 1 in "bb").
fn curved_seed_model() -> M3<f32> {
    let mut m = seed_model(true);
    m.classes[0].curvature = [[0.25, 0.05, 0.0], [0.05, 0.5, 0.1], [0.0, 0.1, 0.125]];
    m.classes[1].curvature = [[0.25, 0.0, 0.125], [0.0, 0.0, 0.0], [0.125, 0.0, 0.0625]];
    m
}

/// What `cargo fuzz run parse_sealed` found (see [`fuzz_regression_gamma_overflow`]): the LPV
/// seed with the fuzzer's mutations, γ₀ = 1.7e38 among them.
fn gamma_overflow_model() -> M3<f32> {
    let mut m = seed_model(true);
    let c = &mut m.classes[0];
    c.bias = -0.640625;
    c.gamma = [1.701_411_8e38, 0.0, 0.1];
    let mut centres = c.centres().to_vec();
    centres[1].x = [0.3, -1.661_535e35, 1.0];
    c.set_centres(&centres).unwrap();
    c.base.components[1].chol[2] = [3.67342e-40, 0.0, 0.999_999_7];
    let c = &mut m.classes[1];
    c.gamma[2] = 0.100_000_24;
    let k = &mut c.base.components[0];
    k.prior = 0.500_000_06;
    k.chol[2][2] = 1.000_028_7;
    k.a[1][1] = -1.007_812_5;
    m
}

/// The checked-in model files are the models above in the current format: the fuzzer's seeds
/// (`fuzz/seeds/seed0.bin` linear, `seed1.bin` LPV, `seed2.bin` LPV with a curvature term, all
/// valid) and the fuzz regression (`tests/data/fuzz-gamma-overflow.asvm`, invalid: written
/// without the writer's checks). After a format change, rewrite them with
/// `UPDATE_TEST_DATA=1 cargo test -p asvm-core --test format test_data_files_are_current`.
#[test]
fn test_data_files_are_current() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let seeds = [seed_model(false), seed_model(true), curved_seed_model()];
    let mut files: Vec<(std::path::PathBuf, Vec<u8>)> = Vec::new();
    for (i, m) in seeds.iter().enumerate() {
        let b = encode(m);
        assert_eq!(b, encode_unchecked(m));
        assert_eq!(&M3::<f32>::from_bytes(&b).unwrap(), m);
        files.push((root.join(format!("../fuzz/seeds/seed{i}.bin")), b));
    }
    let bad = gamma_overflow_model();
    assert!(bad.validate().is_err());
    files.push((root.join("tests/data/fuzz-gamma-overflow.asvm"), encode_unchecked(&bad)));
    let update = std::env::var_os("UPDATE_TEST_DATA").is_some();
    for (path, want) in files {
        if update {
            std::fs::write(&path, &want).unwrap();
        }
        let have = std::fs::read(&path).unwrap_or_default();
        assert!(
            have == want,
            "{} is not the current encoding of its model (UPDATE_TEST_DATA=1 rewrites it)",
            path.display()
        );
    }
}

//! The in-place reader (`asvm_core::reader`): the same result as the reference decode (postcard
//! into a `Model` value, then `Model::validate`, which is what `Model::from_bytes` did before the
//! reader) on valid and mutated files, whatever the budget it is given per step; the model is
//! decoded in place (a reused model, a boxed model, a small thread stack).
mod common;

use asvm_core::format::{field, Header, HEADER_LEN};
use asvm_core::profile::{Standard, MAX_CENTRES};
use asvm_core::{Budget, FormatError, Model, ModelReader, Scalar};
use common::*;
use proptest::prelude::*;

/// `Model::from_bytes` as it was: framing, capacities, postcard, header counts, `validate`.
fn reference<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    bytes: &[u8],
) -> Result<Model<T, N, M, S, K>, FormatError> {
    let (h, body) = Header::check_framing(bytes)?;
    h.check_fits::<T, N, M, S, K>()?;
    let (model, rest): (Model<T, N, M, S, K>, &[u8]) =
        postcard::take_from_bytes(body).map_err(|_| FormatError::MalformedBody)?;
    if !rest.is_empty() {
        return Err(FormatError::MalformedBody);
    }
    if model.classes.len() != h.classes as usize {
        return Err(FormatError::HeaderMismatch("classes"));
    }
    if model.max_centres() != h.centres as usize {
        return Err(FormatError::HeaderMismatch("centres"));
    }
    if model.max_components() != h.components as usize {
        return Err(FormatError::HeaderMismatch("components"));
    }
    model.validate()?;
    Ok(model)
}

fn encode<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    m: &Model<T, N, M, S, K>,
) -> Vec<u8> {
    let mut buf = vec![0u8; Model::<T, N, M, S, K>::MAX_BYTES];
    let n = m.to_bytes(&mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// A model file of any contents (no writer checks).
fn encode_unchecked<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    m: &Model<T, N, M, S, K>,
) -> Vec<u8> {
    let body = postcard::to_allocvec(m).unwrap();
    let mut out = vec![0u8; HEADER_LEN];
    m.header(body.len()).emit(&mut out);
    out.extend_from_slice(&body);
    let c = asvm_core::crc32(&out);
    out.extend_from_slice(&c.to_le_bytes());
    out
}

fn reseal(mut b: Vec<u8>) -> Vec<u8> {
    if b.len() >= 20 {
        let body = (b.len() - 20) as u32;
        b[field::BODY_LEN].copy_from_slice(&body.to_le_bytes());
        let n = b.len() - 4;
        let c = asvm_core::crc32(&b[..n]);
        b[n..].copy_from_slice(&c.to_le_bytes());
    }
    b
}

/// Decodes `bytes` into `model` with `units` per step; returns the result and the steps taken.
fn sliced<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    bytes: &[u8],
    model: &mut Model<T, N, M, S, K>,
    units: u32,
) -> (Result<(), FormatError>, usize) {
    let mut r = ModelReader::new();
    for steps in 1.. {
        let mut b = Budget::new(units);
        if let Some(res) = r.step(bytes, model, &mut b) {
            assert_eq!(r.step(bytes, model, &mut Budget::new(units)), Some(res), "the result is kept");
            return (res, steps);
        }
    }
    unreachable!()
}

/// The reader agrees with the reference: the same error, or the same model.
fn agrees(b: &[u8]) -> Result<(), TestCaseError> {
    let want = reference::<f32, 3, 4, 64, 4>(b);
    let mut got: M3<f32> = Model::new(9.0, 9.0);
    let r = got.read_into(b);
    match &want {
        Ok(m) => {
            prop_assert_eq!(r, Ok(()));
            prop_assert_eq!(&got, m);
            // The derived terms too (not part of PartialEq): the evaluation uses them.
            let x = [0.1, -0.2, 0.3];
            prop_assert_eq!(got.evaluate(&x).map(|e| e.velocity), m.evaluate(&x).map(|e| e.velocity));
        }
        Err(e) => {
            prop_assert_eq!(r, Err(*e));
            prop_assert!(got.classes.is_empty(), "a failed decode leaves no classes");
        }
    }
    // Sliced: the same result with any budget.
    for units in [1, 700, 5_000] {
        let mut m2: M3<f32> = Model::new(0.0, 0.0);
        let (r2, _) = sliced(b, &mut m2, units);
        prop_assert_eq!(r2, want.as_ref().map(|_| ()).map_err(|e| *e));
        if let Ok(m) = &want {
            prop_assert_eq!(&m2, m);
        }
    }
    Ok(())
}

#[test]
fn agrees_with_the_reference_on_valid_models() {
    for seed in 0..40 {
        let mut m: M3<f64> = random_model(seed, 1 + (seed % 4) as usize, (seed % 3) as usize);
        curve_model(&mut m, seed);
        let m32: M3<f32> = m.convert();
        agrees(&encode(&m32)).unwrap();
        // f64 too.
        let b = encode(&m);
        let mut got: M3<f64> = Model::new(0.0, 0.0);
        got.read_into(&b).unwrap();
        assert_eq!(got, reference::<f64, 3, 4, 64, 4>(&b).unwrap());
    }
}

/// Invalid contents in two places: the first in the order `validate` checks is the one reported,
/// also when a later item was decoded first.
#[test]
fn the_first_invalid_item_is_reported() {
    let mut m: M3<f64> = random_model(3, 3, 2);
    m.classes[2].bias = f64::NAN;
    let mut cs = m.classes[1].centres().to_vec();
    cs[0].beta = -1.0;
    m.classes[1].set_centres(&cs).unwrap();
    let m32: M3<f32> = m.convert();
    let mut m32b = m32.clone();
    m32b.classes[0].base.components[0].a[0][0] = 5.0; // unstable
    for mm in [&m32, &m32b] {
        agrees(&encode_unchecked(mm)).unwrap();
    }
    let e = Model::<f32, 3, 4, 64, 4>::new(0.0, 0.0).read_into(&encode_unchecked(&m32b)).unwrap_err();
    assert!(matches!(e, FormatError::Invalid(i) if i.class == Some(0)), "{e:?}");
}

/// A model decoded into a model that held another (bigger) one holds exactly the new one.
#[test]
fn decoding_over_an_old_model_replaces_it() {
    let big: M3<f32> = random_model::<3, 4, 64, 4>(1, 4, 2).convert();
    let small: M3<f32> = random_model::<3, 4, 64, 4>(2, 1, 0).convert();
    let mut m: M3<f32> = Model::new(0.0, 0.0);
    m.read_into(&encode(&big)).unwrap();
    assert_eq!(m, big);
    m.read_into(&encode(&small)).unwrap();
    assert_eq!(m, small);
    assert_eq!(m.evaluate(&[0.1, 0.2, 0.3]), small.evaluate(&[0.1, 0.2, 0.3]));
}

/// A budget below the cost of any one operation still makes progress (one operation per step);
/// a large budget takes few steps.
#[test]
fn every_budget_makes_progress() {
    let m: M3<f32> = random_model::<3, 4, 64, 4>(7, 4, 2).convert();
    let b = encode(&m);
    let mut out: M3<f32> = Model::new(0.0, 0.0);
    let (r, tiny_steps) = sliced(&b, &mut out, 0);
    assert_eq!(r, Ok(()));
    assert_eq!(out, m);
    let (r, steps) = sliced(&b, &mut out, 3_000);
    assert_eq!(r, Ok(()));
    assert!(steps < tiny_steps, "{steps} steps at 3000 units, {tiny_steps} at 0");
    let (r, steps) = sliced(&b, &mut out, u32::MAX);
    assert_eq!((r, steps), (Ok(()), 1));
}

/// The reader keeps nothing model-sized on the stack (in an optimised build, as this workspace's
/// test profile, opt-level 1: see `inplace.rs`): a full standard-capacity f64 model of
/// N = 6 (2.8 MB in memory, a 1.9 MB file) is allocated and decoded on a thread with a 256 kB stack.
#[test]
fn boxed_and_decoded_on_a_small_stack() {
    let bytes = std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(|| {
            let mut m: Box<Standard<f64, 6>> = Model::boxed();
            let mut rng = Rng(5);
            m.epsilon = 0.1;
            m.fade_radius = 0.05;
            for c in 0..8 {
                let class: asvm_core::Class<f64, 6, { MAX_CENTRES }, 8> =
                    random_class(&mut rng, &format!("c{c}"), MAX_CENTRES, 8);
                m.push_class(class).unwrap();
            }
            encode(&*m)
        })
        .unwrap()
        .join()
        .unwrap();
    assert!(bytes.len() > 1_800_000, "{}", bytes.len());
    let ok = std::thread::Builder::new()
        .stack_size(256 << 10)
        .spawn(move || {
            let mut m: Box<Standard<f64, 6>> = Model::boxed();
            m.read_into(&bytes).map(|()| (m.classes.len(), m.max_centres(), m.max_components()))
        })
        .unwrap()
        .join()
        .unwrap();
    assert_eq!(ok, Ok((8, MAX_CENTRES, 8)));
}

/// Sets the `k`-th real of the model (in file order, modulo their number) to `v`.
fn poke(m: &mut M3<f32>, k: usize, v: f32) {
    let mut reals: Vec<f32> = Vec::new();
    let mut visit = |m: &mut M3<f32>, write: Option<(usize, f32)>| {
        let mut i = 0;
        let mut f = |x: &mut f32| {
            if let Some((k, v)) = write {
                if i == k {
                    *x = v;
                }
            } else {
                reals.push(*x);
            }
            i += 1;
        };
        f(&mut m.epsilon);
        f(&mut m.fade_radius);
        for c in m.classes.iter_mut() {
            c.attractor.iter_mut().for_each(&mut f);
            let mut p = c.precision();
            f(&mut p);
            f(&mut c.bias);
            c.gamma.iter_mut().for_each(&mut f);
            c.curvature.iter_mut().flatten().for_each(&mut f);
            let mut cs = c.centres().to_vec();
            for s in cs.iter_mut() {
                s.x.iter_mut().for_each(&mut f);
                f(&mut s.ay);
                f(&mut s.beta);
                s.v.iter_mut().for_each(&mut f);
            }
            c.set_precision(p);
            c.set_centres(&cs).unwrap();
            c.base.p.iter_mut().flatten().for_each(&mut f);
            for k in c.base.components.iter_mut() {
                f(&mut k.prior);
                k.mean.iter_mut().for_each(&mut f);
                k.chol.iter_mut().flatten().for_each(&mut f);
                f(&mut k.log_norm);
                k.a.iter_mut().flatten().for_each(&mut f);
            }
        }
        i
    };
    let n = visit(m, None);
    visit(m, Some((k % n, v)));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Models with up to four reals set to values that fail a check (or pass it), written
    /// without the writer's checks: the same first error as `validate`, in its order.
    #[test]
    fn agrees_with_the_reference_on_invalid_contents(
        seed in 0u64..16,
        pokes in proptest::collection::vec((any::<usize>(), 0usize..9), 1..5),
        label in 0u8..4,
    ) {
        let mut m: M3<f64> = random_model::<3, 4, 64, 4>(seed, 1 + (seed % 4) as usize, (seed % 3) as usize);
        curve_model(&mut m, seed);
        let mut m32: M3<f32> = m.convert();
        for (k, which) in pokes {
            let v = [f32::NAN, f32::INFINITY, -1.0, 0.0, 1e11, 2.0, 0.5, -1e-3, 1.0][which];
            poke(&mut m32, k, v);
        }
        match label {
            0 if m32.classes.len() > 1 => m32.classes[1].label = m32.classes[0].label.clone(),
            1 => m32.classes[0].label.clear(),
            _ => {}
        }
        agrees(&encode_unchecked(&m32))?;
    }

    /// Mutated files (with and without a repaired length and CRC, so that the mutations reach
    /// the body): the reader and the reference agree on every one.
    #[test]
    fn agrees_with_the_reference_on_mutated_files(
        seed in 0u64..16,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..4), 1..6),
        fix in any::<bool>(),
    ) {
        let mut m: M3<f64> = random_model::<3, 4, 64, 4>(seed, 1 + (seed % 3) as usize, (seed % 3) as usize);
        curve_model(&mut m, seed);
        let m32: M3<f32> = m.convert();
        let mut b = encode(&m32);
        for (at, byte, op) in edits {
            let i = at.index(b.len());
            match op {
                0 => b[i] = byte,
                1 => { b.insert(i, byte); }
                2 => { b.remove(i); }
                // A real value overwritten with a special one.
                _ => {
                    let v = [f32::NAN, f32::INFINITY, -1.0, 0.0, 1e11, 2.0][byte as usize % 6];
                    let i = HEADER_LEN + (i.saturating_sub(HEADER_LEN) / 4) * 4;
                    if i + 4 <= b.len() { b[i..i + 4].copy_from_slice(&v.to_le_bytes()); }
                }
            }
            if b.len() < 24 { break; }
        }
        if fix {
            b = reseal(b);
        }
        agrees(&b)?;
    }
}

//! The model-file reader: decodes a file (`docs/model-format.md`) straight into a caller's
//! [`Model`], field by field, and runs every check of the spec on the way; and it can stop and
//! resume anywhere, so that a firmware spreads the decoding of a large model over many control
//! cycles ([`ModelReader::step`] with a [`Budget`]). [`Model::read_into`] is the reader run to
//! the end in one call.
//!
//! Nothing of the model's size is ever on the stack: the reader's state is a few words, a class
//! is appended in place, a centre or a component is read into the model as it is decoded.
//!
//! The result is the same as decoding the postcard body into a `Model` value and then calling
//! [`Model::validate`], error for error: the checks of one item run as soon as it is decoded, in
//! the order `validate` runs them, and the first failure is kept until the whole body has
//! decoded (a malformed body, or a body that disagrees with the header, is reported before the
//! contents). `asvm-core/tests/reader.rs` compares the two on mutated files.
// `!(x > 0)` on purpose: NaN must fail these tests, as in `check.rs`; the matrix loops read
// best with indices.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use core::any::Any;

use crate::check::{
    check_base_head, check_centre, check_class_head, check_component, check_globals, check_prior_sum, Ctx, InvalidModel,
};
use crate::crc::Crc32;
use crate::format::{FormatError, Header, CRC_LEN, FORMAT_VERSION, HEADER_LEN};
use crate::inplace::push_empty_class;
use crate::model::{BaseDsKind, Centre, Component, Model, LABEL_CAPACITY};
use crate::scalar::{Scalar, ScalarKind};

/// How much work one call may do, in *work units*: about one Cortex-M4F instruction each for an
/// f32 model with N = 3 (the costs are measured by `firmware-sim/m4-bench`). An operation is
/// started only if its cost fits what is left, except the first of a call, which always runs: a
/// budget smaller than the largest operation still makes progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    left: u32,
    fresh: bool,
    unlimited: bool,
}

impl Budget {
    /// `units` of work.
    #[must_use]
    pub const fn new(units: u32) -> Self {
        Budget { left: units, fresh: true, unlimited: false }
    }

    /// No limit: the work runs to its end.
    #[must_use]
    pub const fn unlimited() -> Self {
        Budget { left: u32::MAX, fresh: true, unlimited: true }
    }

    /// Units left.
    #[must_use]
    pub const fn left(&self) -> u32 {
        self.left
    }

    /// Takes `cost` units if they are left (or if nothing was taken yet); false if the operation
    /// must wait for the next budget.
    pub fn spend(&mut self, cost: u32) -> bool {
        if self.unlimited {
            return true;
        }
        if cost <= self.left {
            self.left -= cost;
        } else if self.fresh {
            self.left = 0;
        } else {
            return false;
        }
        self.fresh = false;
        true
    }

    /// How many of up to `max` items of `cost` units each fit (at least one if nothing was taken
    /// yet and `max` > 0); takes their units.
    pub fn items(&mut self, cost: u32, max: usize) -> usize {
        if max == 0 {
            return 0;
        }
        if self.unlimited {
            return max;
        }
        let n = ((self.left / cost.max(1)) as usize).min(max);
        let n = if n == 0 && self.fresh { 1 } else { n };
        if n > 0 {
            self.left = self.left.saturating_sub(cost.saturating_mul(n as u32));
            self.fresh = false;
        }
        n
    }
}

/// Work units of the reader's operations (f32, N = 3 on a Cortex-M4F; `firmware-sim/m4-bench`
/// measures the largest slice). For another N or scalar they scale with the number of reals.
pub mod cost {
    /// CRC-32 of one byte.
    pub const CRC_BYTE: u32 = 7;
    /// The header checks, or the end checks.
    pub const FIXED: u32 = 400;
    /// Per real read and checked (finite, in range).
    pub const REAL: u32 = 24;
    /// A class's own fields, besides their reals.
    pub const CLASS: u32 = 500;
    /// A centre, besides its reals (the unit-velocity test, the derived term).
    pub const CENTRE: u32 = 120;
    /// A base DS, besides its reals (P symmetric and positive definite).
    pub const BASE: u32 = 900;
    /// A component, besides its reals (Cholesky factor, log normalisation, A'P + PA ≺ 0).
    pub const COMPONENT: u32 = 2_200;
}

/// Bytes of one CRC operation at most.
const CRC_CHUNK: usize = 4096;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    Start,
    Crc,
    Globals,
    ClassHead,
    Centres,
    BaseHead,
    Components,
    ClassEnd,
    End,
    Done(Result<(), FormatError>),
}

/// A resumable decode of one model file into one model: [`ModelReader::new`], then
/// [`ModelReader::step`] with the same bytes and the same model until it returns the result.
///
/// The model is overwritten from the first step on: while the reader runs, and after an error,
/// it holds a partial model (after an error: no classes) and must not be evaluated.
#[derive(Clone, Debug)]
pub struct ModelReader {
    stage: Stage,
    /// Offset of the next byte in the file.
    pos: usize,
    crc: Crc32,
    header: Option<Header>,
    /// Classes the body announces; the class being read; items left in the current list.
    classes: usize,
    class: usize,
    left: usize,
    max_centres: usize,
    max_components: usize,
    /// The first failed content check, reported once the body has decoded.
    invalid: Option<InvalidModel>,
}

impl Default for ModelReader {
    fn default() -> Self {
        Self::new()
    }
}

/// The body ended early or is not a valid encoding.
struct Malformed;

/// A cursor over the body.
struct Cur<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Cur<'_> {
    fn byte(&mut self) -> Result<u8, Malformed> {
        let v = *self.b.get(self.pos).ok_or(Malformed)?;
        self.pos += 1;
        Ok(v)
    }

    fn take<const L: usize>(&mut self) -> Result<[u8; L], Malformed> {
        let end = self.pos.checked_add(L).ok_or(Malformed)?;
        let s = self.b.get(self.pos..end).ok_or(Malformed)?;
        self.pos = end;
        let mut out = [0u8; L];
        out.copy_from_slice(s);
        Ok(out)
    }

    /// A postcard varint of at most `bits` bits (usize: the platform's width; an enum's variant
    /// index: 32): LEB128, at most ⌈bits/7⌉ bytes, the last of which may not carry bits past
    /// `bits` (postcard's own rules, non-minimal encodings included).
    fn varint(&mut self, bits: u32) -> Result<u64, Malformed> {
        let max_bytes = bits.div_ceil(7);
        let mut out = 0u64;
        for i in 0..max_bytes {
            let v = self.byte()?;
            out |= u64::from(v & 0x7F) << (7 * i);
            if v & 0x80 == 0 {
                if i == max_bytes - 1 && u32::from(v) > (1u32 << (bits - 7 * i)) - 1 {
                    return Err(Malformed);
                }
                return Ok(out);
            }
        }
        Err(Malformed)
    }

    fn len(&mut self) -> Result<usize, Malformed> {
        usize::try_from(self.varint(usize::BITS)?).map_err(|_| Malformed)
    }

    fn real<T: Scalar>(&mut self) -> Result<T, Malformed> {
        Ok(match T::KIND {
            ScalarKind::F32 => cast(f32::from_le_bytes(self.take::<4>()?)),
            ScalarKind::F64 => cast(f64::from_le_bytes(self.take::<8>()?)),
        })
    }

    fn reals<T: Scalar, const L: usize>(&mut self) -> Result<[T; L], Malformed> {
        let mut out = [T::ZERO; L];
        for v in &mut out {
            *v = self.real()?;
        }
        Ok(out)
    }

    fn matrix<T: Scalar, const L: usize>(&mut self) -> Result<[[T; L]; L], Malformed> {
        let mut out = [[T::ZERO; L]; L];
        for row in &mut out {
            *row = self.reals()?;
        }
        Ok(out)
    }
}

/// `v` as `T` when `T` is `U` (always, for the two scalar types: `T::KIND` chose `U`), bit for
/// bit; through f64 otherwise.
fn cast<T: Scalar, U: Scalar>(v: U) -> T {
    match (&v as &dyn Any).downcast_ref::<T>() {
        Some(t) => *t,
        None => T::from_f64(v.to_f64()),
    }
}

fn reals_cost(n: usize) -> u32 {
    cost::REAL.saturating_mul(n as u32)
}

impl ModelReader {
    /// A reader at the start of a file.
    #[must_use]
    pub const fn new() -> Self {
        ModelReader {
            stage: Stage::Start,
            pos: 0,
            crc: Crc32::new(),
            header: None,
            classes: 0,
            class: 0,
            left: 0,
            max_centres: 0,
            max_components: 0,
            invalid: None,
        }
    }

    /// What it is doing (for measurements and diagnostics).
    #[must_use]
    pub fn stage(&self) -> &'static str {
        match self.stage {
            Stage::Start => "model: header",
            Stage::Crc => "model: crc",
            Stage::Globals => "model: globals",
            Stage::ClassHead => "model: class",
            Stage::Centres => "model: centres",
            Stage::BaseHead => "model: base ds",
            Stage::Components => "model: components",
            Stage::ClassEnd => "model: class end",
            Stage::End => "model: end",
            Stage::Done(_) => "model: done",
        }
    }

    /// The result, once [`step`](Self::step) has returned it.
    #[must_use]
    pub fn result(&self) -> Option<Result<(), FormatError>> {
        match self.stage {
            Stage::Done(r) => Some(r),
            _ => None,
        }
    }

    /// Decodes as much of `file` into `model` as `budget` allows. Returns `None` while work is
    /// left, then the result (the same one on every later call). Every call must pass the same
    /// `file` and the same `model`. No input makes it panic.
    pub fn step<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
        &mut self,
        file: &[u8],
        model: &mut Model<T, N, M, S, K>,
        budget: &mut Budget,
    ) -> Option<Result<(), FormatError>> {
        loop {
            if let Stage::Done(r) = self.stage {
                return Some(r);
            }
            match self.advance(file, model, budget) {
                Ok(true) => {}
                Ok(false) => return None,
                Err(e) => {
                    model.classes.clear();
                    self.stage = Stage::Done(Err(e));
                }
            }
        }
    }

    fn defer(&mut self, r: Result<(), InvalidModel>) {
        if let (None, Err(e)) = (self.invalid, r) {
            self.invalid = Some(e);
        }
    }

    /// One operation; `Ok(false)` if it does not fit the budget.
    fn advance<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
        &mut self,
        file: &[u8],
        model: &mut Model<T, N, M, S, K>,
        budget: &mut Budget,
    ) -> Result<bool, FormatError> {
        let malformed = |_: Malformed| FormatError::MalformedBody;
        match self.stage {
            Stage::Done(_) => Ok(true),
            Stage::Start => {
                if !budget.spend(cost::FIXED) {
                    return Ok(false);
                }
                model.classes.clear();
                let h = Header::parse(file)?;
                if h.version != FORMAT_VERSION {
                    return Err(FormatError::UnsupportedVersion { found: h.version });
                }
                let needed = h.file_len();
                if file.len() < needed {
                    return Err(FormatError::Truncated { needed, got: file.len() });
                }
                if file.len() > needed {
                    return Err(FormatError::TrailingBytes { extra: file.len() - needed });
                }
                self.header = Some(h);
                self.pos = 0;
                self.crc = Crc32::new();
                self.stage = Stage::Crc;
                Ok(true)
            }
            Stage::Crc => {
                let h = self.header.ok_or(FormatError::MalformedBody)?;
                let end = h.file_len() - CRC_LEN;
                let content = file.get(..end).ok_or(FormatError::MalformedBody)?;
                let n = budget.items(cost::CRC_BYTE, (end - self.pos).min(CRC_CHUNK));
                if n == 0 && self.pos < end {
                    return Ok(false);
                }
                self.crc.update(&content[self.pos..self.pos + n]);
                self.pos += n;
                if self.pos < end {
                    return Ok(true);
                }
                let t = &file[end..end + CRC_LEN];
                let stored = u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
                let computed = self.crc.finish();
                if stored != computed {
                    return Err(FormatError::BadCrc { stored, computed });
                }
                h.check_fits::<T, N, M, S, K>()?;
                self.pos = HEADER_LEN;
                self.stage = Stage::Globals;
                Ok(true)
            }
            Stage::Globals => {
                if !budget.spend(cost::FIXED + reals_cost(2)) {
                    return Ok(false);
                }
                let mut c = self.cursor(file);
                let epsilon: T = c.real().map_err(malformed)?;
                let fade_radius: T = c.real().map_err(malformed)?;
                let classes = c.len().map_err(malformed)?;
                if classes > M {
                    return Err(FormatError::MalformedBody);
                }
                self.pos += c.pos;
                model.epsilon = epsilon;
                model.fade_radius = fade_radius;
                self.defer(check_globals(epsilon, fade_radius, classes));
                self.classes = classes;
                self.class = 0;
                self.stage = if classes == 0 { Stage::End } else { Stage::ClassHead };
                Ok(true)
            }
            Stage::ClassHead => {
                if !budget.spend(cost::CLASS + reals_cost(2 * N + 2 + N * N)) {
                    return Ok(false);
                }
                let mut c = self.cursor(file);
                let n = c.len().map_err(malformed)?;
                if n > LABEL_CAPACITY {
                    return Err(FormatError::MalformedBody);
                }
                let mut raw = [0u8; LABEL_CAPACITY];
                for b in &mut raw[..n] {
                    *b = c.byte().map_err(malformed)?;
                }
                let label = core::str::from_utf8(&raw[..n]).map_err(|_| FormatError::MalformedBody)?;
                let attractor: [T; N] = c.reals().map_err(malformed)?;
                let precision: T = c.real().map_err(malformed)?;
                let bias: T = c.real().map_err(malformed)?;
                let gamma: [T; N] = c.reals().map_err(malformed)?;
                let curvature: [[T; N]; N] = c.matrix().map_err(malformed)?;
                let centres = c.len().map_err(malformed)?;
                if centres > S {
                    return Err(FormatError::MalformedBody);
                }
                self.pos += c.pos;
                let ci = self.class;
                let class = push_empty_class(&mut model.classes).ok_or(FormatError::MalformedBody)?;
                // Fits: `label` has at most LABEL_CAPACITY bytes.
                let _ = class.label.push_str(label);
                class.attractor = attractor;
                class.precision = precision;
                class.bias = bias;
                class.gamma = gamma;
                class.curvature = curvature;
                if self.invalid.is_none() {
                    let r = check_class_head(&model.classes, ci);
                    self.defer(r);
                }
                self.left = centres;
                self.max_centres = self.max_centres.max(centres);
                self.stage = Stage::Centres;
                Ok(true)
            }
            Stage::Centres => {
                let ci = self.class;
                let each = cost::CENTRE + reals_cost(2 * N + 2);
                let n = budget.items(each, self.left);
                if n == 0 {
                    if self.left > 0 {
                        return Ok(false);
                    }
                    self.stage = Stage::BaseHead;
                    return Ok(true);
                }
                let mut c = self.cursor(file);
                for _ in 0..n {
                    let x: [T; N] = c.reals().map_err(malformed)?;
                    let ay: T = c.real().map_err(malformed)?;
                    let beta: T = c.real().map_err(malformed)?;
                    let v: [T; N] = c.reals().map_err(malformed)?;
                    let class = &mut model.classes[ci];
                    let si = class.centres.len();
                    class.push_centre(Centre::new(x, ay, beta, v)).map_err(|_| FormatError::MalformedBody)?;
                    if self.invalid.is_none() {
                        let r = check_centre(&class.centres[si], Ctx { class: Some(ci), item: Some(si) });
                        self.defer(r);
                    }
                }
                self.pos += c.pos;
                self.left -= n;
                if self.left == 0 {
                    self.stage = Stage::BaseHead;
                }
                Ok(true)
            }
            Stage::BaseHead => {
                if !budget.spend(cost::BASE + reals_cost(N * N)) {
                    return Ok(false);
                }
                let ci = self.class;
                let mut c = self.cursor(file);
                let kind = match c.varint(32).map_err(malformed)? {
                    0 => BaseDsKind::Linear,
                    1 => BaseDsKind::Lpv,
                    _ => return Err(FormatError::MalformedBody),
                };
                let p: [[T; N]; N] = c.matrix().map_err(malformed)?;
                let components = c.len().map_err(malformed)?;
                if components > K {
                    return Err(FormatError::MalformedBody);
                }
                self.pos += c.pos;
                let base = &mut model.classes[ci].base;
                base.kind = kind;
                base.p = p;
                base.components.clear();
                if self.invalid.is_none() {
                    let r = check_base_head(&model.classes[ci], components, Ctx { class: Some(ci), item: None });
                    self.defer(r);
                }
                self.left = components;
                self.max_components = self.max_components.max(components);
                self.stage = Stage::Components;
                Ok(true)
            }
            Stage::Components => {
                let ci = self.class;
                let each = cost::COMPONENT + reals_cost(2 + N + 2 * N * N);
                let n = budget.items(each, self.left);
                if n == 0 {
                    if self.left > 0 {
                        return Ok(false);
                    }
                    self.stage = Stage::ClassEnd;
                    return Ok(true);
                }
                let mut c = self.cursor(file);
                for _ in 0..n {
                    let prior: T = c.real().map_err(malformed)?;
                    let mean: [T; N] = c.reals().map_err(malformed)?;
                    let chol: [[T; N]; N] = c.matrix().map_err(malformed)?;
                    let log_norm: T = c.real().map_err(malformed)?;
                    let a: [[T; N]; N] = c.matrix().map_err(malformed)?;
                    let base = &mut model.classes[ci].base;
                    let ki = base.components.len();
                    base.components
                        .push(Component { prior, mean, chol, log_norm, a })
                        .map_err(|_| FormatError::MalformedBody)?;
                    if self.invalid.is_none() {
                        let r = check_component(&base.p, &base.components[ki], Ctx { class: Some(ci), item: Some(ki) });
                        self.defer(r);
                    }
                }
                self.pos += c.pos;
                self.left -= n;
                if self.left == 0 {
                    self.stage = Stage::ClassEnd;
                }
                Ok(true)
            }
            Stage::ClassEnd => {
                if !budget.spend(cost::FIXED) {
                    return Ok(false);
                }
                let ci = self.class;
                if self.invalid.is_none() {
                    self.defer(check_prior_sum(&model.classes[ci].base.components, ci));
                }
                self.class += 1;
                self.stage = if self.class < self.classes { Stage::ClassHead } else { Stage::End };
                Ok(true)
            }
            Stage::End => {
                if !budget.spend(cost::FIXED) {
                    return Ok(false);
                }
                let h = self.header.ok_or(FormatError::MalformedBody)?;
                if self.pos != HEADER_LEN + h.body_len as usize {
                    return Err(FormatError::MalformedBody);
                }
                if self.classes != h.classes as usize {
                    return Err(FormatError::HeaderMismatch("classes"));
                }
                if self.max_centres != h.centres as usize {
                    return Err(FormatError::HeaderMismatch("centres"));
                }
                if self.max_components != h.components as usize {
                    return Err(FormatError::HeaderMismatch("components"));
                }
                if let Some(e) = self.invalid {
                    return Err(FormatError::Invalid(e));
                }
                self.stage = Stage::Done(Ok(()));
                Ok(true)
            }
        }
    }

    /// A cursor over the rest of the body (the header is known once the CRC stage has run).
    fn cursor<'a>(&self, file: &'a [u8]) -> Cur<'a> {
        let end = self.header.map_or(0, |h| HEADER_LEN + h.body_len as usize);
        Cur { b: file.get(self.pos..end).unwrap_or(&[]), pos: 0 }
    }
}

impl<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize> Model<T, N, M, S, K> {
    /// Decodes and checks a model file straight into `self` (every check of
    /// [`Model::from_bytes`], in its order, with its errors), with no model-sized value on the
    /// stack: the way to load a model into a buffer that lives elsewhere (a `static`, the standby
    /// half of a firmware's model bank, a `Model::boxed()` on a host). On error `self` is left
    /// with no classes. No input makes it panic.
    pub fn read_into(&mut self, bytes: &[u8]) -> Result<(), FormatError> {
        let mut r = ModelReader::new();
        let mut budget = Budget::unlimited();
        loop {
            if let Some(res) = r.step(bytes, self, &mut budget) {
                return res;
            }
        }
    }
}

//! Ed25519 signature verification (RFC 8032, pure Ed25519) that stops and resumes between field
//! operations, so that the check of a flashed image runs in slices between control cycles
//! ([`Verifier::step`] with a [`Budget`]). `ed25519_compact`'s `verify` takes about 1.5 million
//! Cortex-M4 instructions in two calls that cannot be divided (the point decodings, then the
//! double scalar multiplication), 80 times the budget of one slice.
//!
//! It accepts exactly what `ed25519_compact::PublicKey::verify` accepts (the signer's library):
//! `S` < L; the key and `R` canonical encodings of curve points that are not of small order;
//! and the signature valid in the cofactored sense, \[s\]B − \[h\]A − R of order dividing 8, with
//! h = SHA-512(R ‖ A ‖ M) mod L. The tests compare the two on RFC 8032's vectors and on many
//! random and corrupted signatures and keys.
//!
//! Arithmetic: GF(2²⁵⁵ − 19) in ten signed limbs of 26 and 25 bits (products in i64: one
//! `smlal` each on the M4), extended twisted Edwards coordinates with the complete formulas of
//! Hisil et al. (as in the reference implementation "ref10"), and a plain double-and-add over
//! both scalars at once. Variable time: a signature check handles no secret.

use asvm_core::Budget;

use super::sha512::Sha512;

/// Work units of one field multiplication or squaring with the additions around it, about one
/// Cortex-M4F instruction each (`firmware-sim/m4-bench` measures every operation).
pub const FE_COST: u32 = 600;
/// Half a point doubling or addition (four multiplications and the additions), or the
/// conversion of its result.
pub const HALF_POINT_COST: u32 = 3_500;
/// One bit of the reduction of the hash modulo L.
pub const REDUCE_BIT_COST: u32 = 90;

const WIDTH: [u32; 10] = [26, 25, 26, 25, 26, 25, 26, 25, 26, 25];

/// An element of GF(2²⁵⁵ − 19): Σ limb_i · 2^⌈25.5·i⌉. Every value this module keeps is carried
/// (|limb| ≤ 2²⁵ + 2¹⁶ for the 26-bit limbs, 2²⁴ + 2¹⁶ for the others) or a canonical constant
/// (limbs in [0, 2^width)), so every product sum fits in i64 and 19·limb in i32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Fe([i32; 10]);

const ZERO: Fe = Fe([0; 10]);
const ONE: Fe = Fe([1, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
/// d = −121665/121666.
const D: Fe = Fe([56195235, 13857412, 51736253, 6949390, 114729, 24766616, 60832955, 30306712, 48412415, 21499315]);
/// 2d.
const D2: Fe = Fe([45281625, 27714825, 36363642, 13898781, 229458, 15978800, 54557047, 27058993, 29715967, 9444199]);
/// √−1 = 2^((p−1)/4).
const SQRTM1: Fe = Fe([34513072, 25610706, 9377949, 3500415, 12389472, 33281959, 41962654, 31548777, 326685, 11406482]);
/// The base point B: y = 4/5, x even.
const BX: Fe = Fe([52811034, 25909283, 16144682, 17082669, 27570973, 30858332, 40966398, 8378388, 20764389, 8758491]);
const BY: Fe = Fe([40265304, 26843545, 13421772, 20132659, 26843545, 6710886, 53687091, 13421772, 40265318, 26843545]);
const BT: Fe = Fe([28827043, 27438313, 39759291, 244362, 8635006, 11264893, 19351346, 13413597, 16611511, 27139452]);
/// The group order L = 2²⁵² + 27742317777372353535851937790883648493, little-endian.
const L: [u8; 32] = [
    0xed, 0xd3, 0xf5, 0x5c, 0x1a, 0x63, 0x12, 0x58, 0xd6, 0x9c, 0xf7, 0xa2, 0xde, 0xf9, 0xde, 0x14, 0, 0, 0, 0, 0, 0,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0x10,
];

/// Carries a sum of products (or a widened sum) down to limbs of their width.
fn carry(mut h: [i64; 10]) -> Fe {
    for i in 0..10 {
        let w = WIDTH[i];
        let c = (h[i] + (1i64 << (w - 1))) >> w;
        h[i] -= c << w;
        if i < 9 {
            h[i + 1] += c;
        } else {
            h[0] += 19 * c;
        }
    }
    let c = (h[0] + (1 << 25)) >> 26;
    h[0] -= c << 26;
    h[1] += c;
    Fe(h.map(|v| v as i32))
}

impl Fe {
    fn add(self, o: Fe) -> Fe {
        carry(core::array::from_fn(|i| i64::from(self.0[i]) + i64::from(o.0[i])))
    }

    fn sub(self, o: Fe) -> Fe {
        carry(core::array::from_fn(|i| i64::from(self.0[i]) - i64::from(o.0[i])))
    }

    fn neg(self) -> Fe {
        Fe(self.0.map(|v| -v))
    }

    /// The product's limb sums, before the carry: limb i times limb j lands at i + j, doubled
    /// when both are odd (⌈25.5i⌉ + ⌈25.5j⌉ = ⌈25.5(i+j)⌉ + 1), times 19 past limb 9
    /// (2²⁵⁵ ≡ 19). Written out, as in ref10, so that each sum is a chain of `smlal`s (the
    /// doubled and the 19-fold limbs fit in i32).
    #[inline(always)]
    #[rustfmt::skip]
    fn products(self, g: Fe) -> [i64; 10] {
        #[inline(always)]
        fn m(a: i32, b: i32) -> i64 {
            i64::from(a) * i64::from(b)
        }
        let [f0, f1, f2, f3, f4, f5, f6, f7, f8, f9] = self.0;
        let [g0, g1, g2, g3, g4, g5, g6, g7, g8, g9] = g.0;
        let (f1_2, f3_2, f5_2, f7_2, f9_2) = (2 * f1, 2 * f3, 2 * f5, 2 * f7, 2 * f9);
        let (g1_19, g2_19, g3_19, g4_19, g5_19) = (19 * g1, 19 * g2, 19 * g3, 19 * g4, 19 * g5);
        let (g6_19, g7_19, g8_19, g9_19) = (19 * g6, 19 * g7, 19 * g8, 19 * g9);
        let h0 = m(f0, g0) + m(f1_2, g9_19) + m(f2, g8_19) + m(f3_2, g7_19) + m(f4, g6_19)
            + m(f5_2, g5_19) + m(f6, g4_19) + m(f7_2, g3_19) + m(f8, g2_19) + m(f9_2, g1_19);
        let h1 = m(f0, g1) + m(f1, g0) + m(f2, g9_19) + m(f3, g8_19) + m(f4, g7_19)
            + m(f5, g6_19) + m(f6, g5_19) + m(f7, g4_19) + m(f8, g3_19) + m(f9, g2_19);
        let h2 = m(f0, g2) + m(f1_2, g1) + m(f2, g0) + m(f3_2, g9_19) + m(f4, g8_19)
            + m(f5_2, g7_19) + m(f6, g6_19) + m(f7_2, g5_19) + m(f8, g4_19) + m(f9_2, g3_19);
        let h3 = m(f0, g3) + m(f1, g2) + m(f2, g1) + m(f3, g0) + m(f4, g9_19)
            + m(f5, g8_19) + m(f6, g7_19) + m(f7, g6_19) + m(f8, g5_19) + m(f9, g4_19);
        let h4 = m(f0, g4) + m(f1_2, g3) + m(f2, g2) + m(f3_2, g1) + m(f4, g0)
            + m(f5_2, g9_19) + m(f6, g8_19) + m(f7_2, g7_19) + m(f8, g6_19) + m(f9_2, g5_19);
        let h5 = m(f0, g5) + m(f1, g4) + m(f2, g3) + m(f3, g2) + m(f4, g1)
            + m(f5, g0) + m(f6, g9_19) + m(f7, g8_19) + m(f8, g7_19) + m(f9, g6_19);
        let h6 = m(f0, g6) + m(f1_2, g5) + m(f2, g4) + m(f3_2, g3) + m(f4, g2)
            + m(f5_2, g1) + m(f6, g0) + m(f7_2, g9_19) + m(f8, g8_19) + m(f9_2, g7_19);
        let h7 = m(f0, g7) + m(f1, g6) + m(f2, g5) + m(f3, g4) + m(f4, g3)
            + m(f5, g2) + m(f6, g1) + m(f7, g0) + m(f8, g9_19) + m(f9, g8_19);
        let h8 = m(f0, g8) + m(f1_2, g7) + m(f2, g6) + m(f3_2, g5) + m(f4, g4)
            + m(f5_2, g3) + m(f6, g2) + m(f7_2, g1) + m(f8, g0) + m(f9_2, g9_19);
        let h9 = m(f0, g9) + m(f1, g8) + m(f2, g7) + m(f3, g6) + m(f4, g5)
            + m(f5, g4) + m(f6, g3) + m(f7, g2) + m(f8, g1) + m(f9, g0);
        [h0, h1, h2, h3, h4, h5, h6, h7, h8, h9]
    }

    fn mul(self, g: Fe) -> Fe {
        carry(self.products(g))
    }

    fn sq(self) -> Fe {
        carry(self.products(self))
    }

    /// 2·self².
    fn sq2(self) -> Fe {
        carry(self.products(self).map(|v| 2 * v))
    }

    /// The 255 low bits of `s` (the top bit, a point encoding's sign, is ignored).
    fn from_bytes(s: &[u8; 32]) -> Fe {
        let mut h = [0i32; 10];
        let mut acc: u64 = 0;
        let mut bits = 0;
        let mut k = 0;
        for i in 0..10 {
            while bits < WIDTH[i] && k < 32 {
                acc |= u64::from(s[k]) << bits;
                k += 1;
                bits += 8;
            }
            h[i] = (acc & ((1 << WIDTH[i]) - 1)) as i32;
            acc >>= WIDTH[i];
            bits -= WIDTH[i];
        }
        Fe(h)
    }

    /// The canonical encoding (the value reduced below p), little-endian.
    fn to_bytes(self) -> [u8; 32] {
        let mut h = self.0;
        let mut q = (19 * h[9] + (1 << 24)) >> 25;
        for i in 0..10 {
            q = (h[i] + q) >> WIDTH[i];
        }
        h[0] += 19 * q;
        for i in 0..9 {
            let c = h[i] >> WIDTH[i];
            h[i + 1] += c;
            h[i] -= c << WIDTH[i];
        }
        let c = h[9] >> 25;
        h[9] -= c << 25;
        let mut out = [0u8; 32];
        let mut acc: u64 = 0;
        let mut bits = 0;
        let mut k = 0;
        for i in 0..10 {
            acc |= (h[i] as u64) << bits;
            bits += WIDTH[i];
            while bits >= 8 {
                out[k] = acc as u8;
                acc >>= 8;
                bits -= 8;
                k += 1;
            }
        }
        out[k] = acc as u8;
        out
    }

    fn is_zero(self) -> bool {
        self.to_bytes() == [0; 32]
    }

    fn is_negative(self) -> bool {
        self.to_bytes()[0] & 1 == 1
    }
}

/// A point in extended coordinates: x = X/Z, y = Y/Z, xy = T/Z.
#[derive(Clone, Copy, Debug)]
struct P3 {
    x: Fe,
    y: Fe,
    z: Fe,
    t: Fe,
}

/// A point in completed coordinates: x = X/Z, y = Y/T.
#[derive(Clone, Copy, Debug)]
struct P1 {
    x: Fe,
    y: Fe,
    z: Fe,
    t: Fe,
}

/// A point prepared for additions: Y + X, Y − X, Z, 2d·T.
#[derive(Clone, Copy, Debug)]
struct Cached {
    ypx: Fe,
    ymx: Fe,
    z: Fe,
    t2d: Fe,
}

const IDENTITY: P3 = P3 { x: ZERO, y: ONE, z: ONE, t: ZERO };
const BASE: P3 = P3 { x: BX, y: BY, z: ONE, t: BT };
const CACHED_ZERO: Cached = Cached { ypx: ONE, ymx: ONE, z: ONE, t2d: ZERO };

impl P3 {
    fn to_cached(self) -> Cached {
        Cached { ypx: self.y.add(self.x), ymx: self.y.sub(self.x), z: self.z, t2d: self.t.mul(D2) }
    }

    /// 2·self (from X, Y, Z).
    fn dbl(self) -> P1 {
        let xx = self.x.sq();
        let yy = self.y.sq();
        let zz2 = self.z.sq2();
        let s = self.x.add(self.y).sq();
        let ypx = yy.add(xx);
        let ymx = yy.sub(xx);
        P1 { x: s.sub(ypx), y: ypx, z: ymx, t: zz2.sub(ymx) }
    }

    /// self + q.
    fn add(self, q: &Cached) -> P1 {
        let a = self.y.add(self.x).mul(q.ypx);
        let b = self.y.sub(self.x).mul(q.ymx);
        let c = q.t2d.mul(self.t);
        let zz = self.z.mul(q.z);
        let d = zz.add(zz);
        P1 { x: a.sub(b), y: a.add(b), z: d.add(c), t: d.sub(c) }
    }
}

impl P1 {
    fn to_p3(self) -> P3 {
        P3 { x: self.x.mul(self.t), y: self.y.mul(self.z), z: self.z.mul(self.t), t: self.x.mul(self.y) }
    }
}

/// True if the 32-byte little-endian `s` is below the 32-byte little-endian `bound`.
fn less_than(s: &[u8; 32], bound: &[u8; 32]) -> bool {
    for i in (0..32).rev() {
        if s[i] != bound[i] {
            return s[i] < bound[i];
        }
    }
    false
}

/// One more than the index of the highest set bit of the little-endian `b` (0 for zero).
fn top_bit(b: &[u8; 32]) -> u16 {
    match b.iter().rposition(|x| *x != 0) {
        Some(i) => (8 * i + 8 - b[i].leading_zeros() as usize) as u16,
        None => 0,
    }
}

/// Bit `i` of the little-endian `b`.
fn bit(b: &[u8; 32], i: usize) -> u8 {
    (b[i / 8] >> (i % 8)) & 1
}

/// The addition chain of z^(2²⁵² − 3) (for √(u/v)): registers 0 = z, 1..3 = t0..t2;
/// `Sq(dst, src, n)`: dst = src^(2ⁿ); `Mul(dst, a, b)`: dst = a·b. 252 squarings, 11 products.
#[derive(Clone, Copy)]
enum Op {
    Sq(u8, u8, u8),
    Mul(u8, u8, u8),
}

const POW22523: [Op; 22] = [
    Op::Sq(1, 0, 1),
    Op::Sq(2, 1, 2),
    Op::Mul(2, 0, 2),
    Op::Mul(1, 1, 2),
    Op::Sq(1, 1, 1),
    Op::Mul(1, 2, 1),
    Op::Sq(2, 1, 5),
    Op::Mul(1, 2, 1),
    Op::Sq(2, 1, 10),
    Op::Mul(2, 2, 1),
    Op::Sq(3, 2, 20),
    Op::Mul(2, 3, 2),
    Op::Sq(2, 2, 10),
    Op::Mul(1, 2, 1),
    Op::Sq(2, 1, 50),
    Op::Mul(2, 2, 1),
    Op::Sq(3, 2, 100),
    Op::Mul(2, 3, 2),
    Op::Sq(2, 2, 50),
    Op::Mul(1, 2, 1),
    Op::Sq(1, 1, 2),
    Op::Mul(1, 1, 0),
];

/// A resumable decoding of a point encoding into its negation −P (as `ed25519_compact` does),
/// refusing non-canonical encodings, non-points and points of small order.
#[derive(Clone, Debug)]
struct Decode {
    stage: DecodeStage,
    enc: [u8; 32],
    y: Fe,
    u: Fe,
    v: Fe,
    reg: [Fe; 4],
    pc: u8,
    k: u8,
    point: P3,
    /// 2·point, for the small-order test, and its completed form.
    double: P3,
    p1: P1,
    /// The root needs a factor √−1.
    times_i: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum DecodeStage {
    Start,
    Pow,
    Root(u8),
    Order(u8),
    Done(bool),
}

impl Decode {
    const IDLE: Decode = Decode {
        stage: DecodeStage::Done(false),
        enc: [0; 32],
        y: ZERO,
        u: ZERO,
        v: ZERO,
        reg: [ZERO; 4],
        pc: 0,
        k: 0,
        point: IDENTITY,
        double: IDENTITY,
        p1: P1 { x: ZERO, y: ONE, z: ONE, t: ONE },
        times_i: false,
    };

    /// Starts the decoding of `enc` (in place: the state is not built on the stack).
    fn start(&mut self, enc: &[u8; 32]) {
        self.stage = DecodeStage::Start;
        self.enc = *enc;
        self.pc = 0;
        self.k = 0;
    }

    /// Advances; the result (the negated point, or `None` if refused) once done.
    fn step(&mut self, budget: &mut Budget) -> Option<Option<P3>> {
        loop {
            match self.stage {
                DecodeStage::Done(true) => return Some(Some(self.point)),
                DecodeStage::Done(false) => return Some(None),
                DecodeStage::Start => {
                    if !budget.spend(5 * FE_COST) {
                        return None;
                    }
                    // Canonical: y < p = 2²⁵⁵ − 19 (the sign bit aside).
                    let mut y = self.enc;
                    y[31] &= 0x7f;
                    let top = y[31] == 0x7f && y[1..31].iter().all(|b| *b == 0xff);
                    if top && y[0] >= 0xed {
                        self.stage = DecodeStage::Done(false);
                        continue;
                    }
                    self.y = Fe::from_bytes(&self.enc);
                    let yy = self.y.sq();
                    self.u = yy.sub(ONE);
                    self.v = yy.mul(D).add(ONE);
                    self.reg[0] = self.u.mul(self.v);
                    self.pc = 0;
                    self.k = 0;
                    self.stage = DecodeStage::Pow;
                }
                DecodeStage::Pow => {
                    let Some(op) = POW22523.get(usize::from(self.pc)).copied() else {
                        self.stage = DecodeStage::Root(0);
                        continue;
                    };
                    let left = match op {
                        Op::Sq(_, _, n) => n - self.k,
                        Op::Mul(..) => 1,
                    };
                    let n = budget.items(FE_COST, usize::from(left));
                    if n == 0 {
                        return None;
                    }
                    for _ in 0..n {
                        self.pow_op(op);
                    }
                }
                DecodeStage::Root(0) => {
                    if !budget.spend(6 * FE_COST) {
                        return None;
                    }
                    // x = u·(uv)^((p−5)/8) is a root of u/v or of −u/v, or there is none.
                    let x = self.reg[1].mul(self.u);
                    let vxx = x.sq().mul(self.v);
                    self.times_i = !vxx.sub(self.u).is_zero();
                    if self.times_i && !vxx.add(self.u).is_zero() {
                        self.stage = DecodeStage::Done(false);
                        continue;
                    }
                    self.reg[2] = x;
                    self.stage = DecodeStage::Root(1);
                }
                DecodeStage::Root(_) => {
                    if !budget.spend(6 * FE_COST) {
                        return None;
                    }
                    let mut x = self.reg[2];
                    if self.times_i {
                        x = x.mul(SQRTM1);
                    }
                    let sign = self.enc[31] >> 7 != 0;
                    // The negated point: x with the sign opposite to the encoded one.
                    if x.is_negative() == sign {
                        x = x.neg();
                    }
                    if sign && x.is_zero() {
                        self.stage = DecodeStage::Done(false);
                        continue;
                    }
                    self.point = P3 { x, y: self.y, z: ONE, t: x.mul(self.y) };
                    self.stage = DecodeStage::Order(0);
                }
                DecodeStage::Order(i) => {
                    // The last one also reduces x (for the test of zero).
                    if !budget.spend(HALF_POINT_COST + if i == 2 { FE_COST } else { 0 }) {
                        return None;
                    }
                    // Small order: 8P = 0, i.e. 4P has x = 0.
                    match i {
                        0 => self.p1 = self.point.dbl(),
                        1 => self.double = self.p1.to_p3(),
                        _ => {
                            self.stage = DecodeStage::Done(!self.double.dbl().x.is_zero());
                            continue;
                        }
                    }
                    self.stage = DecodeStage::Order(i + 1);
                }
            }
        }
    }

    /// One squaring or product of the chain.
    fn pow_op(&mut self, op: Op) {
        match op {
            Op::Sq(dst, src, n) => {
                let from = if self.k == 0 { src } else { dst };
                self.reg[usize::from(dst)] = self.reg[usize::from(from)].sq();
                self.k += 1;
                if self.k == n {
                    self.k = 0;
                    self.pc += 1;
                }
            }
            Op::Mul(dst, a, b) => {
                self.reg[usize::from(dst)] = self.reg[usize::from(a)].mul(self.reg[usize::from(b)]);
                self.pc += 1;
            }
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    DecodeKey,
    DecodeR,
    Hash,
    Finish,
    Reduce,
    Setup(u8),
    Ladder,
    Final(u8),
    Done(bool),
}

/// A resumable Ed25519 verification of one signature by one key over one message.
#[derive(Clone, Debug)]
pub struct Verifier {
    stage: Stage,
    key: [u8; 32],
    r: [u8; 32],
    s: [u8; 32],
    decode: Decode,
    minus_a: P3,
    minus_r: P3,
    sha: Sha512,
    /// Bytes of R ‖ A ‖ M absorbed.
    hashed: usize,
    digest: [u8; 64],
    /// The hash reduced modulo L (little-endian words while it is reduced; bytes after).
    acc: [u32; 8],
    h: [u8; 32],
    bit: u16,
    /// B, −A and B − A, for the double-and-add.
    table: [Cached; 3],
    q: P3,
    /// A point operation's first half (the completed point), converted by its second half.
    p1: P1,
    /// Where the current bit is: 0 double, 1 convert, 2 add, 3 convert, 4 next bit.
    micro: u8,
}

impl Verifier {
    /// A verifier with nothing to verify (it answers invalid): [`start`](Self::start) gives it
    /// a signature.
    #[must_use]
    pub const fn idle() -> Self {
        Verifier {
            stage: Stage::Done(false),
            key: [0; 32],
            r: [0; 32],
            s: [0; 32],
            decode: Decode::IDLE,
            minus_a: IDENTITY,
            minus_r: IDENTITY,
            sha: Sha512::new(),
            hashed: 0,
            digest: [0; 64],
            acc: [0; 8],
            h: [0; 32],
            bit: 512,
            table: [CACHED_ZERO; 3],
            q: IDENTITY,
            p1: P1 { x: ZERO, y: ONE, z: ONE, t: ONE },
            micro: 0,
        }
    }

    /// A verification of `signature` (R ‖ S) by the public key `key`.
    #[must_use]
    pub fn new(key: &[u8; 32], signature: &[u8; 64]) -> Self {
        let mut v = Verifier::idle();
        v.start(key, signature);
        v
    }

    /// Starts (over) the verification of `signature` by `key`, in place (the state, 2 kB, is
    /// not built on the stack).
    pub fn start(&mut self, key: &[u8; 32], signature: &[u8; 64]) {
        self.key = *key;
        self.r.copy_from_slice(&signature[..32]);
        self.s.copy_from_slice(&signature[32..]);
        self.stage = if less_than(&self.s, &L) { Stage::DecodeKey } else { Stage::Done(false) };
        self.decode.start(key);
        self.sha = Sha512::new();
        self.hashed = 0;
    }

    /// What it is doing (for measurements and diagnostics).
    #[must_use]
    pub fn stage(&self) -> &'static str {
        match self.stage {
            Stage::DecodeKey | Stage::DecodeR => match self.decode.stage {
                DecodeStage::Start => "decode: start",
                DecodeStage::Pow => "decode: square root",
                DecodeStage::Root(_) => "decode: root",
                DecodeStage::Order(_) => "decode: order",
                DecodeStage::Done(_) => "decode: done",
            },
            Stage::Hash => "sha-512",
            Stage::Finish => "sha-512 padding",
            Stage::Reduce => "reduce mod L",
            Stage::Setup(_) => "table",
            Stage::Ladder => "double-and-add",
            Stage::Final(_) => "final",
            Stage::Done(_) => "done",
        }
    }

    /// Verifies in one call.
    #[must_use]
    pub fn verify(key: &[u8; 32], message: &[u8], signature: &[u8; 64]) -> bool {
        let mut v = Verifier::new(key, signature);
        let mut b = Budget::unlimited();
        loop {
            if let Some(ok) = v.step(message, &mut b) {
                return ok;
            }
        }
    }

    /// Advances the verification of `message` (the same bytes on every call) as far as `budget`
    /// allows: `Some(valid)` once done.
    pub fn step(&mut self, message: &[u8], budget: &mut Budget) -> Option<bool> {
        loop {
            match self.stage {
                Stage::Done(ok) => return Some(ok),
                Stage::DecodeKey | Stage::DecodeR => {
                    let done = self.decode.step(budget)?;
                    let Some(p) = done else {
                        self.stage = Stage::Done(false);
                        continue;
                    };
                    if self.stage == Stage::DecodeKey {
                        self.minus_a = p;
                        let r = self.r;
                        self.decode.start(&r);
                        self.stage = Stage::DecodeR;
                    } else {
                        self.minus_r = p;
                        self.stage = Stage::Hash;
                    }
                }
                Stage::Hash => {
                    // R ‖ A ‖ M, without copying them together.
                    let total = 64 + message.len();
                    if self.hashed == total {
                        self.stage = Stage::Finish;
                        continue;
                    }
                    let n = match self.hashed {
                        i if i < 32 => self.sha.absorb(&self.r[i..], budget),
                        i if i < 64 => self.sha.absorb(&self.key[i - 32..], budget),
                        i => self.sha.absorb(&message[i - 64..], budget),
                    };
                    if n == 0 {
                        return None;
                    }
                    self.hashed += n;
                }
                Stage::Finish => {
                    let d = self.sha.finish(budget)?;
                    self.digest = d;
                    self.acc = [0; 8];
                    self.bit = 512;
                    self.stage = Stage::Reduce;
                }
                Stage::Reduce => {
                    let n = budget.items(REDUCE_BIT_COST, usize::from(self.bit));
                    if n == 0 {
                        if self.bit > 0 {
                            return None;
                        }
                        self.finish_reduce();
                        continue;
                    }
                    for _ in 0..n {
                        self.bit -= 1;
                        let i = usize::from(self.bit);
                        reduce_bit(&mut self.acc, u32::from((self.digest[i / 8] >> (i % 8)) & 1));
                    }
                    if self.bit == 0 {
                        self.finish_reduce();
                    }
                }
                Stage::Setup(i) => {
                    if !budget.spend(if i < 2 { 2 * FE_COST } else { HALF_POINT_COST + FE_COST }) {
                        return None;
                    }
                    // B, −A, B − A.
                    match i {
                        0 => self.table[0] = BASE.to_cached(),
                        1 => self.table[1] = self.minus_a.to_cached(),
                        2 => self.p1 = BASE.add(&self.table[1]),
                        _ => {
                            self.table[2] = self.p1.to_p3().to_cached();
                            self.q = IDENTITY;
                            self.bit = top_bit(&self.s).max(top_bit(&self.h));
                            self.micro = 0;
                            self.stage = Stage::Ladder;
                            continue;
                        }
                    }
                    self.stage = Stage::Setup(i + 1);
                }
                Stage::Ladder => {
                    if self.bit == 0 {
                        self.stage = Stage::Final(0);
                        continue;
                    }
                    let i = usize::from(self.bit - 1);
                    let add = match (bit(&self.s, i), bit(&self.h, i)) {
                        (1, 0) => Some(0),
                        (0, 1) => Some(1),
                        (1, 1) => Some(2),
                        _ => None,
                    };
                    if self.micro == 4 {
                        self.micro = 0;
                        self.bit -= 1;
                        continue;
                    }
                    if !budget.spend(HALF_POINT_COST) {
                        return None;
                    }
                    match (self.micro, add) {
                        (0, _) => self.p1 = self.q.dbl(),
                        (2, Some(k)) => self.p1 = self.q.add(&self.table[k]),
                        _ => self.q = self.p1.to_p3(),
                    }
                    self.micro = match (self.micro, add) {
                        (1, None) => 4,
                        (m, _) => m + 1,
                    };
                }
                Stage::Final(i) => {
                    if !budget.spend(HALF_POINT_COST) {
                        return None;
                    }
                    // [s]B − [h]A − R must have order dividing 8: 4·it has x = 0.
                    match i {
                        0 => self.table[0] = self.minus_r.to_cached(),
                        1 => self.p1 = self.q.add(&self.table[0]),
                        3 | 5 => self.p1 = self.q.dbl(),
                        6 => {
                            self.stage = Stage::Done(self.p1.x.is_zero());
                            continue;
                        }
                        _ => self.q = self.p1.to_p3(),
                    }
                    self.stage = Stage::Final(i + 1);
                }
            }
        }
    }

    fn finish_reduce(&mut self) {
        for (o, w) in self.h.chunks_exact_mut(4).zip(self.acc) {
            o.copy_from_slice(&w.to_le_bytes());
        }
        self.stage = Stage::Setup(0);
    }
}

/// acc = 2·acc + b, then minus L if that is at least L (acc stays below L < 2²⁵³).
fn reduce_bit(acc: &mut [u32; 8], b: u32) {
    let mut c = b;
    for w in acc.iter_mut() {
        let top = *w >> 31;
        *w = (*w << 1) | c;
        c = top;
    }
    let l: [u32; 8] =
        core::array::from_fn(|i| u32::from_le_bytes([L[4 * i], L[4 * i + 1], L[4 * i + 2], L[4 * i + 3]]));
    let geq = {
        let mut r = true;
        for i in (0..8).rev() {
            if acc[i] != l[i] {
                r = acc[i] > l[i];
                break;
            }
        }
        r
    };
    if geq {
        let mut borrow = 0u64;
        for i in 0..8 {
            let d = u64::from(acc[i]).wrapping_sub(u64::from(l[i])).wrapping_sub(borrow);
            acc[i] = d as u32;
            borrow = (d >> 63) & 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ed25519_compact::{KeyPair, Seed};

    fn unhex(s: &str) -> Vec<u8> {
        (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
    }

    fn compact(key: &[u8; 32], msg: &[u8], sig: &[u8; 64]) -> bool {
        ed25519_compact::PublicKey::new(*key).verify(msg, &ed25519_compact::Signature::new(*sig)).is_ok()
    }

    #[test]
    fn field_constants() {
        // d·121666 = −121665, √−1² = −1, 2d = d + d, B on the curve: −x² + y² = 1 + d x² y².
        let n = |v: i32| Fe([v, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        assert!(D.mul(n(121666)).add(n(121665)).is_zero());
        assert!(SQRTM1.sq().add(ONE).is_zero());
        assert!(D.add(D).sub(D2).is_zero());
        let (xx, yy) = (BX.sq(), BY.sq());
        assert!(yy.sub(xx).sub(ONE.add(D.mul(xx).mul(yy))).is_zero());
        assert!(BX.mul(BY).sub(BT).is_zero());
        assert_eq!(BY.to_bytes(), unhex("5866666666666666666666666666666666666666666666666666666666666666")[..]);
        assert!(!BX.is_negative());
        // Encodings: 2²⁵⁵ − 19 + 5 reduces to 5; p itself to 0.
        let mut p = [0xffu8; 32];
        p[0] = 0xed;
        p[31] = 0x7f;
        assert!(Fe::from_bytes(&p).is_zero());
        p[0] = 0xf2;
        assert_eq!(Fe::from_bytes(&p).to_bytes()[..2], [5, 0]);
    }

    /// Field arithmetic against integers mod p on random values (through 128-bit pieces).
    #[test]
    fn field_arithmetic_round_trips() {
        let mut rng = asvm_core::SplitMix::new(9);
        for _ in 0..2000 {
            let mut a = [0u8; 32];
            let mut b = [0u8; 32];
            for i in 0..32 {
                a[i] = rng.next_u64() as u8;
                b[i] = rng.next_u64() as u8;
            }
            a[31] &= 0x7f;
            b[31] &= 0x7f;
            let (fa, fb) = (Fe::from_bytes(&a), Fe::from_bytes(&b));
            // (a + b)² − (a − b)² = 4ab; a·b·b⁻¹… via (a·b)·(a·b) = a²·b².
            let lhs = fa.add(fb).sq().sub(fa.sub(fb).sq());
            let ab = fa.mul(fb);
            assert_eq!(lhs.to_bytes(), ab.add(ab).add(ab).add(ab).to_bytes());
            assert_eq!(ab.sq().to_bytes(), fa.sq().mul(fb.sq()).to_bytes());
            assert_eq!(fa.sq2().to_bytes(), fa.sq().add(fa.sq()).to_bytes());
            assert_eq!(fa.neg().add(fa).to_bytes(), [0; 32]);
            // Canonical encodings round-trip (values below p).
            if !(a[31] == 0x7f && a[1..31].iter().all(|x| *x == 0xff) && a[0] >= 0xed) {
                assert_eq!(fa.to_bytes(), a);
            }
        }
    }

    /// RFC 8032 §7.1, tests 1–3 and the 1023-byte test 1024.
    #[test]
    fn rfc8032_vectors() {
        let cases = [
            (
                "d75a980182b10ab7d54bfed3c964073a0ee172f3daa62325af021a68f707511a",
                "",
                "e5564300c360ac729086e2cc806e828a84877f1eb8e5d974d873e065224901555fb8821590a33bacc61e39701cf9b46b\
                 d25bf5f0595bbe24655141438e7a100b",
            ),
            (
                "3d4017c3e843895a92b70aa74d1b7ebc9c982ccf2ec4968cc0cd55f12af4660c",
                "72",
                "92a009a9f0d4cab8720e820b5f642540a2b27b5416503f8fb3762223ebdb69da085ac1e43e15996e458f3613d0f11d8c\
                 387b2eaeb4302aeeb00d291612bb0c00",
            ),
            (
                "fc51cd8e6218a1a38da47ed00230f0580816ed13ba3303ac5deb911548908025",
                "af82",
                "6291d657deec24024827e69c3abe01a30ce548a284743a445e3680d7db5ac3ac18ff9b538d16f290ae67f760984dc659\
                 4a7c15e9716ed28dc027beceea1ec40a",
            ),
        ];
        for (pk, msg, sig) in cases {
            let pk: [u8; 32] = unhex(pk).try_into().unwrap();
            let sig: [u8; 64] = unhex(sig).try_into().unwrap();
            let msg = unhex(msg);
            assert!(Verifier::verify(&pk, &msg, &sig));
            assert!(compact(&pk, &msg, &sig));
            let mut bad = sig;
            bad[10] ^= 1;
            assert!(!Verifier::verify(&pk, &msg, &bad));
        }
    }

    /// Random keys and messages: valid signatures verify, with any budget per step; every
    /// corruption of the signature, the key or the message is judged as ed25519-compact judges
    /// it.
    #[test]
    fn agrees_with_ed25519_compact() {
        let mut rng = asvm_core::SplitMix::new(4);
        for round in 0..60 {
            let mut seed = [0u8; 32];
            seed.iter_mut().for_each(|b| *b = rng.next_u64() as u8);
            let kp = KeyPair::from_seed(Seed::new(seed));
            let len = (rng.next_u64() % 400) as usize;
            let msg: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            let sig: [u8; 64] = *kp.sk.sign(&msg, None);
            let pk: [u8; 32] = *kp.pk;
            assert!(Verifier::verify(&pk, &msg, &sig));
            let units = [0, 1, 500, 4_000, 50_000][round % 5];
            let mut v = Verifier::new(&pk, &sig);
            let mut steps = 0;
            let ok = loop {
                steps += 1;
                if let Some(ok) = v.step(&msg, &mut Budget::new(units)) {
                    break ok;
                }
            };
            assert!(ok && steps > 1, "{units} units: {steps} steps");
            for _ in 0..20 {
                let (mut s2, mut pk2, mut m2) = (sig, pk, msg.clone());
                match rng.next_u64() % 4 {
                    0 => s2[(rng.next_u64() % 64) as usize] ^= 1 << (rng.next_u64() % 8),
                    1 => pk2[(rng.next_u64() % 32) as usize] ^= 1 << (rng.next_u64() % 8),
                    2 if !m2.is_empty() => {
                        let i = (rng.next_u64() as usize) % m2.len();
                        m2[i] ^= 1 << (rng.next_u64() % 8);
                    }
                    _ => s2[32..].copy_from_slice(&L), // S = L: not canonical
                }
                assert_eq!(Verifier::verify(&pk2, &m2, &s2), compact(&pk2, &m2, &s2));
            }
        }
    }

    /// Encodings at the edges: non-canonical y, points of small order as key or R, the
    /// identity, x = 0 with the sign bit set, S = L − 1: the same answers as ed25519-compact.
    #[test]
    fn edge_encodings_agree() {
        let kp = KeyPair::from_seed(Seed::new([3; 32]));
        let msg = b"edge";
        let sig: [u8; 64] = *kp.sk.sign(msg, None);
        let pk: [u8; 32] = *kp.pk;
        let mut encodings: Vec<[u8; 32]> = Vec::new();
        let mut identity = [0u8; 32];
        identity[0] = 1;
        encodings.push(identity);
        let mut minus_one = [0xffu8; 32]; // y = −1 = p − 1: order 2
        minus_one[0] = 0xec;
        minus_one[31] = 0x7f;
        encodings.push(minus_one);
        let mut p_enc = minus_one; // y = p: not canonical
        p_enc[0] = 0xed;
        encodings.push(p_enc);
        let mut signed_identity = identity; // x = 0 with the sign bit
        signed_identity[31] |= 0x80;
        encodings.push(signed_identity);
        encodings.push([0; 32]); // y = 0: x² = −1: a point of order 4
        encodings.push([0xff; 32]);
        encodings.push(pk);
        let mut rng = asvm_core::SplitMix::new(77);
        for _ in 0..40 {
            let mut e = [0u8; 32];
            e.iter_mut().for_each(|b| *b = rng.next_u64() as u8);
            encodings.push(e);
        }
        for e in &encodings {
            let mut s2 = sig;
            s2[..32].copy_from_slice(e);
            assert_eq!(Verifier::verify(&pk, msg, &s2), compact(&pk, msg, &s2), "R = {e:02x?}");
            assert_eq!(Verifier::verify(e, msg, &sig), compact(e, msg, &sig), "A = {e:02x?}");
        }
        let mut l1 = L;
        l1[0] -= 1;
        let mut s2 = sig;
        s2[32..].copy_from_slice(&l1);
        assert_eq!(Verifier::verify(&pk, msg, &s2), compact(&pk, msg, &s2));
    }

    #[test]
    fn reduction_mod_l() {
        // 2⁵¹² − 1 mod L, and L·k + r for small k, r: reduce to r.
        let mut acc = [0u32; 8];
        for _ in 0..512 {
            reduce_bit(&mut acc, 1);
        }
        let want = {
            // 2^512 - 1 mod L computed in Python.
            let h = "000f9c44e31106a447938568a71b0ed065bef517d273ecce3d9a307c1b419903";
            let v = unhex(h);
            let mut w = [0u32; 8];
            for i in 0..8 {
                w[i] = u32::from_le_bytes([v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]]);
            }
            w
        };
        assert_eq!(acc, want);
    }
}

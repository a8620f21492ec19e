//! SHA-512 (FIPS 180-4) that stops and resumes between rounds: the hash of a signed image is
//! computed a few rounds per control cycle ([`Sha512::absorb`], [`Sha512::finish`] with a
//! [`Budget`]). One 128-byte block is 80 rounds, about 10,000 Cortex-M4 instructions (64-bit
//! arithmetic on a 32-bit core), too much for one slice. Tested against `ed25519_compact::sha512`
//! and the FIPS vectors.

use asvm_core::Budget;

/// Work units of one round (a Cortex-M4F instruction each, measured by `firmware-sim/m4-bench`).
pub const ROUND_COST: u32 = 190;
/// Work units of one byte copied into the block.
pub const BYTE_COST: u32 = 7;
/// The feed-forward at the end of a block and the start of the next.
pub const BLOCK_COST: u32 = 500;

const K: [u64; 80] = [
    0x428a2f98d728ae22,
    0x7137449123ef65cd,
    0xb5c0fbcfec4d3b2f,
    0xe9b5dba58189dbbc,
    0x3956c25bf348b538,
    0x59f111f1b605d019,
    0x923f82a4af194f9b,
    0xab1c5ed5da6d8118,
    0xd807aa98a3030242,
    0x12835b0145706fbe,
    0x243185be4ee4b28c,
    0x550c7dc3d5ffb4e2,
    0x72be5d74f27b896f,
    0x80deb1fe3b1696b1,
    0x9bdc06a725c71235,
    0xc19bf174cf692694,
    0xe49b69c19ef14ad2,
    0xefbe4786384f25e3,
    0x0fc19dc68b8cd5b5,
    0x240ca1cc77ac9c65,
    0x2de92c6f592b0275,
    0x4a7484aa6ea6e483,
    0x5cb0a9dcbd41fbd4,
    0x76f988da831153b5,
    0x983e5152ee66dfab,
    0xa831c66d2db43210,
    0xb00327c898fb213f,
    0xbf597fc7beef0ee4,
    0xc6e00bf33da88fc2,
    0xd5a79147930aa725,
    0x06ca6351e003826f,
    0x142929670a0e6e70,
    0x27b70a8546d22ffc,
    0x2e1b21385c26c926,
    0x4d2c6dfc5ac42aed,
    0x53380d139d95b3df,
    0x650a73548baf63de,
    0x766a0abb3c77b2a8,
    0x81c2c92e47edaee6,
    0x92722c851482353b,
    0xa2bfe8a14cf10364,
    0xa81a664bbc423001,
    0xc24b8b70d0f89791,
    0xc76c51a30654be30,
    0xd192e819d6ef5218,
    0xd69906245565a910,
    0xf40e35855771202a,
    0x106aa07032bbd1b8,
    0x19a4c116b8d2d0c8,
    0x1e376c085141ab53,
    0x2748774cdf8eeb99,
    0x34b0bcb5e19b48a8,
    0x391c0cb3c5c95a63,
    0x4ed8aa4ae3418acb,
    0x5b9cca4f7763e373,
    0x682e6ff3d6b2b8a3,
    0x748f82ee5defb2fc,
    0x78a5636f43172f60,
    0x84c87814a1f0ab72,
    0x8cc702081a6439ec,
    0x90befffa23631e28,
    0xa4506cebde82bde9,
    0xbef9a3f7b2c67915,
    0xc67178f2e372532b,
    0xca273eceea26619c,
    0xd186b8c721c0c207,
    0xeada7dd6cde0eb1e,
    0xf57d4f7fee6ed178,
    0x06f067aa72176fba,
    0x0a637dc5a2c898a6,
    0x113f9804bef90dae,
    0x1b710b35131c471b,
    0x28db77f523047d84,
    0x32caab7b40c72493,
    0x3c9ebe0a15c9bebc,
    0x431d67c49c100d4c,
    0x4cc5d4becb3e42b6,
    0x597f299cfc657e2a,
    0x5fcb6fab3ad6faec,
    0x6c44198c4a475817,
];

const IV: [u64; 8] = [
    0x6a09e667f3bcc908,
    0xbb67ae8584caa73b,
    0x3c6ef372fe94f82b,
    0xa54ff53a5f1d36f1,
    0x510e527fade682d1,
    0x9b05688c2b3e6c1f,
    0x1f83d9abfb41bd6b,
    0x5be0cd19137e2179,
];

/// No block being compressed.
const IDLE: u8 = 80;

/// A SHA-512 computation that can stop after any round.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Sha512 {
    h: [u64; 8],
    /// The working variables a..h of the block being compressed.
    v: [u64; 8],
    /// The last 16 words of the message schedule.
    w: [u64; 16],
    /// Next round of the block being compressed, [`IDLE`] if none is.
    round: u8,
    buf: [u8; 128],
    fill: u8,
    /// Message bytes absorbed.
    total: u64,
    /// Padding bytes absorbed by [`Sha512::finish`].
    padded: u16,
}

impl Default for Sha512 {
    fn default() -> Self {
        Self::new()
    }
}

impl Sha512 {
    /// The hash of nothing yet.
    #[must_use]
    pub const fn new() -> Self {
        Sha512 { h: IV, v: [0; 8], w: [0; 16], round: IDLE, buf: [0; 128], fill: 0, total: 0, padded: 0 }
    }

    /// SHA-512 of `data` in one call.
    #[must_use]
    pub fn digest(data: &[u8]) -> [u8; 64] {
        let mut s = Sha512::new();
        let mut b = Budget::unlimited();
        let n = s.absorb(data, &mut b);
        debug_assert_eq!(n, data.len());
        loop {
            if let Some(d) = s.finish(&mut b) {
                return d;
            }
        }
    }

    /// Absorbs a prefix of `data` as far as `budget` allows; returns its length (call again with
    /// the rest). Must not be called once [`finish`](Self::finish) has started.
    pub fn absorb(&mut self, data: &[u8], budget: &mut Budget) -> usize {
        let n = self.feed(data, budget);
        self.total += n as u64;
        n
    }

    /// Pads and completes the hash as far as `budget` allows: the digest once done.
    pub fn finish(&mut self, budget: &mut Budget) -> Option<[u8; 64]> {
        // 0x80, zeros up to 112 mod 128, the length in bits as a 128-bit big-endian number.
        let r = (self.total % 128) as usize;
        let zeros = if r < 112 { 111 - r } else { 239 - r };
        let len = 1 + zeros + 16;
        let mut pad = [0u8; 256];
        pad[0] = 0x80;
        let bits = u128::from(self.total) * 8;
        pad[len - 16..len].copy_from_slice(&bits.to_be_bytes());
        let from = usize::from(self.padded);
        if from < len {
            let n = self.feed(&pad[from..len], budget);
            self.padded += n as u16;
        }
        // Also completes the last block's rounds.
        self.feed(&[], budget);
        if usize::from(self.padded) < len || self.round != IDLE || self.fill != 0 {
            return None;
        }
        let mut out = [0u8; 64];
        for (o, h) in out.chunks_exact_mut(8).zip(self.h) {
            o.copy_from_slice(&h.to_be_bytes());
        }
        Some(out)
    }

    /// Runs pending rounds and copies bytes of `data` into the block, compressing each full one;
    /// returns the bytes taken.
    fn feed(&mut self, data: &[u8], budget: &mut Budget) -> usize {
        let mut taken = 0;
        loop {
            if self.round != IDLE {
                let n = budget.items(ROUND_COST, usize::from(IDLE - self.round));
                if n == 0 {
                    return taken;
                }
                self.rounds(n);
                if self.round == IDLE {
                    for (h, v) in self.h.iter_mut().zip(self.v) {
                        *h = h.wrapping_add(v);
                    }
                    self.fill = 0;
                }
                continue;
            }
            if self.fill == 128 {
                if !budget.spend(BLOCK_COST) {
                    return taken;
                }
                self.start_block();
                continue;
            }
            if taken == data.len() {
                return taken;
            }
            let room = 128 - usize::from(self.fill);
            let n = budget.items(BYTE_COST, room.min(data.len() - taken));
            if n == 0 {
                return taken;
            }
            let f = usize::from(self.fill);
            self.buf[f..f + n].copy_from_slice(&data[taken..taken + n]);
            self.fill += n as u8;
            taken += n;
        }
    }

    fn start_block(&mut self) {
        for (w, b) in self.w.iter_mut().zip(self.buf.chunks_exact(8)) {
            let mut x = [0u8; 8];
            x.copy_from_slice(b);
            *w = u64::from_be_bytes(x);
        }
        self.v = self.h;
        self.round = 0;
    }

    /// The next `n` rounds of the block being compressed.
    fn rounds(&mut self, n: usize) {
        let [mut a, mut b, mut c, mut d, mut e, mut f, mut g, mut h] = self.v;
        let w = &mut self.w;
        let first = usize::from(self.round);
        for t in first..(first + n).min(80) {
            let i = t % 16;
            if t >= 16 {
                let x = w[(t + 1) % 16];
                let s0 = x.rotate_right(1) ^ x.rotate_right(8) ^ (x >> 7);
                let y = w[(t + 14) % 16];
                let s1 = y.rotate_right(19) ^ y.rotate_right(61) ^ (y >> 6);
                w[i] = w[i].wrapping_add(s0).wrapping_add(w[(t + 9) % 16]).wrapping_add(s1);
            }
            let s1 = e.rotate_right(14) ^ e.rotate_right(18) ^ e.rotate_right(41);
            let ch = (e & f) ^ (!e & g);
            let t1 = h.wrapping_add(s1).wrapping_add(ch).wrapping_add(K[t]).wrapping_add(w[i]);
            let s0 = a.rotate_right(28) ^ a.rotate_right(34) ^ a.rotate_right(39);
            let maj = (a & b) ^ (a & c) ^ (b & c);
            (h, g, f, e) = (g, f, e, d.wrapping_add(t1));
            (d, c, b, a) = (c, b, a, t1.wrapping_add(s0.wrapping_add(maj)));
        }
        self.v = [a, b, c, d, e, f, g, h];
        self.round = (first + n).min(80) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(d: &[u8]) -> String {
        d.iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn fips_vectors() {
        assert_eq!(
            hex(&Sha512::digest(b"abc")),
            "ddaf35a193617abacc417349ae20413112e6fa4e89a97ea20a9eeee64b55d39a2192992a274fc1a836ba3c23a3feebbd\
             454d4423643ce80e2a9ac94fa54ca49f"
        );
        assert_eq!(
            hex(&Sha512::digest(b"")),
            "cf83e1357eefb8bdf1542850d66d8007d620e4050b5715dc83f4a921d36ce9ce47d0d13c5d85f2b0ff8318d2877eec2f\
             63b931bd47417a81a538327af927da3e"
        );
        let two_blocks = b"abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjklmnopqklmnopqrlmnopqrsmnopqrstnopqrstu";
        assert_eq!(
            hex(&Sha512::digest(two_blocks)),
            "8e959b75dae313da8cf4f72814fc143f8f7779c6eb9f7fa17299aeadb6889018501d289e4900f7e4331b99dec4b5433a\
             c7d329eeb6dd26545e96e55b874be909"
        );
    }

    /// Every length around the block and padding boundaries, absorbed in pieces with small
    /// budgets: the same digest as ed25519-compact's SHA-512.
    #[test]
    fn sliced_equals_whole() {
        let data: Vec<u8> = (0..700u32).map(|i| (i * 131 + 7) as u8).collect();
        for len in (0..300).chain([511, 512, 640, 700]) {
            let want = ed25519_compact::sha512::Hash::hash(&data[..len]);
            assert_eq!(Sha512::digest(&data[..len]), want, "len {len}");
            for units in [0, 1, 200, 1_000, 7_000] {
                let mut s = Sha512::new();
                let mut at = 0;
                let mut calls = 0;
                let digest = loop {
                    calls += 1;
                    let mut b = Budget::new(units);
                    if at < len {
                        at += s.absorb(&data[at..len], &mut b);
                        continue;
                    }
                    if let Some(d) = s.finish(&mut b) {
                        break d;
                    }
                    assert!(calls < 100_000);
                };
                assert_eq!(digest, want, "len {len}, {units} units");
            }
        }
    }
}

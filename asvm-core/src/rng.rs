//! SplitMix64 (Steele, Lea & Flood 2014; Vigna's `splitmix64.c`), the workspace's one seeded
//! generator: k-means++ seeding in the trainer, the examples' and the plant simulation's random
//! starts, the CAN fault injector's seed mixing, and the tests' random cases.
//!
//! Tiny, seedable, every seed (0 included) gives a full-period stream, good enough for
//! simulations and tests; not cryptographic. `no_std`, allocation-free; the floating-point helpers
//! use `libm`, so a seed gives the same numbers on every target.

/// The golden-ratio increment of the SplitMix64 state.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// One SplitMix64 step: advances `state` and returns the next output. The whole generator; a
/// caller that keeps its own `u64` state (a test's helper, a one-shot seed mix) calls this.
#[must_use]
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(GAMMA);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A SplitMix64 generator; the field is its state (the seed before the first draw).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The generator seeded with `seed`.
    #[must_use]
    pub const fn new(seed: u64) -> Self {
        SplitMix(seed)
    }

    /// Next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        splitmix64(&mut self.0)
    }

    /// Uniform in `[0, 1)`: the top 53 bits of [`SplitMix::next_u64`] over 2⁵³.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform index in `0..n` (`n > 0`; 0 for `n = 0`), from one [`SplitMix::uniform`].
    pub fn below(&mut self, n: usize) -> usize {
        ((self.uniform() * n as f64) as usize).min(n.saturating_sub(1))
    }

    /// Standard normal (Box–Muller, from two [`SplitMix::uniform`]s).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        libm::sqrt(-2.0 * libm::log(u)) * libm::cos(2.0 * core::f64::consts::PI * v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference outputs of Vigna's `splitmix64.c` (seed 1234567 is the reference sequence of
    /// the Java `SplittableRandom` tests; seed 0 gives 0xE220A8397B1DCDAF first).
    #[test]
    fn reference_sequences() {
        let mut g = SplitMix::new(0);
        assert_eq!(
            [g.next_u64(), g.next_u64(), g.next_u64()],
            [16_294_208_416_658_607_535, 7_960_286_522_194_355_700, 487_617_019_471_545_679]
        );
        let mut g = SplitMix(1_234_567);
        let first: [u64; 5] = core::array::from_fn(|_| g.next_u64());
        assert_eq!(
            first,
            [
                6_457_827_717_110_365_317,
                3_203_168_211_198_807_973,
                9_817_491_932_198_370_423,
                4_593_380_528_125_082_431,
                16_408_922_859_458_223_821
            ]
        );
        let mut s = 1_234_567u64;
        assert_eq!(splitmix64(&mut s), 6_457_827_717_110_365_317);
        assert_eq!(s, 1_234_567u64.wrapping_add(GAMMA));
    }

    #[test]
    fn floats_are_in_range_and_reproducible() {
        let mut a = SplitMix(7);
        let mut b = SplitMix(7);
        let mut sum = 0.0;
        for _ in 0..10_000 {
            let u = a.uniform();
            assert_eq!(u, b.uniform());
            assert!((0.0..1.0).contains(&u));
            sum += u;
            let k = a.below(5);
            assert_eq!(k, b.below(5));
            assert!(k < 5);
            let z = a.normal();
            assert_eq!(z.to_bits(), b.normal().to_bits());
            assert!(z.is_finite());
        }
        assert!((sum / 10_000.0 - 0.5).abs() < 0.02, "mean {}", sum / 10_000.0);
        // uniform is exactly the top 53 bits
        let mut g = SplitMix(0);
        assert_eq!(g.uniform(), (16_294_208_416_658_607_535u64 >> 11) as f64 / 9_007_199_254_740_992.0);
        assert_eq!(SplitMix(3).below(0), 0);
    }
}

//! A seeded, deterministic fault injector around any [`CanBus`] (after smoltcp's
//! `phy::FaultInjector`): drop transmitted or received frames, flip a data bit of received
//! frames, or refuse transmits with ENOBUFS, each with a probability in parts per million.
//!
//! Bit flips model a frame whose contents are wrong although the CAN layer delivered it (a faulty
//! sender, or a test of the parsers); the bus's own CRC would catch real line errors. The same
//! seed gives the same faults, so a failing lock-step test can be replayed.

use asvm_firmware::can::frame::CanFrame;
use asvm_firmware::can::transport::{BusError, CanBus};

/// Probabilities in parts per million (0 = never, 1_000_000 = always).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultConfig {
    /// Transmitted frames silently lost (`transmit` still returns `Ok`).
    pub drop_tx_ppm: u32,
    /// Transmits refused with [`BusError::NoBuffers`].
    pub enobufs_tx_ppm: u32,
    /// Received frames silently lost.
    pub drop_rx_ppm: u32,
    /// Received frames with one data bit flipped.
    pub corrupt_rx_ppm: u32,
}

/// What the injector has done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// Transmitted frames dropped.
    pub tx_dropped: u64,
    /// Transmits refused with ENOBUFS.
    pub tx_refused: u64,
    /// Received frames dropped.
    pub rx_dropped: u64,
    /// Received frames corrupted.
    pub rx_corrupted: u64,
}

/// A [`CanBus`] wrapper that injects faults.
#[derive(Debug)]
pub struct FaultInjector<B> {
    inner: B,
    state: u64,
    config: FaultConfig,
    stats: FaultStats,
}

impl<B: CanBus> FaultInjector<B> {
    /// Wrap `inner`; `seed` fixes the sequence of faults.
    pub fn new(inner: B, seed: u64, config: FaultConfig) -> Self {
        // splitmix64 of the seed, so that seeds 0, 1, 2 give unrelated streams (and never state 0)
        let z = asvm_core::rng::SplitMix(seed).next_u64();
        FaultInjector { inner, state: z | 1, config, stats: FaultStats::default() }
    }

    /// Change the probabilities (e.g. to start or stop faults mid-test).
    pub fn set_config(&mut self, config: FaultConfig) {
        self.config = config;
    }

    /// What has been injected so far.
    pub fn stats(&self) -> FaultStats {
        self.stats
    }

    /// The wrapped interface.
    pub fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }

    /// Unwrap.
    pub fn into_inner(self) -> B {
        self.inner
    }

    fn next(&mut self) -> u64 {
        // xorshift64*
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn roll(&mut self, ppm: u32) -> bool {
        ppm > 0 && (self.next() % 1_000_000) < u64::from(ppm)
    }
}

impl<B: CanBus> CanBus for FaultInjector<B> {
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        if self.roll(self.config.enobufs_tx_ppm) {
            self.stats.tx_refused += 1;
            return Err(BusError::NoBuffers);
        }
        if self.roll(self.config.drop_tx_ppm) {
            self.stats.tx_dropped += 1;
            return Ok(());
        }
        self.inner.transmit(frame)
    }

    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        loop {
            let Some(mut frame) = self.inner.receive()? else {
                return Ok(None);
            };
            if self.roll(self.config.drop_rx_ppm) {
                self.stats.rx_dropped += 1;
                continue;
            }
            if !frame.is_empty() && self.roll(self.config.corrupt_rx_ppm) {
                let bit = (self.next() % (frame.len() as u64 * 8)) as usize;
                frame.flip_bit(bit);
                self.stats.rx_corrupted += 1;
            }
            return Ok(Some(frame));
        }
    }
}

//! CAN FD bit timing of both buses (`docs/can-protocol.md` §1: 1 Mbit/s nominal, 5 Mbit/s data,
//! bit-rate switching) at the FDCAN kernel clock of 85 MHz (PLL Q: 24 MHz HSE / 6 × 85 / 4).
//!
//! Both phases use prescaler 1 (one time quantum = one clock: CiA 601-3 asks for the same
//! prescaler in both phases, and the transceiver delay compensation needs DBRP ≤ 2). Nominal:
//! 85 tq, sample point 80%; data: 17 tq, sample point 76.5%. The secondary sample point for the
//! transceiver delay compensation sits at the data phase's sample point (TDCO = 1 + DTSEG1 tq),
//! measured from the transmitter's own delayed edge.

/// FDCAN kernel clock (Hz).
pub const FDCAN_CLOCK_HZ: u32 = 85_000_000;

/// One phase's bit timing, in time quanta (the register fields are these minus one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BitTiming {
    /// Clock prescaler (tq = prescaler / clock).
    pub prescaler: u16,
    /// Propagation + phase 1 segment.
    pub seg1: u8,
    /// Phase 2 segment.
    pub seg2: u8,
    /// Synchronisation jump width.
    pub sjw: u8,
}

impl BitTiming {
    /// Time quanta per bit (the sync segment and both segments).
    #[must_use]
    pub const fn quanta(&self) -> u32 {
        1 + self.seg1 as u32 + self.seg2 as u32
    }

    /// The bit rate (bit/s) at `clock_hz`.
    #[must_use]
    pub const fn bit_rate(&self, clock_hz: u32) -> u32 {
        clock_hz / (self.prescaler as u32 * self.quanta())
    }

    /// Sample point in per mille of the bit.
    #[must_use]
    pub const fn sample_point_permille(&self) -> u32 {
        (1 + self.seg1 as u32) * 1000 / self.quanta()
    }
}

/// Arbitration phase: 1 Mbit/s.
pub const NOMINAL: BitTiming = BitTiming { prescaler: 1, seg1: 67, seg2: 17, sjw: 17 };
/// Data phase: 5 Mbit/s.
pub const DATA: BitTiming = BitTiming { prescaler: 1, seg1: 12, seg2: 4, sjw: 4 };
/// Transceiver delay compensation offset (TDCR.TDCO, in minimum time quanta = clocks).
pub const TDC_OFFSET: u8 = (DATA.prescaler as u8) * (1 + DATA.seg1);

// The delay compensation needs DBRP ≤ 2; TDCO is a 7-bit field.
const _: () = assert!(DATA.prescaler <= 2 && TDC_OFFSET <= 127);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_are_exact_and_fields_fit_the_registers() {
        assert_eq!(NOMINAL.bit_rate(FDCAN_CLOCK_HZ), 1_000_000);
        assert_eq!(FDCAN_CLOCK_HZ % (NOMINAL.prescaler as u32 * NOMINAL.quanta()), 0);
        assert_eq!(DATA.bit_rate(FDCAN_CLOCK_HZ), 5_000_000);
        assert_eq!(FDCAN_CLOCK_HZ % (DATA.prescaler as u32 * DATA.quanta()), 0);
        // RM0440 FDCAN_NBTP / FDCAN_DBTP / FDCAN_TDCR field widths.
        assert!((1..=512).contains(&NOMINAL.prescaler) && (1..=256).contains(&u32::from(NOMINAL.seg1)));
        assert!((1..=128).contains(&NOMINAL.seg2) && (1..=128).contains(&NOMINAL.sjw) && NOMINAL.sjw <= NOMINAL.seg2);
        assert!((1..=32).contains(&DATA.prescaler) && (1..=32).contains(&DATA.seg1));
        assert!((1..=16).contains(&DATA.seg2) && (1..=16).contains(&DATA.sjw) && DATA.sjw <= DATA.seg2);
        for t in [NOMINAL, DATA] {
            assert!((750..=875).contains(&t.sample_point_permille()), "{t:?}");
        }
    }
}

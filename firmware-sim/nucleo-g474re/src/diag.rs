//! What the board reports about its control cycle: the DWT cycle count of each
//! [`Firmware::cycle`](asvm_firmware::node::Firmware::cycle) (the last and the largest), and the
//! ticks the timer gave while a cycle still ran (missed: the cycle took longer than 1 ms).
//!
//! The protocol has no diagnostic frame (`docs/can-protocol.md` §2: every identifier is taken
//! by a message with its own meaning), so the board prints these over RTT once a second.

/// Cycle-time statistics of the control task.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepStats {
    /// Cycles run.
    pub cycles: u64,
    /// CPU cycles of the last control cycle.
    pub last: u32,
    /// CPU cycles of the longest control cycle.
    pub max: u32,
    /// Timer ticks that found the previous one still pending (a cycle longer than the period).
    pub missed: u32,
}

impl StepStats {
    /// Records a cycle that took `cpu_cycles` (the difference of two DWT CYCCNT reads, wrapping).
    pub fn record(&mut self, start: u32, end: u32) {
        let d = end.wrapping_sub(start);
        self.cycles += 1;
        self.last = d;
        self.max = self.max.max(d);
    }

    /// `cpu_cycles` in µs at `cpu_hz`.
    #[must_use]
    pub const fn micros(cpu_cycles: u32, cpu_hz: u32) -> u32 {
        ((cpu_cycles as u64 * 1_000_000) / cpu_hz as u64) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn last_and_max_across_a_counter_wrap() {
        let mut s = StepStats::default();
        s.record(100, 1_100);
        s.record(u32::MAX - 9, 40);
        s.record(0, 500);
        assert_eq!((s.cycles, s.last, s.max), (3, 500, 1_000));
        assert_eq!(StepStats::micros(170_000, 170_000_000), 1_000);
    }
}

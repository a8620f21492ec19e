//! Bus-time budget: the worst-case length of a CAN / CAN FD frame in bits and time, and the load
//! of a configurable layout (which frames, how long, how often, on which bus).
//!
//! vcan has no bandwidth limit, so nothing in a test would show an overloaded layout unless it is
//! computed. The formulas (also in `docs/can-protocol.md`):
//!
//! **Classic base frame** (11-bit id), Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN)
//! schedulability analysis: refuted, revisited and revised", Real-Time Systems 35 (2007), eq. 1
//! with g = 34: `47 + 8n` bits without stuffing (SOF 1, id 11, RTR 1, IDE 1, r0 1, DLC 4, data 8n,
//! CRC 15, CRC delimiter 1, ACK 2, EOF 7, intermission 3), plus at most `⌊(34 + 8n − 1)/4⌋` stuff
//! bits (stuffing covers the 34 + 8n bits from SOF to the end of the CRC; one stuff bit after five
//! equal bits, then at worst one per four, since a stuff bit starts the next run).
//!
//! **CAN FD base frame** (ISO 11898-1:2015 frame format, with the stuff count):
//! - arbitration phase at the nominal rate: SOF 1, id 11, RRS 1, IDE 1, FDF 1, res 1, BRS 1 = 17
//!   bits, and after the data phase ACK 1, ACK delimiter 1, EOF 7, intermission 3 = 12 bits;
//! - data phase at the data rate (when BRS is set): ESI 1, DLC 4, data 8n, stuff count 4, CRC 17
//!   (n ≤ 16) or 21 (n > 16), its fixed stuff bits 6 or 7 (one before the stuff count and one
//!   after every 4 bits of stuff count + CRC), CRC delimiter 1 = 33 + 8n or 38 + 8n bits;
//! - dynamic stuff bits over SOF..end of data (22 + 8n bits): at most `⌊(22 + 8n − 1)/4⌋`, of
//!   which at most `⌊(17 − 1)/4⌋ = 4` fall in the arbitration phase; the worst case puts those 4
//!   at the slower nominal rate and the rest in the data phase.
//!
//! The bit-rate switch happens at the sample points of BRS and of the CRC delimiter; counting
//! both bits wholly in one phase changes the result by less than one nominal bit. The checks in
//! `tests/can_busload.rs` reproduce the figures of `system.md`: a classic 8-byte frame is 111 bits
//! (135 worst case), and 10 joints × (command + feedback) plus SYNC on one classic 1 Mbit/s bus
//! is 227% (276% worst case).

/// Nominal (arbitration) and data bit rates of a bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BitRates {
    /// Nominal bit rate in bit/s.
    pub nominal_bps: u32,
    /// Data-phase bit rate in bit/s (used only by CAN FD frames with BRS).
    pub data_bps: u32,
}

impl BitRates {
    /// Classic CAN at 1 Mbit/s.
    pub const CLASSIC_1M: BitRates = BitRates { nominal_bps: 1_000_000, data_bps: 1_000_000 };
    /// CAN FD at 1 Mbit/s nominal, 5 Mbit/s data (the project's buses).
    pub const FD_1M_5M: BitRates = BitRates { nominal_bps: 1_000_000, data_bps: 5_000_000 };
}

/// How a frame is sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameFormat {
    /// Classic CAN (0..=8 bytes).
    Classic,
    /// CAN FD without bit-rate switch (everything at the nominal rate).
    Fd,
    /// CAN FD with bit-rate switch (data phase at the data rate).
    FdBrs,
}

/// Whether to count stuff bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stuffing {
    /// No stuff bits (fixed stuff bits of CAN FD are still counted: they are always there).
    None,
    /// The worst-case number of dynamic stuff bits.
    WorstCase,
}

/// The bits of one frame, split by the rate they are sent at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameBits {
    /// Bits at the nominal rate (intermission included).
    pub nominal: u32,
    /// Bits at the data rate (zero for classic frames and CAN FD without BRS).
    pub data: u32,
}

impl FrameBits {
    /// Total bits.
    #[must_use]
    pub const fn total(&self) -> u32 {
        self.nominal + self.data
    }

    /// Duration in nanoseconds at `rates` (rounded up).
    #[must_use]
    pub const fn duration_ns(&self, rates: BitRates) -> u64 {
        ceil_div(self.nominal as u64 * 1_000_000_000, rates.nominal_bps as u64)
            + ceil_div(self.data as u64 * 1_000_000_000, rates.data_bps as u64)
    }
}

const fn ceil_div(a: u64, b: u64) -> u64 {
    if b == 0 {
        return u64::MAX / 4; // a zero bit rate: effectively infinite time, without overflow
    }
    a.div_ceil(b)
}

/// The data length a frame of `len` requested bytes really has on the wire (classic: at most 8;
/// CAN FD: padded to the next FD length, at most 64).
#[must_use]
pub const fn wire_len(format: FrameFormat, len: usize) -> usize {
    match format {
        FrameFormat::Classic => {
            if len > 8 {
                8
            } else {
                len
            }
        }
        FrameFormat::Fd | FrameFormat::FdBrs => match super::frame::fd_padded_len(len) {
            Some(l) => l,
            None => 64,
        },
    }
}

/// Bits of one data frame with a standard identifier and `len` data bytes (see the module docs).
#[must_use]
pub const fn frame_bits(format: FrameFormat, len: usize, stuffing: Stuffing) -> FrameBits {
    let n = wire_len(format, len) as u32;
    match format {
        FrameFormat::Classic => {
            let stuff = match stuffing {
                Stuffing::None => 0,
                Stuffing::WorstCase => (34 + 8 * n - 1) / 4,
            };
            FrameBits { nominal: 47 + 8 * n + stuff, data: 0 }
        }
        FrameFormat::Fd | FrameFormat::FdBrs => {
            const ARBITRATION: u32 = 17; // SOF, id 11, RRS, IDE, FDF, res, BRS
            const TRAILER: u32 = 12; // ACK slot, ACK delimiter, EOF 7, intermission 3
            let (crc, fixed_stuff) = if n <= 16 { (17, 6) } else { (21, 7) };
            // ESI, DLC 4, data, stuff count 4, CRC, fixed stuff bits, CRC delimiter
            let data_phase = 1 + 4 + 8 * n + 4 + crc + fixed_stuff + 1;
            let (stuff_nominal, stuff_data) = match stuffing {
                Stuffing::None => (0, 0),
                Stuffing::WorstCase => {
                    let total = (ARBITRATION + 5 + 8 * n - 1) / 4;
                    let nominal = (ARBITRATION - 1) / 4;
                    (nominal, total - nominal)
                }
            };
            let nominal = ARBITRATION + TRAILER + stuff_nominal;
            let data = data_phase + stuff_data;
            match format {
                FrameFormat::FdBrs => FrameBits { nominal, data },
                _ => FrameBits { nominal: nominal + data, data: 0 },
            }
        }
    }
}

/// Duration of one frame in nanoseconds.
#[must_use]
pub const fn frame_time_ns(format: FrameFormat, len: usize, rates: BitRates, stuffing: Stuffing) -> u64 {
    frame_bits(format, len, stuffing).duration_ns(rates)
}

/// A periodic (or budgeted sporadic) stream of identical frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Flow {
    /// What it is (for reports).
    pub name: &'static str,
    /// How it is sent.
    pub format: FrameFormat,
    /// Data bytes per frame.
    pub len: usize,
    /// Frames per second of one sender.
    pub per_second: u32,
    /// Number of senders (e.g. 7 feedback frames, one per drive).
    pub count: u32,
}

/// The load of a bus as a fraction of its time (1.0 = saturated).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BusLoad {
    /// Without dynamic stuff bits.
    pub no_stuffing: f64,
    /// With worst-case dynamic stuff bits.
    pub worst_case: f64,
}

/// One bus: its bit rates and the flows on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BusLayout<'a> {
    /// Name for reports.
    pub name: &'static str,
    /// Bit rates.
    pub rates: BitRates,
    /// Frames on the bus.
    pub flows: &'a [Flow],
}

impl BusLayout<'_> {
    /// The bus load of this layout.
    #[must_use]
    pub fn load(&self) -> BusLoad {
        bus_load(self.rates, self.flows)
    }
}

/// The load of `flows` on a bus with `rates`.
#[must_use]
pub fn bus_load(rates: BitRates, flows: &[Flow]) -> BusLoad {
    let ns_per_s = |stuffing| -> f64 {
        flows
            .iter()
            .map(|f| {
                frame_time_ns(f.format, f.len, rates, stuffing) as f64 * f64::from(f.per_second) * f64::from(f.count)
            })
            .sum()
    };
    BusLoad { no_stuffing: ns_per_s(Stuffing::None) / 1e9, worst_case: ns_per_s(Stuffing::WorstCase) / 1e9 }
}

/// The project's configured layout: two CAN FD buses, 1 Mbit/s nominal, 5 Mbit/s data, BRS.
pub mod layout {
    use super::{BitRates, BusLayout, Flow, FrameFormat};
    use crate::can::msg::{command, emcy, estop, feedback, flash, heartbeat, nmt, pose};

    const fn fd(name: &'static str, len: usize, per_second: u32, count: u32) -> Flow {
        Flow { name, format: FrameFormat::FdBrs, len, per_second, count }
    }

    /// Flows on the arm bus. Sporadic frames get a budget: EMCY 10/s per node, NMT and E-stop
    /// 10/s (E-stop is repeated at 10 Hz while engaged).
    pub const ARM_FLOWS: [Flow; 6] = [
        fd("ArmCommand", command::ARM_LEN, 1000, 1),
        fd("Feedback A1..A7", feedback::LEN, 1000, 7),
        fd("Heartbeat controller + 7 drives", heartbeat::LEN, 10, 8),
        fd("EMCY budget, 8 nodes", emcy::LEN, 10, 8),
        fd("E-stop repeat", estop::LEN, 10, 1),
        fd("NMT budget", nmt::LEN, 10, 1),
    ];

    /// Flows on the base bus, including a model flash running at its maximum rate (one segment
    /// and one status per 1 ms cycle) and the object tracker at 100 Hz.
    pub const BASE_FLOWS: [Flow; 9] = [
        fd("BaseCommand", command::BASE_LEN, 1000, 1),
        fd("Feedback X, Y, Yaw", feedback::LEN, 1000, 3),
        fd("ObjectPose", pose::LEN, 100, 1),
        fd("Heartbeat controller + 3 drives", heartbeat::LEN, 10, 4),
        fd("EMCY budget, 4 nodes", emcy::LEN, 10, 4),
        fd("E-stop repeat", estop::LEN, 10, 1),
        fd("NMT budget", nmt::LEN, 10, 1),
        fd("FlashData at 1 segment/cycle", flash::DATA_LEN, 1000, 1),
        fd("FlashStatus per segment", flash::STATUS_LEN, 1000, 1),
    ];

    /// The arm bus.
    pub const ARM_BUS: BusLayout<'static> =
        BusLayout { name: "arm (7 joints)", rates: BitRates::FD_1M_5M, flows: &ARM_FLOWS };
    /// The base bus.
    pub const BASE_BUS: BusLayout<'static> =
        BusLayout { name: "base (3 axes)", rates: BitRates::FD_1M_5M, flows: &BASE_FLOWS };

    /// The naive layout of `system.md`: one classic 8-byte command and one 8-byte feedback frame
    /// per joint per 1 ms, plus a SYNC frame, for all 10 joints on one classic 1 Mbit/s bus.
    pub const NAIVE_CLASSIC_FLOWS: [Flow; 3] = [
        Flow { name: "command per joint", format: FrameFormat::Classic, len: 8, per_second: 1000, count: 10 },
        Flow { name: "feedback per joint", format: FrameFormat::Classic, len: 8, per_second: 1000, count: 10 },
        Flow { name: "SYNC", format: FrameFormat::Classic, len: 0, per_second: 1000, count: 1 },
    ];
    /// The naive layout as a bus.
    pub const NAIVE_CLASSIC_BUS: BusLayout<'static> =
        BusLayout { name: "naive classic 1 Mbit/s", rates: BitRates::CLASSIC_1M, flows: &NAIVE_CLASSIC_FLOWS };
}

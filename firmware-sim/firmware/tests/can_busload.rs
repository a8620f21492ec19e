//! The bus-load computation against known figures (Davis et al. 2007 for classic frames; the
//! numbers in system.md), the CAN FD frame formula by hand, and the configured layout's budget.
//!
//! `cargo test -p firmware-sim --test can_busload -- --nocapture` prints the load table.

use asvm_firmware::can::busload::layout::{ARM_BUS, BASE_BUS, NAIVE_CLASSIC_BUS};
use asvm_firmware::can::busload::{
    bus_load, frame_bits, frame_time_ns, BitRates, BusLayout, Flow, FrameBits, FrameFormat, Stuffing,
};

fn pct(x: f64) -> f64 {
    100.0 * x
}

#[test]
fn classic_frames_match_the_known_bit_counts() {
    // 47 + 8n bits; worst case + floor((34 + 8n - 1) / 4) stuff bits
    assert_eq!(frame_bits(FrameFormat::Classic, 8, Stuffing::None), FrameBits { nominal: 111, data: 0 });
    assert_eq!(frame_bits(FrameFormat::Classic, 8, Stuffing::WorstCase).total(), 135);
    assert_eq!(frame_bits(FrameFormat::Classic, 0, Stuffing::None).total(), 47);
    assert_eq!(frame_bits(FrameFormat::Classic, 0, Stuffing::WorstCase).total(), 55);
    // "a worst-case classic 8-byte frame takes 135 µs at 1 Mbit/s"
    assert_eq!(frame_time_ns(FrameFormat::Classic, 8, BitRates::CLASSIC_1M, Stuffing::WorstCase), 135_000);
    // classic frames cannot carry more than 8 bytes
    assert_eq!(frame_bits(FrameFormat::Classic, 12, Stuffing::None).total(), 111);
}

#[test]
fn naive_layout_is_227_percent_276_worst_case() {
    let load = NAIVE_CLASSIC_BUS.load();
    println!("naive classic: {:.1}% / {:.1}% worst case", pct(load.no_stuffing), pct(load.worst_case));
    // 20 x 111 + 47 = 2267 bits per ms; 20 x 135 + 55 = 2755 bits per ms
    assert!((pct(load.no_stuffing) - 226.7).abs() < 1e-9);
    assert!((pct(load.worst_case) - 275.5).abs() < 1e-9);
    assert_eq!(pct(load.no_stuffing).round(), 227.0);
    assert_eq!(pct(load.worst_case).round(), 276.0);
}

#[test]
fn fd_frame_bits_by_hand() {
    // 12 bytes, CRC-17: nominal 17 + 12 = 29; data 1 + 4 + 96 + 4 + 17 + 6 + 1 = 129
    assert_eq!(frame_bits(FrameFormat::FdBrs, 12, Stuffing::None), FrameBits { nominal: 29, data: 129 });
    // worst case: floor((22 + 96 - 1) / 4) = 29 stuff bits, 4 of them in the arbitration phase
    assert_eq!(frame_bits(FrameFormat::FdBrs, 12, Stuffing::WorstCase), FrameBits { nominal: 33, data: 154 });
    // at 1 / 5 Mbit/s: 29 µs + 25.8 µs; worst 33 µs + 30.8 µs
    assert_eq!(frame_time_ns(FrameFormat::FdBrs, 12, BitRates::FD_1M_5M, Stuffing::None), 54_800);
    assert_eq!(frame_time_ns(FrameFormat::FdBrs, 12, BitRates::FD_1M_5M, Stuffing::WorstCase), 63_800);
    // 64 bytes, CRC-21 with 7 fixed stuff bits: data 1 + 4 + 512 + 4 + 21 + 7 + 1 = 550
    assert_eq!(frame_bits(FrameFormat::FdBrs, 64, Stuffing::None), FrameBits { nominal: 29, data: 550 });
    // 16 bytes is the last CRC-17 length, 20 the first CRC-21 one
    assert_eq!(frame_bits(FrameFormat::FdBrs, 16, Stuffing::None).data, 33 + 128);
    assert_eq!(frame_bits(FrameFormat::FdBrs, 20, Stuffing::None).data, 38 + 160);
    // 9 requested bytes are sent as 12
    assert_eq!(frame_bits(FrameFormat::FdBrs, 9, Stuffing::None), frame_bits(FrameFormat::FdBrs, 12, Stuffing::None));
    // without BRS everything is at the nominal rate
    let no_brs = frame_bits(FrameFormat::Fd, 12, Stuffing::WorstCase);
    assert_eq!(no_brs, FrameBits { nominal: 187, data: 0 });
}

#[test]
fn reproduces_system_md_fd_figures() {
    // system.md: arm 48% / 56%, base 23% / 27% for one packed command + one 12-byte feedback per
    // joint at 1 kHz. Those figures fit a 32-byte arm command and a 16-byte base command.
    let fd = |len, count| Flow { name: "", format: FrameFormat::FdBrs, len, per_second: 1000, count };
    let arm = bus_load(BitRates::FD_1M_5M, &[fd(32, 1), fd(12, 7)]);
    let base = bus_load(BitRates::FD_1M_5M, &[fd(16, 1), fd(12, 3)]);
    println!(
        "system.md check: arm {:.1}% / {:.1}%, base {:.1}% / {:.1}%",
        pct(arm.no_stuffing),
        pct(arm.worst_case),
        pct(base.no_stuffing),
        pct(base.worst_case)
    );
    assert!((pct(arm.no_stuffing) - 48.0).abs() < 1.5);
    assert!((pct(arm.worst_case) - 56.0).abs() < 1.5);
    assert!((pct(base.no_stuffing) - 23.0).abs() < 1.0);
    assert!((pct(base.worst_case) - 27.0).abs() < 1.0);
}

fn report(bus: &BusLayout<'_>) {
    println!("{} @ {}/{} bit/s:", bus.name, bus.rates.nominal_bps, bus.rates.data_bps);
    for f in bus.flows {
        let t = frame_time_ns(f.format, f.len, bus.rates, Stuffing::None);
        let w = frame_time_ns(f.format, f.len, bus.rates, Stuffing::WorstCase);
        let one = bus_load(bus.rates, std::slice::from_ref(f));
        println!(
            "  {:<34} {:>2} B x{:<2} @ {:>4}/s: {:>6.1} / {:>6.1} us per frame, {:>5.2}% / {:>5.2}%",
            f.name,
            f.len,
            f.count,
            f.per_second,
            t as f64 / 1000.0,
            w as f64 / 1000.0,
            pct(one.no_stuffing),
            pct(one.worst_case)
        );
    }
    let l = bus.load();
    println!("  total: {:.1}% / {:.1}% worst case", pct(l.no_stuffing), pct(l.worst_case));
}

#[test]
fn configured_layout_fits_60_percent_per_bus() {
    for bus in [ARM_BUS, BASE_BUS] {
        report(&bus);
        let l = bus.load();
        assert!(l.worst_case <= 0.60, "{}: {:.1}% worst case", bus.name, pct(l.worst_case));
        assert!(l.no_stuffing < l.worst_case);
    }
    report(&NAIVE_CLASSIC_BUS);
}

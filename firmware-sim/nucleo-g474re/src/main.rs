//! The firmware of the NUCLEO-G474RE: the `asvm-firmware` node ([`Firmware`]) at 1 kHz on two
//! CAN FD buses, the model store in internal flash. The same loop as the Linux program
//! (`firmware-sim/linux/src/bin/asvm-firmware.rs`): boot the store, build the node, then one
//! [`Firmware::cycle`] per millisecond; here the tick is a hardware timer.
//!
//! Contexts, highest priority first:
//!
//! - the time driver (TIM2, embassy-time, P0): the µs clock the cycle reads;
//! - FDCAN1/FDCAN2 interrupt 0 (P1): embassy's buffered driver moves frames between the
//!   peripheral's 3-deep FIFOs and RAM queues (7 feedback frames arrive within a fraction of a
//!   millisecond after the arm command, more than the hardware FIFO holds);
//! - **the control task: the TIM6 update interrupt (P2)**, 1 kHz from the timer's own period:
//!   one [`Firmware::cycle`], the watchdog fed, the cycle's DWT count recorded. A plain
//!   interrupt rather than an embassy `InterruptExecutor`: the cycle is synchronous code, so an
//!   executor would add a time-queue wake-up and a poll to every tick and nothing else; the timer
//!   interrupt starts the cycle with a fixed latency from the timer's edge.
//! - thread mode (lowest): the flash worker ([`OpQueue::run_one`]: page erases and double-word
//!   programs of the model store, up to 24.5 ms each, busy-waiting in embassy's blocking flash
//!   driver without a critical section, so every interrupt preempts it), and once a second the
//!   diagnostics over RTT.
//!
//! The flash check of a received image runs inside the cycle in slices
//! ([`FirmwareConfig::flash_budget`]); the erases and programs never do (`board::flash_queue`).
#![no_std]
#![no_main]
#![deny(unsafe_op_in_unsafe_fn)]

use core::cell::Cell;
use core::fmt::Write as _;
use core::sync::atomic::{AtomicU32, Ordering};

use asvm_firmware::can::{BusError, CanBus, CanFrame};
use asvm_firmware::controller::{controller_params, ControllerConfig};
use asvm_firmware::flash::{ModelStore, TrustedKey};
use asvm_firmware::node::{Firmware, FirmwareConfig, ModelBank, Phase};
use asvm_firmware::robot::{IkConfig, RobotParams};
use asvm_firmware::time::Instant;
use board::diag::StepStats;
use board::filters::{filters, Fifo};
use board::flash_queue::{DeviceError, DwDevice, FlashRead, OpQueue, QueueStats, QueuedFlash};
use board::hold::FlashHold;
use board::layout::{BANK_LEN, DOUBLE_WORD, MODEL_AREA, MODEL_AREA_LEN, PAGE};
use board::profile::{BoardModel, BoardProfile, K, M, MAX_IMAGE, S};
use board::timing::{DATA, FDCAN_CLOCK_HZ, NOMINAL, TDC_OFFSET};
use cortex_m::peripheral::DWT;
use critical_section::Mutex;
use embassy_stm32::can::config::{
    DataBitTiming, FrameTransmissionConfig, GlobalFilter, NominalBitTiming, TxBufferMode,
};
use embassy_stm32::can::filter::{Action, FilterType, StandardFilter, StandardFilterSlot};
use embassy_stm32::can::frame::{FdFrame, Header};
use embassy_stm32::can::{
    BufferedCanFd, BufferedFdCanReceiver, BufferedFdCanSender, CanConfigurator, IT0InterruptHandler,
    IT1InterruptHandler, OperatingMode, RxFdBuf, TxFdBuf,
};
use embassy_stm32::flash::{Blocking, Flash};
use embassy_stm32::interrupt::{self, InterruptExt, Priority};
use embassy_stm32::peripherals::{FDCAN1, FDCAN2, IWDG, TIM6};
use embassy_stm32::time::Hertz;
use embassy_stm32::timer::low_level::{RoundTo, Timer};
use embassy_stm32::wdg::IndependentWatchdog;
use embassy_stm32::{bind_interrupts, pac};
use embedded_can::{Id, StandardId};
use rtt_target::{rprint, rprintln, rtt_init_print};
use static_cell::{ConstStaticCell, StaticCell};

include!(concat!(env!("OUT_DIR"), "/trusted_key.rs"));

/// SYSCLK: 24 MHz HSE / 6 × 85 / 2.
const CPU_HZ: u32 = 170_000_000;
/// Flash operations queued at most (a segment needs up to 10).
const QUEUE_LEN: usize = 32;
/// Received frames buffered per bus between two cycles (a cycle brings about 10).
const RX_LEN: usize = 32;
/// Frames queued for transmission per bus (a cycle sends at most 4).
const TX_LEN: usize = 8;
/// Flash frames the base bus holds while the flash is busy (the host sends one at a time).
const HOLD_LEN: usize = 4;
/// The independent watchdog resets the chip when no cycle fed it for this long (µs).
const WATCHDOG_US: u32 = 20_000;

type StoreFlash = QueuedFlash<'static, Bank2, QUEUE_LEN>;
type Node = Firmware<StoreFlash, M, S, K>;

static FLASH_QUEUE: OpQueue<QUEUE_LEN> = OpQueue::new();
/// Uncorrectable ECC errors seen by the NMI handler (a read compares it before and after).
static ECC_ERRORS: AtomicU32 = AtomicU32::new(0);
/// The control state, lent to each tick of the control interrupt (the only one to use it).
static CONTROL: Mutex<Cell<Option<&'static mut Control>>> = Mutex::new(Cell::new(None));
/// What the control task reports, copied at the end of each cycle for the RTT printer.
static REPORT: Mutex<Cell<Report>> = Mutex::new(Cell::new(Report::EMPTY));

bind_interrupts!(struct Irqs {
    FDCAN1_IT0 => IT0InterruptHandler<FDCAN1>;
    FDCAN1_IT1 => IT1InterruptHandler<FDCAN1>;
    FDCAN2_IT0 => IT0InterruptHandler<FDCAN2>;
    FDCAN2_IT1 => IT1InterruptHandler<FDCAN2>;
    TIM6_DAC => ControlTick;
});

/// The diagnostics of the last cycle.
#[derive(Clone, Copy)]
struct Report {
    steps: StepStats,
    phase: Option<Phase>,
    rx_frames: u64,
    tx_errors: u32,
    bus_errors: [u32; 2],
    held_dropped: u32,
    busy_reads: u32,
}

impl Report {
    const EMPTY: Report = Report {
        steps: StepStats { cycles: 0, last: 0, max: 0, missed: 0 },
        phase: None,
        rx_frames: 0,
        tx_errors: 0,
        bus_errors: [0; 2],
        held_dropped: 0,
        busy_reads: 0,
    };
}

/// Reads of the model area in bank 2 (memory-mapped). While the worker erases or programs, a
/// read of bank 2 stalls until the operation ends; the board avoids that (`board::hold`).
struct Bank2;

impl FlashRead for Bank2 {
    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<(), DeviceError> {
        if offset as usize + buf.len() > MODEL_AREA_LEN {
            return Err(DeviceError::Range);
        }
        let before = ECC_ERRORS.load(Ordering::Acquire);
        let base = (MODEL_AREA + offset) as *const u8;
        for (i, b) in buf.iter_mut().enumerate() {
            // SAFETY: `base + i` lies in the model area (checked above), inside flash bank 2,
            // which is always mapped and readable; volatile, as the worker programs it.
            *b = unsafe { core::ptr::read_volatile(base.add(i)) };
        }
        if ECC_ERRORS.load(Ordering::Acquire) != before {
            return Err(DeviceError::Ecc);
        }
        Ok(())
    }
}

/// The worker's device: embassy-stm32's blocking flash driver (no critical section: the
/// interrupts preempt it while the flash is busy), offsets from the model area.
struct G4Flash {
    flash: Flash<'static, Blocking>,
}

impl DwDevice for G4Flash {
    fn erase_page(&mut self, offset: u32) -> Result<(), DeviceError> {
        let from = BANK_LEN + offset;
        self.flash.blocking_erase(from, from + PAGE as u32).map_err(|_| DeviceError::Erase)
    }

    fn program(&mut self, offset: u32, data: &[u8; DOUBLE_WORD]) -> Result<(), DeviceError> {
        self.flash.blocking_write(BANK_LEN + offset, data).map_err(|_| DeviceError::Program)?;
        let mut back = [0u8; DOUBLE_WORD];
        Bank2.read(offset, &mut back)?;
        if &back != data {
            return Err(DeviceError::Verify);
        }
        Ok(())
    }
}

/// Counters of one bus adapter.
#[derive(Clone, Copy, Default)]
struct BusStats {
    /// Error frames and protocol errors the driver reported (the CAN controller retransmits).
    errors: u32,
    /// Extended-identifier or remote frames (the protocol has none; the filters reject them).
    foreign: u32,
}

/// The protocol's [`CanBus`] over embassy's buffered FDCAN driver: non-blocking both ways.
struct FdcanBus {
    _driver: BufferedCanFd<'static, TX_LEN, RX_LEN>,
    tx: BufferedFdCanSender,
    rx: BufferedFdCanReceiver,
    regs: pac::can::Fdcan,
    stats: BusStats,
}

impl FdcanBus {
    /// Bus-off or error-passive (the trait's `BusOff`): more than 127 errors counted.
    fn bus_off(&self) -> bool {
        let psr = self.regs.psr().read();
        psr.bo() || psr.ep()
    }

    /// True once after the hardware lost a frame because an RX FIFO was full.
    fn lost(&self) -> bool {
        let ir = self.regs.ir().read();
        if ir.rfl(0) || ir.rfl(1) {
            self.regs.ir().write(|w| {
                w.set_rfl(0, true);
                w.set_rfl(1, true);
            });
            return true;
        }
        false
    }
}

fn to_driver(frame: &CanFrame) -> Option<FdFrame> {
    let id = Id::Standard(StandardId::new(frame.id())?);
    let len = frame.len() as u8;
    let header =
        if frame.is_fd() { Header::new_fd(id, len, false, frame.is_brs()) } else { Header::new(id, len, false) };
    FdFrame::new(header, frame.data()).ok()
}

fn from_driver(frame: &FdFrame) -> Option<CanFrame> {
    let Id::Standard(id) = *frame.id() else { return None };
    let h = frame.header();
    if h.rtr() {
        return None;
    }
    if h.fdcan() {
        CanFrame::new_fd(id.as_raw(), frame.data()).map(|f| f.with_brs(h.bit_rate_switching()))
    } else {
        CanFrame::new_classic(id.as_raw(), frame.data())
    }
}

impl CanBus for FdcanBus {
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        if self.bus_off() {
            return Err(BusError::BusOff);
        }
        let f = to_driver(frame).ok_or(BusError::Other)?;
        self.tx.try_write(f).map_err(|_| BusError::NoBuffers)
    }

    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        if self.lost() {
            return Err(BusError::Overrun);
        }
        loop {
            match self.rx.try_receive() {
                Err(_) => return Ok(None),
                Ok(Err(_)) => self.stats.errors = self.stats.errors.saturating_add(1),
                Ok(Ok(env)) => match from_driver(&env.frame) {
                    Some(f) => return Ok(Some(f)),
                    None => self.stats.foreign = self.stats.foreign.saturating_add(1),
                },
            }
        }
    }
}

/// The base bus as the node sees it: flash frames held while the flash is busy.
struct HeldBus<'a> {
    bus: &'a mut FdcanBus,
    hold: &'a mut FlashHold<HOLD_LEN>,
}

impl CanBus for HeldBus<'_> {
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        self.bus.transmit(frame)
    }

    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        let bus = &mut *self.bus;
        self.hold.receive(FLASH_QUEUE.is_idle(), || bus.receive())
    }
}

/// Everything the control interrupt owns.
struct Control {
    node: Node,
    arm: FdcanBus,
    base: FdcanBus,
    hold: FlashHold<HOLD_LEN>,
    bank: ModelBank<'static, M, S, K>,
    scratch: &'static mut [u8],
    tick: Timer<'static, TIM6>,
    dog: IndependentWatchdog<'static, IWDG>,
    steps: StepStats,
}

impl Control {
    fn cycle(&mut self) {
        self.tick.clear_update_interrupt();
        let start = DWT::cycle_count();
        let now = Instant::from_micros(embassy_time::Instant::now().as_micros());
        self.hold.new_cycle();
        let mut base = HeldBus { bus: &mut self.base, hold: &mut self.hold };
        self.node.cycle(now, &mut self.arm, &mut base, &mut self.bank, self.scratch);
        self.dog.pet();
        self.steps.record(start, DWT::cycle_count());
        if self.tick.regs_core().sr().read().uif() {
            // The next tick came while this cycle ran.
            self.steps.missed = self.steps.missed.saturating_add(1);
        }
        let stats = self.node.stats();
        let report = Report {
            steps: self.steps,
            phase: Some(self.node.phase()),
            rx_frames: stats.rx_frames,
            tx_errors: stats.tx_errors,
            bus_errors: [self.arm.stats.errors, self.base.stats.errors],
            held_dropped: self.hold.dropped(),
            busy_reads: self.node.store().flash().stats().busy_reads,
        };
        critical_section::with(|cs| REPORT.borrow(cs).set(report));
    }
}

/// The control task's interrupt.
struct ControlTick;

impl interrupt::typelevel::Handler<interrupt::typelevel::TIM6_DAC> for ControlTick {
    unsafe fn on_interrupt() {
        let Some(ctl) = critical_section::with(|cs| CONTROL.borrow(cs).take()) else {
            // Not handed over (cannot happen: the interrupt is enabled after the hand-over); the
            // flag is cleared so that the interrupt does not fire again at once.
            pac::TIM6.sr().modify(|w| w.set_uif(false));
            return;
        };
        ctl.cycle();
        critical_section::with(|cs| CONTROL.borrow(cs).set(Some(ctl)));
    }
}

/// Bit timing, filters, CAN FD with BRS; started with the transceiver delay compensation on.
fn start_bus(
    mut can: CanConfigurator<'static>,
    bus: asvm_firmware::can::Bus,
    regs: pac::can::Fdcan,
) -> embassy_stm32::can::Can<'static> {
    let nz16 = |v: u16| core::num::NonZeroU16::new(v).unwrap_or(core::num::NonZeroU16::MIN);
    let nz8 = |v: u8| core::num::NonZeroU8::new(v).unwrap_or(core::num::NonZeroU8::MIN);
    let config = can
        .config()
        .set_nominal_bit_timing(NominalBitTiming {
            prescaler: nz16(NOMINAL.prescaler),
            seg1: nz8(NOMINAL.seg1),
            seg2: nz8(NOMINAL.seg2),
            sync_jump_width: nz8(NOMINAL.sjw),
        })
        .set_data_bit_timing(DataBitTiming {
            transceiver_delay_compensation: true,
            prescaler: nz16(DATA.prescaler),
            seg1: nz8(DATA.seg1),
            seg2: nz8(DATA.seg2),
            sync_jump_width: nz8(DATA.sjw),
        })
        .set_frame_transmit(FrameTransmissionConfig::AllowFdCanAndBRS)
        .set_tx_buffer_mode(TxBufferMode::Priority)
        .set_automatic_retransmit(true)
        .set_global_filter(GlobalFilter::reject_all());
    can.set_config(config);
    for (i, r) in filters(bus).iter().enumerate() {
        let (Some(from), Some(to)) = (StandardId::new(r.first), StandardId::new(r.last)) else { continue };
        let action = match r.fifo {
            Fifo::Fifo0 => Action::StoreInFifo0,
            Fifo::Fifo1 => Action::StoreInFifo1,
        };
        can.properties().set_standard_filter(
            StandardFilterSlot::from(i as u8),
            StandardFilter { filter: FilterType::Range { from, to }, action },
        );
    }
    let can = can.start(OperatingMode::NormalOperationMode);
    // embassy-stm32 0.6 writes neither DBTP.TDC nor TDCR: set them in configuration mode, as
    // 5 Mbit/s with a transceiver's loop delay needs (RM0440 §44.3.3).
    regs.cccr().modify(|w| w.set_init(true));
    while !regs.cccr().read().init() {}
    regs.cccr().modify(|w| w.set_cce(true));
    regs.dbtp().modify(|w| w.set_tdc(true));
    regs.tdcr().write(|w| {
        w.set_tdco(TDC_OFFSET);
        w.set_tdcf(0);
    });
    regs.cccr().modify(|w| w.set_cce(false));
    regs.cccr().modify(|w| w.set_init(false));
    while regs.cccr().read().init() {}
    can
}

#[cortex_m_rt::entry]
fn main() -> ! {
    rtt_init_print!();
    let mut config = embassy_stm32::Config::default();
    {
        use embassy_stm32::rcc::{mux, Hse, HseMode, Pll, PllMul, PllPreDiv, PllQDiv, PllRDiv, PllSource, Sysclk};
        let rcc = &mut config.rcc;
        rcc.hse = Some(Hse { freq: Hertz(24_000_000), mode: HseMode::Oscillator });
        rcc.pll = Some(Pll {
            source: PllSource::HSE,
            prediv: PllPreDiv::DIV6,
            mul: PllMul::MUL85,
            divp: None,
            divq: Some(PllQDiv::DIV4),
            divr: Some(PllRDiv::DIV2),
        });
        rcc.sys = Sysclk::PLL1_R;
        rcc.boost = true;
        rcc.mux.fdcansel = mux::Fdcansel::PLL1_Q;
    }
    let p = embassy_stm32::init(config);
    let mut cp = cortex_m::Peripherals::take().unwrap_or_else(|| panic!("core peripherals taken"));
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();
    rprintln!(
        "nucleo-g474re: profile M={} S={} K={}, slot {} B, FDCAN {} MHz",
        M,
        S,
        K,
        board::profile::SLOT_LEN,
        FDCAN_CLOCK_HZ / 1_000_000
    );

    // The worker's flash driver first: it checks that the option bytes select dual-bank mode
    // (DBANK = 1) and panics otherwise, before the watchdog runs.
    let mut worker = G4Flash { flash: Flash::new_blocking(p.FLASH) };

    // The models and the scratch image live in statics, initialised in place (34 KB each: never
    // on the stack).
    static BANK_A: StaticCell<BoardModel> = StaticCell::new();
    static BANK_B: StaticCell<BoardModel> = StaticCell::new();
    static SCRATCH: ConstStaticCell<[u8; MAX_IMAGE]> = ConstStaticCell::new([0; MAX_IMAGE]);
    let a: &'static mut BoardModel = BoardModel::init_in_place(BANK_A.uninit(), 0.0, 0.0);
    let b: &'static mut BoardModel = BoardModel::init_in_place(BANK_B.uninit(), 0.0, 0.0);
    let scratch: &'static mut [u8] = SCRATCH.take();

    // Boot: the newest confirmed slot that verifies, decoded into bank A (the worker has not
    // started: nothing is queued, the reads do not stall).
    let flash = QueuedFlash::new(&FLASH_QUEUE, Bank2);
    let store: ModelStore<StoreFlash, BoardProfile> =
        ModelStore::boot(flash, TrustedKey::from_bytes(TRUSTED_KEY), scratch, a);
    let booted = store.active_slot().map(|_| 0);
    rprintln!("boot: active slot {:?}", store.active_slot());
    let mut bank = ModelBank::with_active(a, b, booted);
    let params = controller_params(&RobotParams::<f64>::lwr4_omnirob());
    let node: Node = Firmware::new(
        FirmwareConfig::default(),
        params,
        IkConfig::lwr4_omnirob(),
        ControllerConfig::default(),
        store,
        &mut bank,
        scratch,
    );

    // Both buses: FDCAN1 = arm (PA11 RX, PA12 TX), FDCAN2 = base (PB12 RX, PB13 TX), AF9.
    static ARM_TX: StaticCell<TxFdBuf<TX_LEN>> = StaticCell::new();
    static ARM_RX: StaticCell<RxFdBuf<RX_LEN>> = StaticCell::new();
    static BASE_TX: StaticCell<TxFdBuf<TX_LEN>> = StaticCell::new();
    static BASE_RX: StaticCell<RxFdBuf<RX_LEN>> = StaticCell::new();
    let open = |can: CanConfigurator<'static>,
                bus,
                regs: pac::can::Fdcan,
                tx: &'static mut TxFdBuf<TX_LEN>,
                rx: &'static mut RxFdBuf<RX_LEN>| {
        let driver = start_bus(can, bus, regs).buffered_fd(tx, rx);
        FdcanBus { tx: driver.writer(), rx: driver.reader(), _driver: driver, regs, stats: BusStats::default() }
    };
    let arm = open(
        CanConfigurator::new(p.FDCAN1, p.PA11, p.PA12, Irqs),
        asvm_firmware::can::Bus::Arm,
        pac::FDCAN1,
        ARM_TX.init(TxFdBuf::new()),
        ARM_RX.init(RxFdBuf::new()),
    );
    let base = open(
        CanConfigurator::new(p.FDCAN2, p.PB12, p.PB13, Irqs),
        asvm_firmware::can::Bus::Base,
        pac::FDCAN2,
        BASE_TX.init(TxFdBuf::new()),
        BASE_RX.init(RxFdBuf::new()),
    );
    interrupt::FDCAN1_IT0.set_priority(Priority::P1);
    interrupt::FDCAN2_IT0.set_priority(Priority::P1);

    // The watchdog from here on: the control interrupt feeds it every cycle.
    let mut dog = IndependentWatchdog::new(p.IWDG, WATCHDOG_US);
    dog.unleash();

    let tick = Timer::new(p.TIM6);
    tick.set_frequency(Hertz(1_000), RoundTo::Slower);
    tick.enable_update_interrupt(true);
    static CONTROL_CELL: StaticCell<Control> = StaticCell::new();
    let control = CONTROL_CELL.init(Control {
        node,
        arm,
        base,
        hold: FlashHold::new(),
        bank,
        scratch,
        tick,
        dog,
        steps: StepStats::default(),
    });
    control.tick.start();
    critical_section::with(|cs| CONTROL.borrow(cs).set(Some(control)));
    interrupt::TIM6_DAC.set_priority(Priority::P2);
    // SAFETY: the handler's state was handed over just above; nothing else masks or unmasks this
    // interrupt.
    unsafe { interrupt::TIM6_DAC.enable() };

    // Thread mode: the flash worker, and the diagnostics once a second.
    let mut next_report = embassy_time::Instant::now();
    loop {
        if FLASH_QUEUE.run_one(&mut worker) {
            continue;
        }
        if embassy_time::Instant::now() >= next_report {
            next_report += embassy_time::Duration::from_secs(1);
            report(critical_section::with(|cs| REPORT.borrow(cs).get()), FLASH_QUEUE.stats());
        }
        cortex_m::asm::wfi();
    }
}

/// One RTT line: formatted first, then written in one short critical section.
fn report(r: Report, q: QueueStats) {
    let mut line: heapless::String<256> = heapless::String::new();
    let us = |c| StepStats::micros(c, CPU_HZ);
    let _ = writeln!(
        line,
        "cycles {} step last {} cyc ({} us) max {} cyc ({} us) missed {} | phase {:?} rx {} tx_err {} \
         bus_err {}/{} | flash done {} failed {} queued {} busy_reads {} held_dropped {} ecc {}",
        r.steps.cycles,
        r.steps.last,
        us(r.steps.last),
        r.steps.max,
        us(r.steps.max),
        r.steps.missed,
        r.phase,
        r.rx_frames,
        r.tx_errors,
        r.bus_errors[0],
        r.bus_errors[1],
        q.done,
        q.failed,
        q.queued,
        r.busy_reads,
        r.held_dropped,
        ECC_ERRORS.load(Ordering::Relaxed),
    );
    rprint!("{}", line.as_str());
}

/// An uncorrectable ECC error on a flash read raises the NMI: counted (the read in progress then
/// fails with `DeviceError::Ecc`), cleared, and execution goes on. Any other NMI (clock security,
/// SRAM parity) resets the chip.
#[cortex_m_rt::exception]
unsafe fn NonMaskableInt() {
    let eccr = pac::FLASH.eccr().read();
    if eccr.eccd() || eccr.eccd2() {
        // Write-one-to-clear: writing back what was read clears the flags that were set.
        pac::FLASH.eccr().write_value(eccr);
        ECC_ERRORS.fetch_add(1, Ordering::AcqRel);
    } else {
        cortex_m::peripheral::SCB::sys_reset();
    }
}

/// A panic stops the cycle: no more commands go out (the drives stop on their command timeout)
/// and the watchdog resets the chip within [`WATCHDOG_US`] (if it runs yet).
#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    cortex_m::interrupt::disable();
    rprintln!("panic: {}", info);
    loop {
        cortex_m::asm::nop();
    }
}

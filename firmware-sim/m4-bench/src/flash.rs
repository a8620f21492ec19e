//! Model flash on the emulated Cortex-M4F (issue #14, items 1 and 2).
//!
//! 1. **Per profile** (`Model<f32, 3, M, S, K>` for the bench's sizes and the firmware's
//!    `profile::Standard<f32, 3>`), with a full-capacity model (every class `S` centres, `K`
//!    components): `Model::read_into` (decode), `verify_image` (signature + decode, one call) and
//!    the activation after a transfer through `FlashReceiver` (the confirm write and the bank's
//!    flip), each once between two `BENCH_MARK` writes and once on a painted stack; and the
//!    sliced check the firmware runs (`FlashReceiver::work` with the default budget) timed per
//!    slice on SysTick. Prints `m,...` labels, `r,stack,...`, `r,flash-...` lines.
//! 2. **A flash while the loop runs**: the firmware node, the drive rig and the flash host in
//!    lock step on two in-process buses, as the `node_flash` tests do: the controller runs a
//!    model, a full-capacity model of the same profile is flashed, checked and switched to.
//!    Every `Firmware::cycle` is measured (`m,...,fw-cycle,...`) and timed on SysTick; the run
//!    fails (`FAIL`) if a cycle from the first flash frame to the switch takes more than 1.25× the
//!    median cycle before the flash by SysTick (one tick is 40 instructions under
//!    `-icount shift=0`), or if a stack above exceeds 8 KiB. `scripts/bench-m4.sh` checks the
//!    exact counts.
#![allow(unsafe_code)]

use core::hint::black_box;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use asvm_core::format::FORMAT_VERSION;
use asvm_core::{BaseDs, Budget, Centre, Class, Component, Model};
use asvm_firmware::can::message::{decode_frame, encode, Message};
use asvm_firmware::can::msg::flash::{
    Crc32, FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashReason, FlashStatusRepr, Slot,
    SEGMENT_PAYLOAD,
};
use asvm_firmware::can::{Bus, CanBus};
use asvm_firmware::controller::controller_params;
use asvm_firmware::controller::{ControllerConfig, State};
use asvm_firmware::flash::store::CONFIRM_OFFSET;
use asvm_firmware::flash::{
    verify_image, FlashReceiver, FlashStorage, ModelStore, Profile, Region, SlotMeta, StorageError, TrustedKey,
    SIG_TRAILER_LEN,
};
use asvm_firmware::node::{Firmware, FirmwareConfig, FlashOutcome, FlashSender, ModelBank, SenderStep};
use asvm_firmware::robot::{forward_kinematics, IkConfig, JointVector, RobotParams};
use asvm_firmware::time::{Duration, Instant};
use cortex_m_semihosting::hprintln;
use firmware_sim::plant::{ObjectSim, Scenario, SceneConfig, ServoConfig, Servos};
use firmware_sim::{DriveRig, RigConfig, SimBus};

use super::worst::systick;
use super::{ctl, mark, stack, synth, Bench};

/// Bytes painted for the per-cycle measurements (they paint every cycle, so a small window).
const PAINT_WINDOW: u32 = 16 * 1024;

/// The stack the issue allows decode, verify and activation (bytes).
const STACK_LIMIT: u32 = 8 * 1024;
/// The largest cycle during a flash, against the median cycle before it.
const CYCLE_RATIO_LIMIT: f32 = 1.25;
/// Instructions per SysTick tick under `-icount shift=0` on mps2-an386.
const INSNS_PER_TICK: u32 = 40;

type Std = asvm_core::profile::Standard<f32, 3>;
/// The largest image (the standard profile's full model, signed), rounded up to whole pages.
const PAGE: usize = 256;
const MAX_IMAGE: usize = (Std::MAX_BYTES + SIG_TRAILER_LEN).div_ceil(PAGE) * PAGE;

static mut SLOT_A: [u8; MAX_IMAGE] = [0; MAX_IMAGE];
static mut SLOT_B: [u8; MAX_IMAGE] = [0; MAX_IMAGE];
static mut IMAGE: [u8; MAX_IMAGE] = [0; MAX_IMAGE];
static mut SCRATCH: [u8; MAX_IMAGE] = [0; MAX_IMAGE];

/// The statics above, borrowed once each.
struct Buffers {
    slots: Option<[&'static mut [u8]; 2]>,
    image: &'static mut [u8],
    scratch: &'static mut [u8],
}

fn buffers() -> Buffers {
    // SAFETY: called once (from `run`); the benchmark is single-threaded without interrupts, so
    // these are the only references to the four statics.
    unsafe {
        Buffers {
            slots: Some([&mut *addr_of_mut!(SLOT_A), &mut *addr_of_mut!(SLOT_B)]),
            image: &mut *addr_of_mut!(IMAGE),
            scratch: &mut *addr_of_mut!(SCRATCH),
        }
    }
}

/// NOR flash over two static image regions (erase to 0xFF, writes clear bits), `len` bytes each.
struct RefFlash {
    image: [&'static mut [u8]; 2],
    meta: [[u8; PAGE]; 2],
    len: usize,
}

impl RefFlash {
    fn new(slots: [&'static mut [u8]; 2], len: usize) -> Self {
        let len = (len.div_ceil(PAGE) * PAGE).min(slots[0].len());
        let mut f = RefFlash { image: slots, meta: [[0xFF; PAGE]; 2], len };
        for s in &mut f.image {
            s.fill(0xFF);
        }
        f
    }

    fn bytes(&mut self, region: Region) -> &mut [u8] {
        match region {
            Region::Image(Slot::A) => &mut self.image[0][..self.len],
            Region::Image(Slot::B) => &mut self.image[1][..self.len],
            Region::Meta(Slot::A) => &mut self.meta[0],
            Region::Meta(Slot::B) => &mut self.meta[1],
        }
    }
}

impl FlashStorage for RefFlash {
    fn page_size(&self) -> usize {
        PAGE
    }
    fn region_len(&self, region: Region) -> usize {
        match region {
            Region::Image(_) => self.len,
            Region::Meta(_) => PAGE,
        }
    }
    fn erase_page(&mut self, region: Region, page: usize) -> Result<(), StorageError> {
        let b = self.bytes(region);
        let p = b.get_mut(page * PAGE..(page + 1) * PAGE).ok_or(StorageError::OutOfRange)?;
        p.fill(0xFF);
        Ok(())
    }
    fn write(&mut self, region: Region, offset: usize, data: &[u8]) -> Result<(), StorageError> {
        let b = self.bytes(region);
        let d = b.get_mut(offset..offset + data.len()).ok_or(StorageError::OutOfRange)?;
        for (x, y) in d.iter_mut().zip(data) {
            *x &= *y;
        }
        Ok(())
    }
    fn read(&mut self, region: Region, offset: usize, buf: &mut [u8]) -> Result<(), StorageError> {
        let b = self.bytes(region);
        buf.copy_from_slice(b.get(offset..offset + buf.len()).ok_or(StorageError::OutOfRange)?);
        Ok(())
    }
}

/// The signing key of the images (the firmware trusts its public half).
fn keypair() -> ed25519_compact::KeyPair {
    ed25519_compact::KeyPair::from_seed(ed25519_compact::Seed::new([7; 32]))
}

/// Fills `m` to capacity: `M` classes of `S` centres, each with a base DS of `K` components
/// (linear for K = 1), every check passing. `seed` changes the numbers.
fn full_model<const M: usize, const S: usize, const K: usize>(m: &mut Model<f32, 3, M, S, K>, seed: u64) {
    let mut rng = synth::Rng(seed);
    m.classes.clear();
    m.epsilon = 0.05;
    m.fade_radius = 0.1;
    const LABELS: [&str; 8] = ["a", "b", "c", "d", "e", "f", "g", "h"];
    let eye = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for (ci, label) in LABELS.iter().enumerate().take(M) {
        let stable = |rng: &mut synth::Rng| {
            let s = rng.uniform(-0.3, 0.3) as f32;
            [[-1.0, s, 0.0], [-s, -1.2, 0.0], [0.0, 0.0, -0.8]]
        };
        let base = if K == 1 {
            BaseDs::linear(stable(&mut rng), eye)
        } else {
            let comps: [Component<f32, 3>; K] = core::array::from_fn(|_| {
                let mean = rng.point(&[0.0; 3], 1.0).map(|v| v as f32);
                let chol = [[0.3, 0.0, 0.0], [0.05, 0.25, 0.0], [0.0, -0.05, 0.35]];
                Component::new(1.0 / K as f32, mean, chol, stable(&mut rng))
            });
            BaseDs::lpv(eye, &comps)
        };
        let Ok(base) = base else { return };
        let attractor = rng.point(&[0.0; 3], 0.8).map(|v| v as f32);
        let Ok(mut class) = Class::new(label, attractor, 5.0, 0.1 * ci as f32, [0.01, 0.0, -0.02], base) else {
            return;
        };
        for _ in 0..S {
            let x = rng.point(&[0.0; 3], 1.0).map(|v| v as f32);
            let v = rng.unit::<3>().map(|v| v as f32);
            let _ = class.push_centre(Centre::new(x, rng.uniform(-1.0, 1.0) as f32, rng.uniform(0.0, 1.0) as f32, v));
        }
        let _ = m.push_class(class);
    }
}

/// Writes `m`'s file, signed, into `out`; returns the image length.
fn signed_image<const M: usize, const S: usize, const K: usize>(m: &Model<f32, 3, M, S, K>, out: &mut [u8]) -> usize {
    let Ok(n) = m.to_bytes(out) else { return 0 };
    let sig = keypair().sk.sign(&out[..n], None);
    out[n..n + 4].copy_from_slice(b"ASIG");
    out[n + 4..n + SIG_TRAILER_LEN].copy_from_slice(&sig[..]);
    n + SIG_TRAILER_LEN
}

fn trusted() -> TrustedKey {
    TrustedKey::from_bytes(*keypair().pk)
}

#[inline(never)]
fn decode_call<const M: usize, const S: usize, const K: usize>(m: &mut Model<f32, 3, M, S, K>, file: &[u8]) -> bool {
    m.read_into(file).is_ok()
}

#[inline(never)]
fn verify_call<const M: usize, const S: usize, const K: usize>(
    m: &mut Model<f32, 3, M, S, K>,
    image: &[u8],
    key: &TrustedKey,
) -> bool {
    verify_image::<Profile<f32, 3, M, S, K>>(image, key, m).is_ok()
}

#[inline(never)]
fn activate_call<const M: usize, const S: usize, const K: usize>(
    rx: &mut FlashReceiver,
    store: &mut ModelStore<RefFlash, Profile<f32, 3, M, S, K>>,
    bank: &mut ModelBank<'_, M, S, K>,
) -> bool {
    match rx.activate(store) {
        Some(st) if st.reason == FlashReason::Ok => {
            bank.activate_standby();
            true
        }
        _ => false,
    }
}

/// Calibration of the sliced check's work units, per stage of the check: with a budget of 1
/// unit per call (exactly one operation: `r,op,<stage>,<most insns>,<mean insns>,<calls>`) and
/// with the firmware's default budget (`r,slice,<stage>,<most insns>,<insns per 1000 units>,
/// <calls>`, 1000 when the units are instructions). What the costs of `asvm_core::reader::cost`,
/// `flash::ed25519` and `flash::sha512` are set from.
#[inline(never)]
fn calibrate<const M: usize, const S: usize, const K: usize>(
    image: &[u8],
    file: &[u8],
    model: &mut Model<f32, 3, M, S, K>,
) {
    const STAGES: usize = 24;
    for units in [1, FirmwareConfig::default().flash_budget] {
        let mut names: [&str; STAGES] = [""; STAGES];
        let mut max = [0u32; STAGES];
        let mut count = [0u32; STAGES];
        let mut sum = [0u64; STAGES];
        let mut spent = [0u64; STAGES];
        let mut record = |name: &'static str, t: u32, used: u32| {
            let i = names.iter().position(|n| *n == name || n.is_empty()).unwrap_or(STAGES - 1);
            names[i] = name;
            max[i] = max[i].max(t);
            count[i] += 1;
            sum[i] += u64::from(t);
            spent[i] += u64::from(used);
        };
        systick::start();
        let Some((_, sig)) = asvm_firmware::flash::split_signed(image) else { return };
        let mut v = asvm_firmware::flash::ed25519::Verifier::new(&keypair().pk, sig);
        loop {
            let stage = v.stage();
            let mut budget = Budget::new(units);
            let t0 = systick::now();
            let r = v.step(black_box(file), &mut budget);
            record(stage, systick::since(t0, systick::now()), units - budget.left());
            if r.is_some() {
                break;
            }
        }
        let mut reader = asvm_core::ModelReader::new();
        loop {
            let stage = reader.stage();
            let mut budget = Budget::new(units);
            let t0 = systick::now();
            let r = reader.step(black_box(file), model, &mut budget);
            record(stage, systick::since(t0, systick::now()), units - budget.left());
            if r.is_some() {
                break;
            }
        }
        for i in 0..STAGES {
            if names[i].is_empty() {
                continue;
            }
            let insns = sum[i] * u64::from(INSNS_PER_TICK);
            if units == 1 {
                hprintln!("f,op,{},{},{},{}", names[i], max[i] * INSNS_PER_TICK, insns / u64::from(count[i]), count[i]);
            } else {
                let per_kilo = insns * 1000 / spent[i].max(1);
                hprintln!("f,slice,{},{},{},{}", names[i], max[i] * INSNS_PER_TICK, per_kilo, count[i]);
            }
        }
    }
}

/// Part 1 for one profile: `banks` are two empty models of it.
#[inline(never)]
fn profile<const M: usize, const S: usize, const K: usize>(
    b: &mut Bench,
    name: &str,
    bufs: &mut Buffers,
    banks: [&mut Model<f32, 3, M, S, K>; 2],
) {
    let [src, dst] = banks;
    full_model(src, 21);
    let n = signed_image(src, bufs.image);
    b.check(n > 0, "signed image");
    let image = &bufs.image[..n];
    let file = &image[..n - SIG_TRAILER_LEN];
    hprintln!("r,flash,image-{},{}", name, n);
    hprintln!("r,ram,model-{},{}", name, core::mem::size_of::<Model<f32, 3, M, S, K>>());

    hprintln!("m,{},flash,decode,{}", b.k, name);
    let ok = b.measure(|| decode_call(black_box(&mut *dst), black_box(file)));
    b.check(ok && *dst == *src, "decode");
    let (ok, used) = stack::high_water(|| decode_call(black_box(&mut *dst), black_box(file)));
    b.check(ok, "decode");
    hprintln!("r,stack,decode-{},{}", name, used);
    b.check(used <= STACK_LIMIT, "decode stack above 8 KiB");

    let key = trusted();
    hprintln!("m,{},flash,verify,{}", b.k, name);
    let ok = b.measure(|| verify_call(black_box(&mut *dst), black_box(image), &key));
    b.check(ok && *dst == *src, "verify");
    let (ok, used) = stack::high_water(|| verify_call(black_box(&mut *dst), black_box(image), &key));
    b.check(ok, "verify");
    hprintln!("r,stack,verify-{},{}", name, used);
    b.check(used <= STACK_LIMIT, "verify stack above 8 KiB");
    if K == 4 {
        calibrate(image, file, dst);
    }

    // A transfer through the receiver, checked in slices as the firmware does it, then the
    // switch.
    let Some(slots) = bufs.slots.take() else { return };
    let flash = RefFlash::new(slots, n);
    let mut store: ModelStore<RefFlash, Profile<f32, 3, M, S, K>> = ModelStore::boot(flash, key, bufs.scratch, dst);
    let mut rx = FlashReceiver::new();
    let crc = Crc32::of(image);
    let begin = FlashBeginRepr {
        image_size: n as u32,
        image_crc: crc,
        slot: None,
        resume: false,
        format_version: FORMAT_VERSION,
    };
    let mut ok = rx.on_begin(&mut store, &begin, Instant::ZERO).reason == FlashReason::Ok;
    let segments = n.div_ceil(SEGMENT_PAYLOAD);
    for seq in 0..segments {
        let d = &image[seq * SEGMENT_PAYLOAD..((seq + 1) * SEGMENT_PAYLOAD).min(n)];
        let Some(frame) = FlashDataRepr::new(seq as u16, d) else { break };
        ok &= rx.on_data(&mut store, &frame, Instant::ZERO).reason == FlashReason::Ok;
    }
    let end = FlashEndRepr { segment_count: segments as u16, image_crc: crc, action: FlashAction::VerifyAndActivate };
    ok &= rx.begin_end(&mut store, &end, Instant::ZERO).reason == FlashReason::Ok;
    b.check(ok, "transfer");
    let budget = FirmwareConfig::default().flash_budget;
    let (mut slices, mut max_ticks, mut max_stack) = (0u32, 0u32, 0u32);
    systick::start();
    let mut bank = ModelBank::new(src, dst);
    let status = loop {
        slices += 1;
        let ((t, st), used) = stack::high_water_in(PAINT_WINDOW, || {
            let t0 = systick::now();
            let st = rx.work(&mut store, bufs.scratch, bank.standby_mut(), &mut Budget::new(budget));
            (systick::since(t0, systick::now()), st)
        });
        max_ticks = max_ticks.max(t);
        max_stack = max_stack.max(used);
        if let Some(st) = st {
            break st;
        }
        if slices > 1_000_000 {
            break FlashStatusRepr { reason: FlashReason::Timeout, phase: rx.phase(), next_seq: 0, active_slot: None };
        }
    };
    b.check(status.reason == FlashReason::Ok && rx.activation_pending(), "sliced verification");
    hprintln!("f,slices,{},{},{},{}", name, slices, max_ticks * INSNS_PER_TICK, budget);
    hprintln!("r,stack,work-slice-{},{}", name, max_stack);
    b.check(max_stack <= STACK_LIMIT, "verification slice stack above 8 KiB");

    hprintln!("m,{},flash,activate,{}", b.k, name);
    let (ok, used) = stack::high_water(|| b.measure(|| activate_call(&mut rx, &mut store, &mut bank)));
    b.check(ok && bank.active_index() == Some(0) && bank.active().is_some(), "activation");
    hprintln!("r,stack,activate-{},{}", name, used);
    b.check(used <= STACK_LIMIT, "activation stack above 8 KiB");
    bufs.slots = Some(store.into_flash().into_slots());
}

impl RefFlash {
    fn into_slots(self) -> [&'static mut [u8]; 2] {
        self.image
    }
}

/// An empty model in a static (`init_in_place`: never on the stack).
macro_rules! static_model {
    ($t:ty) => {{
        static mut SLOT: MaybeUninit<$t> = MaybeUninit::uninit();
        // SAFETY: each expansion has its own static, reached once (the benchmark runs each
        // profile once, single-threaded).
        let slot = unsafe { &mut *addr_of_mut!(SLOT) };
        Model::init_in_place(slot, 0.0, 0.0)
    }};
}

/// The model of the lock-step run: `counts` centres per class around the flange, as
/// `ctl::model` places them (`seed` changes the numbers).
fn scene_model<const M: usize, const S: usize>(m: &mut Model<f32, 3, M, S, 1>, seed: u64, counts: &[usize]) {
    let params = RobotParams::<f32>::lwr4_omnirob();
    let q = JointVector::from_column_slice(&ctl::Q0);
    let pose = forward_kinematics(&params, &q);
    let obj = ctl::object();
    let rel = obj.rotation.inverse() * (pose.position - obj.position);
    let x = [rel.x as f64, rel.y as f64, rel.z as f64];
    let r = libm::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    let half = 0.5 * r + 0.05;
    let scene = synth::Scene { centre: x.map(|v| 0.5 * v), half, sigma: half / 3.0 };
    *m = synth::model(seed, counts, &scene);
}

/// Cycles timed before the flash (the median's sample).
const PRE: usize = 200;
/// Cycles timed after the switch.
const POST: usize = 100;
/// Most cycles of one run.
const MAX_CYCLES: usize = 6_000;
/// Cycles measured exactly (between `BENCH_MARK` writes) per run and profile: the plugin keeps
/// 4,096 marker writes in all, so the rest are timed on SysTick only.
const EXACT_PRE: usize = 100;
const EXACT_TOP: usize = 20;

/// What a run records per cycle: SysTick ticks and the phase (0 before the flash, 1 from the
/// first flash frame to the switch, 2 after it; 3 before the controller runs).
struct Trace {
    ticks: [u32; MAX_CYCLES],
    phase: [u8; MAX_CYCLES],
    /// The receiver's phase after the cycle (`FlashPhase` as u8).
    flash: [u8; MAX_CYCLES],
    len: usize,
}

static mut TRACES: [Trace; 2] =
    [const { Trace { ticks: [0; MAX_CYCLES], phase: [3; MAX_CYCLES], flash: [0; MAX_CYCLES], len: 0 } }; 2];

/// One `Firmware::cycle`, kept out of line: a root from which `scripts/bench-m4.sh` walks the
/// disassembly for soft-float f64 calls (the node's whole cycle: the protocol, the controller,
/// the slices of a flash check and the switch).
#[inline(never)]
fn cycle_call<const M: usize, const S: usize, A: CanBus, B: CanBus>(
    fw: &mut Firmware<RefFlash, M, S, 1>,
    now: Instant,
    arm: &mut A,
    base: &mut B,
    bank: &mut ModelBank<'_, M, S, 1>,
    scratch: &mut [u8],
) {
    fw.cycle(now, arm, base, bank, scratch);
}

/// One lock-step run: the controller runs the `counts` model around the flange; with `flash`, a
/// model of the same counts is flashed once the controller has run [`PRE`] cycles, checked and
/// switched to; the run ends [`POST`] cycles after the flash (or as long after the start without
/// it). Cycles whose index is in `exact` are measured between two `BENCH_MARK` writes, labelled
/// `label`. Returns false if the run failed.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn lockstep_run<const M: usize, const S: usize>(
    b: &mut Bench,
    name: &str,
    label: &str,
    bufs: &mut Buffers,
    banks: &mut [&mut Model<f32, 3, M, S, 1>; 2],
    counts: &[usize],
    flash: bool,
    cycles: usize,
    exact: &[u16],
    trace: &mut Trace,
) -> bool {
    let [bank_a, bank_b] = banks;
    let (bank_a, bank_b): (&mut Model<f32, 3, M, S, 1>, &mut Model<f32, 3, M, S, 1>) = (bank_a, bank_b);
    // The new model's signed image in `image`; the old one written to slot A, activated (as a
    // finished flash leaves it), and booted.
    scene_model(bank_b, 12, counts);
    let new_len = signed_image(bank_b, bufs.image);
    scene_model(bank_b, 11, counts);
    let old_len = signed_image(bank_b, bufs.scratch);
    let Some(slots) = bufs.slots.take() else { return false };
    let mut device = RefFlash::new(slots, old_len.max(new_len));
    let old = &bufs.scratch[..old_len];
    let crc = Crc32::of(old);
    let ok = device.write(Region::Image(Slot::A), 0, old).is_ok()
        && device.write(Region::Meta(Slot::A), 0, &SlotMeta::written_record(1, old_len as u32, crc)).is_ok()
        && device.write(Region::Meta(Slot::A), CONFIRM_OFFSET, &SlotMeta::confirm_record(1, crc)).is_ok();
    b.check(ok, "write the old model");
    let store: ModelStore<RefFlash, Profile<f32, 3, M, S, 1>> =
        ModelStore::boot(device, trusted(), bufs.scratch, bank_a);
    b.check(store.active_slot() == Some(Slot::A), "boot runs the old model");
    let booted = store.active_slot().map(|_| 0);
    let mut bank = ModelBank::with_active(bank_a, bank_b, booted);

    let params64 = RobotParams::<f64>::lwr4_omnirob();
    let mut fw = Firmware::new(
        FirmwareConfig::default(),
        controller_params(&params64),
        IkConfig::lwr4_omnirob(),
        ControllerConfig::default(),
        store,
        &mut bank,
        bufs.scratch,
    );
    // The rig's object where `ctl::object` puts it (the model's frame).
    let scene = SceneConfig { object_yaw: 0.3, ..SceneConfig::default() };
    let q0: JointVector<f64> = JointVector::from_iterator(ctl::Q0.iter().map(|v| f64::from(*v)));
    let mut rig = DriveRig::new(
        RigConfig::default(),
        Servos::new(ServoConfig::default(), params64, q0),
        ObjectSim::new(Scenario::Static, scene),
    );
    let arm_bus: SimBus<3, 64> = SimBus::new();
    let base_bus: SimBus<3, 64> = SimBus::new();
    let (Some(mut fw_arm), Some(mut fw_base), Some(mut rig_arm), Some(mut rig_base), Some(mut host_base)) =
        (arm_bus.attach(), base_bus.attach(), arm_bus.attach(), base_bus.attach(), base_bus.attach())
    else {
        return false;
    };
    let mut sender = FlashSender::new(&bufs.image[..new_len], FlashAction::VerifyAndActivate);
    let mut status = None;
    systick::start();
    let mut phase = 3u8;
    let (mut ran, mut post) = (0usize, 0usize);
    let mut outcome = None;
    let mut ok = true;
    trace.len = 0;
    for k in 0..cycles.min(MAX_CYCLES) {
        let t = Instant::from_millis(k as u64);
        let measured = exact.contains(&(k as u16));
        if measured {
            hprintln!(
                "m,{},fw-cycle,{},{},{},{}",
                b.k,
                name,
                label,
                ["pre", "flash", "post", "start"][usize::from(phase)],
                k
            );
        }
        let (mut t0, mut t1) = (0, 0);
        let ((), _) = stack::high_water_in(PAINT_WINDOW, || {
            if measured {
                mark();
            }
            t0 = systick::now();
            cycle_call(&mut fw, t, &mut fw_arm, &mut fw_base, &mut bank, bufs.scratch);
            t1 = systick::now();
            if measured {
                mark();
            }
        });
        if measured {
            b.k += 1;
        }
        trace.ticks[k] = systick::since(t0, t1);
        trace.phase[k] = phase;
        trace.flash[k] = fw.flash_phase() as u8;
        trace.len = k + 1;
        while let Ok(Some(f)) = rig_arm.receive() {
            rig.on_frame(t + Duration::from_micros(100), Bus::Arm, &f, &mut rig_arm);
        }
        while let Ok(Some(f)) = rig_base.receive() {
            rig.on_frame(t + Duration::from_micros(100), Bus::Base, &f, &mut rig_base);
        }
        rig.tick(t + Duration::from_micros(500), &mut rig_arm, &mut rig_base);
        while let Ok(Some(f)) = host_base.receive() {
            if let Ok(Message::FlashStatus(s)) = decode_frame(&f) {
                status = Some(s);
            }
        }
        if phase == 3 {
            if fw.controller_state() == State::Running {
                phase = 0;
            }
            continue;
        }
        if fw.controller_state() != State::Running {
            b.check(false, "the controller left Running during the flash run");
            ok = false;
            break;
        }
        ran += 1;
        match phase {
            0 if flash && ran == PRE => phase = 1,
            1 => match sender.step(t + Duration::from_micros(900), status.take().as_ref()) {
                SenderStep::Send(m) => {
                    let _ = host_base.transmit(&encode(&m));
                }
                SenderStep::Wait => {}
                SenderStep::Done(o) => {
                    outcome = Some(o);
                    phase = 2;
                }
            },
            2 => {
                post += 1;
                if post == POST {
                    break;
                }
            }
            _ => {}
        }
    }
    if flash {
        ok &= matches!(outcome, Some(FlashOutcome::Activated { slot: Some(Slot::B) }));
        b.check(ok, "flash while running");
        b.check(fw.stats().model_switches == 1 && bank.active_index() == Some(1), "one model switch");
    }
    bufs.slots = Some(fw.into_store().into_flash().into_slots());
    ok
}

/// Part 2 for one profile: the run without a flash, the run with it (both timed on SysTick),
/// then both again with the cycles that decide measured exactly. The flash's own cost per cycle
/// is the difference of the two runs (the control path is the same up to the switch). Prints
/// `r,flash-cycles,<profile>,<image bytes>,<median cycle>,<largest cycle of the flash>,
/// <its ratio to the median>,<largest flash cost in one cycle>,<its ratio to the median>,
/// <cycles of the flash>,<largest cycle before it>` (instructions by SysTick) and fails the run
/// if the flash adds more than a quarter of the median cycle to any cycle.
#[inline(never)]
fn lockstep<const M: usize, const S: usize>(
    b: &mut Bench,
    name: &str,
    bufs: &mut Buffers,
    mut banks: [&mut Model<f32, 3, M, S, 1>; 2],
    counts: &[usize],
) {
    // SAFETY: only this function uses the traces, once at a time.
    let [base, with] = unsafe { &mut *addr_of_mut!(TRACES) };
    if !lockstep_run(b, name, "", bufs, &mut banks, counts, true, MAX_CYCLES, &[], with) {
        return;
    }
    let n = with.len;
    if !lockstep_run(b, name, "", bufs, &mut banks, counts, false, n, &[], base) || base.len != n {
        b.check(false, "the run without a flash");
        return;
    }
    let phases = &with.phase;
    let in_phase = |p: u8| (0..n).filter(move |&k| phases[k] == p);
    let mut pre: [u32; PRE] = [0; PRE];
    let mut m = 0;
    for k in in_phase(0) {
        if m < PRE {
            pre[m] = with.ticks[k];
            m += 1;
        }
    }
    let pre_max = pre[..m].iter().copied().max().unwrap_or(0);
    pre[..m].sort_unstable();
    let median = pre.get(m / 2).copied().unwrap_or(0).max(1);
    let flash_cycles = in_phase(1).count();
    let cost = |k: usize| with.ticks[k].saturating_sub(base.ticks[k]);
    let (cycle_max, k_cycle) = in_phase(1).map(|k| (with.ticks[k], k)).max().unwrap_or((0, 0));
    let (cost_max, k_cost) = in_phase(1).map(|k| (cost(k), k)).max().unwrap_or((0, 0));
    let cycle_ratio = cycle_max as f32 / median as f32;
    let cost_ratio = cost_max as f32 / median as f32;
    hprintln!(
        "f,cycles,{},{},{},{},{},{},{},{},{}",
        name,
        with.ticks[..n].len(),
        median * INSNS_PER_TICK,
        cycle_max * INSNS_PER_TICK,
        cycle_ratio,
        cost_max * INSNS_PER_TICK,
        cost_ratio,
        flash_cycles,
        pre_max * INSNS_PER_TICK
    );
    hprintln!("f,cycles-at,{},largest-cycle,{},largest-cost,{}", name, k_cycle, k_cost);
    b.check(cost_ratio <= CYCLE_RATIO_LIMIT - 1.0, "the flash added more than 1/4 of the median cycle to a cycle");
    b.check(cycle_ratio <= CYCLE_RATIO_LIMIT, "a cycle of the flash took more than 1.25x the median cycle");
    // The cycles measured exactly: a sample of the cycles before the flash (the median), and
    // the slowest cycles and the costliest of the flash, in both runs.
    let mut exact = [0u16; EXACT_PRE + 2 * EXACT_TOP];
    let mut e = 0;
    for k in in_phase(0).take(EXACT_PRE) {
        exact[e] = k as u16;
        e += 1;
    }
    let mut by_cycle = [(0u32, 0usize); MAX_CYCLES];
    let mut by_cost = [(0u32, 0usize); MAX_CYCLES];
    let mut f = 0;
    for k in in_phase(1) {
        by_cycle[f] = (with.ticks[k], k);
        by_cost[f] = (cost(k), k);
        f += 1;
    }
    by_cycle[..f].sort_unstable_by(|x, y| y.cmp(x));
    by_cost[..f].sort_unstable_by(|x, y| y.cmp(x));
    for (_, k) in by_cycle[..f].iter().take(EXACT_TOP).chain(by_cost[..f].iter().take(EXACT_TOP)) {
        if !exact[..e].contains(&(*k as u16)) {
            exact[e] = *k as u16;
            e += 1;
        }
    }
    let exact = &exact[..e];
    lockstep_run(b, name, "flash", bufs, &mut banks, counts, true, n, exact, with);
    lockstep_run(b, name, "base", bufs, &mut banks, counts, false, n, exact, base);
}

/// Both parts, every profile.
#[inline(never)]
pub fn run(b: &mut Bench) {
    let mut bufs = buffers();
    profile::<3, 100, 1>(
        b,
        "f32-N3-M3-S100-K1",
        &mut bufs,
        [static_model!(Model<f32, 3, 3, 100, 1>), static_model!(Model<f32, 3, 3, 100, 1>)],
    );
    profile::<3, 256, 1>(
        b,
        "f32-N3-M3-S256-K1",
        &mut bufs,
        [static_model!(Model<f32, 3, 3, 256, 1>), static_model!(Model<f32, 3, 3, 256, 1>)],
    );
    profile::<3, 256, 4>(
        b,
        "f32-N3-M3-S256-K4",
        &mut bufs,
        [static_model!(Model<f32, 3, 3, 256, 4>), static_model!(Model<f32, 3, 3, 256, 4>)],
    );
    profile::<
        { asvm_core::profile::MAX_CLASSES },
        { asvm_core::profile::MAX_CENTRES },
        { asvm_core::profile::MAX_COMPONENTS },
    >(b, "f32-N3-standard", &mut bufs, [static_model!(Std), static_model!(Std)]);
    lockstep::<3, 34>(
        b,
        "M3-S34",
        &mut bufs,
        [static_model!(Model<f32, 3, 3, 34, 1>), static_model!(Model<f32, 3, 3, 34, 1>)],
        &[34; 3],
    );
    lockstep::<3, 256>(
        b,
        "M3-S256",
        &mut bufs,
        [static_model!(Model<f32, 3, 3, 256, 1>), static_model!(Model<f32, 3, 3, 256, 1>)],
        &[256; 3],
    );
}

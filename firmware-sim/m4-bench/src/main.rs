//! Bare-metal benchmark on QEMU's `mps2-an386` (Cortex-M4F, thumbv7em-none-eabihf).
//!
//! Every measured call is bracketed by two stores to `BENCH_MARK`; the `qemu-insncount` TCG
//! plugin (`../shared/tools/qemu-insncount`) records the executed-instruction count at each
//! store, so measurement k is the delta between marker writes 2k and 2k+1. Before each one the
//! program prints `m,<k>,<what>,...` over semihosting; `scripts/bench-m4.sh` joins the two and
//! subtracts the bracket's own cost (the `calib` measurements). It also prints, as `r,...` lines,
//! the stack high-water marks (painted stack) and the model sizes, and ends with `done` and a
//! semihosting exit code: 0 when every call succeeded.
//!
//! The models are the host benches' synthetic ones (`asvm-core/benches/common/synth.rs`) and
//! the controller setup is the host bench's (`firmware-sim/firmware/benches/common/ctl.rs`).
//!
//! `flash.rs` measures the model flash (decode, verify and activation per profile, the sliced
//! check, a flash while the loop runs; `f,...` lines). The plugin keeps 4,096 marker writes, so
//! long runs are timed on SysTick and only their decisive calls counted exactly.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::sync::atomic::{compiler_fence, AtomicU32, Ordering};

use asvm_core::{Evaluation, Model, Scalar};
use asvm_firmware::controller::{Controller, Instant, JointFeedback, ObjectPose, State, StepOutput};
use asvm_firmware::robot::{
    ik_step_with_jacobian, pose_and_jacobian, IkConfig, IkError, IkOutput, Jacobian, JointVector, Pose, RobotParams,
    Twist,
};
use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hprintln};

#[path = "../../firmware/benches/common/ctl.rs"]
mod ctl;
mod flash;
#[path = "../../../asvm-core/benches/common/synth.rs"]
mod synth;
mod worst;

/// The marker the plugin watches (its address comes from `nm`). In `.uninit`, so that the
/// start-up code's zeroing of `.bss` is not a marker write.
#[no_mangle]
#[link_section = ".uninit.BENCH_MARK"]
pub static BENCH_MARK: AtomicU32 = AtomicU32::new(0);

#[inline(always)]
fn mark() {
    compiler_fence(Ordering::SeqCst);
    BENCH_MARK.store(0, Ordering::Relaxed);
    compiler_fence(Ordering::SeqCst);
}

/// Counts measurements; a measurement is one bracketed call.
struct Bench {
    k: u32,
    failures: u32,
}

impl Bench {
    /// Runs `f` between two marker writes; returns its result.
    #[inline(always)]
    fn measure<R>(&mut self, f: impl FnOnce() -> R) -> R {
        mark();
        let r = f();
        mark();
        self.k += 1;
        r
    }

    fn check(&mut self, ok: bool, what: &str) {
        if !ok {
            self.failures += 1;
            hprintln!("FAIL {}", what);
        }
    }
}

const M: usize = 3;
const POINTS: usize = 16;

#[inline(never)]
fn eval_call<T: Scalar, const N: usize, const S: usize>(
    m: &Model<T, N, M, S, 1>,
    x: &[T; N],
    out: &mut Evaluation<T, N, M>,
) -> bool {
    m.evaluate_into(x, out).is_ok()
}

#[inline(never)]
fn bench_eval<T: Scalar, const N: usize, const S: usize>(b: &mut Bench, scalar: &str) {
    let scene = synth::Scene::<N>::unit();
    let model: Model<T, N, M, S, 1> = synth::model(7, &[S; M], &scene);
    let pts: [[T; N]; POINTS] = synth::points(7, &scene);
    let mut out = Evaluation::default();
    for (p, x) in pts.iter().enumerate() {
        hprintln!("m,{},eval,{},{},{},{}", b.k, scalar, N, S, p);
        let ok = b.measure(|| eval_call(black_box(&model), black_box(x), &mut out));
        black_box(&out);
        b.check(ok, "eval");
    }
}

#[inline(never)]
fn step_call(c: &mut Controller<'_, 3, 34, 1>, now: Instant, fb: &JointFeedback, obj: &ObjectPose) -> StepOutput {
    c.step(now, fb, obj)
}

#[inline(never)]
fn fk_call(p: &RobotParams<f32>, q: &JointVector<f32>) -> (Pose<f32>, Jacobian<f32>) {
    pose_and_jacobian(p, q)
}

#[inline(never)]
fn sigma_call(j: &Jacobian<f32>) -> Result<f32, IkError> {
    asvm_firmware::robot::dls::sigma_min(j)
}

#[inline(never)]
fn ik_call(
    p: &RobotParams<f32>,
    ik: &IkConfig<f32>,
    q: &JointVector<f32>,
    j: &Jacobian<f32>,
    twist: &Twist<f32>,
    prev: &JointVector<f32>,
) -> Result<IkOutput<f32>, IkError> {
    ik_step_with_jacobian(p, ik, q, j, twist, prev, 0.001)
}

const STEPS: u32 = 40;

#[inline(never)]
fn bench_step(b: &mut Bench) {
    let model = ctl::model();
    let mut c = ctl::controller(&model);
    let mut lp = ctl::Loop::new();
    for s in 0..STEPS {
        let (now, fb) = lp.inputs();
        hprintln!("m,{},step,{}", b.k, s);
        let out = b.measure(|| step_call(black_box(&mut c), black_box(now), black_box(&fb), black_box(&lp.object)));
        b.check(out.state == State::Running, "controller left Running");
        lp.advance(&out);
    }
    // What the step is made of, at the loop's last state: FK + Jacobian, the model evaluation
    // (as the controller does it), σ_min(J) (the Jacobi eigenvalues of JJᵀ, inside the IK) and
    // the whole velocity IK (DLS + limits).
    let params = RobotParams::<f32>::lwr4_omnirob();
    let ik = IkConfig::<f32>::lwr4_omnirob();
    let prev = JointVector::<f32>::zeros();
    let twist = Twist::<f32>::from_column_slice(&[0.05, -0.02, 0.01, 0.0, 0.0, 0.0]);
    for i in 0..4 {
        hprintln!("m,{},part,fk-jacobian,{}", b.k, i);
        let (pose, j) = b.measure(|| fk_call(black_box(&params), black_box(&lp.q)));
        let rel = lp.object.rotation.inverse() * (pose.position - lp.object.position);
        let x = [rel.x, rel.y, rel.z];
        let mut out = Evaluation::default();
        hprintln!("m,{},part,evaluate,{}", b.k, i);
        let ok = b.measure(|| eval_call(black_box(&model), black_box(&x), &mut out));
        b.check(ok, "evaluate");
        hprintln!("m,{},part,sigma-min,{}", b.k, i);
        let sm = b.measure(|| sigma_call(black_box(&j)));
        b.check(sm.is_ok(), "sigma_min");
        hprintln!("m,{},part,ik,{}", b.k, i);
        let r = b.measure(|| {
            ik_call(
                black_box(&params),
                black_box(&ik),
                black_box(&lp.q),
                black_box(&j),
                black_box(&twist),
                black_box(&prev),
            )
        });
        b.check(r.is_ok(), "ik");
    }
    // The FK's single-precision sin/cos per joint, and libm's sincosf it replaced (which computes
    // in f64: soft-float here).
    for i in 0..4 {
        hprintln!("m,{},part,sin-cos,{}", b.k, i);
        let r = b.measure(|| asvm_firmware::robot::trig::sin_cos_f32(black_box(0.3 + 0.2 * i as f32)));
        black_box(r);
        hprintln!("m,{},part,libm-sincosf,{}", b.k, i);
        let r = b.measure(|| libm::sincosf(black_box(0.3 + 0.2 * i as f32)));
        black_box(r);
    }
    // Stack high-water mark of one more step.
    let (now, fb) = lp.inputs();
    let (out, used) =
        stack::high_water(|| step_call(black_box(&mut c), black_box(now), black_box(&fb), black_box(&lp.object)));
    b.check(out.state == State::Running, "controller left Running");
    hprintln!("r,stack,step,{}", used);
}

#[inline(never)]
fn bench_eval_stack(b: &mut Bench) {
    let scene = synth::Scene::<3>::unit();
    let model: Model<f32, 3, M, 100, 1> = synth::model(7, &[100; M], &scene);
    let x: [[f32; 3]; 1] = synth::points(7, &scene);
    let mut out = Evaluation::default();
    let (ok, used) = stack::high_water(|| eval_call(black_box(&model), black_box(&x[0]), &mut out));
    b.check(ok, "eval");
    hprintln!("r,stack,eval-f32-N3-S100,{}", used);
}

/// The Cortex-M4F kernel of f32, N = 3 classes against the portable Rust loop: h and ∇h must be
/// the same bits, at random points, at the centres themselves, far from every centre (kernels
/// dropped) and on a narrower kernel; prints `k,<comparisons>,<mismatches>`.
#[inline(never)]
fn check_kernel<const S: usize>(b: &mut Bench, seed: u64, scene: &synth::Scene<3>, compared: &mut u32, bad: &mut u32) {
    let model: Model<f32, 3, M, S, 1> = synth::model(seed, &[S; M], scene);
    let bad_before = *bad;
    let pts: [[f32; 3]; 32] = synth::points(seed, scene);
    let far = [[40.0, -3.0, 2.5], [1e6, 1e6, -1e6], [scene.centre[0] as f32 + 3.0 * scene.sigma as f32, 0.0, 0.0]];
    for class in &model.classes {
        let at_centres = class.centres().iter().take(8).map(|c| c.x);
        for x in pts.iter().copied().chain(far).chain(at_centres).chain([class.attractor]) {
            let (mut g1, mut g2) = ([0.0f32; 3], [0.0f32; 3]);
            let h1 = class.value_and_gradient(black_box(&x), &mut g1);
            let h2 = class.value_and_gradient_portable(black_box(&x), &mut g2);
            *compared += 1;
            if h1.to_bits() != h2.to_bits() || g1.map(f32::to_bits) != g2.map(f32::to_bits) {
                *bad += 1;
            }
        }
    }
    b.check(*bad == bad_before, "the M4 kernel differs from the portable loop");
}

#[inline(never)]
fn check_kernels(b: &mut Bench) {
    let (mut compared, mut bad) = (0, 0);
    let narrow = synth::Scene { centre: [0.4, -0.2, 0.3], half: 2.0, sigma: 0.08 };
    check_kernel::<20>(b, 11, &synth::Scene::unit(), &mut compared, &mut bad);
    check_kernel::<101>(b, 12, &synth::Scene::unit(), &mut compared, &mut bad);
    check_kernel::<100>(b, 13, &narrow, &mut compared, &mut bad);
    check_kernel::<3>(b, 14, &narrow, &mut compared, &mut bad);
    hprintln!("k,{},{}", compared, bad);
}

type Sized256 = Model<f32, 3, 3, 256, 1>;
type Sized256Lpv = Model<f32, 3, 3, 256, 4>;
type ParseModel = Model<f32, 3, 3, 100, 1>;

#[inline(never)]
fn parse_call(bytes: &[u8]) -> bool {
    let m = ParseModel::from_bytes(bytes);
    black_box(&m);
    m.is_ok()
}

#[inline(never)]
fn bench_sizes_and_parse(b: &mut Bench) {
    hprintln!("r,ram,model-f32-N3-M3-S256-K1,{}", core::mem::size_of::<Sized256>());
    hprintln!("r,ram,model-f32-N3-M3-S256-K4,{}", core::mem::size_of::<Sized256Lpv>());
    hprintln!("r,ram,model-f32-N3-M3-S34-K1,{}", core::mem::size_of::<ctl::CtlModel>());
    hprintln!("r,ram,model-f32-N3-standard,{}", core::mem::size_of::<asvm_core::profile::Standard<f32, 3>>());
    hprintln!("r,ram,controller-M3-S34-K1,{}", core::mem::size_of::<Controller<'static, 3, 34, 1>>());
    hprintln!("r,max-bytes,model-f32-N3-M3-S256-K1,{}", Sized256::MAX_BYTES);
    {
        let m: Sized256 = synth::model(3, &[256; 3], &synth::Scene::unit());
        let mut buf = [0u8; Sized256::MAX_BYTES];
        match m.to_bytes(&mut buf) {
            Ok(n) => hprintln!("r,flash,model-f32-N3-M3-S256-K1,{}", n),
            Err(_) => b.check(false, "to_bytes S256"),
        }
    }
    let m: ParseModel = synth::model(7, &[100; 3], &synth::Scene::unit());
    let mut buf = [0u8; ParseModel::MAX_BYTES];
    let Ok(n) = m.to_bytes(&mut buf) else {
        b.check(false, "to_bytes S100");
        return;
    };
    hprintln!("r,flash,model-f32-N3-M3-S100-K1,{}", n);
    for i in 0..4 {
        hprintln!("m,{},parse,f32,3,100,{}", b.k, i);
        let ok = b.measure(|| parse_call(black_box(&buf[..n])));
        b.check(ok, "parse");
    }
}

#[entry]
fn main() -> ! {
    let mut b = Bench { k: 0, failures: 0 };
    for i in 0..8 {
        hprintln!("m,{},calib,{}", b.k, i);
        b.measure(|| ());
    }
    bench_eval::<f32, 2, 20>(&mut b, "f32");
    bench_eval::<f32, 2, 100>(&mut b, "f32");
    bench_eval::<f32, 2, 500>(&mut b, "f32");
    bench_eval::<f32, 3, 20>(&mut b, "f32");
    bench_eval::<f32, 3, 100>(&mut b, "f32");
    bench_eval::<f32, 3, 500>(&mut b, "f32");
    bench_eval::<f64, 2, 20>(&mut b, "f64");
    bench_eval::<f64, 2, 100>(&mut b, "f64");
    bench_eval::<f64, 2, 500>(&mut b, "f64");
    bench_eval::<f64, 3, 20>(&mut b, "f64");
    bench_eval::<f64, 3, 100>(&mut b, "f64");
    bench_eval::<f64, 3, 500>(&mut b, "f64");
    bench_step(&mut b);
    check_kernels(&mut b);
    bench_eval_stack(&mut b);
    bench_sizes_and_parse(&mut b);
    worst::search(&mut b);
    flash::run(&mut b);
    hprintln!("done,{},{}", b.k, b.failures);
    debug::exit(if b.failures == 0 { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {
        cortex_m::asm::wfi();
    }
}

/// Stack painting: fill the stack below the caller with a pattern, run the code, find the
/// lowest word that changed.
mod stack {
    const PATTERN: u32 = 0xA5C3_5A3C;
    /// Bytes painted below the current stack pointer.
    const WINDOW: u32 = 128 * 1024;

    #[inline(never)]
    fn paint(top: u32, window: u32) {
        // Stop short of this function's own frame.
        let here = cortex_m::register::msp::read() & !3;
        let mut a = top - window;
        while a < here - 64 {
            // SAFETY: [top − window, here − 64) is below every live frame (the stack grows down
            // from `top` and this function's frame is at `here`) and inside RAM (the stack starts
            // at the top of 4 MiB and the benchmark's frames are far smaller than that).
            unsafe { core::ptr::write_volatile(a as *mut u32, PATTERN) };
            a += 4;
        }
    }

    /// Runs `f` and returns its result and the bytes of stack it used below the caller's frame
    /// (`WINDOW` if it used all the painted window: the true use is then larger).
    #[inline(always)]
    pub fn high_water<R>(f: impl FnOnce() -> R) -> (R, u32) {
        high_water_in(WINDOW, f)
    }

    /// [`high_water`] painting only `window` bytes (≤ `WINDOW`; for measurements repeated every
    /// cycle).
    #[inline(always)]
    pub fn high_water_in<R>(window: u32, f: impl FnOnce() -> R) -> (R, u32) {
        let window = window.min(WINDOW);
        let top = cortex_m::register::msp::read() & !3;
        paint(top, window);
        let r = f();
        let mut a = top - window;
        // SAFETY: the same window, which the code above painted; reads only.
        while a < top && unsafe { core::ptr::read_volatile(a as *const u32) } == PATTERN {
            a += 4;
        }
        (r, top - a)
    }
}

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    hprintln!("FAIL hard fault at pc {:#x}", ef.pc());
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("FAIL panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}

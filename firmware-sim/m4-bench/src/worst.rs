//! The controller step's worst case, searched on the emulated Cortex-M4F itself (issue #14).
//!
//! A step's work depends on its state: near a singularity the IK runs Jacobi sweeps for σ_min
//! (at most `dls::MAX_SWEEPS` per solve, `ik::SWEEP_BUDGET` per step), near a position limit it
//! re-solves with joints held (at most `ik::MAX_HELD` times). The model is M = 3 classes of 100
//! support vectors each, with kernels wide enough that no term is skipped anywhere the flange
//! can be (the evaluator's most expensive case at every pose).
//!
//! A state is the measured joint position `q`, the joint position `hold` at which the step
//! before it latched the orientation hold (so `q` against `hold` sets the orientation error),
//! a few steps from `hold` toward `q` before it (so the previous command, which the
//! acceleration limits act on, is not zero), and an offset of the object (which sets the DS
//! velocity). The search:
//!
//! 1. times the step of [`SAMPLES`] random states on SysTick: near the stretched-arm
//!    singularity (a2, a4, a6 ≈ 0), near the wrist singularity (a6 ≈ 0), with one to three arm
//!    joints at or near a position limit, and both at once;
//! 2. climbs from the [`STARTS`] slowest of them: [`CLIMB`] times, moves one to three
//!    coordinates of the state (by up to ±0.05 rad or m, or onto a limit) and keeps the move when
//!    the step is not faster;
//! 3. measures the [`REPORTED`] slowest states found exactly (between two `BENCH_MARK` writes,
//!    for the instruction-count plugin) and prints each as a `w,...` line: the SysTick
//!    estimate, the IK's work (solves, sweeps, cap hit, held joints) and the state.
//!
//! Under `-icount shift=0` QEMU runs one instruction per virtual nanosecond and clocks SysTick
//! at mps2-an386's 25 MHz: one tick is 40 instructions, so the search sees every step to within
//! 40 instructions, and fails the run (`FAIL` line) if any exceeds [`LIMIT`] by that estimate,
//! with or without the plugin.

use core::hint::black_box;

use asvm_core::Model;
use asvm_firmware::controller::{Controller, ControllerConfig, Instant, JointFeedback, ObjectPose, State, StepOutput};
use asvm_firmware::robot::{IkConfig, JointVector, RobotParams, DOF};
use cortex_m_semihosting::hprintln;
use nalgebra::Vector3;

use super::{ctl, synth, Bench};

/// The model of the worst case: M = 3, 100 support vectors per class.
pub type WorstModel = Model<f32, 3, 3, 100, 1>;

/// Random states timed before the climb.
pub const SAMPLES: u32 = 10_240;
/// States the climb starts from.
pub const STARTS: usize = 8;
/// Moves tried from each start.
pub const CLIMB: u32 = 400;
/// States measured exactly at the end.
pub const REPORTED: usize = 8;
/// The bound on one step (instructions).
pub const LIMIT: u32 = 50_000;
/// Instructions per SysTick tick under `-icount shift=0` on mps2-an386.
const INSNS_PER_TICK: u32 = 40;

/// What one measured step starts from (see the module docs).
#[derive(Clone, Copy, Debug)]
pub struct Start {
    pub q: [f32; DOF],
    pub hold: [f32; DOF],
    pub object: [f32; 3],
    pub lead: u8,
}

/// The model: kernels of σ = 2 m over a box of ±1.5 m around the object's origin, so that at
/// the flange (within a few metres of the object) no kernel term underflows.
pub fn model() -> WorstModel {
    let scene = synth::Scene { centre: [0.0, 0.0, 0.0], half: 1.5, sigma: 2.0 };
    synth::model(23, &[100; 3], &scene)
}

fn object(offset: &[f32; 3]) -> ObjectPose {
    let mut o = ctl::object();
    o.position += Vector3::new(offset[0], offset[1], offset[2]);
    o
}

fn now(k: u32) -> Instant {
    Instant::from_micros(u64::from(k) * 1000)
}

#[inline(never)]
fn step_call(c: &mut Controller<'_, 3, 100, 1>, now: Instant, fb: &JointFeedback, obj: &ObjectPose) -> StepOutput {
    c.step(now, fb, obj)
}

/// SysTick, counting down from 2²⁴ − 1 at the core clock (also `flash.rs`'s timer).
pub(crate) mod systick {
    use cortex_m::peripheral::{syst::SystClkSource, SYST};

    pub fn start() {
        // SAFETY: the benchmark is single-threaded with no interrupts enabled; its parts that time
        // with SysTick run one after another and each starts it here before it reads it.
        #[allow(unsafe_code)]
        let mut p = unsafe { cortex_m::Peripherals::steal() };
        p.SYST.set_clock_source(SystClkSource::Core);
        p.SYST.set_reload(0x00FF_FFFF);
        p.SYST.clear_current();
        p.SYST.enable_counter();
    }

    #[inline(always)]
    pub fn now() -> u32 {
        SYST::get_current()
    }

    /// Ticks from `t0` to `t1` (a down-counter of 24 bits).
    pub fn since(t0: u32, t1: u32) -> u32 {
        t0.wrapping_sub(t1) & 0x00FF_FFFF
    }
}

/// Runs the steps of `s` on a fresh controller; returns the last step's SysTick ticks and output.
fn run(model: &WorstModel, s: &Start, exact: Option<&mut Bench>) -> (u32, StepOutput) {
    let mut c =
        Controller::new(model, RobotParams::lwr4_omnirob(), IkConfig::lwr4_omnirob(), ControllerConfig::default());
    c.start();
    let obj = object(&s.object);
    let hold = JointVector::from_column_slice(&s.hold);
    let q = JointVector::from_column_slice(&s.q);
    let mut k = 1;
    step_call(&mut c, now(k), &JointFeedback::fresh(hold), &obj);
    for i in 1..=u32::from(s.lead) {
        k += 1;
        let f = i as f32 / (f32::from(s.lead) + 1.0);
        let at = hold + (q - hold) * f;
        step_call(&mut c, now(k), &JointFeedback::fresh(at), &obj);
    }
    k += 1;
    let fb = JointFeedback::fresh(q);
    match exact {
        Some(b) => {
            let out = b.measure(|| step_call(black_box(&mut c), black_box(now(k)), black_box(&fb), black_box(&obj)));
            (0, out)
        }
        None => {
            let t0 = systick::now();
            let out = step_call(black_box(&mut c), black_box(now(k)), black_box(&fb), black_box(&obj));
            let t1 = systick::now();
            (systick::since(t0, t1), out)
        }
    }
}

/// The controller's IK work of a step output, as `solves,sweeps,capped,held`.
fn work(out: &StepOutput) -> (u8, u8, bool, u16) {
    out.ik.map_or((0, 0, false, out.held), |w| (w.solves, w.sweeps, w.capped, out.held))
}

struct Sampler {
    rng: synth::Rng,
    params: RobotParams<f32>,
}

impl Sampler {
    fn u(&mut self, lo: f32, hi: f32) -> f32 {
        self.rng.uniform(f64::from(lo), f64::from(hi)) as f32
    }

    fn below(&mut self, n: u32) -> u32 {
        (self.rng.next_u64() % u64::from(n)) as u32
    }

    fn random_q(&mut self) -> [f32; DOF] {
        let l = self.params.limits;
        core::array::from_fn(|i| match i {
            0 | 1 => self.u(-2.0, 2.0),
            2 => self.u(-core::f32::consts::PI, core::f32::consts::PI),
            _ => self.u(l.lower[i], l.upper[i]),
        })
    }

    /// Arm joint `i` at most `gap` from one of its limits (inside).
    fn near_limit(&mut self, q: &mut [f32; DOF], i: usize, gap: f32) {
        let l = self.params.limits;
        let g = self.u(0.0, gap);
        q[i] = if self.below(2) == 0 { l.upper[i] - g } else { l.lower[i] + g };
    }

    fn sample(&mut self, n: u32) -> Start {
        let mut q = self.random_q();
        let kind = n % 4;
        if kind == 0 || kind == 2 {
            for i in [4, 6, 8] {
                q[i] = self.u(-0.05, 0.05);
            }
        }
        if kind == 3 {
            q[8] = self.u(-0.02, 0.02);
        }
        if kind >= 1 {
            for _ in 0..1 + self.below(3) {
                let i = 3 + self.below(7) as usize;
                self.near_limit(&mut q, i, 0.05);
            }
        }
        let spread = if self.below(2) == 0 { 0.05 } else { 0.6 };
        let hold = core::array::from_fn(|i| q[i] + self.u(-spread, spread));
        let object = core::array::from_fn(|_| self.u(-0.3, 0.3));
        Start { q, hold, object, lead: self.below(4) as u8 }
    }

    /// `s` with one to three coordinates moved.
    fn neighbour(&mut self, s: &Start) -> Start {
        let mut t = *s;
        let l = self.params.limits;
        for _ in 0..1 + self.below(3) {
            let which = self.below(2 * DOF as u32 + 4) as usize;
            let d = self.u(-0.05, 0.05);
            match which {
                i if i < DOF => {
                    if i >= 3 && self.below(5) == 0 {
                        self.near_limit(&mut t.q, i, 0.01);
                    } else {
                        t.q[i] += d;
                    }
                }
                i if i < 2 * DOF => t.hold[i - DOF] += 4.0 * d,
                i if i < 2 * DOF + 3 => t.object[i - 2 * DOF] += d,
                _ => t.lead = self.below(4) as u8,
            }
        }
        for i in 3..DOF {
            t.q[i] = t.q[i].max(l.lower[i]).min(l.upper[i]);
        }
        t
    }
}

fn print_start(i: usize, insns: u32, out: &StepOutput, s: &Start) {
    let (solves, sweeps, capped, held) = work(out);
    let st = match out.state {
        State::Running => "running",
        State::Stopping => "stopping",
        State::Idle => "idle",
        State::Fault => "fault",
    };
    hprintln!(
        "w,{},{},{},{},{},{},{},{:?},{:?},{:?},{}",
        i,
        insns,
        st,
        solves,
        sweeps,
        u8::from(capped),
        held,
        s.q,
        s.hold,
        s.object,
        s.lead
    );
}

/// The search; see the module docs.
#[inline(never)]
pub fn search(b: &mut Bench) {
    systick::start();
    let model = model();
    let mut sampler = Sampler { rng: synth::Rng(0x0057_0E57), params: RobotParams::lwr4_omnirob() };
    let mut best: [(u32, Start); STARTS] = [(0, sampler.sample(0)); STARTS];
    let (mut capped, mut running) = (0u32, 0u32);
    for n in 0..SAMPLES {
        let s = sampler.sample(n);
        let (t, out) = run(&model, &s, None);
        capped += u32::from(work(&out).2);
        running += u32::from(out.state == State::Running);
        if let Some(slot) = (0..STARTS).min_by_key(|&k| best[k].0) {
            if t > best[slot].0 {
                best[slot] = (t, s);
            }
        }
    }
    let sampled_max = best.iter().map(|b| b.0).max().unwrap_or(0);
    hprintln!("ws,sampled,{},{},{},{}", SAMPLES, running, capped, sampled_max * INSNS_PER_TICK);
    for entry in best.iter_mut() {
        for _ in 0..CLIMB {
            let s = sampler.neighbour(&entry.1);
            let (t, _) = run(&model, &s, None);
            if t >= entry.0 {
                *entry = (t, s);
            }
        }
    }
    best.sort_unstable_by(|x, y| y.0.cmp(&x.0));
    let climbed_max = best[0].0 * INSNS_PER_TICK;
    hprintln!("ws,climbed,{},{}", STARTS as u32 * CLIMB, climbed_max);
    for (i, (t, s)) in best.iter().take(REPORTED).enumerate() {
        let (_, out) = run(&model, s, None);
        print_start(i, t * INSNS_PER_TICK, &out, s);
        hprintln!("m,{},worst-step,f32,3,100,{}", b.k, i);
        run(&model, s, Some(b));
    }
    b.check(climbed_max <= LIMIT, "worst step above 50,000 instructions (SysTick estimate)");
}

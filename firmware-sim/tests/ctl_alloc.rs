//! The controller's step (and the whole lock-step simulation) never allocates: a counting
//! global allocator sees no allocation during the loop. It counts only this thread's
//! allocations: the test harness's own threads allocate whenever they like (seen in CI: 4
//! allocations by libtest's main thread while the loop ran).
#![allow(unsafe_code)]

#[path = "../firmware/tests/ctl_common/mod.rs"]
mod ctl_common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use asvm_firmware::controller::{Controller, ControllerConfig, Instant, JointFeedback, ObjectPose, State};
use asvm_firmware::robot::{IkConfig, JointVector, RobotParams};
use firmware_sim::plant::{simulate, Scenario, SceneConfig, ServoConfig};
use nalgebra::{Rotation3, Vector3};

struct Counting;

thread_local! {
    // `const` and without a destructor, so reading it never allocates or registers anything.
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCS.with(Cell::get)
}

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_counter_sees_this_threads_allocations_and_not_another_threads() {
    let before = allocations();
    let v = std::hint::black_box(vec![1u8, 2, 3].into_boxed_slice());
    assert_eq!(allocations() - before, 1);
    assert_eq!(v.len(), 3);

    let before = allocations();
    std::thread::spawn(|| {
        for i in 0..1000 {
            std::hint::black_box(vec![0u8; 16 + i]);
        }
    })
    .join()
    .unwrap();
    // Spawning allocates a few times here (the handle, the packet); the other thread's 1000
    // vectors are not counted.
    let here = allocations() - before;
    assert!((1..100).contains(&here), "{here}");
}

#[test]
fn step_and_simulation_do_not_allocate() {
    let m = ctl_common::model();
    let params = RobotParams::<f32>::lwr4_omnirob();
    let mut c = Controller::new(&m, params, IkConfig::lwr4_omnirob(), ControllerConfig::default());
    let mut q: JointVector<f32> = JointVector::from_column_slice(&[0.0, 0.0, 0.0, 0.3, 0.6, -0.2, -1.2, 0.1, 0.8, 0.0]);
    let mut outputs = [JointVector::<f32>::zeros(); 4];

    let before = allocations();
    c.start();
    for k in 0..2000u32 {
        let t = k as f64 * 0.001;
        let obj = ObjectPose {
            rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3 * t as f32),
            position: Vector3::new(1.0 + 0.05 * t as f32, 0.2, 0.87),
        };
        let mut fb = JointFeedback::fresh(q);
        if k == 1500 {
            fb.q[3] = f32::NAN; // fault path too
        }
        let o = c.step(Instant::from_micros(u64::from(k) * 1000), &fb, &obj);
        q += o.qdot * 0.001;
        outputs[(k % 4) as usize] = o.qdot;
    }
    c.estop(Instant::from_micros(2_000_000));
    c.reset();
    let during_controller = allocations() - before;
    assert_eq!(c.state(), State::Idle);

    let p64 = RobotParams::<f64>::lwr4_omnirob();
    let q0 = JointVector::from_column_slice(&[0.0, 0.0, 0.0, 0.3, 0.6, -0.2, -1.2, 0.1, 0.8, 0.0]);
    let scene = SceneConfig { max_time: 1.5, ..SceneConfig::default() };
    let before = allocations();
    let mut cycles = 0u64;
    let out = simulate(
        &m,
        &p64,
        ServoConfig::default(),
        scene,
        Scenario::Rotated,
        q0,
        ControllerConfig::default(),
        IkConfig::lwr4_omnirob(),
        |_| cycles += 1,
    );
    let during_sim = allocations() - before;

    assert_eq!(during_controller, 0, "controller steps allocated");
    assert_eq!(during_sim, 0, "simulation allocated");
    assert!(cycles > 100 && out.cycles == cycles);
    assert!(outputs.iter().all(|o| o.iter().all(|v| v.is_finite())));
}

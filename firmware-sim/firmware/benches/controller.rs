//! One controller step (`Controller::step` in Running: FK + Jacobian, the A-SVM evaluation, the
//! orientation hold and the DLS velocity IK with its limits) on the default 10-DOF robot with a
//! synthetic model of M = 3 classes, 100 support vectors in all, N = 3, f32 (the firmware's
//! scalar). The same setup runs on the emulated Cortex-M4F in `firmware-sim/m4-bench`.
#![allow(unsafe_code)]

#[path = "../../../asvm-core/benches/common/alloc_count.rs"]
mod alloc_count;
#[path = "common/ctl.rs"]
mod ctl;
#[path = "../../../asvm-core/benches/common/synth.rs"]
mod synth;

use std::hint::black_box;

use asvm_firmware::controller::State;
use criterion::{criterion_group, criterion_main, Criterion};

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

fn step(c: &mut Criterion) {
    let model = Box::new(ctl::model());
    let mut ctl = ctl::controller(&model);
    let mut lp = ctl::Loop::new();
    let allocs = alloc_count::per_call(1000, || {
        let (now, fb) = lp.inputs();
        let out = ctl.step(now, &fb, &lp.object);
        assert_eq!(out.state, State::Running, "the benchmark loop left Running");
        lp.advance(&out);
    });
    println!("controller/step: {allocs} allocations per call");
    assert_eq!(allocs, 0.0);

    // Steps of one long run: the state stays Running (checked after).
    let mut ctl = ctl::controller(&model);
    let mut lp = ctl::Loop::new();
    let mut last = State::Running;
    c.bench_function("controller/step/M3-SV100-N3", |b| {
        b.iter(|| {
            // Restart every 100 s of simulated time, before the f32 clock loses its millisecond.
            if lp.k >= 100_000 {
                ctl = ctl::controller(&model);
                lp = ctl::Loop::new();
            }
            let (now, fb) = lp.inputs();
            let out = ctl.step(black_box(now), black_box(&fb), black_box(&lp.object));
            last = out.state;
            lp.advance(&out);
        })
    });
    assert_eq!(last, State::Running, "the benchmark loop left Running");
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = step
}
criterion_main!(benches);

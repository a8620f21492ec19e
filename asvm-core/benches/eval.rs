//! Full evaluation (h of every class, ∇h of the winner, base DS, modulated velocity) of
//! synthetic models: N = 2 and 3, M = 3 classes, S = 20, 100, 500 support vectors per class, f32
//! and f64. Throughput is in support-vector·class evaluations, so criterion's "elem/s" is the
//! inverse of the cost per support vector per class. `scripts/bench-all.sh` turns the medians
//! into `BENCHMARKS.md`'s tables and plots.
#![allow(unsafe_code)]

#[path = "common/alloc_count.rs"]
mod alloc_count;
#[path = "common/synth.rs"]
mod synth;

use std::hint::black_box;

use asvm_core::{Evaluation, Model, Scalar};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

const M: usize = 3;
const POINTS: usize = 64;

fn bench_one<T: Scalar, const N: usize, const S: usize>(c: &mut Criterion, scalar: &str) {
    let scene = synth::Scene::<N>::unit();
    let model: Box<Model<T, N, M, S, 1>> = Box::new(synth::model(7, &[S; M], &scene));
    let pts: [[T; N]; POINTS] = synth::points(7, &scene);
    let mut out = Evaluation::default();
    let mut i = 0usize;
    let allocs = alloc_count::per_call(1000, || {
        model.evaluate_into(black_box(&pts[i % POINTS]), &mut out).unwrap();
        i += 1;
    });
    println!("eval/{scalar}/N{N}/S{S}: {allocs} allocations per call");
    assert_eq!(allocs, 0.0);

    let mut g = c.benchmark_group(format!("eval/{scalar}/N{N}"));
    g.throughput(Throughput::Elements((M * S) as u64));
    g.bench_function(BenchmarkId::from_parameter(S), |b| {
        let mut i = 0usize;
        b.iter(|| {
            let r = model.evaluate_into(black_box(&pts[i % POINTS]), &mut out);
            i = i.wrapping_add(1);
            black_box(r).ok();
            black_box(&out);
        })
    });
    g.finish();
}

fn eval(c: &mut Criterion) {
    bench_one::<f32, 2, 20>(c, "f32");
    bench_one::<f32, 2, 100>(c, "f32");
    bench_one::<f32, 2, 500>(c, "f32");
    bench_one::<f32, 3, 20>(c, "f32");
    bench_one::<f32, 3, 100>(c, "f32");
    bench_one::<f32, 3, 500>(c, "f32");
    bench_one::<f64, 2, 20>(c, "f64");
    bench_one::<f64, 2, 100>(c, "f64");
    bench_one::<f64, 2, 500>(c, "f64");
    bench_one::<f64, 3, 20>(c, "f64");
    bench_one::<f64, 3, 100>(c, "f64");
    bench_one::<f64, 3, 500>(c, "f64");
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = eval
}
criterion_main!(benches);

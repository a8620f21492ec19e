//! Model parsing: `Model::from_bytes` (framing, CRC, postcard body, every content check) of
//! synthetic f32 models with N = 3, M = 3 and S = 20, 100, 500 centres per class, into a model of
//! exactly that capacity. Throughput is in bytes of the file.
#![allow(unsafe_code)]

#[path = "common/alloc_count.rs"]
mod alloc_count;
#[path = "common/synth.rs"]
mod synth;

use std::hint::black_box;

use asvm_core::Model;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

fn bench_one<const S: usize>(c: &mut Criterion) {
    type Mdl<const S: usize> = Model<f32, 3, 3, S, 1>;
    let scene = synth::Scene::<3>::unit();
    let model: Box<Mdl<S>> = Box::new(synth::model(7, &[S; 3], &scene));
    let mut buf = vec![0u8; Mdl::<S>::MAX_BYTES];
    let len = model.to_bytes(&mut buf).unwrap();
    let bytes = &buf[..len];
    let allocs = alloc_count::per_call(100, || {
        let m = Mdl::<S>::from_bytes(black_box(bytes)).unwrap();
        black_box(&m);
    });
    println!("parse/f32/N3/S{S}: {len} bytes, {allocs} allocations per call");
    assert_eq!(allocs, 0.0);
    let mut g = c.benchmark_group("parse/f32/N3");
    g.throughput(Throughput::Bytes(len as u64));
    g.bench_function(BenchmarkId::from_parameter(S), |b| {
        b.iter(|| black_box(Mdl::<S>::from_bytes(black_box(bytes))).is_ok())
    });
    g.finish();
}

fn parse(c: &mut Criterion) {
    bench_one::<20>(c);
    bench_one::<100>(c);
    bench_one::<500>(c);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = parse
}
criterion_main!(benches);

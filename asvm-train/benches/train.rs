//! Training time of the built-in curved 2-D example (4 attractors, linear base DS, σ = 0.3 and
//! C = 10 given explicitly: [`TrainOptions::default`] takes σ from the data, which changes with
//! the size of the set) at small sizes, with the full and the working-set solver. The whole curve (500 to 28,000 points)
//! takes minutes per point and is measured by `scripts/bench-train.sh` instead, with repeats.

use std::hint::black_box;
use std::path::Path;

use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::fit::SolverKind;
use asvm_train::train::{train, BaseDsChoice, TrainOptions};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

/// The σ of the figures in BENCHMARKS.md (the default before σ was taken from the data).
const SIGMA: f64 = 0.3;

fn fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("train/curved-2d");
    // demos per class × samples per demo × 4 classes
    for (demos, samples) in [(5usize, 25usize), (5, 50)] {
        let points = demos * samples * 4;
        let data = generate(ExampleKind::Curved2d, &ExampleOptions { demos, samples, ..ExampleOptions::default() });
        g.throughput(Throughput::Elements(points as u64));
        for (name, solver) in [("full", SolverKind::Full), ("working-set", SolverKind::WorkingSet)] {
            let mut o =
                TrainOptions { sigma: SIGMA, c: 10.0, base_ds: BaseDsChoice::Linear, ..TrainOptions::default() };
            o.fit.solver = solver;
            g.bench_with_input(BenchmarkId::new(name, points), &data, |b, data| {
                b.iter(|| black_box(train(data, Path::new("bench.csv"), &o, &|_, _| {}).expect("trains")))
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).warm_up_time(std::time::Duration::from_secs(1)).measurement_time(std::time::Duration::from_secs(20));
    targets = fit
}
criterion_main!(benches);

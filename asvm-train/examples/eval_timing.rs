//! The Rust side of the Python package's evaluation-overhead benchmark (`asvm-py/bench/bench.py`):
//! times, in one thread, what `Model.velocity` and `Model.evaluate` compute per point (the core
//! evaluator through `analysis::Field`, as the package calls it), without Python.
//!
//!     cargo run --release -p asvm-train --example eval_timing -- MODEL POINTS.csv [REPEATS]
//!
//! Prints one JSON line: the best of REPEATS (default 20) passes over the points, in ns per point.

use std::path::Path;
use std::time::Instant;

use asvm_train::analysis::cli::read_points;
use asvm_train::analysis::load_field;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: eval_timing MODEL POINTS.csv [REPEATS]".into());
    }
    let field = load_field(Path::new(&args[1]))?;
    let points = read_points(Path::new(&args[2]), None)?;
    let repeats: usize = args.get(3).map(|r| r.parse()).transpose()?.unwrap_or(20);
    let n = points.len() as f64;
    let mut best_velocity = f64::INFINITY;
    let mut best_evaluate = f64::INFINITY;
    let mut sink = 0.0;
    for _ in 0..repeats {
        let t = Instant::now();
        for p in &points {
            sink += field.eval(p).ok_or("not finite")?.velocity[0];
        }
        best_velocity = best_velocity.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        for p in &points {
            let e = field.eval(p).ok_or("not finite")?;
            sink += e.velocity[0];
            for m in 0..field.classes() {
                sink += field.class_value_grad(m, p).1[0];
            }
        }
        best_evaluate = best_evaluate.min(t.elapsed().as_secs_f64());
    }
    println!(
        "{{\"points\": {}, \"velocity_ns_per_point\": {:.1}, \"evaluate_ns_per_point\": {:.1}, \"sink\": {}}}",
        points.len(),
        best_velocity / n * 1e9,
        best_evaluate / n * 1e9,
        sink.is_finite()
    );
    Ok(())
}

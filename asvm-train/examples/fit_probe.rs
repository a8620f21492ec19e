//! Diagnostic: fits one class of a CSV data set as `asvm fit` does (f32 stored checks) and
//! prints every progress message with its time.
//! `cargo run --release -p asvm-train --example fit_probe -- FILE SIGMA C CLASS`; with `F64` set
//! the stored type is f64, with `NO_HESS` there is no Hessian constraint, and with `AT_C` the β at
//! C are counted by their distance to the attractor; `CACHE_MB` sets the Newton finish's column cache.
use std::path::Path;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let path = Path::new(&a[1]);
    let sigma: f64 = a[2].parse().unwrap();
    let c: f64 = a[3].parse().unwrap();
    let class: usize = a[4].parse().unwrap();
    let data = asvm_train::data::Dataset::load(path).unwrap();
    let set = asvm_train::problem::TrainingSet::build_with(
        &data,
        &[],
        path,
        &asvm_train::problem::Preprocess::for_sigma(sigma),
    )
    .unwrap();
    let hm = if std::env::var_os("NO_HESS").is_some() { None } else { Some(0.01 / (sigma * sigma)) };
    let p = set.class_problem(class, sigma, c, hm);
    eprintln!("{}: {} α, {} β", set.labels[class], p.n_alpha(), p.n_beta());
    let t0 = Instant::now();
    let mut o = asvm_train::fit::ClassFitOptions::default();
    if let Some(mb) = std::env::var("CACHE_MB").ok().and_then(|v| v.parse().ok()) {
        o.newton.cache_mb = mb;
    }
    let fit = asvm_train::fit::fit_class_stored(
        &p,
        "probe",
        &o,
        Some(if std::env::var_os("F64").is_some() { asvm_core::ScalarKind::F64 } else { asvm_core::ScalarKind::F32 }),
        &|m| eprintln!("{:8.3} s  {m}", t0.elapsed().as_secs_f64()),
    )
    .unwrap();
    eprintln!("{:8.3} s  done: {:?}", t0.elapsed().as_secs_f64(), fit.stats);
    if std::env::var_os("AT_C").is_some() {
        // Where the β at C are: their distance to the attractor, in σ, as a histogram.
        let mut hist = [0usize; 8];
        for (x, _, b, _) in &fit.h.centres {
            if *b >= c * (1.0 - 1e-6) {
                let d = x.iter().zip(&p.attractor).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt() / sigma;
                let k = if d < 0.01 {
                    0
                } else if d < 0.1 {
                    1
                } else if d < 0.5 {
                    2
                } else if d < 1.0 {
                    3
                } else if d < 2.0 {
                    4
                } else if d < 5.0 {
                    5
                } else if d < 10.0 {
                    6
                } else {
                    7
                };
                hist[k] += 1;
            }
        }
        eprintln!("β at C by distance to x* in σ (<0.01, <0.1, <0.5, <1, <2, <5, <10, more): {hist:?}");
    }
}

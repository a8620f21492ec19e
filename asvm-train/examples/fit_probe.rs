//! Diagnostic: fits one class of a CSV data set as `asvm fit` does (f32 stored checks) and
//! prints every progress message with its time.
//! `cargo run --release -p asvm-train --example fit_probe -- FILE SIGMA C CLASS`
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
    let o = asvm_train::fit::ClassFitOptions::default();
    let fit = asvm_train::fit::fit_class_stored(
        &p,
        "probe",
        &o,
        Some(if std::env::var_os("F64").is_some() { asvm_core::ScalarKind::F64 } else { asvm_core::ScalarKind::F32 }),
        &|m| eprintln!("{:8.3} s  {m}", t0.elapsed().as_secs_f64()),
    )
    .unwrap();
    eprintln!("{:8.3} s  done: {:?}", t0.elapsed().as_secs_f64(), fit.stats);
}

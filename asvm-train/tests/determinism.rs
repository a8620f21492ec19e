//! A fit is a function of its data and options alone: the model bytes and the fit report (less its
//! timings) are the same whatever the number of threads. The Python package and the CLI compare
//! their reports field by field (`asvm-py/tests/test_cli_equivalence.py`), and a report that
//! changed in its last bits from run to run (a parallel floating-point reduction whose tree follows
//! the thread schedule, as the KKT certificate's ‖w‖² once did) made that comparison fail at random.

use std::path::Path;

use asvm_core::ScalarKind;
use asvm_train::examples::{generate, generate_recorded, ExampleKind, ExampleOptions, RecordedOptions};
use asvm_train::fit::SolverKind;
use asvm_train::train::{train, TrainOptions};
use serde_json::Value;

/// `v` without the keys whose values are wall times.
fn strip_timings(v: &mut Value) {
    match v {
        Value::Object(m) => {
            m.retain(|k, _| k != "seconds" && k != "solver_seconds");
            m.values_mut().for_each(strip_timings);
        }
        Value::Array(a) => a.iter_mut().for_each(strip_timings),
        _ => {}
    }
}

/// The model file and the report of a fit on a pool of `threads` threads.
fn fit_on(threads: usize, data: &asvm_train::data::Dataset, o: &TrainOptions) -> (Vec<u8>, Value) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).stack_size(64 << 20).build().unwrap();
    pool.install(|| {
        let (m, _) = train(data, Path::new("determinism"), o, &|_, _| {}).expect("trains");
        let bytes = m.to_bytes(ScalarKind::F32).expect("stores");
        let mut report = m.report_json();
        strip_timings(&mut report);
        (bytes, report)
    })
}

fn assert_same_on_1_2_and_5_threads(data: &asvm_train::data::Dataset, o: &TrainOptions, what: &str) {
    let (bytes1, report1) = fit_on(1, data, o);
    for threads in [2, 5] {
        let (bytes, report) = fit_on(threads, data, o);
        assert_eq!(bytes, bytes1, "{what}: model bytes on {threads} threads differ from 1 thread");
        if report != report1 {
            let (a, b) =
                (serde_json::to_string_pretty(&report1).unwrap(), serde_json::to_string_pretty(&report).unwrap());
            let first = a.lines().zip(b.lines()).find(|(x, y)| x != y);
            panic!("{what}: the report on {threads} threads differs from 1 thread, first at {first:?}");
        }
    }
}

#[test]
fn the_cli_equivalence_fits_give_the_same_report_on_any_thread_count() {
    let data = generate(ExampleKind::Curved2d, &ExampleOptions { demos: 3, samples: 40, ..ExampleOptions::default() });
    for solver in [SolverKind::Auto, SolverKind::WorkingSet] {
        let mut o = TrainOptions { sigma: 0.8, ..TrainOptions::default() };
        o.fit.solver = solver;
        assert_same_on_1_2_and_5_threads(&data, &o, &format!("curved-2d, {solver:?}"));
    }
}

#[test]
fn a_recorded_like_fit_gives_the_same_report_on_any_thread_count() {
    let data = generate_recorded(&RecordedOptions { points: Some(600), ..RecordedOptions::default() });
    let o = TrainOptions { sigma: 0.012, c: 1000.0, ..TrainOptions::default() };
    assert_same_on_1_2_and_5_threads(&data, &o, "recorded-like 600");
}

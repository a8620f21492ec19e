//! What the Python package relies on: a data set from arrays is the data set of the same rows in
//! a CSV file (so both give the same model), its errors name the array and row, training stops
//! with `Cancelled` once the cancel flag is set, and the model of a signed image is found.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use asvm_train::data::Dataset;
use asvm_train::error::TrainError;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::fit::SolverKind;
use asvm_train::model_io::parse_scalar;
use asvm_train::sign::{keypair_from_seed, model_of_image, sign_model};
use asvm_train::train::{train, TrainOptions};

fn quiet(_: &str, _: String) {}

fn small() -> Dataset {
    generate(ExampleKind::Curved2d, &ExampleOptions { demos: 2, samples: 20, ..ExampleOptions::default() })
}

#[test]
fn arrays_give_the_data_set_of_the_csv_rows() {
    let d = small();
    let (x, v, labels, demos) = d.to_arrays();
    assert_eq!(labels.len(), d.len());
    let from_arrays = Dataset::from_arrays(2, &x, &v, &labels, Some(&demos)).unwrap();
    let from_csv = Dataset::parse(&d.to_csv(), Path::new("d.csv")).unwrap();
    // `lines` differ (0 for arrays, the file's lines for CSV); everything else is the same.
    let strip = |mut d: Dataset| {
        for c in &mut d.classes {
            for demo in &mut c.demos {
                demo.lines.clear();
            }
        }
        d
    };
    assert_eq!(strip(from_arrays.clone()), strip(from_csv));
    assert_eq!(strip(from_arrays), strip(d.clone()));
    // Interleaved rows of two demonstrations keep each demonstration's order.
    let x = [0.0, 1.0, 2.0, 3.0];
    let labels: Vec<String> = ["a", "a", "a", "a"].map(String::from).to_vec();
    let demos: Vec<String> = ["1", "2", "1", "2"].map(String::from).to_vec();
    let one = Dataset::from_arrays(1, &x, &x, &labels, Some(&demos)).unwrap();
    assert_eq!(one.classes[0].demos[0].positions, vec![vec![0.0], vec![2.0]]);
    assert_eq!(one.classes[0].demos[1].positions, vec![vec![1.0], vec![3.0]]);
    // No demo labels: one demonstration per class.
    let one = Dataset::from_arrays(1, &x, &x, &labels, None).unwrap();
    assert_eq!(one.classes[0].demos.len(), 1);
}

#[test]
fn array_errors_name_the_array_and_row() {
    let labels: Vec<String> = ["a", "b", ""].map(String::from).to_vec();
    let x = [0.0, 1.0, 2.0];
    let err = |x: &[f64], v: &[f64], l: &[String], d: Option<&[String]>| {
        Dataset::from_arrays(1, x, v, l, d).unwrap_err().to_string()
    };
    assert_eq!(err(&[0.0, f64::NAN, 2.0], &x, &labels, None), "X row 1: column 0: NaN is not finite");
    assert_eq!(err(&x, &[0.0, 1.0, f64::INFINITY], &labels, None), "V row 2: column 0: inf is not finite");
    assert_eq!(err(&x, &x, &labels, None), "labels row 2: empty class label");
    let demos: Vec<String> = ["1", "", "1"].map(String::from).to_vec();
    assert_eq!(
        err(&x, &x, &labels[..2].iter().chain(&labels[..1]).cloned().collect::<Vec<_>>(), Some(&demos)),
        "demo row 1: empty demonstration label"
    );
    assert!(err(&x[..2], &x, &labels, None).contains("X has 2 values and V 3 values"));
    assert!(err(&x, &x, &labels, Some(&demos[..2])).contains("demo has 2 entries, labels 3"));
    assert!(err(&[], &[], &[], None).contains("no rows"));
    assert!(matches!(Dataset::from_arrays(1, &x, &x, &labels, None), Err(TrainError::Array { row: 2, .. })));
}

#[test]
fn a_set_cancel_flag_stops_training() {
    let cancel = Arc::new(AtomicBool::new(false));
    let mut o = TrainOptions::default();
    o.fit.cancel = Some(cancel.clone());
    let d = small();
    // Not set: trains.
    assert!(train(&d, Path::new("d"), &o, &quiet).is_ok());
    // Set by the progress callback at the first message (as the Python package does on Ctrl-C).
    let progress = |_: &str, _: String| cancel.store(true, Ordering::Relaxed);
    cancel.store(false, Ordering::Relaxed);
    let e = train(&d, Path::new("d"), &o, &progress).unwrap_err();
    assert!(matches!(e, TrainError::Cancelled), "{e}");
    assert_eq!(e.to_string(), "training cancelled");
}

#[test]
fn solver_and_scalar_names() {
    assert_eq!(SolverKind::parse("full").unwrap(), SolverKind::Full);
    assert_eq!(SolverKind::parse("working-set").unwrap(), SolverKind::WorkingSet);
    assert_eq!(SolverKind::parse("smo").unwrap(), SolverKind::Smo);
    assert_eq!(SolverKind::parse("auto").unwrap(), SolverKind::Auto);
    assert_eq!(
        SolverKind::parse("fast").unwrap_err().to_string(),
        "--solver 'fast': expected smo, full, working-set or auto"
    );
    assert_eq!(parse_scalar("f32").unwrap(), asvm_core::ScalarKind::F32);
    assert_eq!(parse_scalar("f64").unwrap(), asvm_core::ScalarKind::F64);
    assert_eq!(parse_scalar("f16").unwrap_err().to_string(), "--scalar 'f16': expected f32 or f64");
}

#[test]
fn the_model_of_a_signed_image() {
    let d = small();
    let (m, _) = train(&d, Path::new("d"), &TrainOptions::default(), &quiet).unwrap();
    let bytes = m.to_bytes(asvm_core::ScalarKind::F32).unwrap();
    let signed = sign_model(&bytes, &keypair_from_seed([7; 32])).unwrap();
    assert_eq!(model_of_image(&signed), (&bytes[..], true));
    assert_eq!(model_of_image(&bytes), (&bytes[..], false));
    // A trailer of the wrong length or magic is not a signature: the bytes are returned whole.
    assert_eq!(model_of_image(&signed[..signed.len() - 1]), (&signed[..signed.len() - 1], false));
    let mut bad = signed.clone();
    bad[bytes.len()] ^= 1;
    assert_eq!(model_of_image(&bad), (&bad[..], false));
    assert_eq!(model_of_image(&[]), (&[][..], false));
}

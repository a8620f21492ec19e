//! `asvm gridsearch`: the folds × σ fits on any number of threads give the same results
//! (`--jobs`), the folds asked for are the folds run (more than a class's demonstrations is an
//! error, not a silent cut), a σ grid from the data when `--sigma` is not given, and σ printed in
//! its shortest digits.

use std::path::Path;
use std::process::{Command, Output};

use asvm_train::analysis::gridsearch::{
    check_folds, fold_warnings, grid_search, grid_search_jobs, parse_range, FlowOptions, GridOptions,
};
use asvm_train::data::Dataset;
use asvm_train::examples::{generate, ExampleKind, ExampleOptions};
use asvm_train::scale::{default_sigma, sigma_grid};
use asvm_train::train::TrainOptions;

const BIN: &str = env!("CARGO_BIN_EXE_asvm");

fn small(demos: usize) -> Dataset {
    generate(ExampleKind::Curved2d, &ExampleOptions { demos, samples: 20, ..ExampleOptions::default() })
}

fn asvm(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN).args(args).current_dir(dir).output().expect("run asvm")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn the_results_do_not_depend_on_the_number_of_threads() {
    let data = small(3);
    let go = GridOptions {
        sigmas: vec![0.4, 0.7],
        cs: vec![10.0],
        folds: 3,
        train: TrainOptions::default(),
        progress: false,
        flow: Some(FlowOptions::default()),
    };
    let one = grid_search_jobs(&data, None, Path::new("g.csv"), &go, 1).unwrap();
    let three = grid_search_jobs(&data, None, Path::new("g.csv"), &go, 3).unwrap();
    assert_eq!(one.folds_csv(), three.folds_csv());
    assert_eq!(one.summary_csv(), three.summary_csv());
    assert_eq!(one.flow_csv(), three.flow_csv());
    assert_eq!((one.best_sigma, one.best_c), (three.best_sigma, three.best_c));
    assert_eq!(one.folds.len(), 2 * 3 * 4);
}

#[test]
fn more_folds_than_demonstrations_is_an_error_not_a_silent_cut() {
    let data = small(3);
    let e = check_folds(&data, 10).unwrap_err().to_string();
    assert_eq!(
        e,
        "--folds 10: the most demonstrations of a class is 3 (class 'a'), and each fold holds out at least one; \
         give --folds 3 or fewer"
    );
    let go = GridOptions {
        sigmas: vec![0.5],
        cs: vec![10.0],
        folds: 10,
        train: TrainOptions::default(),
        progress: false,
        flow: None,
    };
    assert_eq!(grid_search(&data, Path::new("g.csv"), &go).unwrap_err().to_string(), e);
    assert!(check_folds(&data, 3).is_ok() && check_folds(&data, 1).is_err());
    // The folds asked for are the folds run: 3 of them, each holding out one demonstration.
    let gs = grid_search(&data, Path::new("g.csv"), &GridOptions { folds: 3, ..go }).unwrap();
    let mut folds: Vec<usize> = gs.folds.iter().map(|r| r.fold).collect();
    folds.dedup();
    assert_eq!(folds, [0, 1, 2]);
    // A class with fewer demonstrations than folds: a warning naming it.
    let mut uneven = small(4);
    uneven.classes[1].demos.truncate(2);
    assert!(check_folds(&uneven, 4).is_ok());
    let w = fold_warnings(&uneven, 4);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].starts_with("class 'b' has 2 demonstration(s), fewer than --folds 4"), "{w:?}");
    assert!(fold_warnings(&uneven, 2).is_empty());
}

#[test]
fn ranges_are_built_from_the_start_and_print_in_their_shortest_digits() {
    let v = parse_range("0.3:1.2:4", "--sigma").unwrap();
    assert_eq!(v, [0.3, 0.6, 0.9, 1.2]);
    assert_eq!(v.iter().map(|s| s.to_string()).collect::<Vec<_>>(), ["0.3", "0.6", "0.9", "1.2"]);
    // 0.1 + 7 × 0.1 by accumulation is 0.7999999999999999.
    assert_eq!(parse_range("0.1:1.5:15", "--sigma").unwrap()[7], 0.8);
    assert_eq!(parse_range("0.05:0.2:4", "--sigma").unwrap(), [0.05, 0.1, 0.15, 0.2]);
    assert!(parse_range("0:1:4", "--C").is_err(), "0 is not a positive value");
    // A step with no short decimal form: 13 significant digits.
    assert_eq!(parse_range("1:2:4", "--sigma").unwrap(), [1.0, 1.333333333333, 1.666666666667, 2.0]);
    assert_eq!(parse_range("1e-3:4e-3:4", "--sigma").unwrap(), [0.001, 0.002, 0.003, 0.004]);
}

#[test]
fn the_command_line_takes_jobs_and_refuses_too_many_folds() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    std::fs::write(d.join("d.csv"), small(2).to_csv()).unwrap();
    let run = |args: &[&str]| {
        let o = asvm(d, args);
        assert!(o.status.success(), "asvm {args:?}: {}", text(&o.stderr));
        o
    };
    let base = ["gridsearch", "d.csv", "--sigma", "0.5,0.8", "--folds", "2", "--no-flow"];
    let a = run(&[&base[..], &["--jobs", "1", "-o", "one.csv"]].concat());
    let b = run(&[&base[..], &["-j", "2", "-o", "two.csv"]].concat());
    for f in ["", "_folds"] {
        let read = |stem: &str| std::fs::read(d.join(format!("{stem}{f}.csv"))).unwrap();
        assert_eq!(read("one"), read("two"), "{f}");
    }
    let strip = |o: &Output| text(&o.stdout).lines().filter(|l| !l.starts_with("wrote")).collect::<Vec<_>>().join("\n");
    assert_eq!(strip(&a), strip(&b));
    assert!(text(&a.stdout).contains("best sigma = 0.5") || text(&a.stdout).contains("best sigma = 0.8"));
    // Not a terminal: no progress on stderr, nothing on it at all here.
    assert_eq!(text(&a.stderr), "");

    let o = asvm(d, &["gridsearch", "d.csv", "--sigma", "0.5", "--folds", "10", "--no-flow", "-o", "x.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("--folds 10: the most demonstrations of a class is 2"), "{}", text(&o.stderr));
    assert!(!d.join("x.csv").exists());
    let o = asvm(d, &["gridsearch", "d.csv", "--sigma", "0.5", "--jobs", "0", "-o", "x.csv"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));

    // Without --sigma: a grid around the data's σ, printed on stderr (not with --quiet).
    let o = run(&["gridsearch", "d.csv", "--folds", "2", "--no-flow", "-o", "auto.csv"]);
    let e = text(&o.stderr);
    let choice = default_sigma(&small(2), &[], Path::new("d.csv")).unwrap();
    let grid = sigma_grid(choice.sigma);
    assert_eq!(grid.len(), 7);
    let listed = grid.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
    assert!(
        e.starts_with(&format!("asvm: sigma = {listed} (7 values around sigma = {} (from the data", choice.sigma)),
        "{e}"
    );
    let rows: Vec<String> =
        std::fs::read_to_string(d.join("auto.csv")).unwrap().lines().skip(1).map(String::from).collect();
    for s in &grid {
        assert!(rows.iter().any(|r| r.starts_with(&format!("{s},10,"))), "σ = {s} missing: {rows:?}");
    }
    let o = run(&["--quiet", "gridsearch", "d.csv", "--folds", "2", "--no-flow", "-o", "q.csv"]);
    assert_eq!(text(&o.stderr), "");
}

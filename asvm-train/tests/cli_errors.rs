//! Every bad input of `asvm fit` gets a one-line error naming its cause, exit code 2, and no
//! model file.

use std::path::{Path, PathBuf};
use std::process::Command;

struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new() -> Self {
        Case { dir: tempfile::tempdir().unwrap() }
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    fn model(&self) -> PathBuf {
        self.dir.path().join("out.asvm")
    }
    /// Runs `asvm fit DATA -o out.asvm ARGS`; returns stderr, asserting exit code 2, one line,
    /// and that no file besides the inputs exists.
    fn fit_fails(&self, data: &Path, args: &[&str]) -> String {
        let out = Command::new(env!("CARGO_BIN_EXE_asvm"))
            .arg("fit")
            .arg(data)
            .arg("-o")
            .arg(self.model())
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(out.status.code(), Some(2), "stderr: {err}");
        // The one line of the failure, after the note of the σ chosen from the data (printed
        // before training starts).
        let lines: Vec<&str> =
            err.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("asvm: sigma = ")).collect();
        assert_eq!(lines.len(), 1, "expected one line, got: {err}");
        assert!(lines[0].starts_with("asvm: error: "), "{err}");
        assert!(!self.model().exists(), "a model file was written");
        let leftovers: Vec<_> = std::fs::read_dir(self.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains("asvm") || n.starts_with('.'))
            .collect();
        assert!(leftovers.is_empty(), "left behind: {leftovers:?}");
        lines[0].to_string()
    }
}

const GOOD: &str = "class,demo,x0,x1,v0,v1\n\
a,1,1.0,1.0,-1.0,-1.0\na,1,0.5,0.5,-0.5,-0.5\na,1,0.0,0.0,0.0,0.0\n\
b,1,-1.0,1.0,1.0,-1.0\nb,1,-0.5,0.5,0.5,-0.5\nb,1,0.0,1.0,0.0,0.0\n";

#[test]
fn empty_file() {
    let c = Case::new();
    let f = c.file("d.csv", "");
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("d.csv") && e.contains("empty file"), "{e}");
}

#[test]
fn missing_or_bad_header() {
    let c = Case::new();
    let f = c.file("d.csv", "a,1,1.0,1.0,-1.0,-1.0\n");
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("d.csv:1:") && e.contains("unknown column 'a'"), "{e}");
    let f = c.file("d2.csv", "class,demo,x0,x1,v0\na,1,1,1,1\n");
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("d2.csv:1:") && e.contains("2 position columns but 1 velocity columns"), "{e}");
}

#[test]
fn ragged_row() {
    let c = Case::new();
    let f = c.file("d.csv", &GOOD.replace("a,1,0.5,0.5,-0.5,-0.5", "a,1,0.5,0.5,-0.5"));
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("d.csv:3:") && e.contains("expected 6 fields, found 5"), "{e}");
}

#[test]
fn non_numeric_and_non_finite() {
    let c = Case::new();
    let f = c.file("d.csv", &GOOD.replace("a,1,0.5,0.5,-0.5,-0.5", "a,1,0.5,abc,-0.5,-0.5"));
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("d.csv:3:") && e.contains("column 4 ('x1'): 'abc' is not a number"), "{e}");
    let f = c.file("e.csv", &GOOD.replace("b,1,-0.5,0.5,0.5,-0.5", "b,1,-0.5,0.5,inf,-0.5"));
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("e.csv:6:") && e.contains("column 5 ('v0'): 'inf' is not finite"), "{e}");
    let f = c.file("n.csv", &GOOD.replace("b,1,-0.5,0.5,0.5,-0.5", "b,1,NaN,0.5,0.5,-0.5"));
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("n.csv:6:") && e.contains("not finite"), "{e}");
}

#[test]
fn one_class_only() {
    let c = Case::new();
    let f = c.file("d.csv", &GOOD.lines().filter(|l| !l.starts_with("b,")).collect::<Vec<_>>().join("\n"));
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("only one class ('a')"), "{e}");
}

#[test]
fn class_with_one_point() {
    let c = Case::new();
    let text: String =
        GOOD.lines().filter(|l| !l.starts_with("b,1,-1") && !l.starts_with("b,1,-0.5")).collect::<Vec<_>>().join("\n");
    let f = c.file("d.csv", &text);
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("class 'b' has 1 point; needs at least 2"), "{e}");
}

#[test]
fn all_velocities_zero() {
    let c = Case::new();
    let text = GOOD.replace("-1.0,-1.0\n", "0,0\n").replace("-0.5,-0.5\n", "0,0\n");
    let f = c.file("d.csv", &text);
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("class 'a': all velocities are zero"), "{e}");
}

#[test]
fn attractor_dimension_mismatch() {
    let c = Case::new();
    let f = c.file("d.csv", GOOD);
    let e = c.fit_fails(&f, &["--attractor", "a=0,0,0"]);
    assert!(e.contains("--attractor a=") && e.contains("3 coordinates, but the data has dimension 2"), "{e}");
    let e = c.fit_fails(&f, &["--attractor", "zz=0,0"]);
    assert!(e.contains("no class 'zz'"), "{e}");
    let e = c.fit_fails(&f, &["--attractor", "a=0,x"]);
    assert!(e.contains("expected LABEL=x,y"), "{e}");
}

#[test]
fn sigma_and_c_must_be_positive() {
    let c = Case::new();
    let f = c.file("d.csv", GOOD);
    for (arg, val) in [("--sigma", "0"), ("--sigma", "-1"), ("--C", "0"), ("--C", "-2"), ("--sigma", "nan")] {
        let e = c.fit_fails(&f, &[arg, val]);
        assert!(e.contains(&format!("'{arg} <")) && e.contains("out of range"), "{e}");
    }
}

#[test]
fn missing_file() {
    let c = Case::new();
    let e = c.fit_fails(&c.dir.path().join("nope.csv"), &[]);
    assert!(e.contains("nope.csv") && e.contains("No such file"), "{e}");
}

#[test]
fn same_point_in_two_classes() {
    let c = Case::new();
    let f = c.file("d.csv", &GOOD.replace("b,1,-0.5,0.5,0.5,-0.5", "b,1,0.5,0.5,0.5,-0.5"));
    let e = c.fit_fails(&f, &[]);
    assert!(e.contains("classes 'a' (line 3) and 'b' (line 6) both have a point at [0.5, 0.5]"), "{e}");
}

/// Nine classes do not fit an evaluator with room for eight: refused while reading, at the line of
/// the ninth.
#[test]
fn model_over_capacity() {
    let c = Case::new();
    let mut text = String::from("class,demo,x0,x1,v0,v1\n");
    for k in 0..9 {
        let a = k as f64 * 0.7;
        let (s, co) = (a.sin() * 3.0, a.cos() * 3.0);
        text += &format!("c{k},1,{},{},{},{}\n", co * 1.2, s * 1.2, -co, -s);
        text += &format!("c{k},1,{},{},{},{}\n", co * 1.1, s * 1.1, -co, -s);
        text += &format!("c{k},1,{co},{s},0,0\n");
    }
    let f = c.file("d.csv", &text);
    let e = c.fit_fails(&f, &["--sigma", "0.5", "--base-ds", "linear"]);
    assert!(e.contains("d.csv:26: class 'c8' is class 9: a model holds at most 8"), "{e}");
}

#[test]
fn bad_options() {
    let c = Case::new();
    let f = c.file("d.csv", GOOD);
    let e = c.fit_fails(&f, &["--base-ds", "lpv:99"]);
    assert!(e.contains("--base-ds 'lpv:99'"), "{e}");
    let e = c.fit_fails(&f, &["--solver", "magic"]);
    assert!(e.contains("--solver 'magic'"), "{e}");
}

/// `asvm flash`: a missing interface, a missing model and a bad timeout are one-line errors with
/// exit code 2 (the transfer itself runs on vcan in the HIL suite).
#[test]
fn flash_errors_name_their_cause() {
    let c = Case::new();
    let model = c.file("m.asvm", "not a model");
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_asvm")).arg("flash").args(args).output().unwrap();
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(out.status.code(), Some(2), "stderr: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        err
    };
    let m = model.to_str().unwrap();
    let err = run(&[m, "--bus", "asvmnope9"]);
    assert!(err.contains("CAN interface asvmnope9"), "{err}");
    let missing = c.dir.path().join("missing.asvm");
    let err = run(&[missing.to_str().unwrap(), "--bus", "asvmnope9"]);
    assert!(err.contains("missing.asvm"), "{err}");
    let err = run(&[m, "--bus", "asvmnope9", "--timeout", "0"]);
    assert!(err.contains("--timeout") && err.contains("out of range"), "{err}");
    // --key with a model that does not frame: the signing refuses it, naming the file.
    let key = c.dir.path().join("key");
    assert!(Command::new(env!("CARGO_BIN_EXE_asvm")).args(["keygen", "-o"]).arg(&key).status().unwrap().success());
    let err = run(&[m, "--bus", "asvmnope9", "--key", key.to_str().unwrap()]);
    assert!(err.contains("m.asvm"), "{err}");
}

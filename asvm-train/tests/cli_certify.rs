//! The certification options and exit codes of `asvm fit`, `gridsearch` and `report`: bad
//! `--workspace` and `--hessian-margin` values are usage errors (exit 2, one line, nothing
//! written); a model that cannot be certified is written with a warning, or refused with
//! `--strict` (exit 3, nothing written); a grid search in which no σ passes writes its files and
//! exits 3.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn asvm(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_asvm")).current_dir(dir).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The planted gap of `tests/certify.rs` as CSV: class a's second demonstration stops at
/// x = 1.2 and jumps to x*, which leaves a spurious maximum of h_a there.
fn gap_csv(dir: &Path) -> PathBuf {
    let mut s = String::from("class,demo,x0,x1,v0,v1\n");
    for k in 0..=10 {
        let x = if k == 10 { 0.0 } else { -1.0 + 0.1 * k as f64 };
        let v = if k == 10 { 0.0 } else { 1.0 };
        s += &format!("a,a0,{x},0,{v},0\n");
    }
    for (x, v) in [(1.6, -1.0), (1.4, -1.0), (1.2, -1.0), (0.0, 0.0)] {
        s += &format!("a,a1,{x},0,{v},0\n");
    }
    for (d, x0) in [("b0", -1.0), ("b1", 1.0)] {
        for k in 0..=10 {
            let t = k as f64 / 10.0;
            let v = if k == 10 { 0.0 } else { -x0 };
            s += &format!("b,{d},{},3,{v},0\n", x0 * (1.0 - t));
        }
    }
    let p = dir.join("gap.csv");
    std::fs::write(&p, s).unwrap();
    p
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn bad_certification_options_are_usage_errors() {
    let d = tempfile::tempdir().unwrap();
    gap_csv(d.path());
    for (args, want) in [
        (vec!["--workspace", "1,2"], "LO:HI"),
        (vec!["--workspace", "0,0:1"], "2 lower and 1 upper"),
        (vec!["--workspace", "1,0:0,1"], "axis 0"),
        (vec!["--workspace", "0,x:1,1"], "'x'"),
        (vec!["--workspace", "-1,-1,-1:1,1,1"], "dimension 2"),
        (vec!["--hessian-margin", "-1"], "--hessian-margin"),
        (vec!["--hessian-margin", "nan"], "--hessian-margin"),
        (vec!["--certify-rounds", "101"], "--certify-rounds"),
    ] {
        let mut a = vec!["fit", "gap.csv", "-o", "m.asvm", "--sigma", "0.3", "--base-ds", "linear"];
        a.extend(&args);
        let o = asvm(d.path(), &a);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(want), "{args:?}: {e}");
        assert_eq!(files(d.path()), vec!["gap.csv"], "{args:?} wrote something");
    }
}

#[test]
fn an_uncertified_model_is_a_warning_or_with_strict_exit_3() {
    let d = tempfile::tempdir().unwrap();
    gap_csv(d.path());
    let base = ["fit", "gap.csv", "-o", "m.asvm", "--sigma", "0.3", "--base-ds", "linear", "--certify-rounds", "0"];
    let mut strict = base.to_vec();
    strict.push("--strict");
    let o = asvm(d.path(), &strict);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(e.starts_with("asvm: error: not certified after 0 round(s)") && e.contains("'a'"), "{e}");
    assert_eq!(files(d.path()), vec!["gap.csv"]);

    let o = asvm(d.path(), &base);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{e}");
    assert!(e.contains("warning") && e.contains("not certified"), "{e}");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("certificate: 1681 starts (41 per axis)"), "{out}");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("m.asvm.report.json")).unwrap()).unwrap();
    let cert = &r["certificate"];
    assert_eq!(cert["certified"], false);
    assert_eq!(cert["starts"], 1681);
    assert_eq!(cert["classes"][0]["certified"], false);
    assert!(cert["classes"][0]["converged"].as_u64().unwrap() < cert["classes"][0]["starts"].as_u64().unwrap());
    assert!(cert["scope"].as_str().unwrap().contains("not proven"));

    // `asvm report` shows the certificate of the matching fit report.
    let o = asvm(d.path(), &["report", "m.asvm", "gap.csv", "-o", "rep"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("certificate (fit report): 1681 starts") && out.contains("NOT certified"), "{out}");

    // Certified (default rounds) the same data trains with the trap removed.
    let o = asvm(d.path(), &["fit", "gap.csv", "-o", "c.asvm", "--sigma", "0.3", "--base-ds", "linear"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("c.asvm.report.json")).unwrap()).unwrap();
    assert!(r["certificate"]["classes"][0]["fraction"].as_f64().unwrap() >= 0.99, "{}", r["certificate"]);
    assert!(r["certificate"]["classes"][0]["virtual_constraints"].as_u64().unwrap() > 0);

    // --no-certify: no certificate.
    let o = asvm(d.path(), &["fit", "gap.csv", "-o", "n.asvm", "--sigma", "0.3", "--no-certify"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("n.asvm.report.json")).unwrap()).unwrap();
    assert!(r["certificate"].is_null());
}

#[test]
fn a_grid_search_in_which_nothing_passes_exits_3() {
    let d = tempfile::tempdir().unwrap();
    gap_csv(d.path());
    let o =
        asvm(d.path(), &["gridsearch", "gap.csv", "--sigma", "0.3", "--folds", "2", "--no-certify", "-o", "gs.csv"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(e.contains("no σ of 0.3 passes the flow criteria"), "{e}");
    // It ran: its files are written and its table printed.
    for f in ["gs.csv", "gs_folds.csv", "gs_flow.csv", "gs.png"] {
        assert!(d.path().join(f).exists(), "{f} missing: {:?}", files(d.path()));
    }
    assert!(String::from_utf8_lossy(&o.stdout).contains("best sigma = 0.3"));
    let flow = std::fs::read_to_string(d.path().join("gs_flow.csv")).unwrap();
    assert!(flow.lines().next().unwrap().ends_with(",passed,certified"), "{flow}");
    assert!(flow.lines().skip(1).all(|l| l.ends_with(",false,-")), "{flow}");
}

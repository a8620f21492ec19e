//! The interface conventions of the `asvm` command line (issue #17, item 5; docs/cli.md): exit
//! statuses (2 usage error or bad input, 1 runtime failure, 3 quality criterion failed), `-C`
//! beside `--C`, the enumerations' possible values in `--help`, an example in every subcommand's
//! help that runs as written, and stored numbers printed in the digits of their own type.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_asvm");

fn asvm(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN).current_dir(dir).args(args).output().unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs and asserts the exit status `code` with a one-line `asvm: error:` message; returns it.
fn fails(dir: &Path, args: &[&str], code: i32) -> String {
    let o = asvm(dir, args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "asvm {args:?}: {e}");
    assert!(e.starts_with("asvm: error: ") && e.trim_end().lines().count() == 1, "asvm {args:?}: {e}");
    e
}

fn ok(dir: &Path, args: &[&str]) -> Output {
    let o = asvm(dir, args);
    assert_eq!(o.status.code(), Some(0), "asvm {args:?}: {}", stderr(&o));
    o
}

/// A small demonstration set (curved-2d, 2 demonstrations of 20 samples per class) in `dir`.
fn demos(dir: &Path) -> PathBuf {
    ok(dir, &["example", "curved-2d", "--demos", "2", "--samples", "20", "-o", "d.csv"]);
    dir.join("d.csv")
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn usage_errors_and_bad_input_exit_2() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    demos(d);
    // clap's own errors: an unknown flag, a bad enumeration value, a missing argument.
    let e = fails(d, &["fit", "d.csv", "-o", "m.asvm", "--no-such-flag"], 2);
    assert!(e.contains("--no-such-flag"), "{e}");
    let e = fails(d, &["fit", "d.csv", "-o", "m.asvm", "--solver", "magic"], 2);
    assert!(e.contains("--solver 'magic'") && e.contains("smo, working-set, full, auto"), "{e}");
    let e = fails(d, &["example", "curved-4d"], 2);
    assert!(e.contains("'curved-4d'") && e.contains("recorded"), "{e}");
    fails(d, &["fit", "d.csv"], 2);
    // A bad value of a range-checked option.
    fails(d, &["fit", "d.csv", "-o", "m.asvm", "-C", "-1"], 2);
    // A malformed CSV, a missing one, and a file that is not a model.
    std::fs::write(d.join("bad.csv"), "class,demo,x0,x1,v0,v1\na,1,0.5,zero,1,1\n").unwrap();
    let e = fails(d, &["fit", "bad.csv", "-o", "m.asvm"], 2);
    assert!(e.contains("bad.csv:2"), "{e}");
    let e = fails(d, &["fit", "missing.csv", "-o", "m.asvm"], 2);
    assert!(e.contains("missing.csv"), "{e}");
    let e = fails(d, &["inspect", "d.csv"], 2);
    assert!(e.contains("not a model file"), "{e}");
    assert_eq!(files(d), ["bad.csv", "d.csv"], "a failed command wrote something");
}

#[test]
fn a_write_failure_exits_1() {
    let d = tempfile::tempdir().unwrap();
    // /dev/full is written to in place (a special file) and refuses every byte.
    let e = fails(d.path(), &["example", "curved-2d", "-o", "/dev/full"], 1);
    assert!(e.contains("/dev/full"), "{e}");
}

/// The planted gap of `tests/cli_certify.rs`: class a's second demonstration jumps from x = 1.2
/// to x*, which leaves a spurious maximum of h_a; at σ = 0.3 no flow passes.
fn gap_csv(dir: &Path) {
    let mut s = String::from("class,demo,x0,x1,v0,v1\n");
    for k in 0..=10 {
        let (x, v) = if k == 10 { (0.0, 0.0) } else { (-1.0 + 0.1 * k as f64, 1.0) };
        s += &format!("a,a0,{x},0,{v},0\n");
    }
    for (x, v) in [(1.6, -1.0), (1.4, -1.0), (1.2, -1.0), (0.0, 0.0)] {
        s += &format!("a,a1,{x},0,{v},0\n");
    }
    for (d, x0) in [("b0", -1.0), ("b1", 1.0)] {
        for k in 0..=10 {
            let v = if k == 10 { 0.0 } else { -x0 };
            s += &format!("b,{d},{},3,{v},0\n", x0 * (1.0 - k as f64 / 10.0));
        }
    }
    std::fs::write(dir.join("gap.csv"), s).unwrap();
}

#[test]
fn a_grid_search_in_which_no_sigma_passes_exits_3_after_writing_its_files() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    gap_csv(d);
    let args = ["gridsearch", "gap.csv", "--sigma", "0.3", "--folds", "2", "--no-certify", "-o", "gs.csv"];
    let o = asvm(d, &args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(e.contains("asvm: error: no σ of 0.3 passes the flow criteria"), "{e}");
    assert!(stdout(&o).contains("best sigma = 0.3"), "{}", stdout(&o));
    assert_eq!(files(d), ["gap.csv", "gs.csv", "gs.png", "gs_flow.csv", "gs_folds.csv"]);
    // Selecting by e_m alone, the same search passes.
    let o = asvm(d, &["gridsearch", "gap.csv", "--sigma", "0.3", "--folds", "2", "--no-flow", "-o", "e.csv"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn short_and_long_c_are_the_same_option() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    demos(d);
    let fit = |out: &str, c: &[&str]| {
        let mut a = vec!["fit", "d.csv", "-o", out, "--sigma", "0.5", "--no-certify"];
        a.extend(c);
        ok(d, &a);
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join(format!("{out}.report.json"))).unwrap()).unwrap();
        (std::fs::read(d.join(out)).unwrap(), report["C"].as_f64())
    };
    let (short, c_short) = fit("short.asvm", &["-C", "5"]);
    let (long, c_long) = fit("long.asvm", &["--C", "5"]);
    let (alias, c_alias) = fit("alias.asvm", &["--c=5"]);
    assert_eq!(short, long, "-C 5 and --C 5 give different models");
    assert_eq!(short, alias, "--c=5 and --C 5 give different models");
    // C itself is not in the model file: the fit reports say it was taken.
    assert_eq!((c_short, c_long, c_alias), (Some(5.0), Some(5.0), Some(5.0)));
    let (_, c_default) = fit("default.asvm", &[]);
    assert_eq!(c_default, Some(10.0));
    // The grid search takes -C too.
    let o = asvm(d, &["gridsearch", "--help"]);
    assert!(stdout(&o).contains("-C, --C <C>"), "{}", stdout(&o));
}

#[test]
fn fit_help_lists_the_possible_values() {
    let o = ok(Path::new("."), &["fit", "--help"]);
    let h = stdout(&o);
    let section = |opt: &str| {
        let start = h.find(&format!("      {opt} <")).unwrap_or_else(|| panic!("{opt} missing: {h}"));
        let rest = &h[start..];
        rest[..rest[1..].find("\n  -").map_or(rest.len(), |e| e + 1)].to_string()
    };
    let solver = section("--solver");
    for v in ["smo", "working-set", "full", "auto"] {
        assert!(solver.contains(&format!("- {v}:")), "--solver lacks {v}: {solver}");
    }
    let scalar = section("--scalar");
    for v in ["f32", "f64"] {
        assert!(scalar.contains(&format!("- {v}:")), "--scalar lacks {v}: {scalar}");
    }
    let base = section("--base-ds");
    for v in ["linear", "lpv", "lpv:K"] {
        assert!(base.contains(&format!("- {v}:")), "--base-ds lacks {v}: {base}");
    }
    assert!(h.contains("-C, --C <C>") && h.contains("[alias: --c]"), "{h}");
    let o = ok(Path::new("."), &["robot", "--help"]);
    assert!(stdout(&o).contains("static, moved, rotated, falling, pushed"), "{}", stdout(&o));
    let o = ok(Path::new("."), &["example", "--help"]);
    assert!(stdout(&o).contains("curved-2d, straight-2d, curved-3d, straight-3d, recorded"), "{}", stdout(&o));
}

/// The subcommands `asvm --help` lists.
fn subcommands() -> Vec<String> {
    let o = ok(Path::new("."), &["--help"]);
    let h = stdout(&o);
    let list = &h[h.find("Commands:\n").expect("Commands:")..];
    let list = &list[..list.find("\n\n").unwrap()];
    list.lines()
        .skip(1)
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(String::from)
        .collect()
}

/// The example lines of a help text: the indented lines after `Example:`.
fn examples(help: &str) -> Vec<String> {
    let Some(at) = help.find("\nExample:\n") else { return vec![] };
    help[at + 10..].lines().take_while(|l| l.starts_with("  ")).map(|l| l.trim().to_string()).collect()
}

#[test]
fn every_subcommand_help_has_an_example_that_runs() {
    let subs = subcommands();
    assert!(subs.len() >= 13 && subs.contains(&"fit".to_string()), "{subs:?}");
    let mut lines: Vec<(String, Vec<String>)> = vec![];
    for s in &subs {
        for flag in ["--help", "-h"] {
            let o = ok(Path::new("."), &[s, flag]);
            let ex = examples(&stdout(&o));
            assert!(!ex.is_empty(), "asvm {s} {flag} has no Example: {}", stdout(&o));
            assert!(ex.iter().any(|l| l.contains(&format!("asvm {s} "))), "asvm {s}: {ex:?}");
        }
        lines.push((s.clone(), examples(&stdout(&ok(Path::new("."), &[s, "--help"])))));
    }
    assert!(!examples(&stdout(&ok(Path::new("."), &["--help"]))).is_empty(), "asvm --help has no Example");
    // The quick ones run as written, in this order, in one folder, with this `asvm` first on PATH
    // (gridsearch, report, robot, robot-model and demo take from seconds to minutes; flash needs
    // a CAN bus).
    let d = tempfile::tempdir().unwrap();
    let bin_dir = Path::new(BIN).parent().unwrap();
    let path = format!("{}:{}", bin_dir.display(), std::env::var("PATH").unwrap_or_default());
    for sub in ["example", "fit", "inspect", "eval", "simulate", "keygen", "sign", "verify"] {
        let (_, ex) = lines.iter().find(|(s, _)| s == sub).unwrap();
        for line in ex {
            let o = Command::new("sh").arg("-c").arg(line).current_dir(d.path()).env("PATH", &path).output().unwrap();
            assert!(o.status.success(), "{sub}: `{line}` failed: {}", stderr(&o));
        }
    }
    for f in ["demos.csv", "model.asvm", "model.asvm.report.json", "points.csv", "paths.csv", "key", "model.signed"] {
        assert!(d.path().join(f).exists(), "{f} missing: {:?}", files(d.path()));
    }
}

#[test]
fn stored_numbers_print_in_the_digits_of_their_own_type() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    demos(d);
    ok(d, &["fit", "d.csv", "-o", "m32.asvm", "--sigma", "0.5", "--no-certify"]);
    ok(d, &["fit", "d.csv", "-o", "m64.asvm", "--sigma", "0.5", "--no-certify", "--scalar", "f64"]);
    let json =
        |m: &str| -> serde_json::Value { serde_json::from_str(&stdout(&ok(d, &["inspect", m, "--json"]))).unwrap() };
    let (j32, j64) = (json("m32.asvm"), json("m64.asvm"));
    let eps32 = j32["epsilon"].as_f64().unwrap();
    let eps64 = j64["epsilon"].as_f64().unwrap();
    // The f32 model's ε, widened: its f64 digits are not its f32 digits.
    assert_ne!(format!("{eps32}"), format!("{}", eps32 as f32), "pick another number");
    let t32 = stdout(&ok(d, &["inspect", "m32.asvm"]));
    assert!(t32.contains(&format!("ε = {},", eps32 as f32)), "{t32}");
    assert!(!t32.contains(&format!("{eps32}")), "{t32}");
    let b = j32["classes"][0]["bias"].as_f64().unwrap();
    assert!(t32.contains(&format!("b = {},", b as f32)), "{t32}");
    let t64 = stdout(&ok(d, &["inspect", "m64.asvm"]));
    assert!(t64.contains(&format!("ε = {eps64},")), "{t64}");

    // eval: every number an f32 in its shortest digits, the winner a label.
    std::fs::write(d.join("p.csv"), "x0,x1\n0.5,0.5\n-0.3,0.9\n0.1,-1.2\n").unwrap();
    let labels: Vec<String> =
        j32["classes"].as_array().unwrap().iter().map(|c| c["label"].as_str().unwrap().to_string()).collect();
    let out = stdout(&ok(d, &["eval", "m32.asvm", "p.csv"]));
    let mut lines = out.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let w = header.iter().position(|h| *h == "winner").unwrap();
    let mut widened = 0;
    for line in lines {
        for (i, f) in line.split(',').enumerate() {
            if i == w {
                assert!(labels.iter().any(|l| l == f), "winner {f} is not a label of {labels:?}");
                continue;
            }
            let v: f32 = f.parse().unwrap_or_else(|_| panic!("{f}"));
            assert_eq!(format!("{v}"), f, "not the shortest f32 digits");
            widened += usize::from(format!("{}", f64::from(v)) != f);
        }
    }
    assert!(widened > 0, "no number whose f64 digits differ: the test shows nothing");
    // The f64 model's numbers in f64 digits.
    let out = stdout(&ok(d, &["eval", "m64.asvm", "p.csv"]));
    for f in out.lines().nth(1).unwrap().split(',').enumerate().filter(|(i, _)| *i != w).map(|(_, f)| f) {
        let v: f64 = f.parse().unwrap();
        assert_eq!(format!("{v}"), f);
    }
}

//! The JSON Schemas of the CLI's JSON outputs (`docs/schemas`, `asvm_train::schema`): the
//! committed files equal the ones generated from the serde types (`UPDATE_SCHEMAS=1` rewrites
//! them), and the real outputs of `asvm fit`, `asvm inspect --json` and `asvm report` on a small
//! built-in data set validate against them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use asvm_train::schema::{file_name, text, SCHEMAS};
use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_asvm");

fn schema_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/schemas")
}

fn asvm(dir: &Path, args: &[&str]) -> Output {
    let o = Command::new(BIN).current_dir(dir).args(args).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "asvm {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    o
}

fn committed(name: &str) -> Value {
    let path = schema_dir().join(file_name(name));
    let s = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&s).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The errors of `instance` against the committed schema `name`, one line each.
fn errors(name: &str, instance: &Value) -> Vec<String> {
    let v = jsonschema::draft202012::new(&committed(name)).unwrap_or_else(|e| panic!("{name}: not a schema: {e}"));
    v.iter_errors(instance).map(|e| format!("{}: {e}", e.instance_path())).collect()
}

fn assert_valid(name: &str, what: &str, instance: &Value) {
    let e = errors(name, instance);
    assert!(e.is_empty(), "{what} does not validate against {}:\n{}", file_name(name), e.join("\n"));
}

fn read_json(path: &Path) -> Value {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&s).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn committed_schemas_are_the_generated_ones() {
    let update = std::env::var_os("UPDATE_SCHEMAS").is_some_and(|v| v == "1");
    let dir = schema_dir();
    let mut stale = vec![];
    for (name, _) in SCHEMAS {
        let path = dir.join(file_name(name));
        let want = text(name).expect("a listed schema");
        if update {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, &want).unwrap();
        } else if std::fs::read_to_string(&path).ok().as_deref() != Some(want.as_str()) {
            stale.push(path.display().to_string());
        }
    }
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".schema.json"))
        .collect();
    files.sort();
    let mut listed: Vec<String> = SCHEMAS.iter().map(|(n, _)| file_name(n)).collect();
    listed.sort();
    assert_eq!(files, listed, "docs/schemas holds a schema that asvm_train::schema does not generate");
    assert!(
        stale.is_empty(),
        "stale schema files (regenerate: UPDATE_SCHEMAS=1 cargo test -p asvm-train --test json_schemas):\n{}",
        stale.join("\n")
    );
}

/// Runs the commands on a small curved-2d set and validates each JSON they write.
#[test]
fn the_outputs_of_fit_inspect_and_report_validate() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    asvm(d, &["example", "curved-2d", "--demos", "2", "--samples", "20", "-o", "d.csv"]);
    asvm(d, &["fit", "d.csv", "-o", "m.asvm", "--sigma", "0.8"]);
    let fit = read_json(&d.join("m.asvm.report.json"));
    assert_valid("fit-report", "m.asvm.report.json", &fit);
    assert!(fit["certificate"].is_object(), "a certified fit: the certificate's schema is exercised");

    let o = asvm(d, &["inspect", "m.asvm", "--json"]);
    let inspect: Value = serde_json::from_slice(&o.stdout).expect("inspect --json prints JSON");
    assert_valid("inspect", "asvm inspect --json", &inspect);
    assert_eq!(inspect["classes"].as_array().map(Vec::len), Some(4));

    asvm(d, &["report", "m.asvm", "d.csv", "-o", "rep"]);
    let report = read_json(&d.join("rep/report.json"));
    assert_valid("report", "report.json", &report);
    assert!(report["certificate"].is_object() && report["classes"][0]["fit_checks"].is_object());

    // σ from the data: the rule's inputs are in the report.
    asvm(d, &["fit", "d.csv", "-o", "data.asvm", "--no-certify"]);
    let data_fit = read_json(&d.join("data.asvm.report.json"));
    assert_valid("fit-report", "data.asvm.report.json", &data_fit);
    assert_eq!((&fit["sigma_source"], &data_fit["sigma_source"]), (&"option".into(), &"data".into()));
    assert!(fit["sigma_rule"].is_null() && data_fit["sigma_rule"].is_object(), "{}", data_fit["sigma_rule"]);

    // The schemas are closed and typed: the same outputs with a stray key, or a number where a
    // string belongs, fail.
    let mut extra = fit.clone();
    extra["classes"][0]["checks"]["no_such_check"] = Value::from(1);
    assert!(!errors("fit-report", &extra).is_empty(), "a key the type does not declare passes");
    let mut wrong = inspect.clone();
    wrong["classes"][0]["label"] = Value::from(3);
    assert!(!errors("inspect", &wrong).is_empty(), "a number as a label passes");
    let mut missing = report.clone();
    missing.as_object_mut().unwrap().remove("grid");
    assert!(!errors("report", &missing).is_empty(), "a report without its grid passes");
    assert!(!errors("report", &fit).is_empty(), "a fit report passes as a report");
}

/// `asvm robot`'s summary (the file and the line it prints), on a 3-D model of the pitcher's
/// shape trained here in a few seconds rather than the default pitcher model.
#[test]
fn the_robot_summary_validates() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    asvm(d, &["example", "curved-3d", "--demos", "2", "--samples", "20", "-o", "d.csv"]);
    asvm(d, &["fit", "d.csv", "-o", "m.asvm", "--sigma", "0.8", "--no-certify"]);
    let o = asvm(d, &["robot", "m.asvm", "--scenario", "static", "-o", "run"]);
    let summary = read_json(&d.join("run/summary.json"));
    assert_valid("robot-summary", "summary.json", &summary);
    let line: Value = serde_json::from_slice(&o.stdout).expect("asvm robot prints its summary as JSON");
    assert_valid("robot-summary", "the line asvm robot prints", &line);
    assert_eq!(summary["scenario"], "static");
}

//! The README's shell blocks, run as written: extracted from README.md (not copied), each block
//! marked by the comment line before it, `<!-- readme-test: KIND -->`:
//!
//! - `run`: run with `bash -eo pipefail` in one empty folder, in the README's order (a block may use
//!   the files an earlier one made), with the `asvm` this test was built with first on PATH.
//! - `main-job`: the set-up, install and main job line, run from the repository's root by the
//!   ignored test [`main_job`] (`scripts/test-all` runs it in its own section: it builds a release
//!   `asvm` and runs the demo, minutes), with `CARGO_INSTALL_ROOT` in `target/` so that a test
//!   run never replaces the `asvm` of the developer's `~/.cargo/bin`.
//! - `python`: a ```python block, run by the Python package's tests
//!   (`asvm-py/tests/test_readme.py`).
//! - `skip: WHY`: not run here, for the reason given (e.g. it needs root, or it is the test
//!   command itself).
//!
//! A fenced `sh` or `python` block without a marker fails the test, so a new block is never left
//! unchecked by accident.

use std::path::{Path, PathBuf};
use std::process::Command;

/// One fenced block of the README.
#[derive(Debug)]
struct Block {
    /// 1-based line of the opening fence.
    line: usize,
    lang: String,
    kind: String,
    text: String,
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn blocks() -> Vec<Block> {
    let path = repo().join("README.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut out = vec![];
    let mut i = 0;
    while i < lines.len() {
        let Some(lang) = lines[i].strip_prefix("```").filter(|l| !l.is_empty()) else {
            i += 1;
            continue;
        };
        let start = i;
        let marker = lines[..i].iter().rev().find(|l| !l.trim().is_empty()).copied().unwrap_or("");
        let kind = marker
            .trim()
            .strip_prefix("<!-- readme-test:")
            .and_then(|m| m.strip_suffix("-->"))
            .map(|m| m.trim().to_string());
        let end = (i + 1..lines.len()).find(|&j| lines[j].trim_end() == "```").unwrap_or_else(|| {
            panic!("README.md:{}: the ```{lang} block is not closed", start + 1);
        });
        if lang == "sh" || lang == "python" {
            let kind = kind.unwrap_or_else(|| {
                panic!(
                    "README.md:{}: the ```{lang} block has no `<!-- readme-test: KIND -->` line before it \
                     (run, main-job, python or skip: WHY)",
                    start + 1
                )
            });
            out.push(Block { line: start + 1, lang: lang.to_string(), kind, text: lines[start + 1..end].join("\n") });
        }
        i = end + 1;
    }
    out
}

fn path_with(dir: &Path) -> std::ffi::OsString {
    let mut paths = vec![dir.to_path_buf()];
    paths.extend(std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()));
    std::env::join_paths(paths).unwrap()
}

fn run_block(b: &Block, cwd: &Path, path: &std::ffi::OsString, envs: &[(&str, &Path)]) {
    eprintln!("--- README.md:{} ({}) in {}\n{}", b.line, b.kind, cwd.display(), b.text);
    let mut cmd = Command::new("bash");
    cmd.arg("-eo").arg("pipefail").arg("-c").arg(&b.text).current_dir(cwd).env("PATH", path);
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let o = cmd.output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    eprintln!("{out}{err}");
    assert!(o.status.success(), "README.md:{}: the block failed ({}):\n{}\n{err}", b.line, o.status, b.text);
}

#[test]
fn every_block_has_a_known_marker() {
    let bs = blocks();
    assert!(bs.iter().filter(|b| b.kind == "run").count() >= 2, "{bs:#?}");
    assert_eq!(bs.iter().filter(|b| b.kind == "main-job").count(), 1, "one main job: {bs:#?}");
    for b in &bs {
        let known = match b.kind.as_str() {
            "run" | "main-job" => b.lang == "sh",
            "python" => b.lang == "python",
            k => k.strip_prefix("skip:").is_some_and(|why| !why.trim().is_empty()),
        };
        assert!(known, "README.md:{}: unknown readme-test marker '{}' on a ```{} block", b.line, b.kind, b.lang);
    }
    // The test command in the README is the one CI runs.
    let ci = std::fs::read_to_string(repo().join(".ci/run")).unwrap();
    let test_cmd = bs.iter().find(|b| b.text.trim() == "scripts/test-all").expect("the README shows scripts/test-all");
    assert!(test_cmd.kind.starts_with("skip:"), "{test_cmd:?}");
    assert!(ci.lines().any(|l| l.trim() == "exec scripts/test-all"), ".ci/run must run scripts/test-all:\n{ci}");
}

#[test]
fn run_blocks_work_pasted_in_order_into_an_empty_folder() {
    let dir = tempfile::tempdir().unwrap();
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_asvm"));
    let path = path_with(exe.parent().unwrap());
    let cache = dir.path().join(".cache");
    let work = dir.path().join("work");
    std::fs::create_dir(&work).unwrap();
    for b in blocks().iter().filter(|b| b.kind == "run") {
        run_block(b, &work, &path, &[("XDG_CACHE_HOME", &cache)]);
    }
    // What the blocks say they make.
    for f in ["demos.csv", "model.asvm", "starts.csv", "eval.csv", "ends.csv", "model.signed", "report/report.json"] {
        assert!(work.join(f).is_file(), "{f} was not made");
    }
    let starts = std::fs::read_to_string(work.join("starts.csv")).unwrap();
    assert!(starts.starts_with("x0,x1\n"), "{}", &starts[..starts.len().min(80)]);
    assert_eq!(starts.lines().count(), 1 + 21 * 21);
    let eval = std::fs::read_to_string(work.join("eval.csv")).unwrap();
    assert_eq!(eval.lines().count(), 1 + 21 * 21);
}

/// The main job as the README gives it (`scripts/test-all` runs this in its own section).
#[test]
#[ignore = "minutes: a release build and the demo; scripts/test-all runs it"]
fn main_job() {
    let b = blocks().into_iter().find(|b| b.kind == "main-job").unwrap();
    let root = repo();
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or(root.join("target"), PathBuf::from);
    let install = target.join("readme-install");
    let path = path_with(&install.join("bin"));
    let out = root.join("out/demo");
    let _ = std::fs::remove_dir_all(&out);
    run_block(&b, &root, &path, &[("CARGO_INSTALL_ROOT", &install)]);
    assert!(install.join("bin/asvm").is_file());
    for f in ["curved-2d/flow.png", "curved-2d/gridsearch.png", "curved-2d/report.json"] {
        assert!(out.join(f).is_file(), "out/demo/{f} was not made");
    }
}

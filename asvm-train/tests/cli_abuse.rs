//! The `asvm` command line under abuse (issue #16): one test per observed defect. No data loss
//! (an output never replaces an input or another output, multi-file outputs appear together,
//! keys are never overwritten, no temporaries left behind), no panics or aborts, no silent wrong
//! answers, and limits checked before any training. Successful fits run with `--no-certify`:
//! the file handling is the same with the certification search (`cli_certify.rs` runs it), which
//! would only add seconds per fit.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The binary under test (`ASVM_UNDER_TEST` runs these tests against another build).
static ASVM: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| std::env::var("ASVM_UNDER_TEST").unwrap_or_else(|_| env!("CARGO_BIN_EXE_asvm").into()));

struct Dir {
    dir: tempfile::TempDir,
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(&*ASVM).current_dir(dir).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

impl Dir {
    fn new() -> Self {
        Dir { dir: tempfile::tempdir().unwrap() }
    }
    fn p(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.p(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    fn read(&self, name: &str) -> Vec<u8> {
        std::fs::read(self.p(name)).unwrap()
    }
    fn run(&self, args: &[&str]) -> Output {
        run_in(self.dir.path(), args)
    }
    /// Runs and asserts success.
    fn ok(&self, args: &[&str]) -> Output {
        let o = self.run(args);
        assert_eq!(o.status.code(), Some(0), "asvm {args:?}: {}", stderr(&o));
        o
    }
    /// Runs, asserts exit 2 with one `asvm: error:` line, that no file
    /// appeared or changed, and returns stderr.
    fn refused(&self, args: &[&str]) -> String {
        let before = self.snapshot();
        let o = self.run(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "asvm {args:?}: {e}");
        assert!(e.starts_with("asvm: error: "), "asvm {args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "one line: {e}");
        assert_eq!(self.snapshot(), before, "asvm {args:?} changed the folder");
        e
    }
    /// Every file below the folder with its bytes.
    fn snapshot(&self) -> Vec<(PathBuf, Vec<u8>)> {
        let mut v = vec![];
        let mut stack = vec![self.dir.path().to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    v.push((p.clone(), vec![]));
                    stack.push(p);
                } else {
                    let b = std::fs::read(&p).unwrap();
                    v.push((p, b));
                }
            }
        }
        v.sort();
        v
    }
    fn names(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
    /// `d.csv`: a small 2-D data set (4 classes, 3 demos of 30 samples).
    fn data(&self) -> PathBuf {
        self.ok(&["example", "straight-2d", "--demos", "3", "--samples", "30", "-o", "d.csv"]);
        self.p("d.csv")
    }
    /// `m.asvm` (and its report) from `d.csv`.
    fn model(&self) {
        self.data();
        self.ok(&["fit", "--no-certify", "d.csv", "-o", "m.asvm", "--sigma", "0.5"]);
    }
}

fn csv_rows(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let h = lines.next().unwrap().split(',').map(str::to_string).collect();
    (h, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

fn join(h: &[String], rows: &[Vec<String>]) -> String {
    let mut s = h.join(",") + "\n";
    for r in rows {
        s += &(r.join(",") + "\n");
    }
    s
}

// ---- data loss ----

#[test]
fn sign_onto_its_own_key_is_refused_and_the_key_survives() {
    let d = Dir::new();
    d.model();
    d.ok(&["keygen", "-o", "key"]);
    let key = d.read("key");
    let e = d.refused(&["sign", "m.asvm", "--key", "key", "-o", "key"]);
    assert!(e.contains("refusing to overwrite an input"), "{e}");
    assert_eq!(d.read("key"), key);
    let e = d.refused(&["sign", "m.asvm", "--key", "key", "-o", "m.asvm"]);
    assert!(e.contains("is the input m.asvm"), "{e}");
}

#[test]
fn fit_outputs_may_not_name_the_data_or_each_other() {
    let d = Dir::new();
    d.data();
    assert!(d.refused(&["fit", "d.csv", "-o", "d.csv"]).contains("is the input d.csv"));
    assert!(d.refused(&["fit", "d.csv", "-o", "m.asvm", "--report", "d.csv"]).contains("is the input d.csv"));
    assert!(d.refused(&["fit", "d.csv", "-o", "m.asvm", "--report", "m.asvm"]).contains("same file"));
    // The same file by another spelling, and through a hard link.
    std::fs::create_dir(d.p("sub")).unwrap();
    assert!(d.refused(&["fit", "d.csv", "-o", "./sub/../d.csv"]).contains("is the input d.csv"));
    std::fs::hard_link(d.p("d.csv"), d.p("link.csv")).unwrap();
    assert!(d.refused(&["fit", "d.csv", "-o", "link.csv"]).contains("is the input d.csv"));
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(d.p("d.csv"), d.p("sym.csv")).unwrap();
        assert!(d.refused(&["fit", "d.csv", "-o", "sym.csv"]).contains("is the input d.csv"));
    }
}

#[test]
fn a_missing_report_folder_stops_fit_before_training_and_writes_no_model() {
    let d = Dir::new();
    d.data();
    let e = d.refused(&["fit", "d.csv", "-o", "m.asvm", "--report", "nodir/r.json"]);
    assert!(e.contains("folder nodir does not exist"), "{e}");
    assert!(!d.p("m.asvm").exists());
}

#[test]
fn the_fit_report_names_its_model_and_a_torn_pair_is_detected() {
    let d = Dir::new();
    d.model();
    let report: serde_json::Value = serde_json::from_slice(&d.read("m.asvm.report.json")).unwrap();
    let digest = report["model_file"]["sha512"].as_str().unwrap().to_string();
    assert_eq!(digest.len(), 128);
    assert_eq!(report["model_file"]["bytes"].as_u64().unwrap() as usize, d.read("m.asvm").len());
    // A pair torn apart: the report of the σ = 0.5 model beside a σ = 0.7 model.
    let old = d.read("m.asvm.report.json");
    d.ok(&["fit", "--no-certify", "d.csv", "-o", "m.asvm", "--sigma", "0.7"]);
    std::fs::write(d.p("m.asvm.report.json"), old).unwrap();
    let o = d.ok(&["report", "m.asvm", "d.csv", "-o", "rep"]);
    assert!(stderr(&o).contains("belongs to another model"), "{}", stderr(&o));
}

#[test]
fn concurrent_fits_to_one_path_leave_a_matching_pair() {
    let d = Dir::new();
    d.data();
    for _ in 0..3 {
        let kids: Vec<_> = ["0.5", "0.7"]
            .iter()
            .map(|s| {
                Command::new(&*ASVM)
                    .current_dir(d.dir.path())
                    .args(["fit", "--no-certify", "d.csv", "-o", "m.asvm", "--sigma", s])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for mut k in kids {
            assert!(k.wait().unwrap().success());
        }
        let report: serde_json::Value = serde_json::from_slice(&d.read("m.asvm.report.json")).unwrap();
        let model = d.read("m.asvm");
        assert_eq!(report["model_file"]["sha512"].as_str().unwrap(), sha512_hex(&model));
        assert_eq!(d.names(), ["d.csv", "m.asvm", "m.asvm.report.json"]);
    }
}

fn sha512_hex(b: &[u8]) -> String {
    asvm_train::analysis::report::model_digest(b)
}

#[test]
fn temporaries_of_a_killed_run_are_removed_by_the_next_one() {
    let d = Dir::new();
    d.data();
    // What a run killed before its rename leaves: pid 99999999 cannot exist (Linux's pid_max is
    // at most 4194304).
    d.write(".asvm-tmp-99999999-0", "partial model");
    d.write(".asvm-tmp-99999999-1.png", "partial figure");
    d.ok(&["fit", "--no-certify", "d.csv", "-o", "m.asvm", "--sigma", "0.5"]);
    assert_eq!(d.names(), ["d.csv", "m.asvm", "m.asvm.report.json"]);
}

#[test]
fn a_killed_fit_leaves_whole_files_and_a_detectable_pair() {
    let d = Dir::new();
    d.model();
    for delay_ms in [50, 150, 300] {
        let mut k = Command::new(&*ASVM)
            .current_dir(d.dir.path())
            .args(["fit", "d.csv", "-o", "m.asvm", "--sigma", "0.2"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = k.kill();
        k.wait().unwrap();
        // Whatever the moment: the visible files are whole (they parse), only temporaries can be
        // partial, and a model beside another model's report is told apart.
        let visible: Vec<String> =
            d.names().into_iter().filter(|n| !n.starts_with(".asvm-tmp-") && n != "rep").collect();
        assert_eq!(visible, ["d.csv", "m.asvm", "m.asvm.report.json"]);
        d.ok(&["inspect", "m.asvm"]);
        let report: serde_json::Value = serde_json::from_slice(&d.read("m.asvm.report.json")).unwrap();
        let matches = report["model_file"]["sha512"].as_str().unwrap() == sha512_hex(&d.read("m.asvm"));
        let o = d.ok(&["report", "m.asvm", "d.csv", "-o", "rep"]);
        assert_eq!(!matches, stderr(&o).contains("belongs to another model"), "{}", stderr(&o));
    }
    // The next run clears what the killed ones left.
    d.ok(&["fit", "--no-certify", "d.csv", "-o", "m.asvm", "--sigma", "0.5"]);
    assert!(d.names().iter().all(|n| !n.starts_with(".asvm-tmp-")), "{:?}", d.names());
}

#[test]
fn keygen_with_a_name_too_long_for_its_pub_writes_neither() {
    let d = Dir::new();
    let long = "k".repeat(252); // KEY.pub would be 256 bytes
    let e = d.refused(&["keygen", "-o", &long]);
    assert!(e.contains("longer than 255 bytes"), "{e}");
    // A retry with a good name works, and keygen never overwrites a key.
    d.ok(&["keygen", "-o", "key"]);
    let key = d.read("key");
    assert!(d.refused(&["keygen", "-o", "key"]).contains("refusing to overwrite a key"));
    std::fs::remove_file(d.p("key")).unwrap();
    assert!(d.refused(&["keygen", "-o", "key"]).contains("key.pub: exists"));
    assert!(!d.p("key").exists());
    let _ = key;
}

#[test]
fn gridsearch_that_fails_writes_nothing_and_makes_no_folder() {
    let d = Dir::new();
    d.data();
    // 4 folds of a class with 3 demonstrations: the search fails (after checking its options).
    let o = d.run(&["gridsearch", "d.csv", "--sigma", "0.5", "--folds", "4", "-o", "new/gs.csv", "--no-flow"]);
    if o.status.success() {
        // A search that copes with empty folds must still write everything or nothing.
        assert!(d.p("new/gs.csv").exists() && d.p("new/gs_folds.csv").exists() && d.p("new/gs.png").exists());
    } else {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(!d.p("new").exists(), "left a folder");
    }
    // A bad option is refused before any work: no folder.
    d.refused(&["gridsearch", "d.csv", "--sigma", "0.5", "--C", "-1", "-o", "new2/gs.csv"]);
    assert!(!d.p("new2").exists());
}

#[test]
fn gridsearch_files_keep_the_whole_stem() {
    let d = Dir::new();
    d.data();
    d.ok(&["gridsearch", "d.csv", "--sigma", "0.5", "--folds", "2", "-o", "s-0.5.csv", "--no-flow"]);
    assert_eq!(d.names(), ["d.csv", "s-0.5.csv", "s-0.5.png", "s-0.5_folds.csv"]);
    let f = asvm_train::analysis::cli::gridsearch_files(Path::new("runs/gs"), true).unwrap();
    let f: Vec<String> = f.iter().map(|p| p.display().to_string()).collect();
    assert_eq!(f, ["runs/gs.csv", "runs/gs_folds.csv", "runs/gs.png", "runs/gs_flow.csv"]);
}

#[test]
fn an_output_that_is_a_fifo_is_written_to_not_replaced() {
    let d = Dir::new();
    assert!(Command::new("mkfifo").arg(d.p("fifo")).status().unwrap().success());
    let (tx, rx) = std::sync::mpsc::channel();
    let p = d.p("fifo");
    // Detached: if the FIFO is replaced, this open never returns (and the process exit ends it).
    std::thread::spawn(move || tx.send(std::fs::read(p).unwrap()));
    d.ok(&["example", "straight-2d", "--demos", "1", "--samples", "5", "-o", "fifo"]);
    let got = rx.recv_timeout(std::time::Duration::from_secs(20)).expect("nothing was written into the FIFO");
    assert!(got.starts_with(b"class,demo,x0,x1,v0,v1\n"), "{}", String::from_utf8_lossy(&got));
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        assert!(std::fs::metadata(d.p("fifo")).unwrap().file_type().is_fifo(), "the FIFO was replaced");
    }
    assert_eq!(d.names(), ["fifo"]);
}

// ---- panics and aborts ----

/// Runs `asvm ARGS` with its standard output a pipe whose reader is gone (as after `| head`
/// has read what it wanted): every write fails with EPIPE, whatever the output's size.
fn into_closed_pipe(dir: &Path, args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Command::new(&*ASVM).current_dir(dir).args(args).stdout(writer).output().unwrap()
}

#[test]
fn a_closed_stdout_ends_quietly_with_status_141() {
    let d = Dir::new();
    d.model();
    d.write("p.csv", "0.5,0.5\n-0.5,0.5\n");
    for args in [
        &["example", "curved-2d"][..],
        &["eval", "m.asvm", "p.csv"],
        &["simulate", "m.asvm", "p.csv", "--steps", "1"],
        &["inspect", "m.asvm"],
        &["inspect", "m.asvm", "--json"],
    ] {
        let o = into_closed_pipe(d.dir.path(), args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(141), "{args:?}: {:?} {e}", o.status);
        assert!(!e.contains("panicked") && !e.contains("Broken pipe") && !e.contains("error"), "{args:?}: {e}");
    }
}

#[test]
fn out_of_range_numbers_are_refused_while_parsing() {
    let d = Dir::new();
    d.model();
    for (args, says) in [
        (&["flash", "m.asvm", "--bus", "nosuchcan0", "--timeout", "1e20"][..], "allowed > 0.0 ..= 86400.0"),
        (&["flash", "m.asvm", "--bus", "nosuchcan0", "--timeout", "nan"], "out of range"),
        (&["flash", "m.asvm", "--bus", "nosuchcan0", "--ack-timeout-ms", "0"], "1..=60000"),
        (&["example", "curved-2d", "--samples", "18446744073709551615"], "points"),
        (&["example", "curved-2d", "--demos", "1e9", "--samples", "1e9"], "invalid value"),
        (&["example", "curved-2d", "--demos", "1000000000", "--samples", "1000000000"], "points"),
        (&["gridsearch", "d.csv", "--sigma", "0.1:1:100000000000"], "at most 1000"),
        (&["gridsearch", "d.csv", "--sigma", "0.1:1:1000", "--C", "1:2:1000"], "more than 10000"),
        (&["simulate", "m.asvm", "d.csv", "--steps", "18446744073709551615"], "10000000"),
        (&["simulate", "m.asvm", "d.csv", "--dt", "0"], "out of range"),
        (&["fit", "d.csv", "-o", "x.asvm", "--sigma", "1e-300"], "allowed 1e-5 ..= 100000000.0"),
        (&["fit", "d.csv", "-o", "x.asvm", "--C", "inf"], "out of range"),
        (&["fit", "d.csv", "-o", "x.asvm", "--epsilon", "1e11"], "out of range"),
    ] {
        let e = d.refused(args);
        assert!(e.contains(says), "{args:?}: {e}");
    }
}

#[test]
fn a_flash_to_a_missing_bus_is_an_error_not_a_panic() {
    let d = Dir::new();
    d.model();
    let e = d.refused(&["flash", "m.asvm", "--bus", "nosuchcan0", "--timeout", "1"]);
    assert!(e.contains("nosuchcan0"), "{e}");
}

/// A 6-D f64 model: the largest the tools take (decoded, several MB).
fn model_6d(d: &Dir) {
    let mut s = String::from("class,demo,x0,x1,x2,x3,x4,x5,v0,v1,v2,v3,v4,v5\n");
    for (c, target, off) in [("a", 1.0, 0.3), ("b", -1.0, -0.3)] {
        for demo in 0..3 {
            let start: Vec<f64> = (0..6).map(|k| off + 0.1 * demo as f64 + 0.05 * k as f64).collect();
            for i in 0..20 {
                let t = i as f64 / 19.0;
                let x: Vec<String> = start.iter().map(|s| (s + (target - s) * t).to_string()).collect();
                let v: Vec<String> = start.iter().map(|s| ((target - s) * (1.0 - t)).to_string()).collect();
                s += &format!("{c},{demo},{},{}\n", x.join(","), v.join(","));
            }
        }
    }
    d.write("d6.csv", &s);
    d.ok(&["fit", "--no-certify", "d6.csv", "-o", "m6.asvm", "--scalar", "f64", "--sigma", "1"]);
    d.write("p6.csv", "0,0,0,0,0,0\n0.5,0.5,0.5,0.5,0.5,0.5\n");
}

#[test]
fn the_largest_models_need_no_large_main_stack() {
    let d = Dir::new();
    model_6d(&d);
    for cmd in ["inspect m6.asvm", "eval m6.asvm p6.csv", "simulate m6.asvm p6.csv --steps 10"] {
        // 1 MiB of main stack; the f64 N = 6 model alone is larger.
        let o = Command::new("sh")
            .current_dir(d.dir.path())
            .arg("-c")
            .arg(format!("ulimit -s 1024 && exec '{}' {cmd}", *ASVM))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{cmd}: {}", stderr(&o));
    }
}

// ---- silent wrong answers ----

#[test]
fn columns_are_taken_by_name() {
    let d = Dir::new();
    d.model();
    let (h, rows) = csv_rows(&String::from_utf8(d.read("d.csv")).unwrap());
    // Extra columns: refused, or skipped when named.
    let mut hx = h.clone();
    hx.extend(["weight".to_string(), "quality".to_string()]);
    let rx: Vec<Vec<String>> = rows.iter().map(|r| [r.clone(), vec!["1".into(), "2".into()]].concat()).collect();
    d.write("extra.csv", &join(&hx, &rx));
    let e = d.refused(&["fit", "extra.csv", "-o", "e.asvm", "--sigma", "0.5"]);
    assert!(e.contains("extra.csv:1: unknown column 'weight'"), "{e}");
    d.ok(&[
        "fit",
        "--no-certify",
        "extra.csv",
        "-o",
        "e.asvm",
        "--sigma",
        "0.5",
        "--ignore-column",
        "weight",
        "--ignore-column",
        "quality",
    ]);
    assert_eq!(d.read("e.asvm"), d.read("m.asvm"));
    // Velocities before positions: the same model.
    let perm = [0, 1, 4, 5, 2, 3];
    let hs: Vec<String> = perm.iter().map(|i| h[*i].clone()).collect();
    let rs: Vec<Vec<String>> = rows.iter().map(|r| perm.iter().map(|i| r[*i].clone()).collect()).collect();
    d.write("swap.csv", &join(&hs, &rs));
    d.ok(&["fit", "--no-certify", "swap.csv", "-o", "s.asvm", "--sigma", "0.5"]);
    assert_eq!(d.read("s.asvm"), d.read("m.asvm"));
    // Names that are neither: missing, repeated.
    for (header, says) in [
        ("class,demo,x0,x2,v0,v1", "'x1' is missing"),
        ("class,demo,x0,x0,v0,v1", "'x0' appears twice"),
        ("class,class,x0,x1,v0,v1", "'class' appears twice"),
        ("klass,demo,x0,x1,v0,v1", "unknown column 'klass'"),
        ("class,demo,x0,x1,v0,x01", "unknown column 'x01'"),
    ] {
        d.write("bad.csv", &format!("{header}\na,1,0,0,1,1\n"));
        let e = d.refused(&["fit", "bad.csv", "-o", "b.asvm"]);
        assert!(e.contains(says), "{header}: {e}");
    }
}

#[test]
fn t_orders_the_rows_of_a_demonstration() {
    let d = Dir::new();
    d.model();
    let (h, rows) = csv_rows(&String::from_utf8(d.read("d.csv")).unwrap());
    // Each demonstration's rows reversed, with t saying the true order.
    let mut ht = h.clone();
    ht.insert(2, "t".into());
    let mut out: Vec<Vec<String>> = vec![];
    let mut i = 0;
    while i < rows.len() {
        let j = (i..rows.len()).find(|k| rows[*k][..2] != rows[i][..2]).unwrap_or(rows.len());
        for (k, r) in rows[i..j].iter().enumerate().rev() {
            let mut r = r.clone();
            r.insert(2, format!("{}", k as f64 * 0.1));
            out.push(r);
        }
        i = j;
    }
    d.write("t.csv", &join(&ht, &out));
    d.ok(&["fit", "--no-certify", "t.csv", "-o", "t.asvm", "--sigma", "0.5"]);
    assert_eq!(d.read("t.asvm"), d.read("m.asvm"));
    // Two rows at one time are an error naming both lines.
    d.write("tt.csv", "class,demo,t,x0,v0\na,1,0,1,-1\na,1,0,0.5,-1\nb,1,0,-1,1\nb,1,1,-0.5,1\n");
    let e = d.refused(&["fit", "tt.csv", "-o", "tt.asvm"]);
    assert!(e.contains("tt.csv:3:") && e.contains("lines 2 and 3"), "{e}");
}

#[test]
fn conflicting_attractors_are_an_error() {
    let d = Dir::new();
    d.data();
    let e = d.refused(&["fit", "d.csv", "-o", "a.asvm", "--attractor", "a=1,0", "--attractor", "a=5,5"]);
    assert!(e.contains("class 'a' is given twice"), "{e}");
}

#[test]
fn a_quoted_label_is_the_same_label() {
    let d = Dir::new();
    d.model();
    let text = String::from_utf8(d.read("d.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let (label, rest) = lines[5].split_once(',').unwrap();
    lines[5] = format!("\"{label}\",{rest}");
    d.write("q.csv", &(lines.join("\n") + "\n"));
    d.ok(&["fit", "--no-certify", "q.csv", "-o", "q.asvm", "--sigma", "0.5"]);
    assert_eq!(d.read("q.asvm"), d.read("m.asvm"));
}

#[test]
fn velocities_against_the_motion_get_a_warning_in_the_fit_report() {
    let d = Dir::new();
    d.data();
    let (h, rows) = csv_rows(&String::from_utf8(d.read("d.csv")).unwrap());
    let flipped: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut r = r.clone();
            for v in &mut r[4..6] {
                *v = (-v.parse::<f64>().unwrap()).to_string();
            }
            r
        })
        .collect();
    d.write("opp.csv", &join(&h, &flipped));
    let o = d.ok(&["fit", "--no-certify", "opp.csv", "-o", "o.asvm", "--sigma", "0.5"]);
    assert!(stderr(&o).contains("point against the demonstrated motion"), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&d.read("o.asvm.report.json")).unwrap();
    let w = report["warnings"].as_array().unwrap();
    assert!(w.iter().any(|w| w["msg"].as_str().unwrap().contains("(100%) point against")), "{w:?}");
    // The same data the right way round: no such warning.
    let o = d.ok(&["fit", "--no-certify", "d.csv", "-o", "m.asvm", "--sigma", "0.5"]);
    assert!(!stderr(&o).contains("against the demonstrated motion"));
}

#[test]
fn csv_as_spreadsheets_write_it_reads_the_same() {
    let d = Dir::new();
    d.model();
    let text = String::from_utf8(d.read("d.csv")).unwrap();
    let (h, rows) = csv_rows(&text);
    // Excel's "CSV UTF-8": a byte-order mark, every field quoted, CRLF; plus comment lines.
    let quoted = |r: &[String]| r.iter().map(|f| format!("\"{f}\"")).collect::<Vec<_>>().join(",");
    let mut excel = format!("\u{feff}# exported by hand\r\n{}\r\n", quoted(&h));
    for (i, r) in rows.iter().enumerate() {
        excel += &format!("{}\r\n", quoted(r));
        if i == 3 {
            excel += "# a comment between rows\r\n";
        }
    }
    d.write("excel.csv", &excel);
    d.ok(&["fit", "--no-certify", "excel.csv", "-o", "x.asvm", "--sigma", "0.5"]);
    assert_eq!(d.read("x.asvm"), d.read("m.asvm"), "the same data read from a spreadsheet's CSV");
    d.write("p.csv", "x,y\n0.25,-0.5\n1,1\n");
    d.write("px.csv", "\u{feff}\"x\",\"y\"\r\n# points\r\n\"0.25\",-0.5\r\n1,\"1\"\r\n");
    let a = d.ok(&["eval", "m.asvm", "p.csv"]);
    let b = d.ok(&["eval", "m.asvm", "px.csv"]);
    assert_eq!(a.stdout, b.stdout);
    // Errors name the line (comments and the header counted) and the column.
    d.write("bad.csv", "# points\nx,y\n0.5,0.5\n0.5,\"zz\"\n");
    let e = d.refused(&["eval", "m.asvm", "bad.csv"]);
    assert!(e.contains("bad.csv:4: column 2: 'zz' is not a number"), "{e}");
    d.write("open.csv", "x,y\n0.5,\"0.5\n");
    let e = d.refused(&["eval", "m.asvm", "open.csv"]);
    assert!(e.contains("open.csv:2: a quoted field runs over a line end"), "{e}");
}

#[test]
fn a_points_header_is_recognised_by_content() {
    let d = Dir::new();
    d.model();
    d.write("typo.csv", "0.5,O.5\n1,1\n");
    let e = d.refused(&["eval", "m.asvm", "typo.csv"]);
    assert!(e.contains("typo.csv:1: column 2: 'O.5' is not a number"), "{e}");
    let e = d.refused(&["simulate", "m.asvm", "typo.csv"]);
    assert!(e.contains("typo.csv:1:"), "{e}");
    d.write("named.csv", "x,y\n0.5,0.5\n");
    let o = d.ok(&["eval", "m.asvm", "named.csv"]);
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 2);
    d.write("wide.csv", "x,y,z\n0.5,0.5,1\n");
    let e = d.refused(&["eval", "m.asvm", "wide.csv"]);
    assert!(e.contains("wide.csv:1: expected 2 header fields"), "{e}");
}

#[test]
fn report_test_data_of_another_dimension_is_refused() {
    let d = Dir::new();
    d.model();
    d.ok(&["example", "straight-3d", "--demos", "3", "--samples", "30", "-o", "d3.csv"]);
    let e = d.refused(&["report", "m.asvm", "d.csv", "--test", "d3.csv", "-o", "rep"]);
    assert!(e.contains("--test: the data have dimension 3, the model 2"), "{e}");
    assert!(d.refused(&["report", "m.asvm", "d3.csv", "-o", "rep"]).contains("dimension 3, the model 2"));
}

#[test]
fn report_figure_names_never_collide() {
    let d = Dir::new();
    d.ok(&["example", "straight-3d", "--demos", "3", "--samples", "30", "-o", "d3.csv"]);
    let text = String::from_utf8(d.read("d3.csv")).unwrap();
    let (h, rows) = csv_rows(&text);
    let mut labels: Vec<String> = vec![];
    for r in &rows {
        if !labels.contains(&r[0]) {
            labels.push(r[0].clone());
        }
    }
    for new in [["α", "β", "γ"], ["a/b", "a_b", "A_B"]] {
        let rows2: Vec<Vec<String>> = rows
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r[0] = new[labels.iter().position(|l| *l == r[0]).unwrap()].to_string();
                r
            })
            .collect();
        d.write("g.csv", &join(&h, &rows2));
        d.ok(&["fit", "--no-certify", "g.csv", "-o", "g.asvm", "--sigma", "0.5"]);
        let f = asvm_train::analysis::load_field(&d.p("g.asvm")).unwrap();
        let names = asvm_train::analysis::report::figure_names(f.as_ref());
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 3, "{names:?}");
        if new[0] == "α" {
            assert_eq!(names, ["planes_α.png", "planes_β.png", "planes_γ.png"]);
        }
    }
}

#[test]
fn sign_refuses_a_public_key_and_a_model_no_reader_accepts() {
    let d = Dir::new();
    d.model();
    d.ok(&["keygen", "-o", "key"]);
    let e = d.refused(&["sign", "m.asvm", "--key", "key.pub", "-o", "s.asvm"]);
    assert!(e.contains("not a secret key") && e.contains("public key"), "{e}");
    // ε set to NaN and the CRC repaired: framing passes, the model checks do not.
    let mut b = d.read("m.asvm");
    let report: serde_json::Value = serde_json::from_slice(&d.read("m.asvm.report.json")).unwrap();
    let eps = (report["epsilon"].as_f64().unwrap() as f32).to_le_bytes();
    let at = b.windows(4).position(|w| w == eps).expect("ε in the file");
    b[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let n = b.len() - 4;
    let crc = asvm_core::format::crc32(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(d.p("nan.asvm"), &b).unwrap();
    assert!(d.refused(&["inspect", "nan.asvm"]).contains("nan.asvm"));
    let e = d.refused(&["sign", "nan.asvm", "--key", "key", "-o", "s.asvm"]);
    assert!(e.contains("nan.asvm"), "{e}");
}

#[test]
fn the_secret_key_is_pkcs8_pem() {
    let d = Dir::new();
    d.ok(&["keygen", "-o", "key"]);
    let k = String::from_utf8(d.read("key")).unwrap();
    assert!(k.starts_with("-----BEGIN PRIVATE KEY-----\n"), "{k}");
    assert!(d.read("key.pub").starts_with(b"-----BEGIN PUBLIC KEY-----\n"));
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(std::fs::metadata(d.p("key")).unwrap().permissions().mode() & 0o777, 0o600);
    }
}

#[test]
fn simulate_says_when_the_flow_leaves_the_finite_range() {
    let d = Dir::new();
    d.model();
    d.write("s.csv", "0.5,0.5\n");
    let o = d.ok(&["simulate", "m.asvm", "s.csv", "--dt", "1e300"]);
    assert!(stderr(&o).contains("stopped being finite after 0 steps"), "{}", stderr(&o));
    d.write("far.csv", "1e39,0\n");
    let e = d.refused(&["simulate", "m.asvm", "far.csv"]);
    assert!(e.contains("far.csv:1: column 1: 1e39 is beyond ±1e18"), "{e}");
}

#[test]
fn robot_start_outside_the_joint_limits_is_refused() {
    let d = Dir::new();
    let e = d.refused(&["robot", "--scenario", "static", "--start", "0,0,0,100,0,0,0,0,0,0", "-o", "r"]);
    assert!(e.contains("joint a1 = 100 is outside its limits"), "{e}");
    assert!(!d.p("r").exists());
}

// ---- limits up front, with file and line ----

#[test]
fn model_limits_are_checked_at_the_line_that_breaks_them() {
    let d = Dir::new();
    let mut many = String::from("class,demo,x0,v0\n");
    for i in 0..1000 {
        many += &format!("c{i},d,{i},1\nc{i},d,{}.5,1\n", i);
    }
    let n10: String = (0..10).map(|i| format!(",x{i}")).chain((0..10).map(|i| format!(",v{i}"))).collect();
    let cases: Vec<(String, &str)> = vec![
        (many, "many.csv:18: class 'c8' is class 9: a model holds at most 8"),
        (format!("class,demo{n10}\na,1{}\n", ",1".repeat(20)), "N = 10 position columns: the tools support N = 1..=6"),
        (
            format!(
                "class,demo{}\n",
                (0..7).map(|i| format!(",x{i}")).chain((0..7).map(|i| format!(",v{i}"))).collect::<String>()
            ),
            "N = 7",
        ),
        (
            format!("class,demo,x0,v0\n{},1,0,1\n", "x".repeat(17)),
            ":2: class 'xxxxxxxxxxxxxxxxx': the label is 17 bytes",
        ),
        ("class,demo,x0,v0\na,1,1e12,1\n".into(), ":2: column 3 ('x0'): 1e12 exceeds 1e10"),
        ("class,demo,x0,v0\na,1,1e308,1\n".into(), ":2: column 3 ('x0'): 1e308 exceeds 1e10"),
        ("class,demo,x0,v0\na,1,0,1e160\n".into(), ":2: column 4 ('v0'): 1e160 exceeds 1e10"),
        (
            "class,demo,x0,v0\na,1,0,1e-160\na,1,1,1e-160\nb,1,3,-1\nb,1,2,-1\n".into(),
            ":2: class 'a': the median speed",
        ),
    ];
    for (i, (text, says)) in cases.iter().enumerate() {
        let name = if i == 0 { "many.csv".to_string() } else { format!("c{i}.csv") };
        d.write(&name, text);
        let e = d.refused(&["fit", &name, "-o", "m.asvm"]);
        assert!(e.contains(says), "{name}: {e}");
    }
}

#[test]
fn slow_but_sane_velocities_still_train() {
    // The speed floor is relative: velocities 1e-6 of the positions' extent per time unit train.
    let d = Dir::new();
    d.data();
    let (h, rows) = csv_rows(&String::from_utf8(d.read("d.csv")).unwrap());
    let slow: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut r = r.clone();
            for v in &mut r[4..6] {
                *v = (v.parse::<f64>().unwrap() * 1e-6).to_string();
            }
            r
        })
        .collect();
    d.write("slow.csv", &join(&h, &slow));
    d.ok(&["fit", "--no-certify", "slow.csv", "-o", "slow.asvm", "--sigma", "0.5"]);
}

#[test]
fn a_long_output_name_works_when_the_file_system_takes_it() {
    let d = Dir::new();
    d.data();
    let name = format!("{}.asvm", "m".repeat(245)); // 250 bytes
    d.ok(&["fit", "--no-certify", "d.csv", "-o", &name, "--report", "r.json", "--sigma", "0.5"]);
    assert!(d.p(&name).exists());
    // Its default report name would be 262 bytes: refused before training, with the reason.
    let e = d.refused(&["fit", "d.csv", "-o", &format!("x{name}")]);
    assert!(e.contains("--report") && e.contains("longer than 255 bytes"), "{e}");
}

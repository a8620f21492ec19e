//! Property test of the `asvm` command line: random argument vectors (every subcommand, valid
//! and invalid option names and values, extreme numbers, odd paths: the input itself, folders
//! that do not exist, two outputs on one path) run against random input files (demonstrations
//! written by `asvm example` and then mutated, random point files, intact and corrupted models and
//! keys). For every run it checks:
//!
//! - no panic (exit 101), no abort (exit 134), no death by a signal, no hang (killed after
//!   [`TIME_LIMIT`]); stdout and stderr are captured, and in a few runs stdout is closed early
//!   (broken pipe), which must not give exit 101 either;
//! - a run that exits non-zero leaves its working folder tree exactly as it was: no new file or
//!   folder (hidden temporary files included), no file changed or removed; except exit 141
//!   after its stdout was closed (the command's work is done and its outputs committed when it
//!   prints), which counts as exit 0 here, and exit 3 of `gridsearch` (no σ passes, reported
//!   after its outputs are written);
//! - a run that exits 0 creates or changes only its named outputs: the values of
//!   `-o`/`--output`, `--report` and `--trajectories`; for `fit` MODEL.report.json when
//!   `--report` is absent; for `keygen` KEY and KEY.pub; for `gridsearch` STEM.csv,
//!   STEM_folds.csv, STEM_flow.csv and STEM.png (STEM: the output without a final `.csv`); for
//!   `report`, `robot` and `demo` the output folder and its contents (and the parent folders
//!   of all of these);
//! - the input files named on the command line are never modified, whatever the exit code.
//!
//! Cases come from a SplitMix64 seeded by a fixed seed list, so the test is deterministic. A
//! failing case prints its seed and argv; `ASVM_PROP_SEEDS=3,17` reruns only those seeds,
//! `ASVM_PROP_CASES=N` runs seeds 0..N, and `ASVM_PROP_KEEP=1` keeps the working folders of
//! failing cases. `flash` only ever names a CAN bus that does not exist. `demo` is only run with
//! arguments that clap rejects (or `--help`): a real demo takes minutes.

use std::collections::{BTreeMap, BTreeSet};
use std::ffi::{OsStr, OsString};
use std::io::Read;
use std::os::unix::ffi::{OsStrExt, OsStringExt};
use std::os::unix::process::ExitStatusExt;
use std::path::{Component, Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant, SystemTime};

const BIN: &str = env!("CARGO_BIN_EXE_asvm");
/// A run taking longer than this is killed and counts as a hang (the slowest legitimate case,
/// a `report`, takes ~12 s on a quiet 2-core machine: the margin is for slow and loaded ones).
const TIME_LIMIT: Duration = Duration::from_secs(90);
/// Seeds 0..DEFAULT_CASES unless `ASVM_PROP_SEEDS` / `ASVM_PROP_CASES` say otherwise.
const DEFAULT_CASES: u64 = 1500;

// ---------------------------------------------------------------------------------------------
// Random numbers.

/// SplitMix64 ([`asvm_core::rng::splitmix64`]) with the cases' helpers.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed ^ 0x5EED_A5F0_0D15_EA5E)
    }
    fn next(&mut self) -> u64 {
        asvm_core::rng::splitmix64(&mut self.0)
    }
    fn below(&mut self, n: usize) -> usize {
        assert!(n > 0);
        (self.next() % n as u64) as usize
    }
    fn chance(&mut self, p: f64) -> bool {
        ((self.next() >> 11) as f64 / (1u64 << 53) as f64) < p
    }
    fn pick<T: Clone>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len())].clone()
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
    /// Index by weight.
    fn weighted(&mut self, w: &[u32]) -> usize {
        let total: u32 = w.iter().sum();
        let mut x = (self.next() % u64::from(total)) as u32;
        for (i, &wi) in w.iter().enumerate() {
            if x < wi {
                return i;
            }
            x -= wi;
        }
        unreachable!()
    }
}

fn os(s: &str) -> OsString {
    OsString::from(s)
}

// ---------------------------------------------------------------------------------------------
// Fixtures: small valid inputs made once by the binary itself.

struct Fixtures {
    /// Demonstration sets written by `asvm example` (small).
    csvs: Vec<Vec<u8>>,
    /// Model files: (bytes, dimension).
    models: Vec<(Vec<u8>, usize)>,
    signed: Vec<u8>,
    key: Vec<u8>,
    key_pub: Vec<u8>,
}

fn run_setup(dir: &Path, args: &[&str]) {
    let out = Command::new(BIN).args(args).current_dir(dir).output().expect("run asvm");
    assert!(out.status.success(), "setup `asvm {}` failed: {:?}", args.join(" "), out);
}

fn fixtures(dir: &Path) -> Fixtures {
    std::fs::create_dir_all(dir).unwrap();
    let sets = [
        ("straight-2d", "2", "5"),
        ("curved-2d", "2", "4"),
        ("straight-3d", "2", "4"),
        ("curved-3d", "1", "6"),
        ("straight-2d", "1", "3"),
    ];
    let mut csvs = vec![];
    for (i, (name, demos, samples)) in sets.iter().enumerate() {
        let f = format!("e{i}.csv");
        run_setup(dir, &["example", name, "--demos", demos, "--samples", samples, "-o", &f]);
        csvs.push(std::fs::read(dir.join(&f)).unwrap());
    }
    run_setup(dir, &["fit", "e0.csv", "-o", "m2.asvm"]);
    run_setup(dir, &["fit", "e0.csv", "-o", "m2d.asvm", "--scalar", "f64", "--base-ds", "linear"]);
    run_setup(dir, &["fit", "e2.csv", "-o", "m3.asvm", "--base-ds", "linear"]);
    run_setup(dir, &["keygen", "-o", "k"]);
    run_setup(dir, &["sign", "m2.asvm", "--key", "k", "-o", "m2.signed"]);
    // Trains and caches the built-in pitcher model if it is not cached yet (without the time
    // limit), so that `robot` and `robot-model` runs are quick.
    run_setup(dir, &["robot-model", "-o", "pitcher.asvm"]);
    let rd = |f: &str| std::fs::read(dir.join(f)).unwrap();
    Fixtures {
        csvs,
        models: vec![(rd("m2.asvm"), 2), (rd("m2d.asvm"), 2), (rd("m3.asvm"), 3)],
        signed: rd("m2.signed"),
        key: rd("k"),
        key_pub: rd("k.pub"),
    }
}

// ---------------------------------------------------------------------------------------------
// Random files.

fn split_lines(b: &[u8]) -> Vec<Vec<u8>> {
    b.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect()
}

fn join_lines(l: &[Vec<u8>]) -> Vec<u8> {
    l.join(&b'\n')
}

fn map_fields(b: &[u8], mut f: impl FnMut(usize, &mut Vec<Vec<u8>>)) -> Vec<u8> {
    let mut lines = split_lines(b);
    for (i, l) in lines.iter_mut().enumerate() {
        if l.is_empty() {
            continue;
        }
        let mut fields: Vec<Vec<u8>> = l.split(|&c| c == b',').map(<[u8]>::to_vec).collect();
        f(i, &mut fields);
        *l = fields.join(&b',');
    }
    join_lines(&lines)
}

const ODD_NUMBERS: &[&str] = &[
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e309",
    "1e-320",
    "5e-324",
    "nan",
    "inf",
    "-inf",
    "-0",
    "0",
    "",
    "123456789012345678901234567890",
    "0x1p3",
    "1e",
    ".",
    "-",
    "1,5",
    "\"1\"",
];

/// One mutation of CSV bytes.
fn mutate_once(r: &mut Rng, b: Vec<u8>) -> Vec<u8> {
    let len = b.len();
    match r.below(19) {
        0 if len > 0 => {
            let mut b = b;
            let i = r.below(len);
            if r.chance(0.5) {
                b[i] ^= 1 << r.below(8);
            } else {
                b[i] = r.next() as u8;
            }
            b
        }
        1 => {
            let cut = r.below(len + 1);
            b[..cut].to_vec()
        }
        2 => {
            // Swap two columns in every row.
            let (i, j) = (r.below(6), r.below(6));
            map_fields(&b, |_, f| {
                if i < f.len() && j < f.len() {
                    f.swap(i, j)
                }
            })
        }
        3 => {
            // Rename a header column.
            let i = r.below(6);
            let name = r
                .pick(&["klass", "Class", "", "x0", "v0", "t", "démo", "class ", "\u{feff}class", "demo", "x1", "DEMO"])
                .to_string();
            map_fields(&b, |line, f| {
                if line == 0 && i < f.len() {
                    f[i] = name.clone().into_bytes()
                }
            })
        }
        4 => {
            // Duplicate a column.
            let i = r.below(6);
            map_fields(&b, |_, f| {
                if i < f.len() {
                    let c = f[i].clone();
                    f.insert(i, c)
                }
            })
        }
        5 => {
            // Extra column, in every row or only in the data rows.
            let only_data = r.chance(0.5);
            map_fields(&b, |line, f| {
                if line == 0 && !only_data {
                    f.push(b"extra".to_vec())
                } else if line > 0 {
                    f.push(b"1.5".to_vec())
                }
            })
        }
        6 => {
            // Rows out of order.
            let mut lines = split_lines(&b);
            if lines.len() > 2 {
                let mode = r.below(3);
                let n = lines.len();
                match mode {
                    0 => lines[1..].reverse(),
                    1 => {
                        for k in (2..n).rev() {
                            let j = 1 + r.below(k);
                            lines.swap(k, j);
                        }
                    }
                    _ => {
                        let h = lines.remove(0);
                        lines.push(h);
                    }
                }
            }
            join_lines(&lines)
        }
        7 => {
            // Extreme or malformed numbers in a few fields.
            let mut b = b;
            for _ in 0..1 + r.below(3) {
                let (row, col) = (1 + r.below(20), 2 + r.below(5));
                let v = r.pick(ODD_NUMBERS).as_bytes().to_vec();
                b = map_fields(&b, |line, f| {
                    if line == row && col < f.len() {
                        f[col] = v.clone()
                    }
                });
            }
            b
        }
        8 => {
            // Bytes that are not UTF-8.
            let mut b = b;
            let i = r.below(len + 1);
            let bad: &[u8] = r.pick(&[&[0xff][..], &[0xc3, 0x28], &[0xed, 0xa0, 0x80], &[0x00], &[0xfe, 0xff]]);
            b.splice(i..i, bad.iter().copied());
            b
        }
        9 => {
            // A very long line: as a row, or as a label.
            if r.chance(0.5) {
                let mut b = b;
                b.extend_from_slice(b"\n");
                let line: Vec<u8> = (0..100_000).map(|k| if k % 7 == 6 { b',' } else { b'1' }).collect();
                b.extend_from_slice(&line);
                b.push(b'\n');
                b
            } else {
                let long = "L".repeat(100_000).into_bytes();
                map_fields(&b, |line, f| {
                    if line == 1 && !f.is_empty() {
                        f[0] = long.clone()
                    }
                })
            }
        }
        10 => match r.below(4) {
            0 => String::from_utf8_lossy(&b).replace('\n', "\r\n").into_bytes(),
            1 => [&[0xef, 0xbb, 0xbf][..], &b].concat(),
            2 => {
                let mut l = split_lines(&b);
                let i = r.below(l.len() + 1);
                l.insert(i, b"   ".to_vec());
                l.insert(i, vec![]);
                join_lines(&l)
            }
            _ => map_fields(&b, |_, f| {
                for x in f.iter_mut() {
                    x.insert(0, b' ');
                    x.push(b'\t')
                }
            }),
        },
        11 => {
            // A t column.
            let mut t = 0.0;
            map_fields(&b, |line, f| {
                if f.len() >= 2 {
                    if line == 0 {
                        f.insert(2, b"t".to_vec())
                    } else {
                        t += 0.1;
                        f.insert(2, format!("{t}").into_bytes())
                    }
                }
            })
        }
        12 => match r.below(3) {
            0 => split_lines(&b).into_iter().skip(1).collect::<Vec<_>>().join(&b'\n'),
            1 => split_lines(&b).into_iter().take(1).collect::<Vec<_>>().join(&b'\n'),
            _ => vec![],
        },
        13 => {
            // A row repeated.
            let mut l = split_lines(&b);
            if l.len() > 1 {
                let i = 1 + r.below(l.len() - 1);
                let row = l[i].clone();
                for _ in 0..1 + r.below(10) {
                    l.insert(i, row.clone());
                }
            }
            join_lines(&l)
        }
        14 => {
            // Class labels: all one, or odd text.
            let label = r.pick(&["a", "ü✓", "\"a\"", " ", "a b", "0", "-"]).as_bytes().to_vec();
            let all = r.chance(0.5);
            map_fields(&b, |line, f| {
                if line > 0 && !f.is_empty() && (all || line % 3 == 0) {
                    f[0] = label.clone()
                }
            })
        }
        15 => {
            // Every row its own demonstration.
            map_fields(&b, |line, f| {
                if line > 0 && f.len() > 1 {
                    f[1] = format!("d{line}").into_bytes()
                }
            })
        }
        16 => {
            // Scale every number.
            let k = r.pick(&[1e300, 1e-300, -1.0, 1e10, 0.0]);
            map_fields(&b, |line, f| {
                if line > 0 {
                    for x in f.iter_mut().skip(2) {
                        if let Some(v) = std::str::from_utf8(x).ok().and_then(|s| s.parse::<f64>().ok()) {
                            *x = format!("{:e}", v * k).into_bytes()
                        }
                    }
                }
            })
        }
        17 => {
            // Drop a header field (dimension mismatch) or a field of one row.
            let row = if r.chance(0.5) { 0 } else { 1 + r.below(10) };
            map_fields(&b, |line, f| {
                if line == row && f.len() > 1 {
                    f.pop();
                }
            })
        }
        _ => {
            // Random bytes.
            (0..r.below(300)).map(|_| r.next() as u8).collect()
        }
    }
}

fn random_csv(r: &mut Rng, fx: &Fixtures) -> Vec<u8> {
    let mut b = r.pick(&fx.csvs).clone();
    let n = if r.chance(0.4) { 0 } else { 1 + r.below(3) };
    for _ in 0..n {
        b = mutate_once(r, b);
    }
    b
}

fn random_points(r: &mut Rng, dim: usize) -> Vec<u8> {
    let dim = if r.chance(0.75) { dim } else { r.pick(&[0, 1, 2, 3, 4, 11]) };
    let mut s = String::new();
    if r.chance(0.4) {
        let h: Vec<String> = (0..dim).map(|i| format!("x{i}")).collect();
        s += &h.join(",");
        s.push('\n');
    }
    for _ in 0..r.below(12) {
        let row: Vec<String> = (0..dim)
            .map(|_| if r.chance(0.04) { r.pick(ODD_NUMBERS).to_string() } else { format!("{}", r.uniform(-2.5, 2.5)) })
            .collect();
        s += &row.join(",");
        s.push('\n');
    }
    let mut b = s.into_bytes();
    if r.chance(0.25) {
        b = mutate_once(r, b);
    }
    b
}

fn maybe_corrupt(r: &mut Rng, b: &[u8], p: f64) -> Vec<u8> {
    let mut b = b.to_vec();
    if !r.chance(p) {
        return b;
    }
    match r.below(6) {
        0 if !b.is_empty() => {
            let i = r.below(b.len());
            b[i] ^= 1 << r.below(8);
        }
        1 => b.truncate(r.below(b.len() + 1)),
        2 => b.extend((0..1 + r.below(100)).map(|_| r.next() as u8)),
        3 => b.clear(),
        4 => b = (0..r.below(200)).map(|_| r.next() as u8).collect(),
        _ => {
            // Only the header survives.
            b.truncate(b.len().min(24));
        }
    }
    b
}

// ---------------------------------------------------------------------------------------------
// Random argument vectors.

#[derive(Clone, Copy, PartialEq, Debug)]
enum Sink {
    /// Read all of stdout.
    Read,
    /// Close stdout's read end right after the start.
    CloseNow,
    /// Read 10 bytes, then close.
    Read10,
}

struct Gen<'a> {
    r: Rng,
    /// Absolute path of the working folder.
    cwd: &'a Path,
}

const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1",
    "0.5",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e309",
    "1e-320",
    "5e-324",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "infinity",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "1e3",
    "0x10",
    "1_000",
    "+3",
    "3,4",
    "1:2:3",
    "１",
    "٣",
    ".5",
    "5.",
    "1e",
    "e5",
];

/// Counts so large that a run asking for them must refuse them (or can do nothing else).
const HUGE_COUNTS: &[&str] = &["18446744073709551615", "9223372036854775807", "4294967296", "1000000000"];

impl Gen<'_> {
    fn weird_str(&mut self) -> OsString {
        match self.r.below(15) {
            0 => os(""),
            1 => os(" "),
            2 => os("ü"),
            3 => os("ünïcødé ✓ 模型"),
            4 => os("\u{202e}txt.exe"),
            5 => os("a\nb"),
            6 => os("-"),
            7 => os("--"),
            8 => os("%s%n%x"),
            9 => os(&"x".repeat(10_000)),
            10 => OsString::from_vec(vec![b'a', 0xff, 0xfe, b'z']),
            11 => os("null"),
            12 => os("\t"),
            13 => os(&"9".repeat(400)),
            _ => os("=x"),
        }
    }
    fn weird_num(&mut self) -> OsString {
        if self.r.chance(0.85) {
            os(self.r.pick(NUMBERS))
        } else {
            self.weird_str()
        }
    }
    /// A good value with probability `p_good`, else an odd number or string.
    fn val(&mut self, good: &[&str], p_good: f64) -> OsString {
        if self.r.chance(p_good) {
            os(self.r.pick(good))
        } else {
            self.weird_num()
        }
    }
    fn text(&mut self, good: &[&str], odd: &[&str]) -> OsString {
        let x = self.r.below(10);
        if x < 7 {
            os(self.r.pick(good))
        } else if x < 9 && !odd.is_empty() {
            os(self.r.pick(odd))
        } else {
            self.weird_str()
        }
    }
    /// A count: small good values, huge ones, or odd text.
    fn count(&mut self, good: &[&str]) -> OsString {
        let x = self.r.below(10);
        if x < 7 {
            os(self.r.pick(good))
        } else if x < 9 {
            os(self.r.pick(HUGE_COUNTS))
        } else {
            self.weird_num()
        }
    }
    /// A count for an option whose huge values legitimately mean a huge amount of work
    /// (`simulate --steps`): odd values, but no parseable count above 10 000.
    fn bounded_count(&mut self, good: &[&str]) -> OsString {
        loop {
            let v = self.count(good);
            let big = v.to_str().and_then(|s| s.parse::<u64>().ok()).is_some_and(|n| n > 10_000);
            if !big {
                return v;
            }
        }
    }
    fn abs(&self, rel: &str) -> OsString {
        self.cwd.join(rel).into_os_string()
    }
    /// An input path: usually `preferred`, sometimes another file, a folder, or nothing there.
    fn input(&mut self, preferred: &str) -> OsString {
        let x = self.r.below(100);
        if x < 78 {
            return os(preferred);
        }
        if x < 82 {
            return self.abs(preferred);
        }
        match self.r.below(14) {
            0 => os("data.csv"),
            1 => os("pts.csv"),
            2 => os("model.asvm"),
            3 => os("model3.asvm"),
            4 => os("signed.asvm"),
            5 => os("key"),
            6 => os("bad.key"),
            7 => os("empty.csv"),
            8 => os("dir"),
            9 => os("missing.csv"),
            10 => os("nodir/x.csv"),
            11 => os(""),
            12 => os("-"),
            _ => self.weird_str(),
        }
    }
    /// A file output path.
    fn output(&mut self, fresh: &str) -> OsString {
        let x = self.r.below(100);
        if x < 55 {
            return os(fresh);
        }
        match self.r.below(30) {
            0 => os("out2.asvm"),
            1 => os("nodir/out.asvm"),
            2 => os("nodir/sub/out"),
            3 => os("../up.asvm"),
            4 => os("dir"),
            5 => os("dir/"),
            6 => os("."),
            7 => os(""),
            8 => os("-"),
            9 => os(&"a".repeat(250)),
            10 => os(&"b".repeat(252)),
            11 => os(&"c".repeat(256)),
            12 => os(&format!("{}/x", "d".repeat(200)).repeat(25)),
            13 => os("ünï ✓.asvm"),
            14 => os("a\nb"),
            15 => os("data.csv"),
            16 => os("model.asvm"),
            17 => os("pts.csv"),
            18 => os("key"),
            19 => os("dir/inner.txt"),
            20 => os(".hidden"),
            21 => os("out.asvm.report.json"),
            22 => os("gs.v1.csv"),
            23 => OsString::from_vec(b"n\xffx.asvm".to_vec()),
            24 => self.abs("abs.asvm"),
            25 => os("dir/inner.txt/x"),
            26 => os("key.pub"),
            27 => os("signed.asvm"),
            28 => os("x/../out.asvm"),
            _ => os("out.asvm"),
        }
    }
    /// An output folder path (report, robot, demo).
    fn out_dir(&mut self) -> OsString {
        let x = self.r.below(100);
        if x < 50 {
            return os("rep");
        }
        if x < 60 {
            return os("busy");
        }
        match self.r.below(14) {
            0 => os("nodir/rep"),
            1 => os("dir"),
            2 => os("data.csv"),
            3 => os(""),
            4 => os("."),
            5 => os("../uprep"),
            6 => os(&"r".repeat(256)),
            7 => os("dir/inner.txt/x"),
            8 => os("ünï ✓"),
            9 => self.abs("absrep"),
            10 => os("rep/"),
            11 => os("busy"),
            12 => OsString::from_vec(b"r\xff".to_vec()),
            _ => os("-"),
        }
    }
}

/// An option occurrence: usually `--name VALUE`, sometimes `--name=VALUE`, a misspelt name, or
/// a missing value.
fn opt(g: &mut Gen, name: &str, value: Option<OsString>) -> Vec<OsString> {
    let name = if g.r.chance(0.03) {
        let bad = [format!("{name}x"), name.to_uppercase(), name.replacen("--", "-", 1), name.replacen("--", "—", 1)];
        g.r.pick(&bad).clone()
    } else {
        name.to_string()
    };
    match value {
        None => vec![os(&name)],
        Some(_) if g.r.chance(0.02) => vec![os(&name)],
        Some(v) if name.starts_with("--") && g.r.chance(0.15) => {
            let mut s = OsString::from(format!("{name}="));
            s.push(v);
            vec![s]
        }
        Some(v) => vec![os(&name), v],
    }
}

/// Builds an argv from positionals (in order) and option units (placed anywhere among them),
/// sometimes with a duplicated option, an unknown option or a stray positional.
fn assemble(g: &mut Gen, sub: &str, pos: Vec<OsString>, mut opts: Vec<Vec<OsString>>) -> Vec<OsString> {
    if !opts.is_empty() && g.r.chance(0.04) {
        let i = g.r.below(opts.len());
        opts.push(opts[i].clone());
    }
    if g.r.chance(0.04) {
        opts.push(vec![os(g.r.pick(&["--bogus", "-z", "--verbose", "--", "--help", "-h"]))]);
    }
    let mut pos = pos;
    if g.r.chance(0.03) {
        let s = g.weird_str();
        pos.push(s);
    }
    // Options are interleaved with positionals.
    let mut units: Vec<Vec<OsString>> = pos.into_iter().map(|p| vec![p]).collect();
    for o in opts {
        let at = g.r.below(units.len() + 1);
        units.insert(at, o);
    }
    let mut argv = vec![os(sub)];
    argv.extend(units.into_iter().flatten());
    argv
}

fn gen_case(g: &mut Gen) -> (Vec<OsString>, Sink) {
    let subs = [
        "fit",
        "example",
        "eval",
        "simulate",
        "inspect",
        "sign",
        "keygen",
        "flash",
        "robot-model",
        "robot",
        "gridsearch",
        "report",
        "demo",
        "",
    ];
    let weights = [18, 12, 9, 9, 7, 7, 6, 7, 3, 5, 8, 1, 3, 4];
    let sub = subs[g.r.weighted(&weights)];
    let mut sink = match g.r.below(100) {
        0..=6 => Sink::CloseNow,
        7..=11 => Sink::Read10,
        _ => Sink::Read,
    };
    let mut pos = vec![];
    let mut opts: Vec<Vec<OsString>> = vec![];
    match sub {
        "fit" => {
            if g.r.chance(0.95) {
                pos.push(g.input("data.csv"));
            }
            if g.r.chance(0.93) {
                let o = if g.r.chance(0.1) { os("data.csv") } else { g.output("out.asvm") };
                opts.push(opt(g, "-o", Some(o)));
            }
            if g.r.chance(0.3) {
                let v = g.val(&["0.3", "0.5", "1"], 0.6);
                opts.push(opt(g, "--sigma", Some(v)));
            }
            if g.r.chance(0.2) {
                let v = g.val(&["10", "1", "100"], 0.6);
                opts.push(opt(g, "--C", Some(v)));
            }
            if g.r.chance(0.15) {
                let v = g.val(&["0", "0.01"], 0.6);
                opts.push(opt(g, "--epsilon", Some(v)));
            }
            if g.r.chance(0.15) {
                let v = g.val(&["0.01", "0.1"], 0.6);
                opts.push(opt(g, "--fade-radius", Some(v)));
            }
            for _ in 0..if g.r.chance(0.2) { 1 + g.r.below(2) } else { 0 } {
                let v = g.text(
                    &["a=0,0", "b=1,1", "a=0,0,0"],
                    &["a=", "=1,2", "a=nan,0", "a=1e308,1e308", "zz=0,0", "a=0;0", "a=1,2=3", "a=1e-320,0"],
                );
                opts.push(opt(g, "--attractor", Some(v)));
            }
            if g.r.chance(0.35) {
                let v = g.text(
                    &["linear", "lpv", "lpv:2", "lpv:1"],
                    &["lpv:0", "lpv:18446744073709551615", "lpv:", "LPV", "lpv:-1", "lpv:9999", "lpv: 2"],
                );
                opts.push(opt(g, "--base-ds", Some(v)));
            }
            if g.r.chance(0.2) {
                let v = g.text(&["auto", "full", "working-set"], &["Full", "ws", "auto "]);
                opts.push(opt(g, "--solver", Some(v)));
            }
            if g.r.chance(0.2) {
                let v = g.text(&["f32", "f64"], &["f16", "F32", "f128"]);
                opts.push(opt(g, "--scalar", Some(v)));
            }
            if g.r.chance(0.15) {
                opts.push(opt(g, "--strict", None));
            }
            // Certification is on by default and costs seconds: mostly off.
            if g.r.chance(0.6) {
                opts.push(opt(g, "--no-certify", None));
            }
            if g.r.chance(0.15) {
                let v = g.text(
                    &["-3,-3:3,3", "-1,-1:1,1", "-3,-3,-3:3,3,3"],
                    &["1,1:0,0", "a:b", ":", "nan,0:1,1", "0,0:1e11,1", "-1,-1", "-1,-1:1", "0,0:0,0", "-1,-1:1,1:2,2"],
                );
                opts.push(opt(g, "--workspace", Some(v)));
            }
            if g.r.chance(0.1) {
                let v = g.text(&["0", "1", "2"], &["101", "-1", "x", "18446744073709551616"]);
                opts.push(opt(g, "--certify-rounds", Some(v)));
            }
            if g.r.chance(0.1) {
                let v = g.text(&["0", "0.01", "1"], &["nan", "-1", "1e4", "inf"]);
                opts.push(opt(g, "--hessian-margin", Some(v)));
            }
            if g.r.chance(0.3) {
                let v = match g.r.below(10) {
                    0 => os("out.asvm"),
                    1 => os("dir"),
                    2 => os("data.csv"),
                    3 => os("nodir/r.json"),
                    4 => os(&"r".repeat(256)),
                    _ => g.output("rep.json"),
                };
                opts.push(opt(g, "--report", Some(v)));
            }
        }
        "example" => {
            if g.r.chance(0.95) {
                let v = g.text(&["curved-2d", "straight-2d", "curved-3d", "straight-3d"], &["curved", "Curved-2d"]);
                pos.push(v);
            }
            let big_stdout = sink == Sink::Read10 || g.r.chance(0.1);
            if !big_stdout {
                if g.r.chance(0.6) {
                    let o = g.output("ex.csv");
                    opts.push(opt(g, "-o", Some(o)));
                }
                // Small sizes unless odd: the default is 5 × 100.
                let v = g.count(&["1", "2", "3", "0"]);
                opts.push(opt(g, "--demos", Some(v)));
                let v = g.count(&["2", "5", "10", "1"]);
                opts.push(opt(g, "--samples", Some(v)));
            } else {
                sink = if g.r.chance(0.5) { Sink::Read10 } else { sink };
            }
            if g.r.chance(0.3) {
                let v = g.val(&["0", "0.1", "1"], 0.6);
                opts.push(opt(g, "--noise", Some(v)));
            }
            if g.r.chance(0.3) {
                let v = g.val(&["1", "0", "18446744073709551615"], 0.6);
                opts.push(opt(g, "--seed", Some(v)));
            }
        }
        "eval" | "inspect" => {
            if g.r.chance(0.95) {
                let m = if g.r.chance(0.15) { "model3.asvm" } else { "model.asvm" };
                pos.push(g.input(m));
            }
            if sub == "eval" {
                if g.r.chance(0.95) {
                    pos.push(g.input("pts.csv"));
                }
            } else if g.r.chance(0.5) {
                opts.push(opt(g, "--json", None));
            }
        }
        "simulate" => {
            if g.r.chance(0.95) {
                let m = if g.r.chance(0.15) { "model3.asvm" } else { "model.asvm" };
                pos.push(g.input(m));
            }
            if g.r.chance(0.95) {
                pos.push(g.input("pts.csv"));
            }
            if g.r.chance(0.4) {
                let v = g.val(&["0.01", "0.05", "0.1"], 0.6);
                opts.push(opt(g, "--dt", Some(v)));
            }
            // Always bounded: the default is 2000 steps.
            let v = g.bounded_count(&["0", "1", "10", "100", "300"]);
            opts.push(opt(g, "--steps", Some(v)));
            if g.r.chance(0.4) {
                let v = if g.r.chance(0.15) { os("pts.csv") } else { g.output("traj.csv") };
                opts.push(opt(g, "--trajectories", Some(v)));
            }
        }
        "sign" => {
            if g.r.chance(0.95) {
                let m = if g.r.chance(0.1) { "signed.asvm" } else { "model.asvm" };
                pos.push(g.input(m));
            }
            if g.r.chance(0.93) {
                let k = if g.r.chance(0.1) { "bad.key" } else { "key" };
                let v = g.input(k);
                opts.push(opt(g, "--key", Some(v)));
            }
            if g.r.chance(0.93) {
                let o = g.output("out.signed");
                opts.push(opt(g, "-o", Some(o)));
            }
        }
        "keygen" => {
            if g.r.chance(0.95) {
                let o = g.output("newkey");
                let name = if g.r.chance(0.5) { "-o" } else { "--output" };
                opts.push(opt(g, name, Some(o)));
            }
        }
        "robot-model" => {
            if g.r.chance(0.95) {
                let o = g.output("pitcher.asvm");
                opts.push(opt(g, "-o", Some(o)));
            }
        }
        "flash" => {
            if g.r.chance(0.95) {
                let m = if g.r.chance(0.5) { "signed.asvm" } else { "model.asvm" };
                pos.push(g.input(m));
            }
            if g.r.chance(0.95) {
                // Never a bus that exists.
                let b = g.text(&["nosuchcan0"], &["", "nosuchcan0_with_a_very_long_name", "ü", "nosuch/can"]);
                opts.push(opt(g, "--bus", Some(b)));
            }
            if g.r.chance(0.3) {
                let k = if g.r.chance(0.2) { "bad.key" } else { "key" };
                let v = g.input(k);
                opts.push(opt(g, "--key", Some(v)));
            }
            if g.r.chance(0.2) {
                opts.push(opt(g, "--verify-only", None));
            }
            if g.r.chance(0.6) {
                let v = g.val(&["1", "0.5", "0.001"], 0.4);
                opts.push(opt(g, "--timeout", Some(v)));
            }
            if g.r.chance(0.3) {
                let v = g.count(&["1", "50"]);
                opts.push(opt(g, "--ack-timeout-ms", Some(v)));
            }
        }
        "robot" => {
            if g.r.chance(0.6) {
                let m = if g.r.chance(0.2) { "model.asvm" } else { "model3.asvm" };
                pos.push(g.input(m));
            }
            if g.r.chance(0.93) {
                let v = g.text(&["static", "moved", "rotated", "falling", "pushed"], &["Static", "fall"]);
                opts.push(opt(g, "--scenario", Some(v)));
            }
            if g.r.chance(0.3) {
                let v = g.val(&["1", "2", "18446744073709551615"], 0.6);
                opts.push(opt(g, "--seed", Some(v)));
            }
            if g.r.chance(0.3) {
                let v = g.text(
                    &["random", "0,0,0,0,0,0,0,0,0,0", "0.1,0,0,-0.5,0.9,1,0.4,-1.3,-0.5,-1"],
                    &[
                        "0,0,0",
                        "nan,0,0,0,0,0,0,0,0,0",
                        "1e308,1e308,1e308,1e308,1e308,1e308,1e308,1e308,1e308,1e308",
                        "1e-320,0,0,0,0,0,0,0,0,0",
                        "100,-100,1000,3,3,3,3,3,3,3",
                        "random,",
                        "0,0,0,0,0,0,0,0,0,0,0",
                    ],
                );
                opts.push(opt(g, "--start", Some(v)));
            }
            if g.r.chance(0.93) {
                let o = g.out_dir();
                opts.push(opt(g, "-o", Some(o)));
            }
        }
        "gridsearch" => {
            // data2.csv is mostly an intact demonstration set, so that some searches succeed.
            let data = if g.r.chance(0.5) { "data2" } else { "data" };
            if g.r.chance(0.95) {
                let d = format!("{data}.csv");
                pos.push(g.input(&d));
            }
            if g.r.chance(0.93) {
                let v = g.text(
                    &["0.3", "0.3,0.6", "0.2:0.6:2", "0.5"],
                    &[
                        "0.1:1:18446744073709551615",
                        "0.1:1:9223372036854775807",
                        "0.1:1:0",
                        "1:0.1:2",
                        "0.1:1:-1",
                        "0:1:2",
                        "1e-320",
                        "1e308",
                        "nan",
                        "0.3,,0.5",
                        ":",
                        "0.1:1:2:3",
                        "0.3;0.5",
                    ],
                );
                opts.push(opt(g, "--sigma", Some(v)));
            }
            if g.r.chance(0.3) {
                let v = g.text(&["10", "1,10"], &["0", "-1", "nan", "1:10:0"]);
                opts.push(opt(g, "--C", Some(v)));
            }
            // Always given, small: the default is 5.
            let v = g.val(&["2", "2", "3"], 0.8);
            opts.push(opt(g, "--folds", Some(v)));
            if g.r.chance(0.85) {
                let o = if g.r.chance(0.7) {
                    let same = [format!("{data}.png"), data.to_string(), format!("{data}.csv")];
                    match g.r.below(8) {
                        0..=2 => os(&g.r.pick(&same)),
                        _ => os(g.r.pick(&[
                            "gs.csv",
                            "gs",
                            "gs.v1.csv",
                            "nodir/gs.csv",
                            ".gs",
                            "gs_flow.csv",
                            "taken.csv",
                            "taken",
                        ])),
                    }
                } else {
                    g.output("gs.csv")
                };
                opts.push(opt(g, "-o", Some(o)));
            }
            // The flow score costs seconds (a fit on all the data and a grid of simulations).
            if g.r.chance(0.92) {
                opts.push(opt(g, "--no-flow", None));
            }
            if g.r.chance(0.5) {
                opts.push(opt(g, "--no-certify", None));
            }
        }
        "report" => {
            // The 2-D f32 model: a report of the f64 one takes about 20 s.
            if g.r.chance(0.95) {
                pos.push(g.input("small.asvm"));
            }
            if g.r.chance(0.95) {
                pos.push(g.input("data.csv"));
            }
            if g.r.chance(0.3) {
                let v = g.input("data2.csv");
                opts.push(opt(g, "--test", Some(v)));
            }
            if g.r.chance(0.93) {
                let o = g.out_dir();
                opts.push(opt(g, "-o", Some(o)));
            }
        }
        "demo" => {
            // Only arguments that clap refuses (or --help): a demo runs for minutes.
            if g.r.chance(0.5) {
                let o = g.out_dir();
                opts.push(vec![os("-o"), o]);
            }
            let killer: Vec<OsString> = match g.r.below(6) {
                0 => vec![os("--bogus")],
                1 => vec![os("extra")],
                2 => vec![os("--help")],
                3 => vec![os("-o"), os("a"), os("-o"), os("b")],
                4 => vec![os("--output")], // no value (placed last below)
                _ => vec![os("-h")],
            };
            let mut argv = vec![os("demo")];
            argv.extend(opts.into_iter().flatten());
            argv.extend(killer);
            return (argv, sink);
        }
        _ => {
            let argv = match g.r.below(12) {
                0 => vec![],
                1 => vec![os("--help")],
                2 => vec![os("-V")],
                3 => vec![os("--version")],
                4 => vec![os("nosuch")],
                5 => vec![os("")],
                6 => vec![os("help")],
                7 => vec![os("help"), os(g.r.pick(&subs[..13]))],
                8 => vec![os("FIT"), os("data.csv")],
                9 => vec![OsString::from_vec(vec![0xff, 0xfe])],
                10 => vec![os(g.r.pick(&subs[..13])), os("--help")],
                _ => vec![g.weird_str()],
            };
            return (argv, sink);
        }
    }
    (assemble(g, sub, pos, opts), sink)
}

// ---------------------------------------------------------------------------------------------
// Which paths a successful run may create or change.

/// The values given to options named in `names` (`--name V`, `--name=V`); a value that clap
/// could read either way is taken both ways, so the set is never too small.
fn option_values(argv: &[OsString], names: &[&str]) -> (Vec<OsString>, BTreeSet<usize>) {
    let mut vals = vec![];
    let mut idx = BTreeSet::new();
    let mut i = 1;
    while i < argv.len() {
        let a = argv[i].as_bytes();
        if a == b"--" {
            break;
        }
        for n in names {
            let n = n.as_bytes();
            if a == n && i + 1 < argv.len() {
                vals.push(argv[i + 1].clone());
                idx.insert(i + 1);
            } else if a.len() > n.len() && a.starts_with(n) && a[n.len()] == b'=' && n.starts_with(b"--") {
                vals.push(OsString::from_vec(a[n.len() + 1..].to_vec()));
                idx.insert(i);
            }
        }
        i += 1;
    }
    (vals, idx)
}

/// `cwd/p` without `.` and `..`, relative to `root` (None if outside it).
fn normalize(root: &Path, cwd: &Path, p: &Path) -> Option<PathBuf> {
    if p.as_os_str().is_empty() {
        return None;
    }
    let full = if p.is_absolute() { p.to_path_buf() } else { cwd.join(p) };
    let mut out = PathBuf::new();
    for c in full.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out.strip_prefix(root).ok().map(Path::to_path_buf)
}

fn concat(p: &OsStr, suffix: &str) -> PathBuf {
    let mut s = p.to_os_string();
    s.push(suffix);
    s.into()
}

#[derive(Default, Debug)]
struct Allowed {
    /// Files (or folders) that may appear or change.
    exact: BTreeSet<PathBuf>,
    /// Folders whose whole contents may appear or change.
    trees: Vec<PathBuf>,
}

impl Allowed {
    fn permits(&self, rel: &Path, is_dir: bool) -> bool {
        if self.exact.contains(rel) || self.trees.iter().any(|t| rel.starts_with(t)) {
            return true;
        }
        // Parent folders of the outputs.
        is_dir && self.exact.iter().chain(&self.trees).any(|e| e.starts_with(rel) && e != rel)
    }
}

fn allowed_outputs(argv: &[OsString], root: &Path, cwd: &Path) -> Allowed {
    let mut a = Allowed::default();
    let Some(sub) = argv.first().and_then(|s| s.to_str()) else { return a };
    let (outs, _) = option_values(argv, &["-o", "--output"]);
    let (reports, _) = option_values(argv, &["--report"]);
    let (trajs, _) = option_values(argv, &["--trajectories"]);
    let mut files: Vec<PathBuf> = vec![];
    let mut trees: Vec<PathBuf> = vec![];
    match sub {
        "fit" => {
            files.extend(outs.iter().map(PathBuf::from));
            files.extend(reports.iter().map(PathBuf::from));
            if reports.is_empty() {
                files.extend(outs.iter().map(|o| concat(o, ".report.json")));
            }
        }
        "keygen" => {
            for o in &outs {
                files.push(o.into());
                files.push(concat(o, ".pub"));
            }
        }
        "gridsearch" => {
            let outs = if outs.is_empty() { vec![os("gridsearch.csv")] } else { outs };
            for o in &outs {
                let o = PathBuf::from(o);
                // The stem is the output with a final `.csv` removed (and only that).
                let b = o.as_os_str().as_bytes();
                let stem = OsStr::from_bytes(b.strip_suffix(b".csv").unwrap_or(b)).to_os_string();
                files.push(o);
                for s in [".csv", "_folds.csv", "_flow.csv", ".png"] {
                    files.push(concat(&stem, s));
                }
            }
        }
        "report" | "robot" => trees.extend(outs.iter().map(PathBuf::from)),
        "demo" => {
            trees.extend(outs.iter().map(PathBuf::from));
            if outs.is_empty() {
                trees.push("out/demo".into());
            }
        }
        "example" | "sign" | "robot-model" => files.extend(outs.iter().map(PathBuf::from)),
        "simulate" => files.extend(trajs.iter().map(PathBuf::from)),
        _ => {}
    }
    a.exact.extend(files.iter().filter_map(|f| normalize(root, cwd, f)));
    a.trees.extend(trees.iter().filter_map(|f| normalize(root, cwd, f)));
    a
}

// ---------------------------------------------------------------------------------------------
// Folder snapshots.

#[derive(Clone, PartialEq, Debug)]
enum Entry {
    Dir,
    File { len: u64, mtime: Option<SystemTime>, hash: u64 },
    Other,
}

fn fnv(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &c| (h ^ u64::from(c)).wrapping_mul(0x100_0000_01b3))
}

fn snapshot(root: &Path) -> BTreeMap<PathBuf, Entry> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Entry>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd.flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            let Ok(m) = std::fs::symlink_metadata(&p) else { continue };
            if m.is_dir() {
                out.insert(rel, Entry::Dir);
                walk(root, &p, out);
            } else if m.is_file() {
                let hash = if m.len() <= 64 << 20 { std::fs::read(&p).map(|b| fnv(&b)).unwrap_or(0) } else { 0 };
                out.insert(rel, Entry::File { len: m.len(), mtime: m.modified().ok(), hash });
            } else {
                out.insert(rel, Entry::Other);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

// ---------------------------------------------------------------------------------------------
// Running one case.

struct Outcome {
    status: Option<ExitStatus>,
    timed_out: bool,
    stdout: Vec<u8>,
    stderr: Vec<u8>,
    elapsed: Duration,
}

fn read_capped(mut r: impl Read, cap: usize) -> Vec<u8> {
    let mut out = vec![];
    let mut buf = [0u8; 65536];
    loop {
        match r.read(&mut buf) {
            Ok(0) | Err(_) => return out,
            Ok(n) => {
                if out.len() < cap {
                    out.extend_from_slice(&buf[..n.min(cap - out.len())]);
                }
            }
        }
    }
}

fn run(cwd: &Path, argv: &[OsString], sink: Sink) -> Outcome {
    let t0 = Instant::now();
    let mut child = Command::new(BIN)
        .args(argv)
        .current_dir(cwd)
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start asvm");
    let stdout = child.stdout.take().unwrap();
    let stderr = child.stderr.take().unwrap();
    let err_t = std::thread::spawn(move || read_capped(stderr, 1 << 20));
    let out_t = match sink {
        Sink::Read => Some(std::thread::spawn(move || read_capped(stdout, 1 << 20))),
        Sink::CloseNow => {
            drop(stdout);
            None
        }
        Sink::Read10 => Some(std::thread::spawn(move || {
            let mut s = stdout;
            let mut got = vec![];
            let mut buf = [0u8; 10];
            while got.len() < 10 {
                match s.read(&mut buf[..10 - got.len()]) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => got.extend_from_slice(&buf[..n]),
                }
            }
            got // the pipe closes here
        })),
    };
    let mut timed_out = false;
    let status = loop {
        match child.try_wait().expect("wait") {
            Some(s) => break Some(s),
            None if t0.elapsed() > TIME_LIMIT => {
                timed_out = true;
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            None => std::thread::sleep(Duration::from_millis(2)),
        }
    };
    let elapsed = t0.elapsed();
    let stdout = out_t.map(|t| t.join().unwrap()).unwrap_or_default();
    let stderr = err_t.join().unwrap();
    Outcome { status, timed_out, stdout, stderr, elapsed }
}

// ---------------------------------------------------------------------------------------------
// Reporting.

fn shell_word(a: &OsStr) -> String {
    let b = a.as_bytes();
    if b.len() > 80 {
        if b.iter().all(|&c| c == b[0]) && b[0].is_ascii_alphanumeric() {
            return format!("\"$(printf '{}%.0s' $(seq {}))\"", b[0] as char, b.len());
        }
        return format!("'{}…'({} bytes)", String::from_utf8_lossy(&b[..60]).replace('\'', "'\\''"), b.len());
    }
    if !b.is_empty() && b.iter().all(|c| c.is_ascii_alphanumeric() || b"_./:=,+-@%".contains(c)) {
        return String::from_utf8_lossy(b).into_owned();
    }
    match a.to_str() {
        Some(s) if !s.contains('\n') => format!("'{}'", s.replace('\'', "'\\''")),
        _ => {
            let mut s = String::from("$'");
            for &c in b {
                if c.is_ascii_graphic() && c != b'\'' && c != b'\\' || c == b' ' {
                    s.push(c as char);
                } else {
                    s += &format!("\\x{c:02x}");
                }
            }
            s + "'"
        }
    }
}

fn short(s: &str) -> String {
    if s.chars().count() > 120 {
        format!("{}…({} bytes)", s.chars().take(100).collect::<String>(), s.len())
    } else {
        s.to_string()
    }
}

fn shell_argv(argv: &[OsString]) -> String {
    std::iter::once("asvm".to_string()).chain(argv.iter().map(|a| shell_word(a))).collect::<Vec<_>>().join(" ")
}

fn tail(b: &[u8], lines: usize) -> String {
    let s = String::from_utf8_lossy(b);
    let v: Vec<&str> = s.lines().collect();
    v[v.len().saturating_sub(lines)..]
        .iter()
        .map(|l| {
            if l.chars().count() > 300 {
                format!("{}…", l.chars().take(300).collect::<String>())
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n      ")
}

/// The panic location `file:line:col` in stderr, if any.
fn panic_site(stderr: &[u8]) -> Option<String> {
    let s = String::from_utf8_lossy(stderr);
    let l = s.lines().find(|l| l.contains("panicked at"))?;
    let after = l.split("panicked at").nth(1)?.trim().trim_end_matches(':');
    // `/rustc/HASH/library/std/...` → `std/...`
    let after = after.split_once("/library/").map_or(after, |(_, rest)| rest);
    Some(after.to_string())
}

/// A short name for a leftover path, for grouping: hidden temporary file, folder, or file.
fn shape(rel: &Path, e: &Entry) -> &'static str {
    let name = rel.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    match e {
        Entry::Dir => "folder",
        _ if name.starts_with('.') && name.contains(".tmp") => "hidden temp file",
        _ => "file",
    }
}

struct Failure {
    class: String,
    seed: u64,
    detail: String,
}

// ---------------------------------------------------------------------------------------------
// The property.

fn write_case_files(r: &mut Rng, fx: &Fixtures, w: &Path) {
    let (model, dim) = r.pick(&fx.models).clone();
    let model = if dim == 3 { fx.models[0].0.clone() } else { model };
    let files: Vec<(&str, Vec<u8>)> = vec![
        ("data.csv", random_csv(r, fx)),
        // Mostly intact, and with 2 demonstrations per class (cross-validation needs them).
        ("data2.csv", {
            let b = r.pick(&fx.csvs[..3]);
            if r.chance(0.3) {
                mutate_once(r, b)
            } else {
                b
            }
        }),
        ("pts.csv", random_points(r, 2)),
        ("model.asvm", maybe_corrupt(r, &model, 0.25)),
        ("model3.asvm", maybe_corrupt(r, &fx.models[2].0, 0.15)),
        ("small.asvm", maybe_corrupt(r, &fx.models[0].0, 0.25)),
        ("signed.asvm", maybe_corrupt(r, &fx.signed, 0.2)),
        ("key", fx.key.clone()),
        ("key.pub", fx.key_pub.clone()),
        ("bad.key", fx.key[..31].to_vec()),
        ("empty.csv", vec![]),
        ("dir/inner.txt", b"inner\n".to_vec()),
        // Folders where a command writes its last file: a run with `-o busy` (robot, report)
        // or `-o taken.csv` (gridsearch) can only fail half way.
        ("busy/path.png/x", vec![]),
        ("busy/flow.png/x", vec![]),
        ("taken.png/x", vec![]),
    ];
    for (name, bytes) in files {
        let p = w.join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
}

struct CaseResult {
    failures: Vec<Failure>,
    elapsed: Duration,
    line: String,
    sub: String,
    /// "0", "2", "101", "hang", ...
    exit: String,
}

fn check_case(seed: u64, fx: &Fixtures, base: &Path, keep: bool) -> CaseResult {
    let root = base.join(format!("case{seed}"));
    let w = root.join("w");
    std::fs::create_dir_all(&w).unwrap();
    let mut r = Rng::new(seed);
    write_case_files(&mut r, fx, &w);
    let mut g = Gen { r, cwd: &w };
    let (argv, sink) = gen_case(&mut g);
    const SUBS: &[&str] = &[
        "keygen",
        "sign",
        "robot-model",
        "flash",
        "fit",
        "inspect",
        "eval",
        "example",
        "robot",
        "simulate",
        "gridsearch",
        "report",
        "demo",
    ];
    let sub = match argv.first().and_then(|s| s.to_str()) {
        Some(s) if SUBS.contains(&s) => s.to_string(),
        _ => "(top level)".to_string(),
    };

    let before = snapshot(&root);
    // Input files: pre-existing files named on the command line other than as an output value.
    let (_, out_idx) = option_values(&argv, &["-o", "--output", "--report", "--trajectories"]);
    let mut inputs: BTreeMap<PathBuf, Vec<u8>> = BTreeMap::new();
    for (i, a) in argv.iter().enumerate().skip(1) {
        if out_idx.contains(&i) {
            continue;
        }
        let b = a.as_bytes();
        let val = if b.starts_with(b"--") { b.iter().position(|&c| c == b'=').map(|k| &b[k + 1..]) } else { None };
        for cand in [Some(b), val].into_iter().flatten() {
            if let Some(rel) = normalize(&root, &w, Path::new(OsStr::from_bytes(cand))) {
                if matches!(before.get(&rel), Some(Entry::File { .. })) {
                    inputs.insert(rel.clone(), std::fs::read(root.join(&rel)).unwrap());
                }
            }
        }
    }

    let o = run(&w, &argv, sink);
    let after = snapshot(&root);

    let mut fails: Vec<(String, String)> = vec![];
    let code = o.status.and_then(|s| s.code());
    let exit_text = match (o.timed_out, o.status) {
        (true, _) => format!("killed after {:.0} s", o.elapsed.as_secs_f64()),
        (false, Some(s)) => match (s.code(), s.signal()) {
            (Some(c), _) => format!("exit {c}"),
            (None, Some(sig)) => format!("signal {sig}"),
            _ => format!("{s:?}"),
        },
        (false, None) => "no status".into(),
    };
    if o.timed_out {
        fails.push(("hang".into(), format!("no exit within {} s", TIME_LIMIT.as_secs())));
    } else if let Some(s) = o.status {
        match (s.code(), s.signal()) {
            (Some(101), _) => {
                let site = panic_site(&o.stderr).unwrap_or_else(|| "?".into());
                let piped = if sink == Sink::Read { "" } else { " (stdout closed early)" };
                fails.push((format!("panic{piped} at {site}"), "exit 101".into()));
            }
            (Some(134), _) => fails.push(("abort".into(), "exit 134".into())),
            (None, sig) => {
                fails.push((format!("killed by signal {}", sig.map_or("?".into(), |s| s.to_string())), String::new()))
            }
            _ => {}
        }
    }
    // Inputs never change.
    for (rel, bytes) in &inputs {
        match std::fs::read(root.join(rel)) {
            Ok(now) if &now == bytes => {}
            Ok(now) => fails.push((
                "input file modified".into(),
                format!("{} ({} bytes → {} bytes)", rel.display(), bytes.len(), now.len()),
            )),
            Err(e) => fails.push(("input file removed".into(), format!("{}: {e}", rel.display()))),
        }
    }
    if !o.timed_out {
        // Exit 141 (stdout closed by its reader) comes after the command's work is done and its
        // outputs are committed: it may leave the same files as exit 0, and no others.
        // Exit 3 of gridsearch (no σ passes) comes after its outputs are written, like exit 0.
        let done = code == Some(0)
            || (code == Some(141) && sink != Sink::Read)
            || (code == Some(3) && argv.first().is_some_and(|a| a == "gridsearch"));
        let allowed = if done { allowed_outputs(&argv, &root, &w) } else { Allowed::default() };
        let how = if done { exit_text.clone() } else { format!("failed run ({exit_text})") };
        for (rel, e) in &after {
            let was = before.get(rel);
            let changed = match (was, e) {
                (None, _) => true,
                (Some(Entry::Dir), Entry::Dir) => false,
                (Some(a), b) => a != b,
            };
            if !changed || (allowed.permits(rel, *e == Entry::Dir) && !inputs.contains_key(rel)) {
                continue;
            }
            let what = if was.is_none() { "left" } else { "changed" };
            let class = if done {
                format!("{exit_text} {what} a {} outside the named outputs", shape(rel, e))
            } else {
                format!("failed run ({exit_text}) {what} a {}", shape(rel, e))
            };
            if was.is_some() && inputs.contains_key(rel) {
                continue; // reported above
            }
            fails.push((class, format!("{how}: {}", short(&rel.display().to_string()))));
        }
        for rel in before.keys() {
            if !after.contains_key(rel) && !inputs.contains_key(rel) {
                fails.push(("a file was removed".into(), rel.display().to_string()));
            }
        }
    }

    let line = format!("seed {seed}: {} → {exit_text} in {:.2} s", shell_argv(&argv), o.elapsed.as_secs_f64());
    let failures: Vec<Failure> = fails
        .into_iter()
        .map(|(class, d)| Failure {
            class: format!("{sub}: {class}"),
            seed,
            detail: format!(
                "seed {seed} (stdout {:?}): cd CASE/w && {}\n    → {exit_text} in {:.2} s; {d}\n    stderr: {}\n    stdout: {}",
                sink,
                shell_argv(&argv),
                o.elapsed.as_secs_f64(),
                tail(&o.stderr, 3),
                tail(&o.stdout, 2),
            ),
        })
        .collect();
    if failures.is_empty() || !keep {
        let _ = std::fs::remove_dir_all(&root);
    }
    let exit = if o.timed_out { "hang".to_string() } else { code.map_or("signal".into(), |c| c.to_string()) };
    CaseResult { failures, elapsed: o.elapsed, line, sub, exit }
}

#[test]
fn random_command_lines_never_crash_and_never_leave_files() {
    let seeds: Vec<u64> = match std::env::var("ASVM_PROP_SEEDS") {
        Ok(s) if !s.trim().is_empty() => s.split(',').map(|x| x.trim().parse().expect("ASVM_PROP_SEEDS")).collect(),
        _ => {
            let n = std::env::var("ASVM_PROP_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(DEFAULT_CASES);
            (0..n).collect()
        }
    };
    let keep = std::env::var_os("ASVM_PROP_KEEP").is_some();
    let tmp = tempfile::tempdir().unwrap();
    let base = if keep { tmp.keep() } else { tmp.path().to_path_buf() };
    let t0 = Instant::now();
    let fx = fixtures(&base.join("fixtures"));

    let mut all: Vec<Failure> = vec![];
    let mut slowest: Vec<(Duration, String)> = vec![];
    let mut stats: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    let mut busy: BTreeMap<String, Duration> = BTreeMap::new();
    for &seed in &seeds {
        let c = check_case(seed, &fx, &base, keep);
        slowest.push((c.elapsed, c.line));
        *busy.entry(c.sub.clone()).or_default() += c.elapsed;
        *stats.entry(c.sub).or_default().entry(c.exit).or_default() += 1;
        all.extend(c.failures);
    }
    slowest.sort_by_key(|s| std::cmp::Reverse(s.0));
    eprintln!("{} cases in {:.1} s; time and exit codes by subcommand:", seeds.len(), t0.elapsed().as_secs_f64());
    for (sub, m) in &stats {
        let v: Vec<String> = m.iter().map(|(k, n)| format!("{k}: {n}")).collect();
        eprintln!("  {sub:<12} {:>5.1} s  exit {}", busy[sub].as_secs_f64(), v.join(", "));
    }
    eprintln!("slowest:");
    for (_, l) in slowest.iter().take(5) {
        eprintln!("  {l}");
    }
    if keep {
        eprintln!("working folders of failing cases kept under {}", base.display());
    }
    if all.is_empty() {
        return;
    }
    // One entry per class of failure, with its first case.
    let mut classes: BTreeMap<String, Vec<&Failure>> = BTreeMap::new();
    for f in &all {
        classes.entry(f.class.clone()).or_default().push(f);
    }
    let mut msg = format!("{} failing checks in {} classes:\n", all.len(), classes.len());
    for (class, fs) in &classes {
        let seeds: BTreeSet<u64> = fs.iter().map(|f| f.seed).collect();
        let list: Vec<String> = seeds.iter().take(8).map(u64::to_string).collect();
        msg += &format!(
            "\n[{class}] {} case(s), seeds {}{}\n  {}\n",
            seeds.len(),
            list.join(","),
            if seeds.len() > 8 { ",…" } else { "" },
            fs[0].detail
        );
    }
    eprintln!("{msg}");
    panic!("{} failing checks in {} classes (see above)", all.len(), classes.len());
}

//! What the two Linux programs share (feature `std`): argument parsing, the monotonic 1 kHz
//! absolute-deadline clock with its cycle statistics, a frame tracer, and a small JSON writer.
//! Everything here is an edge: the node logic stays in [`crate::node`].

extern crate std;

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::string::{String, ToString};
use std::time::{Duration, Instant};
use std::vec::Vec;

use crate::can::message::decode_frame;
use crate::can::{BusError, CanBus, CanFrame};

/// Command-line arguments as `--name value` pairs and bare flags.
pub struct Args {
    items: Vec<String>,
    program: &'static str,
}

impl Args {
    /// The process arguments.
    #[must_use]
    pub fn from_env(program: &'static str) -> Self {
        Self { items: std::env::args().skip(1).collect(), program }
    }

    /// The process arguments of `program`, checked: `-h` / `--help` prints `help` and exits 0;
    /// an option not in `known` (taking a value) or `flags` (bare) exits 2.
    #[must_use]
    pub fn checked(program: &'static str, help: &str, known: &[&str], flags: &[&str]) -> Self {
        let args = Self::from_env(program);
        if args.flag("-h") || args.flag("--help") {
            std::println!("{help}");
            std::process::exit(0);
        }
        args.check_known(known, flags);
        args
    }

    /// `--duration S` as seconds, if given (a positive number, else exit 2).
    #[must_use]
    pub fn duration(&self) -> Option<f64> {
        self.value("--duration").map(|v| {
            v.parse()
                .ok()
                .filter(|d: &f64| *d > 0.0)
                .unwrap_or_else(|| self.fail("--duration: a positive number of seconds"))
        })
    }

    /// Exits with `message` (status 2).
    pub fn fail(&self, message: &str) -> ! {
        std::eprintln!("{}: {message} (see --help)", self.program);
        std::process::exit(2)
    }

    /// True if `--flag` is present.
    #[must_use]
    pub fn flag(&self, name: &str) -> bool {
        self.items.iter().any(|a| a == name)
    }

    /// Every value of `--name`.
    #[must_use]
    pub fn values(&self, name: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut it = self.items.iter();
        while let Some(a) = it.next() {
            if a == name {
                match it.next() {
                    Some(v) => out.push(v.clone()),
                    None => self.fail(&std::format!("{name} needs a value")),
                }
            }
        }
        out
    }

    /// The value of `--name`, if given.
    #[must_use]
    pub fn value(&self, name: &str) -> Option<String> {
        self.values(name).pop()
    }

    /// The value of `--name`, required.
    #[must_use]
    pub fn required(&self, name: &str) -> String {
        self.value(name).unwrap_or_else(|| self.fail(&std::format!("missing {name}")))
    }

    /// The value of `--name` parsed, or `default`.
    pub fn parsed<T: std::str::FromStr>(&self, name: &str, default: T) -> T {
        match self.value(name) {
            None => default,
            Some(v) => v.parse().unwrap_or_else(|_| self.fail(&std::format!("{name}: bad value {v:?}"))),
        }
    }

    /// Refuses any `--option` not in `known` (options that take a value are in `known` too).
    pub fn check_known(&self, known: &[&str], flags: &[&str]) {
        let mut it = self.items.iter();
        while let Some(a) = it.next() {
            if flags.contains(&a.as_str()) {
                continue;
            }
            if known.contains(&a.as_str()) {
                it.next();
                continue;
            }
            self.fail(&std::format!("unknown argument {a:?}"));
        }
    }
}

/// The 1 kHz absolute-deadline schedule: tick k is due at `start + k·period` on the monotonic
/// clock, so lateness never accumulates (no drift). A tick that wakes more than
/// `late_threshold` after its deadline is late; ticks whose deadline passed entirely are
/// skipped and counted as missed, never run in a burst.
pub struct Schedule {
    start: Instant,
    period: Duration,
    next: u64,
    late_threshold: Duration,
    /// Wake-up latencies (µs) of every tick.
    pub latency_us: Histogram,
    /// Intervals between successive tick starts (µs).
    pub period_us: Histogram,
    /// Work time per tick (µs).
    pub work_us: Histogram,
    /// Ticks that woke late.
    pub late: u64,
    /// Ticks skipped because the loop fell more than a period behind.
    pub missed: u64,
    last_start: Option<Instant>,
}

impl Schedule {
    /// Starts now with `period`.
    #[must_use]
    pub fn new(period: Duration, late_threshold: Duration) -> Self {
        Self {
            start: Instant::now(),
            period,
            next: 0,
            late_threshold,
            latency_us: Histogram::new(),
            period_us: Histogram::new(),
            work_us: Histogram::new(),
            late: 0,
            missed: 0,
            last_start: None,
        }
    }

    /// Time since the start (µs): the `now_us` of the nodes.
    #[must_use]
    pub fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    /// The deadline of the next tick.
    #[must_use]
    pub fn next_deadline(&self) -> Instant {
        self.start + self.period * (self.next as u32)
    }

    /// Sleeps until the next tick is due and returns its time (µs since start).
    pub fn wait(&mut self) -> u64 {
        let deadline = self.next_deadline();
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        let woke = Instant::now();
        let lat = woke.saturating_duration_since(deadline);
        if lat > self.late_threshold {
            self.late += 1;
        }
        self.latency_us.record(lat);
        if let Some(prev) = self.last_start {
            self.period_us.record(woke.duration_since(prev));
        }
        self.last_start = Some(woke);
        // Skip deadlines that are already over (no catch-up burst).
        let behind = (lat.as_nanos() / self.period.as_nanos()) as u64;
        self.missed += behind;
        self.next += 1 + behind;
        woke.duration_since(self.start).as_micros() as u64
    }

    /// Records the end of the tick's work.
    pub fn done(&mut self) {
        if let Some(s) = self.last_start {
            self.work_us.record(s.elapsed());
        }
    }
}

/// A fixed-size histogram of durations: 10 µs buckets up to 100 ms plus the exact maximum, so
/// the loop records a tick without allocating, for any length of run. Percentiles are the upper
/// edge of their bucket (at most 10 µs high); durations beyond 100 ms count in the last bucket.
pub struct Histogram {
    counts: Vec<u32>,
    n: u64,
    max_us: u64,
}

impl Histogram {
    const BUCKET_US: u64 = 10;
    const BUCKETS: usize = 10_000;

    /// Empty (allocated once, here).
    #[must_use]
    pub fn new() -> Self {
        Self { counts: std::vec![0; Self::BUCKETS], n: 0, max_us: 0 }
    }

    /// Adds one sample.
    pub fn record(&mut self, d: Duration) {
        let us = d.as_micros().min(u128::from(u64::MAX)) as u64;
        let b = ((us / Self::BUCKET_US) as usize).min(Self::BUCKETS - 1);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.n += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Samples recorded.
    #[must_use]
    pub fn len(&self) -> u64 {
        self.n
    }

    /// True if nothing was recorded.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The `q`-quantile (µs), at most one bucket high.
    #[must_use]
    pub fn quantile(&self, q: f64) -> u64 {
        let target = ((self.n.saturating_sub(1)) as f64 * q).round() as u64 + 1;
        let mut seen = 0u64;
        for (b, c) in self.counts.iter().enumerate() {
            seen += u64::from(*c);
            if seen >= target {
                return ((b as u64 + 1) * Self::BUCKET_US).min(self.max_us);
            }
        }
        self.max_us
    }

    /// `{"n":..,"p50":..,"p99":..,"max":..}` (µs).
    #[must_use]
    pub fn summary(&self) -> String {
        if self.n == 0 {
            return "{\"n\":0}".to_string();
        }
        std::format!(
            "{{\"n\":{},\"p50\":{},\"p99\":{},\"max\":{}}}",
            self.n,
            self.quantile(0.5),
            self.quantile(0.99),
            self.max_us
        )
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

/// A [`CanBus`] that writes every frame it transmits as one JSON line: time, bus, id, data and
/// the decoded signals (the program's own account of what it sent, which the harness compares
/// with the DBC's decoding of the bus).
pub struct Tracing<B> {
    inner: B,
    bus: &'static str,
    out: Option<std::rc::Rc<std::cell::RefCell<BufWriter<File>>>>,
    clock: Instant,
}

/// A shared trace file for several [`Tracing`] buses.
pub type TraceFile = std::rc::Rc<std::cell::RefCell<BufWriter<File>>>;

/// Opens a trace file (created new or truncated).
///
/// # Errors
/// The file cannot be created.
pub fn trace_file(path: &Path) -> std::io::Result<TraceFile> {
    Ok(std::rc::Rc::new(std::cell::RefCell::new(BufWriter::new(File::create(path)?))))
}

impl<B: CanBus> Tracing<B> {
    /// Wraps `inner` (named `bus`, e.g. "arm"); `out` = None traces nothing.
    pub fn new(inner: B, bus: &'static str, out: Option<TraceFile>, clock: Instant) -> Self {
        Self { inner, bus, out, clock }
    }

    /// The wrapped bus.
    pub fn inner(&self) -> &B {
        &self.inner
    }

    /// The wrapped bus, mutably.
    pub fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }

    /// Flushes the trace.
    pub fn flush(&self) {
        if let Some(o) = &self.out {
            let _ = o.borrow_mut().flush();
        }
    }
}

/// One frame as a JSON object (without the trailing newline).
#[must_use]
pub fn frame_json(t_us: u64, bus: &str, frame: &CanFrame) -> String {
    let mut s = String::new();
    let _ = write!(s, "{{\"t_us\":{t_us},\"bus\":\"{bus}\",\"id\":{},\"data\":\"", frame.id());
    for b in frame.data() {
        let _ = write!(s, "{b:02x}");
    }
    s.push('"');
    if let Ok(m) = decode_frame(frame) {
        let _ = write!(s, ",\"name\":\"{}\",\"signals\":{{", m.name());
        let mut first = true;
        m.visit_signals(&mut |name, v| {
            if !first {
                s.push(',');
            }
            first = false;
            let _ = write!(s, "\"{name}\":{}", json_f64(v));
        });
        s.push('}');
    }
    s.push('}');
    s
}

/// A finite f64 as JSON (non-finite as null).
#[must_use]
pub fn json_f64(v: f64) -> String {
    if v.is_finite() {
        std::format!("{v}")
    } else {
        "null".to_string()
    }
}

impl<B: CanBus> CanBus for Tracing<B> {
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let r = self.inner.transmit(frame);
        if r.is_ok() {
            if let Some(o) = &self.out {
                let line = frame_json(self.clock.elapsed().as_micros() as u64, self.bus, frame);
                let _ = writeln!(o.borrow_mut(), "{line}");
            }
        }
        r
    }
    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        self.inner.receive()
    }
}

/// Writes `text` to `path` atomically (temporary file in the same directory, then rename).
///
/// # Errors
/// The file cannot be written.
pub fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let mut tmp = PathBuf::from(path);
    tmp.set_extension("tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// Stops the loop on SIGINT / SIGTERM: the returned flag turns true.
#[must_use]
pub fn stop_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let f = flag.clone();
    if let Err(e) = ctrlc::set_handler(move || f.store(true, std::sync::atomic::Ordering::SeqCst)) {
        std::eprintln!("warning: no SIGINT/SIGTERM handler: {e}");
    }
    flag
}

//! What the two Linux programs share: argument parsing, the monotonic 1 kHz
//! absolute-deadline clock with its cycle statistics, a frame tracer, and a small JSON writer.
//! Everything here is an edge: the node logic stays in `asvm_firmware::node`. The monotonic clock
//! becomes the nodes' [`asvm_firmware::time::Instant`] here, in [`Schedule`], once.

extern crate std;

use std::fmt::{Display, Write as _};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::string::{String, ToString};
use std::time::{Duration, Instant};
use std::vec::Vec;

use asvm_firmware::can::message::decode_frame;
use asvm_firmware::can::{BusError, CanBus, CanFrame};
use asvm_firmware::time;

/// The longest run `--duration` accepts (s): the nodes' clock counts µs since the start in a u64.
pub const MAX_DURATION_S: u64 = u64::MAX / 1_000_000;

/// The largest millisecond option (ms): its value in µs still fits a u64.
pub const MAX_MS: u64 = u64::MAX / 1000;

/// Linux interface names are shorter than `IFNAMSIZ` (16) bytes.
const MAX_IFNAME_LEN: usize = 15;

/// Command-line arguments as `--name value` pairs and bare flags, parsed once against the known
/// options. Every accessor that checks a value exits 2 with one line
/// `PROGRAM: --option "VALUE": cause (allowed ...)`, so a program that reads all of its options
/// first refuses a bad one before it opens any bus or file.
pub struct Args {
    /// `(name, value)` in command-line order; bare flags have no value.
    opts: Vec<(String, Option<String>)>,
    program: &'static str,
}

impl Args {
    /// Parses `items` (the arguments after the program name): an option in `known` takes the
    /// next item as its value (not itself an option or flag), one in `flags` takes none.
    ///
    /// # Errors
    /// The message for an unknown argument or an option without its value.
    pub fn parse(
        program: &'static str,
        items: impl IntoIterator<Item = String>,
        known: &[&str],
        flags: &[&str],
    ) -> Result<Self, String> {
        let is_option = |a: &str| known.contains(&a) || flags.contains(&a);
        let mut opts = Vec::new();
        let mut it = items.into_iter();
        while let Some(a) = it.next() {
            if flags.contains(&a.as_str()) {
                opts.push((a, None));
            } else if known.contains(&a.as_str()) {
                match it.next() {
                    Some(v) if !is_option(&v) => opts.push((a, Some(v))),
                    _ => return Err(std::format!("{a} needs a value")),
                }
            } else {
                return Err(std::format!("unknown argument {a:?}"));
            }
        }
        Ok(Self { opts, program })
    }

    /// The process arguments of `program`, checked: `-h` / `--help` prints `help` and exits 0;
    /// an option not in `known` (taking a value) or `flags` (bare), or one without its value,
    /// exits 2.
    #[must_use]
    pub fn checked(program: &'static str, help: &str, known: &[&str], flags: &[&str]) -> Self {
        let items: Vec<String> = std::env::args().skip(1).collect();
        if items.iter().any(|a| a == "-h" || a == "--help") {
            std::println!("{help}");
            std::process::exit(0);
        }
        Self::parse(program, items, known, flags).unwrap_or_else(|e| {
            std::eprintln!("{program}: {e} (see --help)");
            std::process::exit(2)
        })
    }

    /// Exits with `message` (status 2).
    pub fn fail(&self, message: &str) -> ! {
        std::eprintln!("{}: {message} (see --help)", self.program);
        std::process::exit(2)
    }

    /// Exits with `PROGRAM: NAME "VALUE": CAUSE` (status 2). `cause` says what is allowed.
    pub fn fail_value(&self, name: &str, value: &str, cause: &str) -> ! {
        // The value quoted (`{:?}`), so that the message stays one line whatever it holds.
        std::eprintln!("{}: {name} {value:?}: {cause}", self.program);
        std::process::exit(2)
    }

    /// True if `--flag` is present.
    #[must_use]
    pub fn flag(&self, name: &str) -> bool {
        self.opts.iter().any(|(n, v)| n == name && v.is_none())
    }

    /// Every value of `--name` (an option that may be repeated).
    #[must_use]
    pub fn values(&self, name: &str) -> Vec<String> {
        self.opts.iter().filter(|(n, _)| n == name).filter_map(|(_, v)| v.clone()).collect()
    }

    /// The value of `--name`, if given; given more than once, exits 2.
    #[must_use]
    pub fn value(&self, name: &str) -> Option<String> {
        let mut all = self.values(name);
        if all.len() > 1 {
            self.fail_value(name, &all[1], &std::format!("given {} times (allowed once)", all.len()));
        }
        all.pop()
    }

    /// The value of `--name`, required.
    #[must_use]
    pub fn required(&self, name: &str) -> String {
        self.value(name).unwrap_or_else(|| self.fail(&std::format!("missing {name}")))
    }

    /// `--name`, an integer in `range`, or `default`.
    pub fn integer<T>(&self, name: &str, default: T, range: RangeInclusive<T>) -> T
    where
        T: FromStr + PartialOrd + Display + Copy,
    {
        self.value(name)
            .map_or(default, |v| parse_integer(&v, &range).unwrap_or_else(|e| self.fail_value(name, &v, &e)))
    }

    /// `--name MS` (at least `min_ms` ms, or `default_ms`) as the nodes' duration: checked
    /// ×1000, so a value whose µs do not fit a u64 is refused, never wrapped.
    pub fn millis(&self, name: &str, default_ms: u64, min_ms: u64) -> time::Duration {
        let us = match self.value(name) {
            None => default_ms.checked_mul(1000).unwrap_or_else(|| self.fail(&std::format!("{name}: bad default"))),
            Some(v) => parse_millis_as_micros(&v, min_ms).unwrap_or_else(|e| self.fail_value(name, &v, &e)),
        };
        time::Duration::from_micros(us)
    }

    /// `--name MS`, a finite number of milliseconds in 0..=[`MAX_MS`] (or `default_ms`), in
    /// seconds.
    pub fn millis_f64_as_secs(&self, name: &str, default_ms: f64) -> f64 {
        self.value(name).map_or(default_ms * 1e-3, |v| {
            parse_millis_f64(&v).map(|ms| ms * 1e-3).unwrap_or_else(|e| self.fail_value(name, &v, &e))
        })
    }

    /// `--duration S`, if given: a positive, finite number of seconds, at most
    /// [`MAX_DURATION_S`]; anything else exits 2 (never a panic in the conversion).
    #[must_use]
    pub fn duration(&self) -> Option<Duration> {
        self.value("--duration").map(|v| parse_duration(&v).unwrap_or_else(|e| self.fail_value("--duration", &v, &e)))
    }

    /// `--name IF`, required: a valid Linux interface name.
    #[must_use]
    pub fn interface(&self, name: &str) -> String {
        let v = self.required(name);
        check_interface(&v).unwrap_or_else(|e| self.fail_value(name, &v, &e));
        v
    }

    /// `--name FILE`, if given: a non-empty path.
    #[must_use]
    pub fn path(&self, name: &str) -> Option<PathBuf> {
        self.value(name).map(|v| {
            if v.is_empty() {
                self.fail_value(name, &v, "an empty path (allowed: a file name)");
            }
            PathBuf::from(v)
        })
    }

    /// `--name FILE`, required: a non-empty path.
    #[must_use]
    pub fn required_path(&self, name: &str) -> PathBuf {
        self.path(name).unwrap_or_else(|| self.fail(&std::format!("missing {name}")))
    }

    /// Refuses two options that would use the same file. Each entry: the option, its value, a
    /// file it reads or writes, and what that file is. Paths are compared made absolute,
    /// lexically (no file is touched: symlinks and `..` are not resolved).
    pub fn distinct_files(&self, uses: &[(&str, &Path, PathBuf, &str)]) {
        let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        for (i, (opt, value, file, what)) in uses.iter().enumerate() {
            for (other, _, other_file, other_what) in &uses[..i] {
                if opt != other && abs(file) == abs(other_file) {
                    self.fail_value(
                        opt,
                        &value.to_string_lossy(),
                        &std::format!(
                            "{what} {} is also {other_what} of {other} (allowed: a file no other option uses)",
                            file.display()
                        ),
                    );
                }
            }
        }
    }
}

/// An integer in `range`; the error says why not and what is allowed.
///
/// # Errors
/// Not an integer, or outside `range`.
pub fn parse_integer<T>(v: &str, range: &RangeInclusive<T>) -> Result<T, String>
where
    T: FromStr + PartialOrd + Display + Copy,
{
    integer(v, range).map_err(|cause| std::format!("{cause} (allowed {}..={})", range.start(), range.end()))
}

/// An integer in `range`, or why not: "not an integer" or "out of range" (also for digits
/// beyond the type).
fn integer<T: FromStr + PartialOrd>(v: &str, range: &RangeInclusive<T>) -> Result<T, &'static str> {
    let digits = v.strip_prefix(['+', '-']).unwrap_or(v);
    match v.parse::<T>() {
        Ok(n) if range.contains(&n) => Ok(n),
        Ok(_) => Err("out of range"),
        Err(_) if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) => Err("out of range"),
        Err(_) => Err("not an integer"),
    }
}

/// Milliseconds (an integer, at least `min_ms`) as µs, multiplied with a check: a value whose
/// µs overflow a u64 is an error, not a wrapped timeout.
///
/// # Errors
/// Not an integer, below `min_ms`, or more than [`MAX_MS`].
pub fn parse_millis_as_micros(v: &str, min_ms: u64) -> Result<u64, String> {
    let allowed = std::format!("(allowed {min_ms}..={MAX_MS} ms)");
    let ms = integer(v, &(min_ms..=u64::MAX)).map_err(|cause| std::format!("{cause} {allowed}"))?;
    ms.checked_mul(1000).ok_or_else(|| std::format!("too large: {ms} ms in µs overflows a u64 {allowed}"))
}

/// Milliseconds as a finite number in 0..=[`MAX_MS`].
///
/// # Errors
/// Not a number, not finite, negative or too large.
pub fn parse_millis_f64(v: &str) -> Result<f64, String> {
    let allowed = std::format!("(allowed a finite number of ms in 0..={MAX_MS})");
    let ms: f64 = v.parse().map_err(|_| std::format!("not a number {allowed}"))?;
    if !ms.is_finite() {
        Err(std::format!("not finite {allowed}"))
    } else if ms < 0.0 {
        Err(std::format!("negative {allowed}"))
    } else if ms > MAX_MS as f64 {
        Err(std::format!("too large {allowed}"))
    } else {
        Ok(ms)
    }
}

/// Seconds as a [`Duration`]: positive, finite, at most [`MAX_DURATION_S`] and at least 1 ns.
///
/// # Errors
/// Anything else (never a panic: the conversion is checked).
pub fn parse_duration(v: &str) -> Result<Duration, String> {
    let allowed = std::format!("(allowed 0 < S <= {MAX_DURATION_S} s)");
    let s: f64 = v.parse().map_err(|_| std::format!("not a number of seconds {allowed}"))?;
    if s.is_nan() {
        return Err(std::format!("not a number of seconds {allowed}"));
    }
    if s <= 0.0 {
        return Err(std::format!("not positive {allowed}"));
    }
    if s > MAX_DURATION_S as f64 {
        return Err(std::format!("too long {allowed}"));
    }
    match Duration::try_from_secs_f64(s) {
        Ok(d) if !d.is_zero() => Ok(d),
        Ok(_) => Err(std::format!("shorter than 1 ns {allowed}")),
        Err(e) => Err(std::format!("{e} {allowed}")),
    }
}

/// A Linux network interface name: 1..=15 bytes, not `.` or `..`, without `/`, `:` or white
/// space (what the kernel accepts).
///
/// # Errors
/// What is wrong with it.
pub fn check_interface(v: &str) -> Result<(), String> {
    let allowed = "(allowed an interface name of 1..=15 bytes without '/', ':' or white space)";
    if v.is_empty() || v.len() > MAX_IFNAME_LEN {
        Err(std::format!("{} bytes long {allowed}", v.len()))
    } else if v == "." || v == ".." || v.chars().any(|c| c == '/' || c == ':' || c.is_whitespace() || c.is_control()) {
        Err(std::format!("not an interface name {allowed}"))
    } else {
        Ok(())
    }
}

/// A duration in whole µs, saturating at `u64::MAX` (585 000 years) rather than truncating.
#[must_use]
pub fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

/// `since_start` (on the monotonic clock) as the nodes' clock: whole µs after the epoch,
/// saturating as [`micros`].
#[must_use]
pub fn node_instant(since_start: Duration) -> time::Instant {
    time::Instant::from_micros(micros(since_start))
}

/// The 1 kHz absolute-deadline schedule: tick k is due at `start + k·period` on the monotonic
/// clock, so lateness never accumulates (no drift). A tick that wakes more than
/// `late_threshold` after its deadline is late; ticks whose deadline passed entirely are
/// skipped and counted as missed, never run in a burst.
///
/// Tick numbers are 64-bit and every step of `start + k·period` is checked (k·period in u128
/// ns, then `Instant::checked_add`): at 1 kHz the count runs 585 million years. Should a tick
/// number or its deadline ever not be representable, the schedule is over: [`next_deadline`]
/// and [`wait`] return `None` (the programs then stop as after `--duration`), never a wrapped
/// deadline in the past (a loop that stops sleeping) nor a panic.
///
/// [`next_deadline`]: Schedule::next_deadline
/// [`wait`]: Schedule::wait
pub struct Schedule {
    start: Instant,
    period: Duration,
    /// The next tick's number; `None` once it would exceed `u64::MAX`.
    next: Option<u64>,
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
    ///
    /// # Panics
    /// `period` is zero.
    #[must_use]
    pub fn new(period: Duration, late_threshold: Duration) -> Self {
        Self::resume(period, late_threshold, Instant::now(), 0)
    }

    /// A schedule that started at `start` and whose next tick is number `next_tick` (the ticks
    /// before it count as done, unrecorded): it continues an earlier one on the same clock. The
    /// tests use it for tick counts a real run reaches only after weeks (2³² ms = 49.7 days).
    ///
    /// # Panics
    /// `period` is zero.
    #[must_use]
    pub fn resume(period: Duration, late_threshold: Duration, start: Instant, next_tick: u64) -> Self {
        assert!(!period.is_zero(), "Schedule: zero period");
        Self {
            start,
            period,
            next: Some(next_tick),
            late_threshold,
            latency_us: Histogram::new(),
            period_us: Histogram::new(),
            work_us: Histogram::new(),
            late: 0,
            missed: 0,
            last_start: None,
        }
    }

    /// Time since the start: the `now` of the nodes.
    #[must_use]
    pub fn now(&self) -> time::Instant {
        node_instant(self.start.elapsed())
    }

    /// The number of the next tick (`None`: the schedule is over).
    #[must_use]
    pub fn next_tick(&self) -> Option<u64> {
        self.next
    }

    /// The deadline of tick `tick`, `start + tick·period`, if the clock can represent it.
    #[must_use]
    pub fn deadline(&self, tick: u64) -> Option<Instant> {
        const NS_PER_S: u128 = 1_000_000_000;
        let ns = self.period.as_nanos().checked_mul(u128::from(tick))?;
        let offset = Duration::new(u64::try_from(ns / NS_PER_S).ok()?, u32::try_from(ns % NS_PER_S).ok()?);
        self.start.checked_add(offset)
    }

    /// The deadline of the next tick (`None`: the schedule is over).
    #[must_use]
    pub fn next_deadline(&self) -> Option<Instant> {
        self.next.and_then(|k| self.deadline(k))
    }

    /// Sleeps until the next tick is due and returns the time it woke (since the start, as the
    /// nodes' `now`); `None` (at once) if the schedule is over.
    pub fn wait(&mut self) -> Option<time::Instant> {
        let deadline = self.next_deadline()?;
        let sleep = deadline.saturating_duration_since(Instant::now());
        if !sleep.is_zero() {
            std::thread::sleep(sleep);
        }
        let woke = Instant::now();
        let lat = woke.saturating_duration_since(deadline);
        if lat > self.late_threshold {
            self.late = self.late.saturating_add(1);
        }
        self.latency_us.record(lat);
        if let Some(prev) = self.last_start {
            self.period_us.record(woke.saturating_duration_since(prev));
        }
        self.last_start = Some(woke);
        // Skip deadlines that are already over (no catch-up burst).
        let behind = u64::try_from(lat.as_nanos() / self.period.as_nanos()).unwrap_or(u64::MAX);
        self.missed = self.missed.saturating_add(behind);
        self.next = self.next.and_then(|k| k.checked_add(behind)).and_then(|k| k.checked_add(1));
        Some(node_instant(woke.saturating_duration_since(self.start)))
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
        let us = micros(d);
        let b = usize::try_from(us / Self::BUCKET_US).unwrap_or(usize::MAX).min(Self::BUCKETS - 1);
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
                let line = frame_json(micros(self.clock.elapsed()), self.bus, frame);
                let _ = writeln!(o.borrow_mut(), "{line}");
            }
        }
        r
    }
    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        self.inner.receive()
    }
}

/// The files `--status` and `--trace` write, as [`Args::distinct_files`] takes them: the status
/// file and the trace file. (The status file is written with [`asvm_core::fs::write_atomic`], whose
/// temporaries are fresh hidden names no other option can name.)
#[must_use]
pub fn status_and_trace_files<'a>(
    status: Option<&'a Path>,
    trace: Option<&'a Path>,
) -> Vec<(&'static str, &'a Path, PathBuf, &'static str)> {
    let mut files = Vec::new();
    if let Some(p) = status {
        files.push(("--status", p, p.to_path_buf(), "the status file"));
    }
    if let Some(p) = trace {
        files.push(("--trace", p, p.to_path_buf(), "the trace file"));
    }
    files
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

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);
    /// 2³²: the first tick count the old `self.next as u32` cast wrapped (to 0), after 49.7 days
    /// at 1 kHz.
    const WRAP: u64 = 1 << 32;

    /// `start + k·period` computed independently of [`Schedule::deadline`] (u64 ms).
    fn exact(start: Instant, k_ms: u64) -> Instant {
        start + Duration::from_millis(k_ms)
    }

    #[test]
    fn deadlines_past_u32_ticks_are_exact_and_increasing() {
        let start = Instant::now();
        let s = Schedule::resume(MS, MS, start, 0);
        let mut prev = None;
        for k in [u64::from(u32::MAX) - 1, u64::from(u32::MAX), WRAP, WRAP + 1, WRAP + 2, 5 * WRAP + 7] {
            let d = s.deadline(k).expect("representable");
            assert_eq!(d, exact(start, k), "tick {k}");
            assert!(prev.is_none_or(|p| d > p), "tick {k}: deadline not after the previous one");
            prev = Some(d);
        }
        // What the old `start + period * (k as u32)` gave: tick 2³² due at the start again.
        let old = start + MS * (WRAP as u32);
        assert_eq!(old, start);
        assert_ne!(s.deadline(WRAP), Some(old));
        assert_eq!(Schedule::resume(MS, MS, start, WRAP + 3).next_deadline(), Some(exact(start, WRAP + 3)));
    }

    /// A schedule 2³² ticks in (started 49.7 days ago) still sleeps until its next deadline,
    /// 30 ms from now: with the old cast its deadline was the start, so it returned at once and
    /// counted 2³² ticks as missed (and the loop spun).
    #[test]
    fn wait_still_sleeps_after_2_pow_32_ticks() {
        let ahead = Duration::from_millis(30);
        let now = Instant::now();
        let start = (now + ahead).checked_sub(Duration::from_millis(WRAP)).expect("the clock goes back 49.7 days");
        let mut s = Schedule::resume(MS, Duration::from_secs(1), start, WRAP);
        assert_eq!(s.next_deadline(), Some(now + ahead));
        let t = s.wait().expect("a next tick");
        assert!(now.elapsed() >= ahead, "woke {:?} after the call, before its deadline", now.elapsed());
        // (A busy machine may wake it a few periods late: those are skipped, not 2³² of them.)
        assert!(s.missed < 1000, "missed {}", s.missed);
        assert!(t >= time::Instant::from_millis(WRAP), "woke at {t:?}");
        assert_eq!(s.next_tick(), Some(WRAP + 1 + s.missed));
        assert_eq!(s.next_deadline(), Some(exact(start, WRAP + 1 + s.missed)));
        assert!(s.next_deadline().is_some_and(|d| d > now + ahead));
    }

    #[test]
    fn overflow_ends_the_schedule_instead_of_wrapping_or_panicking() {
        let start = Instant::now();
        // k·period beyond what a Duration holds, and beyond what an Instant holds.
        let s = Schedule::resume(Duration::MAX, MS, start, 2);
        assert_eq!(s.deadline(2), None);
        assert_eq!(s.next_deadline(), None);
        assert_eq!(s.deadline(u64::MAX), None);
        assert_eq!(s.deadline(0), Some(start));
        let s = Schedule::resume(Duration::from_secs(u64::MAX / 4), MS, start, 0);
        assert!(s.deadline(1).is_some_and(|d| d > start));
        assert_eq!(s.deadline(4), None);
        let mut over = Schedule::resume(Duration::MAX, MS, start, 2);
        assert_eq!(over.wait(), None);
        // The tick number cannot pass u64::MAX: tick u64::MAX (1 ns period) is 10 ms overdue,
        // `wait` returns it and the schedule is then over, not back at tick 0.
        let now = Instant::now();
        let start =
            now.checked_sub(Duration::from_nanos(u64::MAX) + Duration::from_millis(10)).expect("585 years back");
        let mut last = Schedule::resume(Duration::from_nanos(1), MS, start, u64::MAX);
        assert_eq!(last.next_deadline(), Some(now - Duration::from_millis(10)));
        assert!(last.wait().is_some());
        assert_eq!(last.next_tick(), None);
        assert_eq!(last.next_deadline(), None);
        assert_eq!(last.wait(), None);
    }

    #[test]
    fn argument_values_are_checked_without_panics() {
        assert_eq!(parse_integer::<u8>("7", &(0..=127)), Ok(7));
        assert_eq!(parse_integer::<u8>("x", &(0..=127)).unwrap_err(), "not an integer (allowed 0..=127)");
        assert_eq!(parse_integer::<u8>("200", &(0..=127)).unwrap_err(), "out of range (allowed 0..=127)");
        assert_eq!(parse_integer::<u8>("300", &(1..=255)).unwrap_err(), "out of range (allowed 1..=255)");
        assert_eq!(parse_integer::<u8>("-1", &(1..=255)).unwrap_err(), "out of range (allowed 1..=255)");
        assert_eq!(parse_millis_as_micros("5", 1), Ok(5000));
        assert_eq!(parse_millis_as_micros(&MAX_MS.to_string(), 1), Ok(MAX_MS * 1000));
        for bad in [MAX_MS + 1, u64::MAX] {
            let e = parse_millis_as_micros(&bad.to_string(), 1).unwrap_err();
            assert!(e.contains("overflows") && e.contains(&std::format!("1..={MAX_MS} ms")), "{e}");
        }
        assert!(parse_millis_as_micros("0", 1).unwrap_err().starts_with("out of range"));
        assert!(parse_millis_as_micros("99999999999999999999999", 1).unwrap_err().starts_with("out of range"));
        for bad in ["nan", "inf", "-inf", "-1", "1e300", "x", ""] {
            assert!(parse_millis_f64(bad).is_err(), "{bad}");
        }
        assert_eq!(parse_millis_f64("1500"), Ok(1500.0));
        assert_eq!(parse_duration("2.5"), Ok(Duration::from_millis(2500)));
        for bad in ["1e20", "nan", "NaN", "-1", "0", "-0", "inf", "infinity", "1e-300", "x", ""] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
        assert_eq!(
            parse_duration(&MAX_DURATION_S.to_string()).map(micros).map(|us| us / 1_000_000),
            Ok(MAX_DURATION_S)
        );
        assert!(check_interface("vcan0").is_ok());
        for bad in ["", "a-very-long-name0", "a/b", "a b", "a:1", ".", ".."] {
            assert!(check_interface(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn options_take_their_value_and_unknown_ones_are_refused() {
        let parse = |a: &[&str]| Args::parse("t", a.iter().map(|s| s.to_string()), &["--a", "--b"], &["--f"]);
        let args = parse(&["--a", "1", "--f", "--b", "--x"]).expect("parses");
        assert_eq!(args.value("--a").as_deref(), Some("1"));
        assert_eq!(args.value("--b").as_deref(), Some("--x"));
        assert!(args.flag("--f") && !args.flag("--a"));
        assert_eq!(parse(&["--a", "--b", "2"]).err().as_deref(), Some("--a needs a value"));
        assert_eq!(parse(&["--a"]).err().as_deref(), Some("--a needs a value"));
        assert_eq!(parse(&["--a", "--f"]).err().as_deref(), Some("--a needs a value"));
        assert_eq!(parse(&["--y"]).err().as_deref(), Some("unknown argument \"--y\""));
    }

    #[test]
    fn the_nodes_clock_is_whole_microseconds_saturating() {
        assert_eq!(node_instant(Duration::from_nanos(1_500_999)), time::Instant::from_micros(1_500));
        assert_eq!(node_instant(Duration::ZERO), time::Instant::ZERO);
        assert_eq!(node_instant(Duration::from_micros(u64::MAX)), time::Instant::MAX);
        assert_eq!(node_instant(Duration::MAX), time::Instant::MAX);
    }

    #[test]
    fn zero_period_is_refused() {
        assert!(std::panic::catch_unwind(|| Schedule::new(Duration::ZERO, MS)).is_err());
    }
}

//! `asvm-firmware`: the robot controller firmware as a Linux program on SocketCAN.
//!
//! Runs [`asvm_firmware::node::Firmware`] at 1 kHz on an absolute-deadline schedule (monotonic
//! clock, no drift), on the arm and base CAN FD interfaces, with the model store in a flash
//! directory (files standing in for flash pages). Prints the cycle statistics as JSON on exit
//! (SIGINT, SIGTERM or `--duration`).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use asvm_core::fs::write_atomic;
use asvm_core::profile::{Standard, MAX_CENTRES, MAX_CLASSES, MAX_COMPONENTS};
use asvm_firmware::can::codes::FaultCode;
use asvm_firmware::can::msg::flash::Slot;
use asvm_firmware::controller::controller_params;
use asvm_firmware::controller::ControllerConfig;
use asvm_firmware::controller::State;
use asvm_firmware::flash::{ModelStore, Profile, TrustedKey, SIG_TRAILER_LEN};
use asvm_firmware::node::{Firmware, FirmwareConfig, FirmwareStats, ModelBank, Phase};
use asvm_firmware::robot::{IkConfig, RobotParams};
use asvm_firmware::time;
use asvm_linux::host::{json_f64, status_and_trace_files, stop_flag, trace_file, Args, Schedule, Tracing};
use asvm_linux::socketcan::SocketCanBus;
use asvm_linux::FileFlash;

const HELP: &str = "\
asvm-firmware: the A-SVM robot controller on SocketCAN (1 kHz)

USAGE:
  asvm-firmware --arm-bus IF --base-bus IF --flash-dir DIR --trusted-key KEY.pub [options]

OPTIONS:
  --arm-bus IF          CAN FD interface of the arm bus (e.g. vcan0; mtu 72)
  --base-bus IF         CAN FD interface of the base bus (e.g. vcan1)
  --flash-dir DIR       model store: slot-a.bin, slot-b.bin, meta-a.bin, meta-b.bin (created erased)
  --trusted-key FILE    the Ed25519 public key models must be signed with: KEY.pub of asvm keygen
                        (PEM 'PUBLIC KEY'), or its 32 raw bytes
  --duration S          stop after S seconds (0 < S <= 18446744073709; default: until SIGINT/SIGTERM)
  --no-autostart        wait for an NMT Start addressed to the controller before moving
  --status FILE         write the node's status as JSON every 100 ms (atomically)
  --trace FILE          one JSON line per frame sent: time, bus, id, data, decoded signals
  --late-us US          a tick waking more than US µs after its deadline is late (0..=2^64-1, default 500)
  --stale-cycles N      cycles without fresh feedback of a joint before the stop (1..255, default 3)
  --pose-timeout-ms MS  the object pose is stale after MS ms (1..=18446744073709551, default 50)
  --heartbeat-consumer-ms MS  a drive heartbeat older than MS ms is lost (1..=18446744073709551,
                        default 250)
  --feedback-lag N      feedback echoing one of the last 1+N commands is fresh (0..=127, half the
                        8-bit sequence; default 0: only the last one, as the protocol says; more
                        only on emulated machines)
  -h, --help            this text

On exit it prints one JSON object: cycles, late and missed ticks, wake-up latency, period and work
time (p50/p99/max, µs), the final phase and fault, and the firmware's frame counters.
Exit status: 0 after a clean stop, 1 if the buses or the flash directory cannot be opened, 2 for
bad arguments (every option is checked before any bus or file is opened; the two buses must differ
and no two options may name the same file).";

/// The flash page of the file flash (bytes).
const PAGE: usize = 256;

/// The status file's period (and the longest a phase change waits to be written).
const STATUS_PERIOD: time::Duration = time::Duration::from_millis(100);

type FwModel = Standard<f32, 3>;

fn stats_json(s: &FirmwareStats) -> String {
    format!(
        "{{\"cycles\":{},\"rx_frames\":{},\"rx_unknown_id\":{},\"rx_bad_length\":{},\"rx_bad_contents\":{},\
         \"rx_ignored\":{},\"rx_stale_feedback\":{},\"rx_duplicate_feedback\":{},\"rx_overruns\":{},\"tx_errors\":{},\
         \"tx_frames\":{},\"emcy_sent\":{},\"flash_frames\":{},\"flash_deferred\":{},\"model_switches\":{}}}",
        s.cycles,
        s.rx_frames,
        s.rx_unknown_id,
        s.rx_bad_length,
        s.rx_bad_contents,
        s.rx_ignored,
        s.rx_stale_feedback,
        s.rx_duplicate_feedback,
        s.rx_overruns,
        s.tx_errors,
        s.tx_frames,
        s.emcy_sent,
        s.flash_frames,
        s.flash_deferred,
        s.model_switches
    )
}

/// What the status file and the exit line report: a copy of the node's state.
#[derive(Clone, Copy)]
struct Snapshot {
    t: time::Instant,
    phase: Phase,
    controller: State,
    fault: Option<FaultCode>,
    winner: Option<usize>,
    seq: u16,
    active_slot: Option<Slot>,
    stats: FirmwareStats,
}

fn snapshot(fw: &Firmware<FileFlash, MAX_CLASSES, MAX_CENTRES, MAX_COMPONENTS>, t: time::Instant) -> Snapshot {
    Snapshot {
        t,
        phase: fw.phase(),
        controller: fw.controller_state(),
        fault: fw.fault(),
        winner: fw.winner(),
        seq: fw.seq(),
        active_slot: fw.store().active_slot(),
        stats: fw.stats(),
    }
}

fn status_json(s: &Snapshot) -> String {
    format!(
        "{{\"t_us\":{},\"phase\":\"{:?}\",\"controller\":\"{:?}\",\"fault\":{},\"winner\":{},\"seq\":{},\
         \"active_slot\":{},\"stats\":{}}}",
        s.t.as_micros(),
        s.phase,
        s.controller,
        s.fault.map_or("null".into(), |f| format!("\"{f:?}\"")),
        s.winner.map_or("null".into(), |w| w.to_string()),
        s.seq,
        s.active_slot.map_or("null".into(), |a| format!("\"{a:?}\"")),
        stats_json(&s.stats)
    )
}

/// Largest `--feedback-lag`: half the 8-bit command sequence; beyond it an old echo cannot be
/// told from a recent one (at 255 every echo would count as fresh).
const MAX_FEEDBACK_LAG: u8 = 127;

/// The command line, every option checked (exit 2) before anything is opened.
struct Options {
    arm_if: String,
    base_if: String,
    flash_dir: PathBuf,
    key_path: PathBuf,
    duration: Option<Duration>,
    autostart: bool,
    status_path: Option<PathBuf>,
    trace_path: Option<PathBuf>,
    late_us: u64,
    stale_cycles: u8,
    pose_timeout: time::Duration,
    heartbeat_consumer: time::Duration,
    feedback_lag: u8,
}

/// The key of `--trusted-key`: the PEM public key (SubjectPublicKeyInfo) `asvm keygen` writes to
/// KEY.pub, or the 32 raw bytes KEY.pub held before (what `TrustedKey::from_bytes` takes).
fn trusted_key(bytes: &[u8]) -> Result<[u8; 32], String> {
    if let Ok(raw) = <[u8; 32]>::try_from(bytes) {
        return Ok(raw);
    }
    match std::str::from_utf8(bytes) {
        Ok(t) if t.contains("-----BEGIN PUBLIC KEY-----") => ed25519_compact::PublicKey::from_pem(t)
            .map(|pk| *pk)
            .map_err(|_| "not an Ed25519 public key (a PEM 'PUBLIC KEY' of another kind)".into()),
        Ok(t) if t.contains("PRIVATE KEY-----") => Err("a secret key: give KEY.pub, the public key".into()),
        _ => Err(format!("{} bytes, a public key has 32 (raw) or is a PEM 'PUBLIC KEY' (KEY.pub)", bytes.len())),
    }
}

fn options() -> Options {
    let args = Args::checked(
        "asvm-firmware",
        HELP,
        &[
            "--arm-bus",
            "--base-bus",
            "--flash-dir",
            "--trusted-key",
            "--duration",
            "--status",
            "--trace",
            "--late-us",
            "--stale-cycles",
            "--pose-timeout-ms",
            "--feedback-lag",
            "--heartbeat-consumer-ms",
        ],
        &["--no-autostart"],
    );
    let arm_if = args.interface("--arm-bus");
    let base_if = args.interface("--base-bus");
    if base_if == arm_if {
        args.fail_value("--base-bus", &base_if, "the same interface as --arm-bus (allowed: another interface)");
    }
    let flash_dir = args.required_path("--flash-dir");
    let key_path = args.required_path("--trusted-key");
    let status_path = args.path("--status");
    let trace_path = args.path("--trace");
    let mut files: Vec<(&str, &std::path::Path, PathBuf, &str)> =
        vec![("--trusted-key", &key_path, key_path.clone(), "the key")];
    for name in ["slot-a.bin", "slot-b.bin", "meta-a.bin", "meta-b.bin"] {
        files.push(("--flash-dir", &flash_dir, flash_dir.join(name), "a flash file"));
    }
    files.extend(status_and_trace_files(status_path.as_deref(), trace_path.as_deref()));
    args.distinct_files(&files);
    Options {
        duration: args.duration(),
        autostart: !args.flag("--no-autostart"),
        late_us: args.integer("--late-us", 500, 0..=u64::MAX),
        stale_cycles: args.integer("--stale-cycles", 3, 1..=u8::MAX),
        pose_timeout: args.millis("--pose-timeout-ms", 50, 1),
        heartbeat_consumer: args.millis("--heartbeat-consumer-ms", 250, 1),
        feedback_lag: args.integer("--feedback-lag", 0, 0..=MAX_FEEDBACK_LAG),
        arm_if,
        base_if,
        flash_dir,
        key_path,
        status_path,
        trace_path,
    }
}

fn main() {
    let Options {
        arm_if,
        base_if,
        flash_dir,
        key_path,
        duration,
        autostart,
        status_path,
        trace_path,
        late_us,
        stale_cycles,
        pose_timeout,
        heartbeat_consumer,
        feedback_lag,
    } = options();

    let fatal = |what: String| -> ! {
        eprintln!("asvm-firmware: {what}");
        std::process::exit(1)
    };
    let key_bytes = std::fs::read(&key_path).unwrap_or_else(|e| fatal(format!("{}: {e}", key_path.display())));
    let key = trusted_key(&key_bytes).unwrap_or_else(|e| fatal(format!("{}: {e}", key_path.display())));
    let slot_len = (FwModel::MAX_BYTES + SIG_TRAILER_LEN).div_ceil(PAGE) * PAGE;
    let flash = FileFlash::open(&flash_dir, slot_len, PAGE)
        .unwrap_or_else(|e| fatal(format!("flash directory {}: {e}", flash_dir.display())));
    let open = |name: &str| SocketCanBus::open(name).unwrap_or_else(|e| fatal(format!("CAN interface {name}: {e}")));
    let clock = Instant::now();
    let trace = trace_path.map(|p| trace_file(&p).unwrap_or_else(|e| fatal(format!("{}: {e}", p.display()))));
    let mut arm = Tracing::new(open(&arm_if), "arm", trace.clone(), clock);
    let mut base = Tracing::new(open(&base_if), "base", trace.clone(), clock);

    let mut scratch = vec![0u8; slot_len];
    type P = Profile<f32, 3, MAX_CLASSES, MAX_CENTRES, MAX_COMPONENTS>;
    let mut a: Box<FwModel> = FwModel::boxed();
    let mut b: Box<FwModel> = FwModel::boxed();
    // Boot decodes the running model into `a` as it checks it.
    let store: ModelStore<FileFlash, P> = ModelStore::boot(flash, TrustedKey::from_bytes(key), &mut scratch, &mut *a);
    let booted = store.active_slot().map(|_| 0);
    let mut bank = ModelBank::with_active(&mut a, &mut b, booted);
    let params = controller_params(&RobotParams::<f64>::lwr4_omnirob());
    let config = FirmwareConfig {
        autostart,
        pose_timeout,
        feedback_lag,
        heartbeat_consumer,
        // The socket buffers hold far more than a cycle brings; after a stall of the process
        // the backlog must drain at once, or every later cycle reads old feedback.
        max_rx_per_cycle: 100_000,
        ..FirmwareConfig::default()
    };
    let ctl_config = ControllerConfig { stale_cycles, ..ControllerConfig::default() };
    let mut fw: Firmware<FileFlash, MAX_CLASSES, MAX_CENTRES, MAX_COMPONENTS> =
        Firmware::new(config, params, IkConfig::lwr4_omnirob(), ctl_config, store, &mut bank, &mut scratch);
    eprintln!(
        "asvm-firmware: arm {arm_if}, base {base_if}, flash {}, active slot {:?}, phase {:?}",
        flash_dir.display(),
        fw.store().active_slot(),
        fw.phase()
    );

    let stop = stop_flag();
    let mut sched = Schedule::new(Duration::from_millis(1), Duration::from_micros(late_us));
    // Formatting and file writes happen on a writer thread: the loop only hands over a copy of
    // the node's state (non-blocking; a snapshot is dropped if the writer falls behind).
    let (tx, rx) = std::sync::mpsc::sync_channel::<Snapshot>(64);
    let writer = std::thread::spawn(move || {
        let mut last: Option<(Phase, Option<FaultCode>)> = None;
        for snap in rx {
            if last != Some((snap.phase, snap.fault)) {
                last = Some((snap.phase, snap.fault));
                eprintln!(
                    "asvm-firmware: t={:.3} s phase {:?} fault {:?}",
                    snap.t.as_micros() as f64 * 1e-6,
                    snap.phase,
                    snap.fault
                );
            }
            if let Some(p) = &status_path {
                let _ = write_atomic(p, status_json(&snap));
            }
        }
    });
    let mut last_sent = (time::Instant::ZERO, fw.phase(), fw.fault());
    while !stop.load(std::sync::atomic::Ordering::SeqCst) {
        let Some(now) = sched.wait() else {
            eprintln!("asvm-firmware: the schedule's clock ran out");
            break;
        };
        if duration.is_some_and(|d| Duration::from_micros(now.as_micros()) >= d) {
            break;
        }
        fw.cycle(now, &mut arm, &mut base, &mut bank, &mut scratch);
        sched.done();
        if fw.phase() != last_sent.1
            || fw.fault() != last_sent.2
            || now.saturating_duration_since(last_sent.0) >= STATUS_PERIOD
        {
            last_sent = (now, fw.phase(), fw.fault());
            let _ = tx.try_send(snapshot(&fw, now));
        }
    }
    arm.flush();
    base.flush();
    let now = sched.now();
    let last = snapshot(&fw, now);
    let _ = tx.send(last);
    drop(tx);
    let _ = writer.join();
    println!(
        "{{\"program\":\"asvm-firmware\",\"run_s\":{},\"ticks\":{},\"late\":{},\"missed\":{},\"late_threshold_us\":{late_us},\
         \"latency_us\":{},\"period_us\":{},\"work_us\":{},\"status\":{}}}",
        json_f64(now.as_micros() as f64 * 1e-6),
        sched.latency_us.len(),
        sched.late,
        sched.missed,
        sched.latency_us.summary(),
        sched.period_us.summary(),
        sched.work_us.summary(),
        status_json(&last)
    );
}

//! `asvm-servos`: the ten simulated joint drives and the object tracker on SocketCAN.
//!
//! Runs [`firmware_sim::DriveRig`]: every command frame is answered at once with the
//! feedback of the drives on its bus; every 1 ms tick (absolute deadlines) advances the servo
//! physics, the watchdogs and the object, and sends the object pose every 10 ms. Faults are
//! injected with `--fail`.

use std::path::PathBuf;
use std::time::Duration;

use asvm_core::fs::{replace_atomic, write_atomic};
use asvm_firmware::can::{Bus, Joint};
use asvm_firmware::robot::{forward_kinematics, RobotParams};
use asvm_firmware::time;
use asvm_linux::host::{json_f64, status_and_trace_files, stop_flag, trace_file, Args, Schedule, Tracing};
use asvm_linux::socketcan::{wait_readable, SocketCanBus};
use firmware_sim::plant::{random_start, ObjectSim, Scenario, SceneConfig, ServoConfig, Servos, SplitMix};
use firmware_sim::{DriveFaults, DriveRig, RigConfig};

const HELP: &str = "\
asvm-servos: ten simulated CiA 402 joint drives and the object tracker on SocketCAN

USAGE:
  asvm-servos --arm-bus IF --base-bus IF [options]

OPTIONS:
  --arm-bus IF         CAN FD interface of the arm bus (drives A1..A7)
  --base-bus IF        CAN FD interface of the base bus (drives X, Y, Yaw and the tracker)
  --scenario NAME      static | moved | rotated | falling | pushed (default static)
  --seed S             seed of the random start configuration (0..=2^64-1, default 1)
  --fail SPEC          inject a fault (repeatable):
                         silent:J[@MS]     joint J (A1..A7, X, Y, Yaw) stops answering at MS ms
                                           (0..=18446744073709551, default 0)
                         stuck-seq:J[@MS]  joint J echoes a stuck command sequence number
                         no-heartbeat:J[@MS]  joint J stops sending heartbeats
                         garbage[:N]       a garbage frame every N ticks (1..=2^32-1, default 10): unknown ids,
                                           wrong lengths, repeated feedback
  --event-ms MS        time of the scenario's event (finite, 0..=18446744073709551; default 500 ms
                       after the start)
  --watchdog-ms MS     drive command watchdog (1..=18446744073709551, default 5)
  --heartbeat-consumer-ms MS  the controller's heartbeat is lost after MS ms (1..=18446744073709551,
                       default 250)
  --duration S         stop after S seconds (0 < S <= 18446744073709; default: until SIGINT/SIGTERM)
  --status FILE        JSON status every 100 ms (atomically): joints, flange, object, drive states
  --trace FILE         one JSON line per frame sent (time, bus, id, data, decoded signals)
  -h, --help           this text

The start configuration puts the flange 0.4-0.8 m from the object. Exit status: 0 after a clean
stop, 1 if a bus cannot be opened, 2 for bad arguments (every option is checked before any bus or
file is opened; the two buses must differ and --status and --trace must be different files).";

/// The status file's period.
const STATUS_PERIOD: time::Duration = time::Duration::from_millis(100);

/// The command line, every option checked (exit 2) before anything is opened.
struct Options {
    arm_if: String,
    base_if: String,
    scenario: Scenario,
    seed: u64,
    faults: DriveFaults,
    duration: Option<Duration>,
    event_time: f64,
    watchdog: time::Duration,
    heartbeat_consumer: time::Duration,
    status_path: Option<PathBuf>,
    trace_path: Option<PathBuf>,
}

fn options() -> Options {
    let args = Args::checked(
        "asvm-servos",
        HELP,
        &[
            "--arm-bus",
            "--base-bus",
            "--scenario",
            "--seed",
            "--fail",
            "--event-ms",
            "--watchdog-ms",
            "--heartbeat-consumer-ms",
            "--duration",
            "--status",
            "--trace",
        ],
        &[],
    );
    let arm_if = args.interface("--arm-bus");
    let base_if = args.interface("--base-bus");
    if base_if == arm_if {
        args.fail_value("--base-bus", &base_if, "the same interface as --arm-bus (allowed: another interface)");
    }
    let scenario = args.value("--scenario").map_or(Scenario::Static, |name| {
        Scenario::parse(&name).unwrap_or_else(|| {
            let names: Vec<&str> = Scenario::ALL.iter().map(|(n, _)| *n).collect();
            args.fail_value("--scenario", &name, &format!("unknown scenario (allowed {})", names.join(" | ")))
        })
    });
    let mut faults = DriveFaults::default();
    for spec in args.values("--fail") {
        faults = faults.parse_into(&spec).unwrap_or_else(|| {
            args.fail_value(
                "--fail",
                &spec,
                "bad fault (allowed silent:J[@MS], stuck-seq:J[@MS], no-heartbeat:J[@MS] with J one of A1..A7, X, \
                 Y, Yaw and MS 0..=18446744073709551, or garbage[:N] with N 1..=4294967295)",
            )
        });
    }
    let status_path = args.path("--status");
    let trace_path = args.path("--trace");
    args.distinct_files(&status_and_trace_files(status_path.as_deref(), trace_path.as_deref()));
    Options {
        scenario,
        seed: args.integer("--seed", 1, 0..=u64::MAX),
        faults,
        duration: args.duration(),
        event_time: args.millis_f64_as_secs("--event-ms", 500.0),
        watchdog: args.millis("--watchdog-ms", 5, 1),
        heartbeat_consumer: args.millis("--heartbeat-consumer-ms", 250, 1),
        arm_if,
        base_if,
        status_path,
        trace_path,
    }
}

fn main() {
    let Options {
        arm_if,
        base_if,
        scenario,
        seed,
        faults,
        duration,
        event_time,
        watchdog,
        heartbeat_consumer,
        status_path,
        trace_path,
    } = options();
    let scene = SceneConfig { event_time, ..SceneConfig::default() };

    let fatal = |what: String| -> ! {
        eprintln!("asvm-servos: {what}");
        std::process::exit(1)
    };
    let open = |name: &str| SocketCanBus::open(name).unwrap_or_else(|e| fatal(format!("CAN interface {name}: {e}")));
    let clock = std::time::Instant::now();
    let trace = trace_path.map(|p| trace_file(&p).unwrap_or_else(|e| fatal(format!("{}: {e}", p.display()))));
    let mut arm = Tracing::new(open(&arm_if), "arm", trace.clone(), clock);
    let mut base = Tracing::new(open(&base_if), "base", trace.clone(), clock);

    let params = RobotParams::<f64>::lwr4_omnirob();
    let object = ObjectSim::new(scenario, scene);
    let mut rng = SplitMix(seed);
    let q0 = random_start(&params, &mut rng, &object.position, scene.table_z, (0.4, 0.8), 0.7)
        .unwrap_or_else(|| fatal("no start configuration found".into()));
    let rig_config = RigConfig { watchdog, heartbeat_consumer, ..RigConfig::default() };
    let mut rig = DriveRig::new(rig_config, Servos::new(ServoConfig::default(), params, q0), object);
    rig.set_faults(faults);
    eprintln!("asvm-servos: arm {arm_if}, base {base_if}, scenario {}, seed {seed}", scenario.name());

    let stop = stop_flag();
    let mut sched = Schedule::new(Duration::from_millis(1), Duration::from_micros(500));
    let status_json = |rig: &DriveRig, now: time::Instant| {
        let ee = forward_kinematics(&params, &rig.servos.q).position;
        let q: Vec<String> = rig.servos.q.iter().map(|v| json_f64(*v)).collect();
        let qd: Vec<String> = rig.servos.qdot.iter().map(|v| json_f64(*v)).collect();
        let states: Vec<String> = Joint::ALL.iter().map(|j| format!("\"{:?}\"", rig.drive_state(*j))).collect();
        let faults: Vec<String> = Joint::ALL.iter().map(|j| format!("\"{:?}\"", rig.drive_fault(*j))).collect();
        let rot = rig.object.rotation.matrix();
        let s = rig.stats();
        format!(
            "{{\"t_us\":{},\"scenario\":\"{}\",\"q\":[{}],\"qdot\":[{}],\"ee\":[{},{},{}],\"object\":[{},{},{}],\
             \"object_rotation\":[{}],\"drive_state\":[{}],\"drive_fault\":[{}],\
             \"stats\":{{\"commands\":{},\"stale_commands\":{},\"refused\":{},\"sent\":{},\"tx_errors\":{},\
             \"garbage\":{},\"watchdog_trips\":{}}}}}",
            now.as_micros(),
            scenario.name(),
            q.join(","),
            qd.join(","),
            json_f64(ee.x),
            json_f64(ee.y),
            json_f64(ee.z),
            json_f64(rig.object.position.x),
            json_f64(rig.object.position.y),
            json_f64(rig.object.position.z),
            rot.iter().map(|v| json_f64(*v)).collect::<Vec<_>>().join(","),
            states.join(","),
            faults.join(","),
            s.commands,
            s.stale_commands,
            s.refused,
            s.sent,
            s.tx_errors,
            s.garbage,
            s.watchdog_trips
        )
    };
    let mut last_status = time::Instant::ZERO;
    let mut next_tick = sched.next_deadline();
    let out_of_clock = || eprintln!("asvm-servos: the schedule's clock ran out");
    while !stop.load(std::sync::atomic::Ordering::SeqCst) {
        // Frames first (commands answered at once), then the tick if it is due: after a stall the
        // queued commands count before the watchdog looks at the time.
        for (bus, which) in [(&mut arm, Bus::Arm), (&mut base, Bus::Base)] {
            while let Ok(Some(f)) = asvm_firmware::can::CanBus::receive(bus) {
                rig.on_frame(sched.now(), which, &f, bus);
            }
        }
        let Some(due) = next_tick else {
            out_of_clock();
            break;
        };
        if std::time::Instant::now() >= due {
            let Some(now) = sched.wait() else {
                out_of_clock();
                break;
            };
            if duration.is_some_and(|d| Duration::from_micros(now.as_micros()) >= d) {
                break;
            }
            rig.tick(now, &mut arm, &mut base);
            sched.done();
            next_tick = sched.next_deadline();
            if let Some(p) = &status_path {
                if now.saturating_duration_since(last_status) >= STATUS_PERIOD {
                    last_status = now;
                    let _ = replace_atomic(p, status_json(&rig, now));
                }
            }
            continue;
        }
        // Block until a frame arrives or the tick is due: no busy polling.
        let wait = due.saturating_duration_since(std::time::Instant::now());
        let _ = wait_readable(&[arm.inner(), base.inner()], wait);
    }
    arm.flush();
    base.flush();
    let now = sched.now();
    if let Some(p) = &status_path {
        let _ = write_atomic(p, status_json(&rig, now));
    }
    println!(
        "{{\"program\":\"asvm-servos\",\"ticks\":{},\"late\":{},\"missed\":{},\"latency_us\":{},\"status\":{}}}",
        sched.latency_us.len(),
        sched.late,
        sched.missed,
        sched.latency_us.summary(),
        status_json(&rig, now)
    );
}

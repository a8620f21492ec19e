//! `asvm-servos`: the ten simulated joint drives and the object tracker on SocketCAN.
//!
//! Runs [`firmware_sim::node::DriveRig`]: every command frame is answered at once with the
//! feedback of the drives on its bus; every 1 ms tick (absolute deadlines) advances the servo
//! physics, the watchdogs and the object, and sends the object pose every 10 ms. Faults are
//! injected with `--fail`.

use std::path::PathBuf;
use std::time::Duration;

use firmware_sim::can::socketcan::{wait_readable, SocketCanBus};
use firmware_sim::can::{Bus, Joint};
use firmware_sim::host::{json_f64, stop_flag, trace_file, write_atomic, Args, Schedule, Tracing};
use firmware_sim::node::{DriveFaults, DriveRig, RigConfig};
use firmware_sim::plant::{random_start, ObjectSim, Scenario, SceneConfig, ServoConfig, Servos, SplitMix};
use firmware_sim::robot::{forward_kinematics, RobotParams};

const HELP: &str = "\
asvm-servos: ten simulated CiA 402 joint drives and the object tracker on SocketCAN

USAGE:
  asvm-servos --arm-bus IF --base-bus IF [options]

OPTIONS:
  --arm-bus IF         CAN FD interface of the arm bus (drives A1..A7)
  --base-bus IF        CAN FD interface of the base bus (drives X, Y, Yaw and the tracker)
  --scenario NAME      static | moved | rotated | falling | pushed (default static)
  --seed S             seed of the random start configuration (default 1)
  --fail SPEC          inject a fault (repeatable):
                         silent:J[@MS]     joint J (A1..A7, X, Y, Yaw) stops answering at MS ms
                         stuck-seq:J[@MS]  joint J echoes a stuck command sequence number
                         no-heartbeat:J[@MS]  joint J stops sending heartbeats
                         garbage[:N]       a garbage frame every N ticks (default 10): unknown ids,
                                           wrong lengths, repeated feedback
  --event-ms MS        time of the scenario's event (default 500 ms after the start)
  --watchdog-ms MS     drive command watchdog (default 5)
  --heartbeat-consumer-ms MS  the controller's heartbeat is lost after MS ms (default 250)
  --duration S         stop after S seconds (default: until SIGINT/SIGTERM)
  --status FILE        JSON status every 100 ms (atomically): joints, flange, object, drive states
  --trace FILE         one JSON line per frame sent (time, bus, id, data, decoded signals)
  -h, --help           this text

The start configuration puts the flange 0.4-0.8 m from the object. Exit status: 0 after a clean
stop, 1 if a bus cannot be opened, 2 for bad arguments.";

fn main() {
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
    let arm_if = args.required("--arm-bus");
    let base_if = args.required("--base-bus");
    let scenario_name = args.value("--scenario").unwrap_or_else(|| "static".into());
    let scenario =
        Scenario::parse(&scenario_name).unwrap_or_else(|| args.fail(&format!("unknown scenario {scenario_name:?}")));
    let seed: u64 = args.parsed("--seed", 1);
    let mut faults = DriveFaults::default();
    for spec in args.values("--fail") {
        faults = faults.parse_into(&spec).unwrap_or_else(|| args.fail(&format!("--fail: bad fault {spec:?}")));
    }
    let duration = args.duration();
    let mut scene = SceneConfig::default();
    scene.event_time = args.parsed::<f64>("--event-ms", 500.0) * 1e-3;
    let status_path = args.value("--status").map(PathBuf::from);
    let trace_path = args.value("--trace").map(PathBuf::from);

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
    let watchdog_ms: u64 = args.parsed("--watchdog-ms", 5);
    if watchdog_ms == 0 {
        args.fail("--watchdog-ms must be positive");
    }
    let rig_config = RigConfig {
        watchdog_us: watchdog_ms * 1000,
        heartbeat_consumer_us: args.parsed::<u64>("--heartbeat-consumer-ms", 250) * 1000,
        ..RigConfig::default()
    };
    let mut rig = DriveRig::new(rig_config, Servos::new(ServoConfig::default(), params, q0), object);
    rig.set_faults(faults);
    eprintln!("asvm-servos: arm {arm_if}, base {base_if}, scenario {}, seed {seed}", scenario.name());

    let stop = stop_flag();
    let mut sched = Schedule::new(Duration::from_millis(1), Duration::from_micros(500));
    let status_json = |rig: &DriveRig, now_us: u64| {
        let ee = forward_kinematics(&params, &rig.servos.q).position;
        let q: Vec<String> = rig.servos.q.iter().map(|v| json_f64(*v)).collect();
        let qd: Vec<String> = rig.servos.qdot.iter().map(|v| json_f64(*v)).collect();
        let states: Vec<String> = Joint::ALL.iter().map(|j| format!("\"{:?}\"", rig.drive_state(*j))).collect();
        let faults: Vec<String> = Joint::ALL.iter().map(|j| format!("\"{:?}\"", rig.drive_fault(*j))).collect();
        let rot = rig.object.rotation.matrix();
        let s = rig.stats();
        format!(
            "{{\"t_us\":{now_us},\"scenario\":\"{}\",\"q\":[{}],\"qdot\":[{}],\"ee\":[{},{},{}],\"object\":[{},{},{}],\
             \"object_rotation\":[{}],\"drive_state\":[{}],\"drive_fault\":[{}],\
             \"stats\":{{\"commands\":{},\"stale_commands\":{},\"refused\":{},\"sent\":{},\"tx_errors\":{},\
             \"garbage\":{},\"watchdog_trips\":{}}}}}",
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
    let mut last_status = 0u64;
    let mut next_tick = sched.next_deadline();
    while !stop.load(std::sync::atomic::Ordering::SeqCst) {
        // Frames first (commands answered at once), then the tick if it is due: after a stall the
        // queued commands count before the watchdog looks at the time.
        for (bus, which) in [(&mut arm, Bus::Arm), (&mut base, Bus::Base)] {
            while let Ok(Some(f)) = firmware_sim::can::CanBus::receive(bus) {
                rig.on_frame(sched.now_us(), which, &f, bus);
            }
        }
        if std::time::Instant::now() >= next_tick {
            let now_us = sched.wait();
            if duration.is_some_and(|d| now_us as f64 * 1e-6 >= d) {
                break;
            }
            rig.tick(now_us, &mut arm, &mut base);
            sched.done();
            next_tick = sched.next_deadline();
            if let Some(p) = &status_path {
                if now_us.saturating_sub(last_status) >= 100_000 {
                    last_status = now_us;
                    let _ = write_atomic(p, &status_json(&rig, now_us));
                }
            }
            continue;
        }
        // Block until a frame arrives or the tick is due: no busy polling.
        let wait = next_tick.saturating_duration_since(std::time::Instant::now());
        let _ = wait_readable(&[arm.inner(), base.inner()], wait);
    }
    arm.flush();
    base.flush();
    let now_us = sched.now_us();
    if let Some(p) = &status_path {
        let _ = write_atomic(p, &status_json(&rig, now_us));
    }
    println!(
        "{{\"program\":\"asvm-servos\",\"ticks\":{},\"late\":{},\"missed\":{},\"latency_us\":{},\"status\":{}}}",
        sched.latency_us.len(),
        sched.late,
        sched.missed,
        sched.latency_us.summary(),
        status_json(&rig, now_us)
    );
}

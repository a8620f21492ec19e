//! The two Linux programs' command lines: help, argument errors (exit 2) and a missing CAN
//! interface (exit 1), each with a one-line message naming the cause. They run for real on vcan
//! in the HIL suite (`hil/tests/test_programs.py`).

use std::process::Command;

fn run(bin: &str, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(bin).args(args).output().expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const FIRMWARE: &str = env!("CARGO_BIN_EXE_asvm-firmware");
const SERVOS: &str = env!("CARGO_BIN_EXE_asvm-servos");

#[test]
fn help_lists_the_options() {
    let (code, out, _) = run(FIRMWARE, &["--help"]);
    assert_eq!(code, 0);
    for opt in ["--arm-bus", "--base-bus", "--flash-dir", "--trusted-key", "--stale-cycles", "--trace"] {
        assert!(out.contains(opt), "{opt} missing from:\n{out}");
    }
    let (code, out, _) = run(SERVOS, &["--help"]);
    assert_eq!(code, 0);
    for opt in ["--scenario", "--fail", "silent:J", "--watchdog-ms"] {
        assert!(out.contains(opt), "{opt} missing from:\n{out}");
    }
}

#[test]
fn bad_arguments_exit_2_with_the_cause() {
    let (code, _, err) = run(FIRMWARE, &["--arm-bus", "vcan0"]);
    assert_eq!(code, 2);
    assert!(err.contains("missing --base-bus"), "{err}");
    let (code, _, err) = run(FIRMWARE, &["--bogus"]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown argument \"--bogus\""), "{err}");
    let (code, _, err) = run(SERVOS, &["--arm-bus", "a", "--base-bus", "b", "--fail", "silent:Q7"]);
    assert_eq!(code, 2);
    assert!(err.contains("--fail \"silent:Q7\": bad fault"), "{err}");
    let (code, _, err) = run(SERVOS, &["--arm-bus", "a", "--base-bus", "b", "--scenario", "flying"]);
    assert_eq!(code, 2);
    assert!(err.contains("--scenario \"flying\": unknown scenario (allowed static | moved"), "{err}");
    let (code, _, err) = run(
        FIRMWARE,
        &["--arm-bus", "a", "--base-bus", "b", "--flash-dir", "f", "--trusted-key", "k", "--stale-cycles", "0"],
    );
    assert_eq!(code, 2);
    assert!(err.contains("--stale-cycles"), "{err}");
}

#[test]
fn missing_interface_or_key_exits_1_with_the_cause() {
    let dir = std::env::temp_dir().join(format!("asvm-fw-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("key.pub");
    std::fs::write(&key, [7u8; 32]).unwrap();
    let flash = dir.join("flash");
    let args = |k: &str| {
        vec![
            "--arm-bus".to_string(),
            "asvmnope0".into(),
            "--base-bus".into(),
            "asvmnope1".into(),
            "--flash-dir".into(),
            flash.to_string_lossy().into_owned(),
            "--trusted-key".into(),
            k.to_string(),
        ]
    };
    let a = args(&key.to_string_lossy());
    let (code, _, err) = run(FIRMWARE, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 1);
    assert!(err.contains("CAN interface asvmnope0"), "{err}");
    // The flash directory was created erased before the bus was opened.
    assert_eq!(std::fs::read(flash.join("meta-a.bin")).unwrap().iter().filter(|b| **b != 0xFF).count(), 0);
    let short = dir.join("short.pub");
    std::fs::write(&short, [1u8; 5]).unwrap();
    let a = args(&short.to_string_lossy());
    let (code, _, err) = run(FIRMWARE, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 1);
    assert!(err.contains("5 bytes, a public key has 32"), "{err}");
    // The PEM public key `asvm keygen` writes (that of seed [7; 32], as OpenSSL prints it) is
    // read: the program gets as far as the bus; a secret key or another PEM is refused.
    let pem = dir.join("pem.pub");
    let block = |label: &str, b64: &str| format!("-----BEGIN {label}-----\n{b64}\n-----END {label}-----\n");
    std::fs::write(&pem, block("PUBLIC KEY", "MCowBQYDK2VwAyEA6kpsY+KcUgq+9VB7Ey7F+ZVHdq6+vnuSQh7qaRRG0iw=")).unwrap();
    let a = args(&pem.to_string_lossy());
    let (code, _, err) = run(FIRMWARE, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 1);
    assert!(err.contains("CAN interface asvmnope0"), "{err}");
    // The secret key of that seed, and its public key under the X25519 algorithm's identifier.
    for (label, b64, why) in [
        ("PRIVATE KEY", "MC4CAQAwBQYDK2VwBCIEIAcHBwcHBwcHBwcHBwcHBwcHBwcHBwcHBwcHBwcHBwcH", "a secret key"),
        ("PUBLIC KEY", "MCowBQYDK2VuAyEA6kpsY+KcUgq+9VB7Ey7F+ZVHdq6+vnuSQh7qaRRG0iw=", "not an Ed25519 public key"),
    ] {
        std::fs::write(&pem, block(label, b64)).unwrap();
        let (code, _, err) = run(FIRMWARE, &a.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(code, 1);
        assert!(err.contains(why) && err.contains("pem.pub"), "{err}");
    }
    let (code, _, err) = run(SERVOS, &["--arm-bus", "asvmnope0", "--base-bus", "asvmnope1"]);
    assert_eq!(code, 1);
    assert!(err.contains("CAN interface asvmnope0"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A scratch directory of one test (nothing in it yet: the programs must not create anything
/// there before their options are checked).
fn scratch(test: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("asvm-cli-{test}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `bin` with `args` (buses that do not exist: a bus opened before the check would exit 1)
/// and asserts exit 2 with one line `PROGRAM: OPTION "VALUE": cause (allowed ...)`, and that
/// nothing was created in `dir` (no flash directory, status or trace file opened first).
fn refused(bin: &str, args: &[&str], dir: &std::path::Path, option: &str, value: &str) -> String {
    let program = if bin == FIRMWARE { "asvm-firmware" } else { "asvm-servos" };
    let (code, out, err) = run(bin, args);
    assert_eq!(code, 2, "{program} {args:?}: exit {code} (2 expected), stderr:\n{err}");
    assert!(out.is_empty(), "{out}");
    let line = err.trim_end();
    assert_eq!(line.lines().count(), 1, "one line expected:\n{err}");
    let head = format!("{program}: {option} {value:?}: ");
    assert!(line.starts_with(&head), "{program} {args:?}: expected {head:?}..., got:\n{err}");
    assert!(line.contains("allowed"), "the message says what is allowed:\n{err}");
    let left: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "{program} {args:?} created {left:?} before refusing");
    line.to_string()
}

/// The firmware's required options (buses that do not exist, a flash directory and key that are
/// not there) plus `extra`.
fn fw_args<'a>(dir: &'a std::path::Path, extra: &[&'a str]) -> Vec<String> {
    let mut a: Vec<String> = ["--arm-bus", "nosuchcan0", "--base-bus", "nosuchcan1"].map(String::from).to_vec();
    a.extend(["--flash-dir".into(), dir.join("flash").to_string_lossy().into_owned()]);
    a.extend(["--trusted-key".into(), dir.join("key.pub").to_string_lossy().into_owned()]);
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn sv_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["--arm-bus", "nosuchcan0", "--base-bus", "nosuchcan1"];
    a.extend(extra);
    a
}

fn refused_fw(dir: &std::path::Path, extra: &[&str], option: &str, value: &str) -> String {
    let a = fw_args(dir, extra);
    refused(FIRMWARE, &a.iter().map(String::as_str).collect::<Vec<_>>(), dir, option, value)
}

/// Issue #16: `--feedback-lag x` exited 1 (`No such device`): the bus was opened before the
/// option was read.
#[test]
fn firmware_feedback_lag_x_exits_2_before_any_bus() {
    let dir = scratch("fw-lag");
    let e = refused_fw(&dir, &["--feedback-lag", "x"], "--feedback-lag", "x");
    assert!(e.contains("not an integer (allowed 0..=127)"), "{e}");
    let e = refused_fw(&dir, &["--feedback-lag", "128"], "--feedback-lag", "128");
    assert!(e.contains("out of range (allowed 0..=127)"), "{e}");
    refused_fw(&dir, &["--feedback-lag", "-1"], "--feedback-lag", "-1");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue #16: `--watchdog-ms 0` exited 1: checked only after the buses were opened.
#[test]
fn servos_watchdog_ms_0_exits_2_before_any_bus() {
    let dir = scratch("sv-wd0");
    let e = refused(SERVOS, &sv_args(&["--watchdog-ms", "0"]), &dir, "--watchdog-ms", "0");
    assert!(e.contains("out of range (allowed 1..=18446744073709551 ms)"), "{e}");
    refused(SERVOS, &sv_args(&["--watchdog-ms", "5ms"]), &dir, "--watchdog-ms", "5ms");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue #16: `--event-ms nan` was never checked.
#[test]
fn servos_event_ms_nan_exits_2() {
    let dir = scratch("sv-event");
    for bad in ["nan", "inf", "-inf", "-1", "1e300", "soon"] {
        refused(SERVOS, &sv_args(&["--event-ms", bad]), &dir, "--event-ms", bad);
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue #16: millisecond options ×1000 wrapped in release builds. 18446744073709552 ms is the
/// first value whose µs overflow a u64.
#[test]
fn ms_options_whose_micros_overflow_u64_exit_2() {
    let dir = scratch("ms-overflow");
    let first_over = (u64::MAX / 1000 + 1).to_string();
    let max = u64::MAX.to_string();
    for value in [first_over.as_str(), max.as_str()] {
        for option in ["--pose-timeout-ms", "--heartbeat-consumer-ms"] {
            let e = refused_fw(&dir, &[option, value], option, value);
            assert!(e.contains("overflows a u64 (allowed 1..=18446744073709551 ms)"), "{e}");
        }
        for option in ["--watchdog-ms", "--heartbeat-consumer-ms"] {
            let e = refused(SERVOS, &sv_args(&[option, value]), &dir, option, value);
            assert!(e.contains("overflows a u64 (allowed 1..=18446744073709551 ms)"), "{e}");
        }
    }
    // Beyond u64 itself, and zero.
    refused_fw(&dir, &["--pose-timeout-ms", "99999999999999999999"], "--pose-timeout-ms", "99999999999999999999");
    refused_fw(&dir, &["--heartbeat-consumer-ms", "0"], "--heartbeat-consumer-ms", "0");
    refused(SERVOS, &sv_args(&["--heartbeat-consumer-ms", "0"]), &dir, "--heartbeat-consumer-ms", "0");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue #16: `--duration` must refuse what a seconds → Duration conversion would panic on.
#[test]
fn duration_out_of_range_exits_2() {
    let dir = scratch("duration");
    for bad in ["1e20", "nan", "-1", "inf", "0", "-0", "1e-300", "18446744073710", "ten"] {
        let e = refused_fw(&dir, &["--duration", bad], "--duration", bad);
        assert!(e.contains("(allowed 0 < S <= 18446744073709 s)"), "{e}");
        let e = refused(SERVOS, &sv_args(&["--duration", bad]), &dir, "--duration", bad);
        assert!(e.contains("(allowed 0 < S <= 18446744073709 s)"), "{e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Every other option of both programs (their HELP): type, range, conflicts, each refused
/// before any bus or file is opened.
#[test]
fn every_other_option_is_checked_before_any_bus() {
    let dir = scratch("others");
    let status = dir.join("status.json").to_string_lossy().into_owned();
    let key = dir.join("key.pub").to_string_lossy().into_owned();
    let flash_meta = dir.join("flash").join("meta-a.bin").to_string_lossy().into_owned();
    let key_tmp_status = dir.join("key.json").to_string_lossy().into_owned();
    refused_fw(&dir, &["--stale-cycles", "256"], "--stale-cycles", "256");
    refused_fw(&dir, &["--stale-cycles", "0"], "--stale-cycles", "0");
    refused_fw(&dir, &["--late-us", "-1"], "--late-us", "-1");
    refused_fw(&dir, &["--late-us", "0.5"], "--late-us", "0.5");
    refused_fw(&dir, &["--status", ""], "--status", "");
    refused_fw(&dir, &["--late-us", "5", "--late-us", "6"], "--late-us", "6");
    refused_fw(&dir, &["--status", &status, "--trace", &status], "--trace", &status);
    refused_fw(&dir, &["--trace", &key], "--trace", &key);
    refused_fw(&dir, &["--trace", &flash_meta], "--trace", &flash_meta);
    // The status file's temporaries are fresh hidden names (`asvm_core::fs::atomic_tmp`), not
    // `key.tmp` beside `key.json` as they once were: that key is no collision, the checks pass
    // and the program gets as far as reading the (missing) key, exit 1.
    let key_tmp = dir.join("key.tmp").to_string_lossy().into_owned();
    let a = fw_args(&dir, &["--status", &key_tmp_status]);
    let mut a: Vec<&str> = a.iter().map(String::as_str).collect();
    a[7] = &key_tmp;
    let (code, _, err) = run(FIRMWARE, &a);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("key.tmp"), "{err}");
    let e =
        refused(FIRMWARE, &["--arm-bus", "nosuchcan0", "--base-bus", "nosuchcan0"], &dir, "--base-bus", "nosuchcan0");
    assert!(e.contains("same interface as --arm-bus"), "{e}");
    refused(FIRMWARE, &["--arm-bus", "a-name-too-long0", "--base-bus", "b"], &dir, "--arm-bus", "a-name-too-long0");
    refused(FIRMWARE, &["--arm-bus", "a", "--base-bus", "../b"], &dir, "--base-bus", "../b");

    refused(SERVOS, &sv_args(&["--seed", "x"]), &dir, "--seed", "x");
    refused(SERVOS, &sv_args(&["--seed", "18446744073709551616"]), &dir, "--seed", "18446744073709551616");
    refused(SERVOS, &sv_args(&["--scenario", "flying"]), &dir, "--scenario", "flying");
    for bad in ["garbage:0", "silent:Q7", "silent:A1@x", "silent:A1@18446744073709552", "stuck-seq:"] {
        refused(SERVOS, &sv_args(&["--fail", bad]), &dir, "--fail", bad);
    }
    refused(SERVOS, &sv_args(&["--status", &status, "--trace", &status]), &dir, "--trace", &status);
    refused(SERVOS, &sv_args(&["--trace", ""]), &dir, "--trace", "");
    refused(SERVOS, &sv_args(&["--seed", "1", "--seed", "2"]), &dir, "--seed", "2");
    refused(SERVOS, &["--arm-bus", "vcan0", "--base-bus", "vcan0"], &dir, "--base-bus", "vcan0");
    refused(SERVOS, &["--arm-bus", "vcan 0", "--base-bus", "vcan1"], &dir, "--arm-bus", "vcan 0");
    // A value that is itself an option is a missing value, not a file named `--trace`.
    let (code, _, err) = run(SERVOS, &sv_args(&["--status", "--trace", "t"]));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--status needs a value"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The valid extremes pass the checks: the programs get as far as the bus (exit 1).
#[test]
fn valid_extremes_get_to_the_bus() {
    let dir = scratch("extremes");
    let max_ms = (u64::MAX / 1000).to_string();
    let a = fw_args(&dir, &[]);
    std::fs::write(dir.join("key.pub"), [7u8; 32]).unwrap();
    let mut a: Vec<&str> = a.iter().map(String::as_str).collect();
    a.extend([
        "--feedback-lag",
        "127",
        "--stale-cycles",
        "255",
        "--late-us",
        "0",
        "--pose-timeout-ms",
        &max_ms,
        "--heartbeat-consumer-ms",
        "1",
        "--duration",
        "18446744073709",
    ]);
    let (code, _, err) = run(FIRMWARE, &a);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("CAN interface nosuchcan0"), "{err}");
    let (code, _, err) = run(
        SERVOS,
        &sv_args(&["--watchdog-ms", &max_ms, "--heartbeat-consumer-ms", "1", "--event-ms", "0", "--duration", "1e-3"]),
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("CAN interface nosuchcan0"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

//! The two Linux programs' command lines: help, argument errors (exit 2) and a missing CAN
//! interface (exit 1), each with a one-line message naming the cause. They run for real on vcan
//! in the HIL suite (`hil/tests/test_programs.py`).
#![cfg(feature = "std")]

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
    assert!(err.contains("bad fault \"silent:Q7\""), "{err}");
    let (code, _, err) = run(SERVOS, &["--arm-bus", "a", "--base-bus", "b", "--scenario", "flying"]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown scenario \"flying\""), "{err}");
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
    let (code, _, err) = run(SERVOS, &["--arm-bus", "asvmnope0", "--base-bus", "asvmnope1"]);
    assert_eq!(code, 1);
    assert!(err.contains("CAN interface asvmnope0"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

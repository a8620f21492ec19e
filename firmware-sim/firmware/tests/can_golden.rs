//! Golden frames: exact bytes written by hand for every message type, checked against the encoder
//! and the decoder, and against `docs/can-golden.json` (which the Python harness decodes with
//! cantools from `docs/asvm.dbc`).
//!
//! To rewrite the JSON after changing a case here: `UPDATE_GOLDEN=1 cargo test -p firmware-sim
//! --test can_golden`. The bytes in the JSON always come from the hand-written arrays below, the
//! physical values from the decoder; the Python test checks those against the DBC independently.

use std::fmt::Write as _;
use std::path::PathBuf;

use asvm_firmware::can::cia402::{DriveCommand, DriveState, StatusWord};
use asvm_firmware::can::codes::{ErrorRegister, FaultCode, NmtCommand, NmtState};
use asvm_firmware::can::msg::command::{AxisCommand, CommandRepr};
use asvm_firmware::can::msg::emcy::EmcyRepr;
use asvm_firmware::can::msg::estop::{EStopAction, EStopRepr};
use asvm_firmware::can::msg::feedback::FeedbackRepr;
use asvm_firmware::can::msg::flash::{
    FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashPhase, FlashReason, FlashStatusRepr, Slot,
};
use asvm_firmware::can::msg::heartbeat::HeartbeatRepr;
use asvm_firmware::can::msg::nmt::NmtRepr;
use asvm_firmware::can::msg::pose::ObjectPoseRepr;
use asvm_firmware::can::units::{CmdVelocity, Effort, FbVelocity, Position};
use asvm_firmware::can::{decode, encode, ids, Joint, Message, Node};

struct Case {
    name: &'static str,
    msg: Message,
    id: u16,
    bytes: Vec<u8>,
}

fn axis(v: f64, c: DriveCommand) -> AxisCommand {
    AxisCommand { velocity: CmdVelocity::from_si(v).unwrap(), control: c.controlword() }
}

fn sw(state: DriveState, flags: u16) -> StatusWord {
    StatusWord::new(state, flags)
}

/// Every golden case: message, identifier and bytes (all written by hand).
fn cases() -> Vec<Case> {
    use DriveCommand::*;
    let mut v = Vec::new();
    let mut add = |name, msg: Message, id, bytes: &[u8]| v.push(Case { name, msg, id, bytes: bytes.to_vec() });

    add("estop_engage", EStopRepr::new(EStopAction::Engage, ids::SAFETY_NODE).unwrap().into(), 0x000, &[0x01, 0x7F]);
    add(
        "estop_release",
        EStopRepr::new(EStopAction::Release, ids::CONTROLLER_NODE).unwrap().into(),
        0x000,
        &[0x02, 0x01],
    );
    add("nmt_start_all", NmtRepr { command: NmtCommand::Start, target: None }.into(), 0x001, &[0x01, 0x00]);
    add(
        "nmt_fault_reset_controller",
        NmtRepr { command: NmtCommand::FaultReset, target: Some(Node::Controller) }.into(),
        0x001,
        &[0x90, 0x01],
    );
    add(
        "arm_command",
        CommandRepr::<7> {
            seq: 0x1234,
            axes: [
                axis(1.5, EnableOperation),
                axis(-1.5, EnableOperation),
                axis(0.0001, SwitchOn),
                axis(-0.0001, Shutdown),
                axis(3.2767, QuickStop),
                axis(-3.2767, DisableVoltage),
                axis(0.0, EnableOperation),
            ],
        }
        .into(),
        0x010,
        &[
            0x34, 0x12, // Seq
            0x98, 0x3A, // A1 15000
            0x68, 0xC5, // A2 -15000
            0x01, 0x00, // A3 1
            0xFF, 0xFF, // A4 -1
            0xFF, 0x7F, // A5 32767
            0x01, 0x80, // A6 -32767
            0x00, 0x00, // A7 0
            0xFF, // A1 F | A2 F
            0x67, // A3 7 | A4 6
            0x02, // A5 2 | A6 0
            0x0F, // A7 F | reserved
        ],
    );
    add(
        "base_command",
        CommandRepr::<3> {
            seq: 0xFFFF,
            axes: [axis(0.25, EnableOperation), axis(-0.5, EnableOperation), axis(0.5, EnableOperation)],
        }
        .into(),
        0x011,
        &[
            0xFF, 0xFF, // Seq
            0xC4, 0x09, // X 2500
            0x78, 0xEC, // Y -5000
            0x88, 0x13, // Yaw 5000
            0xFF, 0x0F, // X F | Y F, Yaw F | reserved
            0x00, 0x00, // padding to 12
        ],
    );
    add(
        "feedback_a3",
        FeedbackRepr {
            joint: Joint::A3,
            position: Position::from_si(1.234567).unwrap(),
            velocity: FbVelocity::from_si(-0.5).unwrap(),
            effort: Effort::from_si(12.34).unwrap(),
            status: sw(
                DriveState::OperationEnabled,
                StatusWord::VOLTAGE_ENABLED | StatusWord::REMOTE | StatusWord::TARGET_REACHED,
            ),
            cmd_seq: 0x34,
            fault: FaultCode::None,
        }
        .into(),
        0x193,
        &[
            0x87, 0xD6, 0x12, 0x00, // 1234567
            0x3C, 0xF6, // -2500
            0x69, 0x02, // 617
            0x37, 0x06, // 0x0637
            0x34, 0x00,
        ],
    );
    add(
        "feedback_x_fault",
        FeedbackRepr {
            joint: Joint::X,
            position: Position::from_si(-2.5).unwrap(),
            velocity: FbVelocity::ZERO,
            effort: Effort::from_si(-100.0).unwrap(),
            status: sw(
                DriveState::Fault,
                StatusWord::VOLTAGE_ENABLED | StatusWord::REMOTE | StatusWord::WATCHDOG_TRIPPED,
            ),
            cmd_seq: 0xFF,
            fault: FaultCode::CommandTimeout,
        }
        .into(),
        0x1A1,
        &[
            0x60, 0xDA, 0xD9, 0xFF, // -2500000
            0x00, 0x00, // 0
            0x78, 0xEC, // -5000
            0x18, 0x82, // 0x8218
            0xFF, 0x0D, // CmdSeq, Fault 13
        ],
    );
    add(
        "emcy_a7_command_timeout",
        EmcyRepr {
            node: Node::Drive(Joint::A7),
            fault: FaultCode::CommandTimeout,
            error_register: FaultCode::CommandTimeout.error_register(),
            counter: 3,
            detail: 0x1234,
        }
        .into(),
        0x097,
        &[0x50, 0x82, 0x11, 0x03, 0x34, 0x12, 0x00, 0x00],
    );
    add(
        "emcy_controller_feedback_stale",
        EmcyRepr {
            node: Node::Controller,
            fault: FaultCode::FeedbackStale,
            error_register: FaultCode::FeedbackStale.error_register(),
            counter: 0,
            detail: (1 << Joint::A2.index()) | (1 << Joint::Yaw.index()),
        }
        .into(),
        0x081,
        &[0x01, 0xFF, 0x81, 0x00, 0x02, 0x02, 0x00, 0x00],
    );
    add(
        "emcy_yaw_error_reset",
        EmcyRepr {
            node: Node::Drive(Joint::Yaw),
            fault: FaultCode::None,
            error_register: ErrorRegister::EMPTY,
            counter: 4,
            detail: 0,
        }
        .into(),
        0x0A3,
        &[0x00, 0x00, 0x00, 0x04, 0x00, 0x00, 0x00, 0x00],
    );
    add(
        "heartbeat_controller",
        HeartbeatRepr {
            node: Node::Controller,
            state: NmtState::Operational,
            counter: 0x2A,
            error_register: ErrorRegister::EMPTY,
        }
        .into(),
        0x701,
        &[0x05, 0x2A, 0x00],
    );
    add(
        "heartbeat_y_preop",
        HeartbeatRepr {
            node: Node::Drive(Joint::Y),
            state: NmtState::PreOperational,
            counter: 7,
            error_register: ErrorRegister::from_bits(0x11).unwrap(),
        }
        .into(),
        0x722,
        &[0x7F, 0x07, 0x11],
    );
    let h = core::f64::consts::FRAC_1_SQRT_2;
    add(
        "object_pose",
        ObjectPoseRepr::new(0x0102, [1.5, -0.25, 0.8], [h, 0.0, 0.0, h]).unwrap().into(),
        0x200,
        &[
            0x02, 0x01, // Seq
            0x01, 0x00, // Valid, reserved
            0x60, 0xE3, 0x16, 0x00, // X 1500000
            0x70, 0x2F, 0xFC, 0xFF, // Y -250000
            0x00, 0x35, 0x0C, 0x00, // Z 800000
            0x82, 0x5A, // Qw 23170
            0x00, 0x00, // Qx
            0x00, 0x00, // Qy
            0x82, 0x5A, // Qz 23170
        ],
    );
    add("object_pose_lost", ObjectPoseRepr::lost(7).into(), 0x200, &{
        let mut b = [0u8; 24];
        b[0] = 0x07;
        b
    });
    add(
        "flash_begin",
        FlashBeginRepr { image_size: 10_000, image_crc: 0xDEAD_BEEF, slot: None, resume: false, format_version: 1 }
            .into(),
        0x7C1,
        &[0x10, 0x27, 0x00, 0x00, 0xEF, 0xBE, 0xAD, 0xDE, 0x00, 0x00, 0x01, 0x00],
    );
    add(
        "flash_begin_resume_slot_b",
        FlashBeginRepr { image_size: 61, image_crc: 0x1234_5678, slot: Some(Slot::B), resume: true, format_version: 2 }
            .into(),
        0x7C1,
        &[0x3D, 0x00, 0x00, 0x00, 0x78, 0x56, 0x34, 0x12, 0x02, 0x01, 0x02, 0x00],
    );
    let payload: Vec<u8> = (0u8..61).collect();
    add("flash_data", FlashDataRepr::new(5, &payload).unwrap().into(), 0x7C3, &{
        let mut b = vec![0x05, 0x00, 0x3D];
        b.extend(0u8..=0x3C);
        b
    });
    add("flash_data_last", FlashDataRepr::new(0x0100, &[0xAA, 0xBB, 0xCC]).unwrap().into(), 0x7C3, &{
        let mut b = vec![0x00, 0x01, 0x03, 0xAA, 0xBB, 0xCC];
        b.resize(64, 0);
        b
    });
    add(
        "flash_end_activate",
        FlashEndRepr { segment_count: 164, image_crc: 0xDEAD_BEEF, action: FlashAction::VerifyAndActivate }.into(),
        0x7C2,
        &[0xA4, 0x00, 0xEF, 0xBE, 0xAD, 0xDE, 0x01, 0x00],
    );
    add(
        "flash_status_bad_crc",
        FlashStatusRepr {
            reason: FlashReason::BadCrc,
            phase: FlashPhase::Idle,
            next_seq: 164,
            active_slot: Some(Slot::A),
        }
        .into(),
        0x7C0,
        &[0x02, 0x00, 0xA4, 0x00, 0x01],
    );
    add(
        "flash_status_receiving",
        FlashStatusRepr {
            reason: FlashReason::Ok,
            phase: FlashPhase::Receiving,
            next_seq: 6,
            active_slot: Some(Slot::B),
        }
        .into(),
        0x7C0,
        &[0x00, 0x01, 0x06, 0x00, 0x02],
    );
    v
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

fn signals(msg: &Message) -> Vec<(&'static str, f64)> {
    let mut out = Vec::new();
    msg.visit_signals(&mut |name, value| out.push((name, value)));
    out
}

fn json_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/can-golden.json")
}

#[test]
fn every_message_kind_has_a_golden_case() {
    let kinds: std::collections::HashSet<_> = cases().iter().map(|c| std::mem::discriminant(&c.msg)).collect();
    assert_eq!(kinds.len(), 12, "one golden case per Message variant at least");
}

#[test]
fn encoder_produces_the_golden_bytes() {
    for c in cases() {
        let f = encode(&c.msg);
        assert_eq!(f.id(), c.id, "{}: id", c.name);
        assert_eq!(hex(f.data()), hex(&c.bytes), "{}: bytes", c.name);
        assert!(f.is_fd() && f.is_brs(), "{}: sent as CAN FD with BRS", c.name);
        assert_eq!(c.msg.len(), c.bytes.len(), "{}: len", c.name);
    }
}

#[test]
fn decoder_reads_the_golden_bytes() {
    for c in cases() {
        assert_eq!(decode(c.id, &c.bytes), Ok(c.msg), "{}", c.name);
    }
}

#[test]
fn golden_json_matches_the_cases() {
    let path = json_path();
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, render_json(&cases())).unwrap();
    }
    let text = std::fs::read_to_string(&path).expect("docs/can-golden.json");
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let list = json["cases"].as_array().expect("cases array");
    let cases = cases();
    assert_eq!(list.len(), cases.len(), "number of cases");
    for (j, c) in list.iter().zip(&cases) {
        assert_eq!(j["name"], c.name);
        assert_eq!(j["message"], c.msg.name(), "{}", c.name);
        assert_eq!(j["id"].as_u64(), Some(u64::from(c.id)), "{}", c.name);
        let data_hex = j["data_hex"].as_str().unwrap();
        assert_eq!(data_hex, hex(&c.bytes), "{}: JSON bytes vs hand-written", c.name);
        assert_eq!(data_hex, hex(encode(&c.msg).data()), "{}: JSON bytes vs encoder", c.name);
        let sig = j["signals"].as_object().unwrap();
        let expected = signals(&c.msg);
        assert_eq!(sig.len(), expected.len(), "{}: signal count", c.name);
        for (name, value) in expected {
            let got = sig[name].as_f64().unwrap_or_else(|| panic!("{}: {name}", c.name));
            assert!(
                (got - value).abs() <= 1e-12 * value.abs().max(1.0),
                "{}: {name} = {got}, decoder says {value}",
                c.name
            );
        }
    }
}

fn render_json(cases: &[Case]) -> String {
    let mut s = String::new();
    s.push_str("{\n  \"about\": \"Golden CAN frames of docs/asvm.dbc. Written by `UPDATE_GOLDEN=1 cargo test -p asvm-firmware --test can_golden` from the hand-written bytes in firmware-sim/firmware/tests/can_golden.rs; checked by that test (Rust encoder and decoder) and by hil/tests/test_dbc_golden.py (cantools). id is decimal; signals are physical values (raw * factor).\",\n");
    s.push_str("  \"cases\": [\n");
    for (i, c) in cases.iter().enumerate() {
        let _ = write!(
            s,
            "    {{\n      \"name\": \"{}\",\n      \"message\": \"{}\",\n      \"id\": {},\n      \"data_hex\": \"{}\",\n      \"signals\": {{",
            c.name,
            c.msg.name(),
            c.id,
            hex(&c.bytes)
        );
        let sig = signals(&c.msg);
        for (k, (name, value)) in sig.iter().enumerate() {
            let sep = if k + 1 < sig.len() { "," } else { "" };
            let _ = write!(s, "\n        \"{name}\": {}{sep}", serde_json::Number::from_f64(*value).unwrap());
        }
        let sep = if i + 1 < cases.len() { "," } else { "" };
        let _ = write!(s, "\n      }}\n    }}{sep}\n");
    }
    s.push_str("  ]\n}\n");
    s
}

//! Decoder refusals (wrong id, wrong length, out-of-range values, reserved bits), round trips of
//! random valid messages, and property tests that decoding never panics and that every accepted
//! frame re-encodes to the same bytes.

use embedded_can::Frame as _;
use proptest::prelude::*;

use asvm_firmware::can::cia402::{ControlWord, DriveState, StatusWord};
use asvm_firmware::can::codes::{ErrorRegister, FaultCode, NmtCommand, NmtState};
use asvm_firmware::can::msg::command::{AxisCommand, CommandRepr};
use asvm_firmware::can::msg::emcy::EmcyRepr;
use asvm_firmware::can::msg::estop::{EStopAction, EStopRepr};
use asvm_firmware::can::msg::feedback::{FeedbackFrame, FeedbackRepr};
use asvm_firmware::can::msg::flash::{
    FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashPhase, FlashReason, FlashStatusRepr, Slot,
    MAX_IMAGE_SIZE,
};
use asvm_firmware::can::msg::heartbeat::HeartbeatRepr;
use asvm_firmware::can::msg::nmt::NmtRepr;
use asvm_firmware::can::msg::pose::ObjectPoseRepr;
use asvm_firmware::can::msg::MessageRepr;
use asvm_firmware::can::units::{CmdVelocity, Effort, FbVelocity, PoseCoord, Position};
use asvm_firmware::can::{decode, encode, ids, CanFrame, DecodeError, Joint, Message, Node};

// ------------------------------------------------------------------------------------------
// A valid frame of each kind to mutate (bytes from the golden cases).

const FEEDBACK_A3: [u8; 12] = [0x87, 0xD6, 0x12, 0x00, 0x3C, 0xF6, 0x69, 0x02, 0x37, 0x06, 0x34, 0x00];
const ARM_CMD: [u8; 20] = [
    0x34, 0x12, 0x98, 0x3A, 0x68, 0xC5, 0x01, 0x00, 0xFF, 0xFF, 0xFF, 0x7F, 0x01, 0x80, 0x00, 0x00, 0xFF, 0x67, 0x02,
    0x0F,
];
const BASE_CMD: [u8; 12] = [0xFF, 0xFF, 0xC4, 0x09, 0x78, 0xEC, 0x88, 0x13, 0xFF, 0x0F, 0x00, 0x00];
const POSE: [u8; 24] = [
    0x02, 0x01, 0x01, 0x00, 0x60, 0xE3, 0x16, 0x00, 0x70, 0x2F, 0xFC, 0xFF, 0x00, 0x35, 0x0C, 0x00, 0x82, 0x5A, 0x00,
    0x00, 0x00, 0x00, 0x82, 0x5A,
];
const EMCY: [u8; 8] = [0x50, 0x82, 0x11, 0x03, 0x34, 0x12, 0x00, 0x00];
const BEGIN: [u8; 12] = [0x10, 0x27, 0x00, 0x00, 0xEF, 0xBE, 0xAD, 0xDE, 0x00, 0x00, 0x01, 0x00];
const END: [u8; 8] = [0xA4, 0x00, 0xEF, 0xBE, 0xAD, 0xDE, 0x01, 0x00];
const STATUS: [u8; 5] = [0x02, 0x00, 0xA4, 0x00, 0x01];

fn with(base: &[u8], at: usize, value: u8) -> Vec<u8> {
    let mut v = base.to_vec();
    v[at] = value;
    v
}

fn out_of_range(id: u16, data: &[u8]) -> &'static str {
    match decode(id, data) {
        Err(DecodeError::OutOfRange { id: got, signal }) => {
            assert_eq!(got, id);
            signal
        }
        other => panic!("0x{id:03X} {data:02X?}: expected OutOfRange, got {other:?}"),
    }
}

fn reserved(id: u16, data: &[u8]) {
    assert_eq!(decode(id, data), Err(DecodeError::Reserved { id }), "0x{id:03X} {data:02X?}");
}

#[test]
fn unknown_identifiers_are_refused() {
    for id in [
        0x002, 0x012, 0x080, 0x082, 0x098, 0x180, 0x198, 0x1A4, 0x201, 0x700, 0x731, 0x7BF, 0x7C4, 0x7FF, 0x800, 0xFFFF,
    ] {
        assert_eq!(decode(id, &[0; 8]), Err(DecodeError::UnknownId { id }), "0x{id:03X}");
    }
}

#[test]
fn message_parsers_refuse_other_identifiers() {
    assert_eq!(FeedbackRepr::decode(0x010, &FEEDBACK_A3), Err(DecodeError::WrongId { id: 0x010 }));
    assert_eq!(CommandRepr::<7>::decode(0x011, &ARM_CMD), Err(DecodeError::WrongId { id: 0x011 }));
    assert_eq!(CommandRepr::<3>::decode(0x010, &BASE_CMD), Err(DecodeError::WrongId { id: 0x010 }));
    assert_eq!(EmcyRepr::decode(0x197, &EMCY), Err(DecodeError::WrongId { id: 0x197 }));
    assert_eq!(HeartbeatRepr::decode(0x097, &[5, 0, 0]), Err(DecodeError::WrongId { id: 0x097 }));
    assert_eq!(EStopRepr::decode(0x001, &[1, 1]), Err(DecodeError::WrongId { id: 0x001 }));
    assert_eq!(NmtRepr::decode(0x000, &[1, 0]), Err(DecodeError::WrongId { id: 0x000 }));
    assert_eq!(ObjectPoseRepr::decode(0x201, &POSE), Err(DecodeError::WrongId { id: 0x201 }));
    assert_eq!(FlashBeginRepr::decode(0x7C2, &BEGIN), Err(DecodeError::WrongId { id: 0x7C2 }));
    assert_eq!(FlashEndRepr::decode(0x7C1, &END), Err(DecodeError::WrongId { id: 0x7C1 }));
    assert_eq!(FlashStatusRepr::decode(0x7C3, &STATUS), Err(DecodeError::WrongId { id: 0x7C3 }));
    assert_eq!(FlashDataRepr::decode(0x7C0, &[0; 64]), Err(DecodeError::WrongId { id: 0x7C0 }));
}

#[test]
fn wrong_lengths_are_refused() {
    let cases: [(u16, usize); 12] = [
        (ids::ESTOP, 2),
        (ids::NMT, 2),
        (ids::ARM_COMMAND, 20),
        (ids::BASE_COMMAND, 12),
        (0x097, 8),
        (0x193, 12),
        (ids::OBJECT_POSE, 24),
        (0x701, 3),
        (ids::FLASH_BEGIN, 12),
        (ids::FLASH_DATA, 64),
        (ids::FLASH_END, 8),
        (ids::FLASH_STATUS, 5),
    ];
    for (id, len) in cases {
        for actual in [0, len - 1, len + 1, 64, 65] {
            if actual == len {
                continue;
            }
            assert_eq!(
                decode(id, &vec![0; actual]),
                Err(DecodeError::Length { id, expected: len, actual }),
                "0x{id:03X} with {actual} bytes"
            );
        }
    }
}

#[test]
fn out_of_range_values_are_refused_with_the_signal_name() {
    // cyclic command: the reserved raw -32768
    assert_eq!(
        out_of_range(0x010, &{
            let mut v = ARM_CMD.to_vec();
            v[2] = 0x00;
            v[3] = 0x80;
            v
        }),
        "A1_Velocity"
    );
    assert_eq!(
        out_of_range(0x011, &{
            let mut v = BASE_CMD.to_vec();
            v[6] = 0x00;
            v[7] = 0x80;
            v
        }),
        "Yaw_Velocity"
    );
    // feedback
    assert_eq!(out_of_range(0x193, &with(&with(&with(&with(&FEEDBACK_A3, 0, 0), 1, 0), 2, 0), 3, 0x80)), "Position");
    assert_eq!(out_of_range(0x193, &with(&with(&FEEDBACK_A3, 4, 0), 5, 0x80)), "Velocity");
    assert_eq!(out_of_range(0x193, &with(&with(&FEEDBACK_A3, 6, 0), 7, 0x80)), "Effort");
    assert_eq!(out_of_range(0x193, &with(&with(&FEEDBACK_A3, 8, 0x01), 9, 0x00)), "Statusword");
    assert_eq!(out_of_range(0x193, &with(&FEEDBACK_A3, 11, 22)), "Fault");
    // EMCY, heartbeat
    assert_eq!(out_of_range(0x097, &with(&with(&EMCY, 0, 0x34), 1, 0x12)), "ErrorCode");
    assert_eq!(out_of_range(0x097, &with(&EMCY, 2, 0x40)), "ErrorRegister");
    assert_eq!(out_of_range(0x701, &[0x03, 0, 0]), "State");
    assert_eq!(out_of_range(0x701, &[0x05, 0, 0x41]), "ErrorRegister");
    // E-stop, NMT
    assert_eq!(out_of_range(0x000, &[0, 1]), "Action");
    assert_eq!(out_of_range(0x000, &[1, 0]), "Source");
    assert_eq!(out_of_range(0x000, &[1, 0x80]), "Source");
    assert_eq!(out_of_range(0x001, &[0x03, 0]), "Command");
    assert_eq!(out_of_range(0x001, &[0x01, 0x18]), "Target");
    // object pose: quaternion far from unit length while valid; reserved raw value
    assert_eq!(out_of_range(0x200, &with(&with(&POSE, 16, 0), 17, 0x10)), "Qw,Qx,Qy,Qz");
    assert_eq!(out_of_range(0x200, &with(&with(&POSE, 18, 0x00), 19, 0x80)), "Qx");
    assert_eq!(out_of_range(0x200, &with(&with(&with(&with(&POSE, 4, 0), 5, 0), 6, 0), 7, 0x80)), "X");
    // a lost pose may carry any quaternion
    assert!(decode(0x200, &with(&with(&with(&POSE, 2, 0), 16, 0), 17, 0x10)).is_ok());
    // flash
    assert_eq!(out_of_range(0x7C1, &with(&with(&BEGIN, 0, 0), 1, 0)), "ImageSize");
    let too_big = (MAX_IMAGE_SIZE + 1).to_le_bytes();
    assert_eq!(
        out_of_range(0x7C1, &{
            let mut v = BEGIN.to_vec();
            v[..4].copy_from_slice(&too_big);
            v
        }),
        "ImageSize"
    );
    assert_eq!(out_of_range(0x7C1, &with(&BEGIN, 8, 3)), "Slot");
    assert_eq!(out_of_range(0x7C1, &with(&BEGIN, 10, 0)), "FormatVersion");
    assert_eq!(out_of_range(0x7C3, &[0; 64]), "Len");
    assert_eq!(out_of_range(0x7C3, &with(&[0; 64], 2, 62)), "Len");
    assert_eq!(out_of_range(0x7C2, &with(&END, 6, 3)), "Action");
    assert_eq!(out_of_range(0x7C0, &with(&STATUS, 0, 16)), "Reason");
    assert_eq!(out_of_range(0x7C0, &with(&STATUS, 1, 5)), "Phase");
    assert_eq!(out_of_range(0x7C0, &with(&STATUS, 4, 3)), "ActiveSlot");
}

#[test]
fn reserved_bits_must_be_zero() {
    reserved(0x010, &with(&ARM_CMD, 19, 0x1F)); // high nibble after A7_Control
    reserved(0x011, &with(&BASE_CMD, 9, 0x1F)); // high nibble after Yaw_Control
    reserved(0x011, &with(&BASE_CMD, 11, 0x01)); // padding byte
    reserved(0x200, &with(&POSE, 2, 0x03)); // flag bit 1
    reserved(0x200, &with(&POSE, 3, 0x01)); // reserved byte
    reserved(0x7C1, &with(&BEGIN, 9, 0x02)); // flag bit 1
    reserved(0x7C2, &with(&END, 7, 0x01));
    reserved(0x7C3, &with(&with(&[0; 64], 2, 3), 7, 0x01)); // payload byte past Len
}

#[test]
fn views_never_panic_on_short_buffers() {
    let short = [0x11u8, 0x22];
    let f = FeedbackFrame::new_unchecked(&short[..]);
    assert_eq!(f.position(), 0x2211);
    assert_eq!(f.fault(), 0);
    assert!(FeedbackFrame::new_checked(&short[..]).is_err());
    let mut buf = [0u8; 3];
    let mut f = FeedbackFrame::new_unchecked(&mut buf[..]);
    f.set_position(-1);
    f.set_fault(9);
    assert_eq!(buf, [0xFF, 0xFF, 0xFF]);
    // a Message encoded into a too-short buffer reports it instead of panicking
    let msg = decode(0x193, &FEEDBACK_A3).unwrap();
    assert_eq!(msg.encode_into(&mut [0u8; 4]), None);
    assert_eq!(msg.encode_into(&mut [0u8; 64]), Some(12));
}

#[test]
fn frame_type_implements_embedded_can() {
    let id = embedded_can::StandardId::new(0x193).unwrap();
    let classic = CanFrame::new(id, &[1, 2, 3]).unwrap();
    assert!(!classic.is_fd() && classic.is_standard() && classic.is_data_frame());
    assert_eq!(classic.dlc(), 3);
    let fd = CanFrame::new(id, &FEEDBACK_A3).unwrap();
    assert!(fd.is_fd() && fd.is_brs());
    assert_eq!(embedded_can::Frame::id(&fd), embedded_can::Id::Standard(id));
    assert_eq!(embedded_can::Frame::data(&fd), &FEEDBACK_A3);
    assert!(CanFrame::new(embedded_can::ExtendedId::new(0x193).unwrap(), &[]).is_none());
    assert!(CanFrame::new_remote(id, 0).is_none());
    // decode_frame accepts the FD frame
    assert!(asvm_firmware::can::decode_frame(&fd).is_ok());
}

// ------------------------------------------------------------------------------------------
// Random valid messages.

fn cmd_velocity() -> impl Strategy<Value = CmdVelocity> {
    (-32767i16..=32767).prop_map(|r| CmdVelocity::from_raw(r).unwrap())
}
fn axis() -> impl Strategy<Value = AxisCommand> {
    (cmd_velocity(), 0u8..16)
        .prop_map(|(velocity, c)| AxisCommand { velocity, control: ControlWord::from_bits(c).unwrap() })
}
fn state() -> impl Strategy<Value = DriveState> {
    prop::sample::select(vec![
        DriveState::NotReadyToSwitchOn,
        DriveState::SwitchOnDisabled,
        DriveState::ReadyToSwitchOn,
        DriveState::SwitchedOn,
        DriveState::OperationEnabled,
        DriveState::QuickStopActive,
        DriveState::FaultReactionActive,
        DriveState::Fault,
    ])
}
fn fault() -> impl Strategy<Value = FaultCode> {
    prop::sample::select(FaultCode::ALL.to_vec())
}
fn node() -> impl Strategy<Value = Node> {
    prop::sample::select(Node::ALL.to_vec())
}
fn error_register() -> impl Strategy<Value = ErrorRegister> {
    any::<u8>().prop_map(|b| ErrorRegister::from_bits(b & !0x40).unwrap())
}
fn slot() -> impl Strategy<Value = Option<Slot>> {
    prop::sample::select(vec![None, Some(Slot::A), Some(Slot::B)])
}

fn message() -> impl Strategy<Value = Message> {
    prop_oneof![
        (prop::sample::select(vec![EStopAction::Engage, EStopAction::Release]), 1u8..=0x7F)
            .prop_map(|(a, s)| EStopRepr::new(a, s).unwrap().into()),
        (
            prop::sample::select(vec![
                NmtCommand::Start,
                NmtCommand::Stop,
                NmtCommand::EnterPreOperational,
                NmtCommand::ResetNode,
                NmtCommand::ResetCommunication,
                NmtCommand::FaultReset,
                NmtCommand::QuickStop,
            ]),
            prop::option::of(node())
        )
            .prop_map(|(command, target)| NmtRepr { command, target }.into()),
        (any::<u16>(), prop::array::uniform7(axis())).prop_map(|(seq, axes)| CommandRepr::<7> { seq, axes }.into()),
        (any::<u16>(), prop::array::uniform3(axis())).prop_map(|(seq, axes)| CommandRepr::<3> { seq, axes }.into()),
        (node(), fault(), error_register(), any::<u8>(), any::<u32>()).prop_map(
            |(node, fault, error_register, counter, detail)| {
                EmcyRepr { node, fault, error_register, counter, detail }.into()
            }
        ),
        (
            prop::sample::select(Joint::ALL.to_vec()),
            -i32::MAX..=i32::MAX,
            -32767i16..=32767,
            -32767i16..=32767,
            state(),
            any::<u16>(),
            any::<u8>(),
            fault()
        )
            .prop_map(|(joint, p, v, e, st, flags, cmd_seq, fault)| {
                FeedbackRepr {
                    joint,
                    position: Position::from_raw(p).unwrap(),
                    velocity: FbVelocity::from_raw(v).unwrap(),
                    effort: Effort::from_raw(e).unwrap(),
                    status: StatusWord::new(st, flags),
                    cmd_seq,
                    fault,
                }
                .into()
            }),
        (any::<u16>(), prop::array::uniform3(-2000.0f64..2000.0), prop::array::uniform4(-1.0f64..1.0))
            .prop_filter_map("nonzero quaternion", |(seq, p, q)| ObjectPoseRepr::new(seq, p, q).map(Into::into)),
        any::<u16>().prop_map(|seq| ObjectPoseRepr::lost(seq).into()),
        (
            node(),
            prop::sample::select(vec![
                NmtState::BootUp,
                NmtState::Stopped,
                NmtState::Operational,
                NmtState::PreOperational
            ]),
            any::<u8>(),
            error_register()
        )
            .prop_map(|(node, state, counter, error_register)| {
                HeartbeatRepr { node, state, counter, error_register }.into()
            }),
        (1u32..=MAX_IMAGE_SIZE, any::<u32>(), slot(), any::<bool>(), 1u16..).prop_map(
            |(image_size, image_crc, slot, resume, format_version)| {
                FlashBeginRepr { image_size, image_crc, slot, resume, format_version }.into()
            }
        ),
        (any::<u16>(), prop::collection::vec(any::<u8>(), 1..=61)).prop_map(|(seq, data)| FlashDataRepr::new(
            seq, &data
        )
        .unwrap()
        .into()),
        (any::<u16>(), any::<u32>(), prop::sample::select(FlashAction::ALL.to_vec())).prop_map(
            |(segment_count, image_crc, action)| { FlashEndRepr { segment_count, image_crc, action }.into() }
        ),
        (
            prop::sample::select(FlashReason::ALL.to_vec()),
            prop::sample::select(FlashPhase::ALL.to_vec()),
            any::<u16>(),
            slot()
        )
            .prop_map(|(reason, phase, next_seq, active_slot)| {
                FlashStatusRepr { reason, phase, next_seq, active_slot }.into()
            }),
    ]
}

/// Identifiers the protocol defines, for targeted fuzzing.
fn known_ids() -> Vec<u16> {
    let mut v = vec![
        ids::ESTOP,
        ids::NMT,
        ids::ARM_COMMAND,
        ids::BASE_COMMAND,
        ids::OBJECT_POSE,
        ids::FLASH_STATUS,
        ids::FLASH_BEGIN,
        ids::FLASH_END,
        ids::FLASH_DATA,
    ];
    for n in Node::ALL {
        v.push(ids::EMCY_BASE + u16::from(n.node_id()));
        v.push(ids::HEARTBEAT_BASE + u16::from(n.node_id()));
    }
    for j in Joint::ALL {
        v.push(ids::FEEDBACK_BASE + u16::from(j.node_id()));
    }
    v
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn valid_messages_round_trip(msg in message()) {
        let frame = encode(&msg);
        prop_assert_eq!(frame.id(), msg.id());
        prop_assert_eq!(frame.len(), msg.len());
        prop_assert_eq!(decode(frame.id(), frame.data()), Ok(msg));
    }

    #[test]
    fn decode_never_panics_on_anything(id in any::<u16>(), data in prop::collection::vec(any::<u8>(), 0..=80)) {
        if let Ok(msg) = decode(id, &data) {
            // canonical: an accepted frame re-encodes to exactly its bytes
            let again = encode(&msg);
            prop_assert_eq!(again.data(), &data[..]);
        }
    }

    #[test]
    fn decode_never_panics_on_known_ids(
        id in prop::sample::select(known_ids()),
        len_pick in 0usize..4,
        seed in prop::collection::vec(any::<u8>(), 64),
    ) {
        // mostly the right length, sometimes not
        let right = match decode(id, &[]) {
            Err(DecodeError::Length { expected, .. }) => expected,
            other => return Err(TestCaseError::fail(format!("{other:?}"))),
        };
        let len = [right, right, right, (right + 1) % 65][len_pick];
        let data = &seed[..len.min(seed.len())];
        if let Ok(msg) = decode(id, data) {
            let again = encode(&msg);
            prop_assert_eq!(again.data(), data);
            prop_assert_eq!(msg.id(), id);
        }
    }

    #[test]
    fn si_conversions_stay_within_half_a_step(v in -3.2767f64..3.2767, p in -2000.0f64..2000.0) {
        let c = CmdVelocity::from_si(v).unwrap();
        prop_assert!((c.to_si() - v).abs() <= CmdVelocity::RESOLUTION / 2.0 + 1e-12);
        let q = PoseCoord::from_si(p).unwrap();
        prop_assert!((q.to_si() - p).abs() <= PoseCoord::RESOLUTION / 2.0 + 1e-9);
    }
}

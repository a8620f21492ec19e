//! Model flash over the bus while the loop runs (lock step): a signed model switches at a cycle
//! boundary with no missed cycle; an unsigned, corrupted, truncated, wrong-version, over-capacity
//! or unstable image is refused with its reason code and the old model keeps running.

#[path = "../firmware/tests/ctl_common/mod.rs"]
mod ctl_common;
#[path = "../firmware/tests/flash_support/mod.rs"]
mod flash_support;
mod node_support;

use asvm_firmware::can::msg::flash::{FlashAction, FlashReason};
use asvm_firmware::controller::State;
use asvm_firmware::node::flash_host::Stage;
use asvm_firmware::node::{FlashOutcome, Phase};
use firmware_sim::plant::{ObjectSim, Scenario, SceneConfig};
use flash_support::{make_unstable, model_file, other_keypair, sign, sign_with, SLOT};
use node_support::*;

fn running_bench<'b>(arm: &'b TestBus, base: &'b TestBus) -> Bench<'b> {
    let q0 = start_q(7, &ObjectSim::new(Scenario::Static, SceneConfig::default()));
    let mut b = Bench::new(arm, base, flash_with(&test_image(0.0)), Scenario::Static, q0);
    b.run_to_running(100);
    b
}

#[test]
fn a_signed_model_switches_at_a_cycle_boundary_without_a_missed_cycle() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = running_bench(&arm, &base);
    let old_slot = b.fw.store().active_slot();
    let image = test_image(0.05);
    let (outcome, cycles) = b.flash(&image, FlashAction::VerifyAndActivate, None, 5_000);
    let Some(FlashOutcome::Activated { slot }) = outcome else { panic!("{outcome:?}") };
    assert_ne!(slot, old_slot);
    assert_eq!(b.fw.store().active_slot(), slot);
    assert_eq!(b.fw.stats().model_switches, 1);
    eprintln!("{} bytes in {cycles} cycles", image.len());
    // Every cycle sent its command, Seq advancing by one, and the controller kept running.
    let cmds = b.commands();
    assert!(cmds.windows(2).all(|w| w[1].1 == w[0].1.wrapping_add(1) && w[1].0 == w[0].0 + 1000));
    assert_eq!(b.fw.controller_state(), State::Running);
    // The robot now goes to the new model's grasp points.
    let n = b.run_until(10_000, |b| b.nearest_grasp(0.05).0 < 0.005);
    assert!(n.is_some(), "the new model's grasp point was not reached");
}

/// The check of the image runs in slices between control cycles: the end is answered Verifying
/// at once, the result comes many cycles later (the host polling meanwhile), the switch at the
/// next cycle boundary after it; every cycle in between sent its command.
#[test]
fn the_check_runs_in_slices_between_cycles_and_the_switch_is_a_flip() {
    use asvm_firmware::can::message::Message;
    use asvm_firmware::can::msg::flash::FlashPhase;
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = running_bench(&arm, &base);
    let image = test_image(0.05);
    let (outcome, _) = b.flash(&image, FlashAction::VerifyAndActivate, None, 5_000);
    assert!(matches!(outcome, Some(FlashOutcome::Activated { .. })), "{outcome:?}");
    let statuses: Vec<(u64, FlashPhase)> = b
        .log
        .iter()
        .filter_map(|s| match s.msg {
            Some(Message::FlashStatus(st)) if st.reason == FlashReason::Ok => Some((s.t_us, st.phase)),
            _ => None,
        })
        .collect();
    let at = |p: FlashPhase| statuses.iter().find(|s| s.1 == p).map(|s| s.0).unwrap_or_else(|| panic!("no {p:?}"));
    let (verifying, verified, activated) =
        (at(FlashPhase::Verifying), at(FlashPhase::Verified), at(FlashPhase::Activated));
    let polls = statuses.iter().filter(|s| s.1 == FlashPhase::Verifying).count();
    eprintln!("{} bytes: checked in {} cycles, {polls} polls", image.len(), (verified - verifying) / 1000);
    assert!(verified - verifying >= 100_000, "the check took {} µs: not sliced", verified - verifying);
    assert!(polls >= 2, "the host polled during the check");
    assert_eq!(activated, verified + 1000, "the switch is at the next cycle boundary");
    let cmds = b.commands();
    let during: Vec<_> = cmds.iter().filter(|c| c.0 >= verifying && c.0 <= activated).collect();
    assert!(during.windows(2).all(|w| w[1].1 == w[0].1.wrapping_add(1) && w[1].0 == w[0].0 + 1000));
    assert_eq!(during.len() as u64, (activated - verifying) / 1000 + 1, "one command per cycle");
    assert_eq!(b.fw.stats().model_switches, 1);
    assert_eq!(b.fw.controller_state(), State::Running);
}

#[test]
fn a_model_flashed_into_an_empty_firmware_starts_the_robot() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let q0 = start_q(8, &ObjectSim::new(Scenario::Static, SceneConfig::default()));
    let mut b = Bench::new(&arm, &base, flash_support::Flash::new(), Scenario::Static, q0);
    b.run(20);
    assert_eq!(b.fw.phase(), Phase::NoModel);
    let (outcome, _) = b.flash(&test_image(0.0), FlashAction::VerifyAndActivate, None, 5_000);
    assert!(matches!(outcome, Some(FlashOutcome::Activated { .. })), "{outcome:?}");
    assert!(b.run_until(10_000, |b| b.nearest_grasp(0.0).0 < 0.005).is_some());
}

fn assert_refused(image: &[u8], version: Option<u16>, expect: FlashReason) {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = running_bench(&arm, &base);
    let old_slot = b.fw.store().active_slot();
    let outcome = match version {
        None => b.flash(image, FlashAction::VerifyAndActivate, None, 5_000).0,
        Some(v) => {
            // The same transfer with another format version announced in FlashBegin.
            use asvm_firmware::node::{FlashSender, SenderStep};
            let mut s = FlashSender::new(image, FlashAction::VerifyAndActivate).with_format_version(v);
            let mut status = None;
            let mut out = None;
            for _ in 0..1000 {
                match s.step(b.now(), status.as_ref()) {
                    SenderStep::Send(m) => b.host_send(asvm_firmware::can::Bus::Base, &m),
                    SenderStep::Wait => {}
                    SenderStep::Done(o) => {
                        out = Some(o);
                        break;
                    }
                }
                status = b.cycle().into_iter().find_map(|m| match m {
                    asvm_firmware::can::message::Message::FlashStatus(s) => Some(s),
                    _ => None,
                });
            }
            out
        }
    };
    match outcome {
        Some(FlashOutcome::Refused { reason, .. }) => assert_eq!(reason, expect),
        other => panic!("expected {expect:?}, got {other:?}"),
    }
    assert_eq!(b.fw.store().active_slot(), old_slot);
    assert_eq!(b.fw.stats().model_switches, 0);
    assert_eq!(b.fw.controller_state(), State::Running, "the old model keeps running");
    assert_eq!(b.fw.fault(), None);
    assert!(b.run_until(10_000, |b| b.nearest_grasp(0.0).0 < 0.005).is_some(), "the old model still reaches");
}

#[test]
fn unsigned_image_is_refused() {
    let signed = test_image(0.05);
    let model_only = &signed[..signed.len() - 68];
    assert_refused(model_only, None, FlashReason::BadSignature);
}

#[test]
fn image_signed_by_another_key_is_refused() {
    let signed = test_image(0.05);
    let model_only = &signed[..signed.len() - 68];
    assert_refused(&sign_with(model_only, &other_keypair()), None, FlashReason::BadSignature);
}

#[test]
fn corrupted_image_is_refused() {
    let mut image = test_image(0.05);
    let k = image.len() / 2;
    image[k] ^= 0x10;
    // The transfer CRC is computed over the corrupted bytes (corruption before sending): the
    // signature catches it.
    assert_refused(&image, None, FlashReason::BadSignature);
}

#[test]
fn wrong_format_version_is_refused() {
    // Format version 1 (before the curvature term).
    assert_refused(&test_image(0.05), Some(1), FlashReason::UnsupportedVersion);
}

#[test]
fn over_capacity_model_is_refused() {
    let image = sign(&model_file::<3, 9, 4, 1>(9, 2, 0));
    assert_refused(&image, None, FlashReason::OverCapacity);
}

#[test]
fn unstable_model_is_refused() {
    let mut m = flash_support::std_model(2, 3, 0);
    make_unstable(&mut m);
    assert_refused(&sign(&m), None, FlashReason::UnstableModel);
}

#[test]
fn truncated_transfer_times_out_and_the_old_model_keeps_running() {
    let arm = TestBus::new();
    let base = TestBus::new();
    let mut b = running_bench(&arm, &base);
    let old_slot = b.fw.store().active_slot();
    let image = sign(&flash_support::std_model(2, 20, 3));
    assert!(image.len() > 10 * 61 && image.len() < SLOT);
    // The host stops after 5 frames: the sender gives up, the firmware drops the session after 1 s.
    let (outcome, _) = b.flash(&image, FlashAction::VerifyAndActivate, Some(5), 5_000);
    assert_eq!(outcome, Some(FlashOutcome::NoAnswer { stage: Stage::Data }));
    let timeouts = b
        .log
        .iter()
        .filter(|s| matches!(s.msg, Some(asvm_firmware::can::message::Message::FlashStatus(st)) if st.reason == FlashReason::Timeout))
        .count();
    b.run(1200);
    let timeouts_after = b
        .log
        .iter()
        .filter(|s| matches!(s.msg, Some(asvm_firmware::can::message::Message::FlashStatus(st)) if st.reason == FlashReason::Timeout))
        .count();
    assert_eq!(timeouts_after, timeouts + 1, "one unsolicited Timeout status");
    assert_eq!(b.fw.store().active_slot(), old_slot);
    assert_eq!(b.fw.controller_state(), State::Running);
}

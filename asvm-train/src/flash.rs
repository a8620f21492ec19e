//! `asvm flash MODEL --bus IF [--key KEY]`: sends a signed model image to the running firmware
//! over SocketCAN with the stop-and-wait protocol of `docs/can-protocol.md` §7
//! ([`asvm_firmware::node::FlashSender`]) and reports how the firmware answered.
//!
//! The transfer needs SocketCAN: cargo feature `flash` (on by default) on Linux. Built without it
//! (`--no-default-features`, or another OS) the trainer has no CAN crate, and `asvm flash` still
//! checks the model (and signs it with `--key`), then fails with an error saying so.

use std::path::Path;
use std::time::Duration;
#[cfg(all(feature = "flash", target_os = "linux"))]
use std::time::Instant;

#[cfg(all(feature = "flash", target_os = "linux"))]
use asvm_firmware::can::message::{decode_frame, encode, Message};
#[cfg(all(feature = "flash", target_os = "linux"))]
use asvm_firmware::can::msg::flash::FlashAction;
#[cfg(all(feature = "flash", target_os = "linux"))]
use asvm_firmware::can::CanBus;
#[cfg(all(feature = "flash", target_os = "linux"))]
use asvm_firmware::node::{FlashOutcome, FlashSender, SenderStep};
#[cfg(all(feature = "flash", target_os = "linux"))]
use asvm_firmware::time;
#[cfg(all(feature = "flash", target_os = "linux"))]
use asvm_linux::host::{micros, node_instant};
#[cfg(all(feature = "flash", target_os = "linux"))]
use asvm_linux::socketcan::SocketCanBus;

use crate::error::{Result, TrainError};
use crate::sign::{read_secret, sign_model};

/// The image to send: MODEL as it is if it is already signed (or if no key is given: the firmware
/// then refuses it), else MODEL signed with `key`.
pub fn image_for(model: &Path, key: Option<&Path>) -> Result<Vec<u8>> {
    let bytes = std::fs::read(model).map_err(|e| TrainError::io(model, e))?;
    let most = usize::from(u16::MAX) * asvm_firmware::can::msg::flash::SEGMENT_PAYLOAD;
    if bytes.len() > most {
        return Err(TrainError::Dataset {
            path: model.into(),
            msg: format!("{} bytes; a transfer carries at most {most}", bytes.len()),
        });
    }
    match key {
        None => Ok(bytes),
        Some(k) => {
            let kp = read_secret(k)?;
            if !crate::sign::model_of_image(&bytes).1 {
                let (_, h) = crate::model_io::read_model(model)?;
                crate::model_io::check_model(&bytes, &h, model)?;
            }
            sign_model(&bytes, &kp).map_err(|msg| TrainError::Dataset { path: model.into(), msg })
        }
    }
}

/// Runs a transfer of `image` on `bus`, calling `progress(acknowledged segments, total)`.
/// Gives up after `timeout` overall.
#[cfg(all(feature = "flash", target_os = "linux"))]
pub fn send_image(
    bus: &mut SocketCanBus,
    image: &[u8],
    action: FlashAction,
    timeout: Duration,
    ack_timeout: Duration,
    mut progress: impl FnMut(u16, u16),
) -> std::result::Result<FlashOutcome, String> {
    let start = Instant::now();
    let mut sender = FlashSender::new(image, action).with_ack_timeout(time::Duration::from_micros(micros(ack_timeout)));
    let total = image.len().div_ceil(asvm_firmware::can::msg::flash::SEGMENT_PAYLOAD) as u16;
    let mut status = None;
    loop {
        // The monotonic clock as the sender's (µs since the start).
        let now = node_instant(start.elapsed());
        match sender.step(now, status.take().as_ref()) {
            SenderStep::Send(m) => {
                bus.transmit(&encode(&m)).map_err(|e| format!("{}: {e}", bus.name()))?;
                progress(sender.acknowledged(), total);
            }
            SenderStep::Wait => {}
            SenderStep::Done(o) => return Ok(o),
        }
        if start.elapsed() > timeout {
            return Err(format!("no result after {:.1} s", timeout.as_secs_f64()));
        }
        // Wait for the firmware's answer (other traffic on the bus is skipped).
        let deadline = Instant::now() + Duration::from_millis(5);
        while status.is_none() && Instant::now() < deadline {
            match bus.receive_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(Some(f)) => {
                    if let Ok(Message::FlashStatus(s)) = decode_frame(&f) {
                        status = Some(s);
                    }
                }
                Ok(None) => break,
                Err(e) => return Err(format!("{}: {e}", bus.name())),
            }
        }
    }
}

/// `asvm flash` built without SocketCAN (feature `flash` off, or not Linux): checks (and signs)
/// the model as the real command does, then fails naming what is missing.
#[cfg(not(all(feature = "flash", target_os = "linux")))]
pub fn flash_cmd(
    model: &Path,
    bus: &str,
    key: Option<&Path>,
    _verify_only: bool,
    _timeout: Duration,
    _ack_timeout: Duration,
) -> Result<String> {
    image_for(model, key)?;
    Err(TrainError::Parameter(format!(
        "CAN interface {bus}: this asvm was built without SocketCAN, so it cannot flash: install it with \
         `cargo install --path asvm-train --features flash` (Linux only)"
    )))
}

/// `asvm flash`: the whole command. Returns the outcome line to print.
#[cfg(all(feature = "flash", target_os = "linux"))]
pub fn flash_cmd(
    model: &Path,
    bus: &str,
    key: Option<&Path>,
    verify_only: bool,
    timeout: Duration,
    ack_timeout: Duration,
) -> Result<String> {
    let image = image_for(model, key)?;
    let device = |msg: String| TrainError::Device { device: format!("firmware on {bus}"), msg };
    let mut can = SocketCanBus::open(bus).map_err(|source| TrainError::Can { bus: bus.into(), source })?;
    let action = if verify_only { FlashAction::VerifyOnly } else { FlashAction::VerifyAndActivate };
    let t0 = Instant::now();
    let mut last_pct = u32::MAX;
    let outcome = send_image(&mut can, &image, action, timeout, ack_timeout, |acked, total| {
        let pct = u32::from(acked) * 100 / u32::from(total.max(1));
        if pct / 10 != last_pct / 10 {
            last_pct = pct;
            crate::note!("asvm flash: {acked}/{total} segments");
        }
    })
    .map_err(|msg| device(format!("flashing {}: {msg}", model.display())))?;
    let secs = t0.elapsed().as_secs_f64();
    match outcome {
        FlashOutcome::Activated { slot } => {
            Ok(format!("activated: {} bytes in {secs:.2} s, running from slot {slot:?}", image.len()))
        }
        FlashOutcome::Verified => Ok(format!("verified (not activated): {} bytes in {secs:.2} s", image.len())),
        FlashOutcome::Refused { reason, stage } => Err(device(format!(
            "refused {}: {reason:?} ({}) during {stage:?}; the old model keeps running",
            model.display(),
            reason.to_u8()
        ))),
        FlashOutcome::NoAnswer { stage } => {
            Err(device(format!("no answer during {stage:?} (after retries) while flashing {}", model.display())))
        }
        FlashOutcome::BadImage => {
            Err(TrainError::Dataset { path: model.into(), msg: "empty or too large to flash".into() })
        }
    }
}

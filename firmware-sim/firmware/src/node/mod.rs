//! The CAN nodes as pure state machines: the firmware (controller + protocol + model flash) and
//! the host side of the model flash. (The ten simulated joint drives with the object tracker are
//! `firmware_sim::DriveRig`.)
//!
//! Every node takes time (`now`, an [`Instant`](crate::time::Instant) on any monotonic clock,
//! converted once at the edge) and its buses ([`CanBus`]) as arguments and never reads a clock,
//! sleeps or allocates, so the same code runs in a lock-step test on `SimBus` (`firmware-sim`),
//! in the Linux programs on SocketCAN (`asvm-firmware`, `asvm-servos`, `asvm flash`) and on a
//! microcontroller.
//!
//! - [`firmware`]: [`Firmware`], one [`Firmware::cycle`] per 1 ms tick.
//! - [`flash_host`]: [`FlashSender`], the stop-and-wait sender of a signed model image.

pub mod firmware;
pub mod flash_host;

pub use firmware::{Firmware, FirmwareConfig, FirmwareStats, ModelBank, Phase};
pub use flash_host::{FlashOutcome, FlashSender, SenderStep};

use crate::can::{BusError, CanBus, CanFrame};

/// Transmit `frame`, counting a failure in `errors`; returns the error for the caller's reaction.
pub fn send<B: CanBus + ?Sized>(bus: &mut B, frame: &CanFrame, errors: &mut u32) -> Result<(), BusError> {
    bus.transmit(frame).inspect_err(|_| *errors = errors.saturating_add(1))
}

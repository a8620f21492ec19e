//! The CAN nodes as pure state machines: the firmware (controller + protocol + model flash), the
//! ten simulated joint drives with the object tracker, and the host side of the model flash.
//!
//! Every node takes time (`now_us`, microseconds on any monotonic clock) and its buses
//! ([`CanBus`]) as arguments and never reads a clock, sleeps or allocates, so
//! the same code runs in a lock-step test on [`SimBus`](crate::can::SimBus), in the Linux programs
//! on SocketCAN (`asvm-firmware`, `asvm-servos`, `asvm flash`) and on a microcontroller.
//!
//! - [`firmware`]: [`Firmware`], one [`Firmware::cycle`] per 1 ms tick.
//! - [`drives`]: [`DriveRig`], CiA 402 drives + servo physics + object tracker + fault injection.
//! - [`flash_host`]: [`FlashSender`], the stop-and-wait sender of a signed model image.

pub mod drives;
pub mod firmware;
pub mod flash_host;

pub use drives::{DriveFaults, DriveRig, RigConfig, RigStats};
pub use firmware::{Firmware, FirmwareConfig, FirmwareStats, ModelBank, Phase};
pub use flash_host::{FlashOutcome, FlashSender, SenderStep};

use crate::can::{BusError, CanBus, CanFrame};

/// Transmit `frame`, counting a failure in `errors`; returns the error for the caller's reaction.
pub(crate) fn send<B: CanBus + ?Sized>(bus: &mut B, frame: &CanFrame, errors: &mut u32) -> Result<(), BusError> {
    bus.transmit(frame).inspect_err(|_| *errors = errors.saturating_add(1))
}

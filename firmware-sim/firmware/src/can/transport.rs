//! The one trait between the protocol logic and a CAN interface.
//!
//! Non-blocking and clock-free: `transmit` queues a frame or says why it cannot, `receive` returns
//! the next frame if one is waiting. The same controller and drive code therefore runs on the
//! in-process `SimBus` (`firmware-sim`), on SocketCAN (`asvm-linux`) and on a
//! microcontroller's CAN peripheral. Socket errors map onto [`BusError`]; the firmware treats
//! `NoBuffers` (ENOBUFS) and `NetworkDown` (ENETDOWN) as faults, never as crashes.

use core::fmt;

use super::frame::CanFrame;

/// Why a transport operation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum BusError {
    /// The transmit queue is full (ENOBUFS): the frame was not sent.
    NoBuffers,
    /// The interface is down or gone (ENETDOWN, ENODEV).
    NetworkDown,
    /// Received frames were lost because the receive queue overflowed; reported once, then
    /// receiving continues with the frames that were kept.
    Overrun,
    /// The controller is bus-off or error-passive.
    BusOff,
    /// The endpoint cannot be used right now (e.g. re-entrant use of a simulated bus).
    Busy,
    /// Any other interface error.
    Other,
}

impl fmt::Display for BusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BusError::NoBuffers => "transmit queue full (ENOBUFS)",
            BusError::NetworkDown => "network down (ENETDOWN)",
            BusError::Overrun => "receive queue overrun: frames lost",
            BusError::BusOff => "bus-off / error-passive",
            BusError::Busy => "endpoint busy",
            BusError::Other => "CAN interface error",
        })
    }
}

impl core::error::Error for BusError {}

impl embedded_can::Error for BusError {
    fn kind(&self) -> embedded_can::ErrorKind {
        match self {
            BusError::Overrun => embedded_can::ErrorKind::Overrun,
            _ => embedded_can::ErrorKind::Other,
        }
    }
}

/// A CAN interface: non-blocking, and it never reads a clock.
pub trait CanBus {
    /// Queue `frame` for transmission.
    ///
    /// # Errors
    /// [`BusError::NoBuffers`] if the queue is full, [`BusError::NetworkDown`] if the interface is
    /// gone, others as the interface reports them.
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError>;

    /// The next received frame, `Ok(None)` if none is waiting.
    ///
    /// # Errors
    /// [`BusError::Overrun`] once after frames were lost, [`BusError::NetworkDown`] if the interface
    /// is gone.
    fn receive(&mut self) -> Result<Option<CanFrame>, BusError>;
}

impl<B: CanBus + ?Sized> CanBus for &mut B {
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        (**self).transmit(frame)
    }
    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        (**self).receive()
    }
}

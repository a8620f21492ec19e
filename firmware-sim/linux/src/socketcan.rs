//! The SocketCAN backend of [`CanBus`] (feature `socketcan`, Linux): one CAN FD raw socket per
//! interface, non-blocking. Socket errors map onto [`BusError`] so that the firmware treats them
//! as faults: ENOBUFS and a full queue (EAGAIN) → `NoBuffers`, ENETDOWN / ENODEV / ENXIO →
//! `NetworkDown`. Received error and remote frames are skipped (the protocol has none).

extern crate std;

use std::io;
use std::string::{String, ToString};

use embedded_can::{Frame as _, Id, StandardId};
use socketcan::{CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, Socket};

use asvm_firmware::can::frame::CanFrame;
use asvm_firmware::can::transport::{BusError, CanBus};

/// Linux errno values the mapping needs that `io::ErrorKind` does not name.
const ENOBUFS: i32 = 105;
const ENODEV: i32 = 19;
const ENXIO: i32 = 6;

/// A CAN FD raw socket on one interface.
pub struct SocketCanBus {
    socket: CanFdSocket,
    name: String,
}

/// Maps a socket error onto [`BusError`].
#[must_use]
pub fn bus_error(e: &io::Error) -> BusError {
    match (e.raw_os_error(), e.kind()) {
        (Some(ENOBUFS), _) | (_, io::ErrorKind::WouldBlock) => BusError::NoBuffers,
        (Some(ENODEV | ENXIO), _) | (_, io::ErrorKind::NetworkDown) => BusError::NetworkDown,
        _ => BusError::Other,
    }
}

impl SocketCanBus {
    /// Opens interface `ifname` (e.g. `vcan0`) in CAN FD mode, non-blocking.
    ///
    /// # Errors
    /// The interface does not exist or does not do CAN FD (mtu 72), or the socket cannot be made.
    pub fn open(ifname: &str) -> io::Result<Self> {
        let socket = CanFdSocket::open(ifname)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, name: ifname.to_string() })
    }

    /// The interface name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Waits up to `timeout` for a frame (blocking read with a timeout), then returns to
    /// non-blocking mode. `Ok(None)` on timeout.
    ///
    /// # Errors
    /// As [`CanBus::receive`].
    pub fn receive_timeout(&mut self, timeout: std::time::Duration) -> Result<Option<CanFrame>, BusError> {
        if timeout.is_zero() {
            return self.receive();
        }
        let _ = self.socket.set_nonblocking(false);
        let r = self.socket.read_frame_timeout(timeout);
        let _ = self.socket.set_nonblocking(true);
        match r {
            Ok(f) => Ok(convert(f)),
            Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => Ok(None),
            Err(e) => Err(bus_error(&e)),
        }
    }
}

/// Waits until one of `buses` has a frame to read or `timeout` passed (ppoll, nanosecond
/// timeout). Returns whether one is readable.
///
/// # Errors
/// The poll itself failed (EINTR counts as "nothing readable").
pub fn wait_readable(buses: &[&SocketCanBus], timeout: std::time::Duration) -> io::Result<bool> {
    use nix::poll::{ppoll, PollFd, PollFlags};
    use std::os::fd::AsFd;
    let mut fds: std::vec::Vec<PollFd<'_>> =
        buses.iter().map(|b| PollFd::new(b.socket.as_fd(), PollFlags::POLLIN)).collect();
    let ts = nix::sys::time::TimeSpec::from_duration(timeout);
    match ppoll(&mut fds, Some(ts), None) {
        Ok(n) => Ok(n > 0),
        Err(nix::errno::Errno::EINTR) => Ok(false),
        Err(e) => Err(io::Error::from(e)),
    }
}

fn convert(f: CanAnyFrame) -> Option<CanFrame> {
    let (id, data, fd, brs) = match &f {
        CanAnyFrame::Fd(f) => (f.id(), f.data(), true, f.is_brs()),
        CanAnyFrame::Normal(f) => (f.id(), f.data(), false, false),
        _ => return None,
    };
    let Id::Standard(id) = id else { return None };
    if fd {
        CanFrame::new_fd(id.as_raw(), data).map(|c| c.with_brs(brs))
    } else {
        CanFrame::new_classic(id.as_raw(), data)
    }
}

impl CanBus for SocketCanBus {
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let id = StandardId::new(frame.id()).ok_or(BusError::Other)?;
        let r = if frame.is_fd() {
            let mut f = CanFdFrame::new(id, frame.data()).ok_or(BusError::Other)?;
            f.set_brs(frame.is_brs());
            self.socket.write_frame(&f)
        } else {
            let f = CanDataFrame::new(id, frame.data()).ok_or(BusError::Other)?;
            self.socket.write_frame(&f)
        };
        r.map_err(|e| bus_error(&e))
    }

    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        loop {
            match self.socket.read_frame() {
                Ok(f) => match convert(f) {
                    Some(c) => return Ok(Some(c)),
                    None => continue,
                },
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) => return Err(bus_error(&e)),
            }
        }
    }
}

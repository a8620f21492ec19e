//! The firmware (`asvm-firmware`) and the simulated servos (`firmware-sim`) as Linux programs:
//! the SocketCAN transport, the file-backed model flash, and the programs' shared host parts
//! (argument parsing, schedule, status and trace files). The programs are `asvm-firmware` and
//! `asvm-servos` (`src/bin`).
#![deny(missing_docs)]

pub mod file;
pub mod host;
#[cfg(target_os = "linux")]
pub mod socketcan;

pub use file::FileFlash;

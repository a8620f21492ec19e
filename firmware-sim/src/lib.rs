//! The simulated robot around the firmware (`asvm-firmware`): the plant (servos, the object and
//! its scenarios, the lock-step simulation), the simulated CAN servo drives, an in-process CAN bus
//! and a fault injector. `no_std`, so the same simulation runs in the host's tests and on the
//! emulated Cortex-M4 (`m4-bench`). Nothing here is linked into a board's firmware.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

pub mod drives;
pub mod fault_injector;
pub mod plant;
pub mod sim_bus;

pub use drives::{DriveFaults, DriveRig, RigConfig, RigStats};
pub use fault_injector::{FaultConfig, FaultInjector, FaultStats};
pub use sim_bus::{Budget, Endpoint, EndpointStats, SimBus};

//! The robot controller firmware as a `no_std` library: 10-DOF kinematics, velocity IK, the
//! A-SVM controller and the CAN protocol. Pure logic only: time and I/O are arguments.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

pub mod can;
pub mod controller;
pub mod flash;
#[cfg(feature = "fs")]
pub mod fs;
#[cfg(feature = "std")]
pub mod host;
pub mod node;
pub mod plant;
pub mod robot;
pub mod time;

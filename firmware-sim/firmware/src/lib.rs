//! The robot controller firmware as a `no_std` library: 10-DOF kinematics, velocity IK, the
//! A-SVM controller, the CAN protocol, the model store and the firmware node. What a board links:
//! pure logic only (time and I/O are arguments), no allocator, no platform crate.
//!
//! The simulated robot around it is the `firmware-sim` crate; the Linux programs that run it over
//! SocketCAN are `asvm-linux`.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

pub mod can;
pub mod controller;
pub mod flash;
pub mod node;
pub mod robot;
pub mod time;

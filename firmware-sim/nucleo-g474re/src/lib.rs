//! The NUCLEO-G474RE board firmware's pure parts: everything of the board that is logic and not
//! register access, so that it is tested on the host (`cargo test --lib --target
//! x86_64-unknown-linux-gnu`). `main.rs` (thumbv7em-none-eabihf only) wires these to
//! embassy-stm32's drivers.
//!
//! - [`layout`]: the memory map `memory.x` reserves (the code in flash bank 1, the model store in
//!   bank 2), as the numbers the flash adapter uses.
//! - [`profile`]: the model capacities (M, S, K) and the slot size that fit the chip's RAM.
//! - [`flash_queue`]: the model store's [`FlashStorage`](asvm_firmware::flash::FlashStorage) over
//!   the G4's 64-bit double-word programming, with the erases and programs carried out by a
//!   lower-priority worker so that the 1 kHz control interrupt never waits for the flash.
//! - [`hold`]: the base bus holds flash frames back while the flash is busy (back-pressure on the
//!   stop-and-wait transfer instead of a wait in the control cycle).
//! - [`filters`]: the FDCAN acceptance filters, from `asvm_firmware::can::ids`.
//! - [`timing`]: the CAN FD bit timings (1 Mbit/s nominal, 5 Mbit/s data) at the FDCAN clock.
//! - [`diag`]: the step's DWT cycle counts (last, maximum) and the missed ticks.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod diag;
pub mod filters;
pub mod flash_queue;
pub mod hold;
pub mod layout;
pub mod profile;
pub mod timing;

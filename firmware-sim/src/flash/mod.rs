//! Model flash (host → firmware), MCUboot-style: two slots, the new model written to the
//! inactive one, checked (CRC, format version, capacities, base-DS stability, an Ed25519
//! signature against the trusted key), and activated between two control cycles by a single
//! metadata write. Power loss at any write step leaves a valid model. Spec: `docs/model-flash.md`.
//!
//! - [`storage`]: the [`FlashStorage`] trait (pages, write steps), [`MemFlash`] with power-cut
//!   injection; `file::FileFlash` (feature `std`) keeps the slots in files.
//! - [`image`]: the signed image format, [`TrustedKey`], [`verify_image`], [`ModelProfile`].
//! - [`store`]: [`ModelStore`], the slot metadata and the boot selection.
//! - [`receiver`]: [`FlashReceiver`], the transfer state machine answering with `FlashStatus`.
//!
//! `no_std`, allocation-free; no input (frames or flash contents) makes it panic.

#[cfg(feature = "std")]
pub mod file;
pub mod image;
pub mod receiver;
pub mod storage;
pub mod store;

#[cfg(feature = "std")]
pub use file::FileFlash;
pub use image::{split_signed, verify_image, ModelProfile, Profile, StandardProfile, TrustedKey, SIG_TRAILER_LEN};
pub use receiver::FlashReceiver;
pub use storage::{FlashStorage, MemFlash, Region, StorageError};
pub use store::{ModelStore, SlotMeta, SlotState};

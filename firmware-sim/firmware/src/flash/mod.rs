//! Model flash (host → firmware), MCUboot-style: two slots, the new model written to the
//! inactive one, checked (CRC, format version, capacities, base-DS stability, an Ed25519
//! signature against the trusted key), and activated between two control cycles by a single
//! metadata write. Power loss at any write step leaves a valid model. Spec: `docs/model-flash.md`.
//!
//! - [`storage`]: the [`FlashStorage`] trait (pages, write steps), [`MemFlash`] with power-cut
//!   injection; `asvm_linux::FileFlash` keeps the slots in files.
//! - [`image`]: the signed image format, [`TrustedKey`], [`verify_image`] and [`ImageCheck`] (the
//!   same check in slices), [`ModelProfile`].
//! - [`ed25519`], [`sha512`]: the signature check and its hash, resumable between any two field
//!   operations or rounds, so that a check spreads over control cycles.
//! - [`store`]: [`ModelStore`], the slot metadata and the boot selection.
//! - [`receiver`]: [`FlashReceiver`], the transfer state machine answering with `FlashStatus`;
//!   it checks a received image in slices ([`FlashReceiver::work`]), decoding the model into the
//!   standby model, so that activating it is a metadata write and a pointer flip.
//!
//! `no_std`, allocation-free; no input (frames or flash contents) makes it panic.

pub mod ed25519;
pub mod image;
pub mod receiver;
pub mod sha512;
pub mod storage;
pub mod store;

pub use image::{
    split_signed, verify_image, ImageCheck, ModelProfile, Profile, StandardProfile, TrustedKey, SIG_TRAILER_LEN,
};
pub use receiver::FlashReceiver;
pub use storage::{FlashStorage, MemFlash, Region, StorageError};
pub use store::{ModelStore, SlotMeta, SlotState};

//! The capacity profile: the largest model the board runs, and what it costs.
//!
//! `Model<f32, 3, M, S, K>` with M = 3 classes, S = 256 centres per class, K = 1 component: the
//! size the m4-bench measures as its full-capacity model (issue #14). RAM holds two of them (the
//! [`ModelBank`](asvm_firmware::node::ModelBank): the running model and the standby one a flash
//! decodes into) and one whole signed image (the store's scratch); flash holds two slots of
//! [`SLOT_LEN`] bytes. `scripts/board-size.sh` prints what the linked program uses.

use asvm_core::Model;
use asvm_firmware::controller::Real;
use asvm_firmware::flash::{Profile, SIG_TRAILER_LEN};

use crate::layout::PAGE;

/// Classes.
pub const M: usize = 3;
/// Centres per class.
pub const S: usize = 256;
/// Base-system components per class.
pub const K: usize = 1;

/// The board's model type.
pub type BoardModel = Model<Real, 3, M, S, K>;
/// The store's profile of it.
pub type BoardProfile = Profile<Real, 3, M, S, K>;

/// The largest signed image of a [`BoardModel`]: the model file's bound and the signature trailer.
pub const MAX_IMAGE: usize = BoardModel::MAX_BYTES + SIG_TRAILER_LEN;
/// A slot's image region: [`MAX_IMAGE`] in whole pages.
pub const SLOT_LEN: usize = MAX_IMAGE.div_ceil(PAGE) * PAGE;
/// RAM of one model buffer.
pub const MODEL_RAM: usize = core::mem::size_of::<BoardModel>();

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_profile_fits_the_chip() {
        // Two banks and the scratch image leave at least 24 KB of the 128 KB for the stack, the
        // firmware node, the CAN buffers and the RTT buffer (the linker checks the real total).
        let ram = 2 * MODEL_RAM + MAX_IMAGE;
        assert!(ram + 24 * 1024 <= crate::layout::RAM_LEN, "models {MODEL_RAM} B ×2 + image {MAX_IMAGE} B = {ram} B");
        println!("profile M={M} S={S} K={K}: model {MODEL_RAM} B, image ≤ {MAX_IMAGE} B, slot {SLOT_LEN} B");
    }
}

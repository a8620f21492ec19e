//! The signed model image and its checks.
//!
//! A signed image is the model file (`docs/model-format.md`: header, postcard body, CRC-32)
//! followed by a 68-byte signature trailer:
//!
//! ```text
//! offset        size  field
//!      0           F  the model file, F = 16 + body length + 4 (from its header)
//!      F           4  signature magic, ASCII "ASIG"
//!      F + 4      64  Ed25519 signature (RFC 8032, pure Ed25519) over bytes 0 .. F
//! ```
//!
//! The firmware trusts exactly one public key ([`TrustedKey`]), configured when the store is made
//! (the firmware program compiles it in with `include_bytes!` of the 32-byte `KEY.pub` that
//! `asvm keygen` writes).

use asvm_core::format::{FORMAT_VERSION, HEADER_LEN};
use asvm_core::{FormatError, Header, Invalid, Model, Scalar};

use crate::can::msg::flash::FlashReason;

/// Magic at the start of the signature trailer.
pub const SIG_MAGIC: [u8; 4] = *b"ASIG";
/// Ed25519 signature bytes.
pub const SIG_LEN: usize = 64;
/// Bytes the signature trailer adds to the model file.
pub const SIG_TRAILER_LEN: usize = SIG_MAGIC.len() + SIG_LEN;

/// The Ed25519 public key whose signatures the firmware accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrustedKey(pub [u8; 32]);

impl TrustedKey {
    /// From the 32 raw bytes of `KEY.pub`.
    #[must_use]
    pub const fn from_bytes(bytes: [u8; 32]) -> Self {
        TrustedKey(bytes)
    }

    /// True if `signature` is a valid Ed25519 signature of `message` by this key.
    #[must_use]
    pub fn verifies(&self, message: &[u8], signature: &[u8; SIG_LEN]) -> bool {
        let pk = ed25519_compact::PublicKey::new(self.0);
        let sig = ed25519_compact::Signature::new(*signature);
        pk.verify(message, &sig).is_ok()
    }
}

/// Splits a signed image into the model file and its signature; `None` if the image is not a
/// model file followed by exactly one signature trailer (framing only, nothing verified).
#[must_use]
pub fn split_signed(image: &[u8]) -> Option<(&[u8], &[u8; SIG_LEN])> {
    let h = Header::parse(image).ok()?;
    let model_len = h.file_len();
    if image.len() != model_len.checked_add(SIG_TRAILER_LEN)? {
        return None;
    }
    let (model, trailer) = image.split_at(model_len);
    if trailer[..SIG_MAGIC.len()] != SIG_MAGIC {
        return None;
    }
    let sig: &[u8; SIG_LEN] = trailer[SIG_MAGIC.len()..].try_into().ok()?;
    Some((model, sig))
}

/// What the firmware accepts as a model: its scalar type and capacities.
pub trait ModelProfile {
    /// Header-only checks (scalar, dimension, capacities) for an early refusal.
    fn check_header(header: &Header) -> Result<(), FlashReason>;
    /// Every check of `Model::from_bytes` (framing, CRC, capacities, contents, stability).
    fn check_model(model_file: &[u8]) -> Result<(), FlashReason>;
}

/// The profile of a model type `Model<T, N, M, S, K>`.
pub struct Profile<T, const N: usize, const M: usize, const S: usize, const K: usize>(core::marker::PhantomData<T>);

/// The firmware's profile: `asvm_core::profile::Standard<f32, 3>`.
pub type StandardProfile = Profile<
    f32,
    3,
    { asvm_core::profile::MAX_CLASSES },
    { asvm_core::profile::MAX_CENTRES },
    { asvm_core::profile::MAX_COMPONENTS },
>;

impl<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize> ModelProfile
    for Profile<T, N, M, S, K>
{
    fn check_header(header: &Header) -> Result<(), FlashReason> {
        if header.version != FORMAT_VERSION {
            return Err(FlashReason::UnsupportedVersion);
        }
        header.check_fits::<T, N, M, S, K>().map_err(|e| reason_of(&e))
    }

    fn check_model(model_file: &[u8]) -> Result<(), FlashReason> {
        Model::<T, N, M, S, K>::from_bytes(model_file).map(drop).map_err(|e| reason_of(&e))
    }
}

/// The `FlashStatus` reason for a model-format error.
#[must_use]
pub fn reason_of(e: &FormatError) -> FlashReason {
    match e {
        FormatError::Truncated { .. } | FormatError::TrailingBytes { .. } => FlashReason::BadLength,
        FormatError::BadMagic
        | FormatError::MalformedBody
        | FormatError::HeaderMismatch(_)
        | FormatError::ScalarMismatch { .. }
        | FormatError::BufferTooSmall { .. } => FlashReason::BadHeader,
        FormatError::UnsupportedVersion { .. } => FlashReason::UnsupportedVersion,
        FormatError::BadCrc { .. } => FlashReason::BadCrc,
        FormatError::DimensionMismatch { .. } => FlashReason::BadDimensions,
        FormatError::CapacityExceeded(_) => FlashReason::OverCapacity,
        FormatError::Invalid(inv) => match inv.reason {
            Invalid::LyapunovNotSymmetric | Invalid::LyapunovNotPositiveDefinite | Invalid::UnstableComponent => {
                FlashReason::UnstableModel
            }
            _ => FlashReason::BadHeader,
        },
        _ => FlashReason::BadHeader,
    }
}

/// Checks the first bytes of an image as soon as they arrive: the model header must be
/// well-formed, of a supported version, fit the profile, and announce exactly
/// `image_size` = model file + signature trailer (a bare model file is `BadSignature`).
pub fn check_prefix<P: ModelProfile>(prefix: &[u8], image_size: usize) -> Result<(), FlashReason> {
    if prefix.len() < HEADER_LEN {
        return Ok(()); // not enough yet; the full check at the end decides
    }
    let h = Header::parse(prefix).map_err(|e| reason_of(&e))?;
    P::check_header(&h)?;
    let model_len = h.file_len();
    if image_size == model_len {
        return Err(FlashReason::BadSignature);
    }
    if Some(image_size) != model_len.checked_add(SIG_TRAILER_LEN) {
        return Err(FlashReason::BadLength);
    }
    Ok(())
}

/// Every check of a complete signed image, in order: framing of the signature trailer and the
/// signature against `key` (`BadSignature`), then everything `Model::from_bytes` checks (CRC,
/// version, capacities, contents, base-DS stability). Returns the model file's length.
pub fn verify_image<P: ModelProfile>(image: &[u8], key: &TrustedKey) -> Result<usize, FlashReason> {
    let h = Header::parse(image).map_err(|e| reason_of(&e))?;
    if h.version != FORMAT_VERSION {
        return Err(FlashReason::UnsupportedVersion);
    }
    let (model, sig) = split_signed(image).ok_or(FlashReason::BadSignature)?;
    if !key.verifies(model, sig) {
        return Err(FlashReason::BadSignature);
    }
    P::check_header(&h)?;
    P::check_model(model)?;
    Ok(model.len())
}

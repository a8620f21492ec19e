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
//! [`verify_image`] checks an image in one call, [`ImageCheck`] in slices (a budget of work per
//! control cycle); both decode the model into the caller's model as they check it.
//!
//! The firmware trusts exactly one public key ([`TrustedKey`], its 32 raw bytes), configured when
//! the store is made: `asvm-firmware --trusted-key KEY.pub` reads the PEM public key `asvm keygen`
//! writes (or 32 raw bytes); firmware that compiles it in takes the raw bytes,
//! `openssl pkey -pubin -in KEY.pub -outform DER | tail -c 32` (docs/model-flash.md).

use asvm_core::format::{FORMAT_VERSION, HEADER_LEN};
use asvm_core::{Budget, FormatError, Header, Invalid, Model, ModelReader, Scalar};

use super::ed25519::Verifier;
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
    /// From the 32 raw bytes of the public key (the last 32 of the DER of the PEM `KEY.pub`).
    #[must_use]
    pub const fn from_bytes(bytes: [u8; 32]) -> Self {
        TrustedKey(bytes)
    }

    /// True if `signature` is a valid Ed25519 signature of `message` by this key (in one call:
    /// [`ImageCheck`] does it in slices).
    #[must_use]
    pub fn verifies(&self, message: &[u8], signature: &[u8; SIG_LEN]) -> bool {
        Verifier::verify(&self.0, message, signature)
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

/// What the firmware accepts as a model: its scalar type and capacities, and the model type an
/// image is decoded into.
pub trait ModelProfile {
    /// The model type (`asvm_core::Model<T, N, M, S, K>`).
    type Model;
    /// Header-only checks (scalar, dimension, capacities) for an early refusal.
    fn check_header(header: &Header) -> Result<(), FlashReason>;
    /// Decodes `model_file` into `model` as far as `budget` allows ([`ModelReader::step`]: every
    /// check of `Model::read_into`); the result once done.
    fn decode_step(
        reader: &mut ModelReader,
        model_file: &[u8],
        model: &mut Self::Model,
        budget: &mut Budget,
    ) -> Option<Result<(), FormatError>>;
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
    type Model = Model<T, N, M, S, K>;

    fn check_header(header: &Header) -> Result<(), FlashReason> {
        if header.version != FORMAT_VERSION {
            return Err(FlashReason::UnsupportedVersion);
        }
        header.check_fits::<T, N, M, S, K>().map_err(|e| reason_of(&e))
    }

    fn decode_step(
        reader: &mut ModelReader,
        model_file: &[u8],
        model: &mut Self::Model,
        budget: &mut Budget,
    ) -> Option<Result<(), FormatError>> {
        reader.step(model_file, model, budget)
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
/// signature against `key` (`BadSignature`), then everything `Model::read_into` checks (CRC,
/// version, capacities, contents, base-DS stability), decoding the model into `model` (which
/// then holds it; after a refusal it holds no classes). Returns the model file's length. In one
/// call: [`ImageCheck`] is the same check in slices.
pub fn verify_image<P: ModelProfile>(
    image: &[u8],
    key: &TrustedKey,
    model: &mut P::Model,
) -> Result<usize, FlashReason> {
    let mut check = ImageCheck::new();
    let mut budget = Budget::unlimited();
    loop {
        if let Some(r) = check.step::<P>(image, key, model, &mut budget) {
            return r;
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum CheckStage {
    Start,
    Signature,
    Model,
    Done(Result<usize, FlashReason>),
}

/// [`verify_image`] as a resumable computation: [`ImageCheck::step`] with a [`Budget`] per call
/// until it returns the result. The signature is checked by [`Verifier`] (SHA-512 and the curve
/// arithmetic a few field operations at a time), then the model is decoded by [`ModelReader`]
/// straight into the caller's model (the standby half of the firmware's bank): the check and
/// the decode are one pass, and a switch to the checked model needs no further work.
#[derive(Clone, Debug)]
pub struct ImageCheck {
    stage: CheckStage,
    model_len: usize,
    signature: Verifier,
    reader: ModelReader,
}

impl Default for ImageCheck {
    fn default() -> Self {
        Self::new()
    }
}

impl ImageCheck {
    /// A check at its start.
    #[must_use]
    pub const fn new() -> Self {
        ImageCheck { stage: CheckStage::Start, model_len: 0, signature: Verifier::idle(), reader: ModelReader::new() }
    }

    /// Starts over (in place: the state, 2.5 kB, is not built on the stack).
    pub fn restart(&mut self) {
        self.stage = CheckStage::Start;
        self.model_len = 0;
        self.reader = ModelReader::new();
    }

    /// What it is doing (for measurements and diagnostics).
    #[must_use]
    pub fn stage(&self) -> &'static str {
        match self.stage {
            CheckStage::Start => "framing",
            CheckStage::Signature => self.signature.stage(),
            CheckStage::Model => self.reader.stage(),
            CheckStage::Done(_) => "done",
        }
    }

    /// Advances the check of `image` (the same bytes, key and model on every call) as far as
    /// `budget` allows; the result of [`verify_image`] once done.
    pub fn step<P: ModelProfile>(
        &mut self,
        image: &[u8],
        key: &TrustedKey,
        model: &mut P::Model,
        budget: &mut Budget,
    ) -> Option<Result<usize, FlashReason>> {
        loop {
            match self.stage {
                CheckStage::Done(r) => return Some(r),
                CheckStage::Start => match Self::framing(image) {
                    Ok((len, sig)) => {
                        self.model_len = len;
                        self.signature.start(&key.0, sig);
                        self.stage = CheckStage::Signature;
                    }
                    Err(e) => self.stage = CheckStage::Done(Err(e)),
                },
                CheckStage::Signature => {
                    let model_file = image.get(..self.model_len).unwrap_or(&[]);
                    let ok = self.signature.step(model_file, budget)?;
                    self.stage = if !ok {
                        CheckStage::Done(Err(FlashReason::BadSignature))
                    } else {
                        match Header::parse(image).map_err(|e| reason_of(&e)).and_then(|h| P::check_header(&h)) {
                            Ok(()) => CheckStage::Model,
                            Err(e) => CheckStage::Done(Err(e)),
                        }
                    };
                }
                CheckStage::Model => {
                    let model_file = image.get(..self.model_len).unwrap_or(&[]);
                    let r = P::decode_step(&mut self.reader, model_file, model, budget)?;
                    self.stage = CheckStage::Done(r.map(|()| self.model_len).map_err(|e| reason_of(&e)));
                }
            }
        }
    }

    /// The header, the version and the signature trailer: the model file's length and the
    /// signature.
    fn framing(image: &[u8]) -> Result<(usize, &[u8; SIG_LEN]), FlashReason> {
        let h = Header::parse(image).map_err(|e| reason_of(&e))?;
        if h.version != FORMAT_VERSION {
            return Err(FlashReason::UnsupportedVersion);
        }
        let (model, sig) = split_signed(image).ok_or(FlashReason::BadSignature)?;
        Ok((model.len(), sig))
    }
}

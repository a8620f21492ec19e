//! The model file: a 16-byte header, a postcard body and a CRC-32 trailer (spec:
//! `docs/model-format.md`). [`Header`] is the typed view of the header; [`Model::read_into`]
//! (the decoder of [`crate::reader`]) decodes a file into a model in place and
//! [`Model::from_bytes`] returns one by value; both check every byte before they trust any and
//! never panic on any input. Writing goes through postcard.
//!
//! ```text
//! offset  size  field
//!      0     4  magic "ASVM"
//!      4     2  format version (u16 LE) = 2
//!      6     1  scalar type: 1 = f32, 2 = f64
//!      7     1  N, state dimension
//!      8     1  M, number of classes
//!      9     1  K, the most base-DS components of any class
//!     10     2  S, the most kernel centres of any class (u16 LE)
//!     12     4  body length in bytes (u32 LE)
//!     16     …  body: postcard encoding of the model
//!  16+len    4  CRC-32/ISO-HDLC of bytes 0 .. 16+len (u32 LE)
//! ```

use crate::check::InvalidModel;
use crate::model::{Capacity, CapacityError, Model, LABEL_CAPACITY};
use crate::scalar::{Scalar, ScalarKind};

/// The file magic.
pub const MAGIC: [u8; 4] = *b"ASVM";
/// The format version this crate reads and writes (2: a class carries the curvature Z after γ;
/// version 1, without it, is refused).
pub const FORMAT_VERSION: u16 = 2;
/// Header bytes.
pub const HEADER_LEN: usize = 16;
/// Trailer (CRC) bytes.
pub const CRC_LEN: usize = 4;

/// Byte ranges of the header fields.
pub mod field {
    /// A byte range.
    pub type Field = core::ops::Range<usize>;
    /// Magic.
    pub const MAGIC: Field = 0..4;
    /// Format version.
    pub const VERSION: Field = 4..6;
    /// Scalar type.
    pub const SCALAR: usize = 6;
    /// Dimension N.
    pub const DIM: usize = 7;
    /// Classes M.
    pub const CLASSES: usize = 8;
    /// Components K.
    pub const COMPONENTS: usize = 9;
    /// Centres S.
    pub const CENTRES: Field = 10..12;
    /// Body length.
    pub const BODY_LEN: Field = 12..16;
}

/// CRC-32/ISO-HDLC (the zlib/PNG CRC) of `bytes`: [`crate::crc::crc32`], here too as the format's
/// CRC.
pub use crate::crc::crc32;

/// Why bytes are not a usable model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FormatError {
    /// Fewer bytes than the header says there are.
    Truncated {
        /// Bytes the header (or the fixed header) requires.
        needed: usize,
        /// Bytes there are.
        got: usize,
    },
    /// More bytes than the header says there are.
    TrailingBytes {
        /// How many extra.
        extra: usize,
    },
    /// The first four bytes are not `ASVM`.
    BadMagic,
    /// A format version this code does not read.
    UnsupportedVersion {
        /// The version in the file.
        found: u16,
    },
    /// The CRC trailer does not match the contents.
    BadCrc {
        /// CRC stored in the file.
        stored: u32,
        /// CRC of the contents.
        computed: u32,
    },
    /// The scalar byte is unknown or not the evaluator's scalar type.
    ScalarMismatch {
        /// The byte in the file.
        found: u8,
        /// The evaluator's.
        expected: u8,
    },
    /// The model's state dimension is not the evaluator's.
    DimensionMismatch {
        /// N in the file.
        found: usize,
        /// The evaluator's N.
        expected: usize,
    },
    /// The model needs more room than the evaluator has.
    CapacityExceeded(CapacityError),
    /// The body is not a valid postcard encoding of a model.
    MalformedBody,
    /// The body disagrees with the header's counts (which header field).
    HeaderMismatch(&'static str),
    /// The model's contents fail validation (non-finite numbers, unstable base DS, …).
    Invalid(InvalidModel),
    /// The output buffer is too small to encode the model.
    BufferTooSmall {
        /// Bytes needed (an upper bound when encoding failed part way).
        needed: usize,
    },
}

impl core::fmt::Display for FormatError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FormatError::Truncated { needed, got } => {
                write!(f, "truncated: needs {needed} bytes, got {got}")
            }
            FormatError::TrailingBytes { extra } => write!(f, "{extra} unexpected bytes after the CRC"),
            FormatError::BadMagic => f.write_str("not a model file (bad magic)"),
            FormatError::UnsupportedVersion { found } => {
                write!(f, "unsupported format version {found} (this build reads {FORMAT_VERSION})")?;
                if *found == 1 {
                    f.write_str(
                        " (format version 1 has no curvature term: re-train the model with this build's `asvm fit`)",
                    )?;
                }
                Ok(())
            }
            FormatError::BadCrc { stored, computed } => {
                write!(f, "CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")
            }
            FormatError::ScalarMismatch { found, expected } => {
                write!(f, "scalar type {found} in file, evaluator uses {expected} (1 = f32, 2 = f64)")
            }
            FormatError::DimensionMismatch { found, expected } => {
                write!(f, "dimension {found} in file, evaluator has {expected}")
            }
            FormatError::CapacityExceeded(e) => write!(f, "{e}"),
            FormatError::MalformedBody => f.write_str("malformed body"),
            FormatError::HeaderMismatch(field) => write!(f, "body disagrees with header field {field}"),
            FormatError::Invalid(e) => write!(f, "invalid model: {e}"),
            FormatError::BufferTooSmall { needed } => write!(f, "output buffer too small: needs {needed} bytes"),
        }
    }
}

/// The message already names the inner capacity or validation error, so there is no source.
impl core::error::Error for FormatError {}

impl From<InvalidModel> for FormatError {
    fn from(e: InvalidModel) -> Self {
        FormatError::Invalid(e)
    }
}

/// The decoded header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Format version.
    pub version: u16,
    /// The raw scalar byte.
    pub scalar: u8,
    /// N.
    pub dim: u8,
    /// M.
    pub classes: u8,
    /// The most components of any class.
    pub components: u8,
    /// The most centres of any class.
    pub centres: u16,
    /// Body bytes.
    pub body_len: u32,
}

impl Header {
    /// Reads the header from the start of `bytes` (checks length and magic only).
    pub fn parse(bytes: &[u8]) -> Result<Header, FormatError> {
        let h =
            bytes.get(..HEADER_LEN).ok_or(FormatError::Truncated { needed: HEADER_LEN + CRC_LEN, got: bytes.len() })?;
        if h[field::MAGIC] != MAGIC {
            return Err(FormatError::BadMagic);
        }
        let u16_at = |r: field::Field| u16::from_le_bytes([h[r.start], h[r.start + 1]]);
        let b = &h[field::BODY_LEN];
        Ok(Header {
            version: u16_at(field::VERSION),
            scalar: h[field::SCALAR],
            dim: h[field::DIM],
            classes: h[field::CLASSES],
            components: h[field::COMPONENTS],
            centres: u16_at(field::CENTRES),
            body_len: u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        })
    }

    /// Writes the header into the first [`HEADER_LEN`] bytes of `out` (which must be that long).
    pub fn emit(&self, out: &mut [u8]) {
        out[field::MAGIC].copy_from_slice(&MAGIC);
        out[field::VERSION].copy_from_slice(&self.version.to_le_bytes());
        out[field::SCALAR] = self.scalar;
        out[field::DIM] = self.dim;
        out[field::CLASSES] = self.classes;
        out[field::COMPONENTS] = self.components;
        out[field::CENTRES].copy_from_slice(&self.centres.to_le_bytes());
        out[field::BODY_LEN].copy_from_slice(&self.body_len.to_le_bytes());
    }

    /// Total file length the header announces.
    pub fn file_len(&self) -> usize {
        HEADER_LEN + self.body_len as usize + CRC_LEN
    }

    /// Checks the whole file's framing: magic, version, length, CRC. Returns the header and the
    /// body. Everything after this may trust that the bytes are what the writer wrote.
    pub fn check_framing(bytes: &[u8]) -> Result<(Header, &[u8]), FormatError> {
        let h = Header::parse(bytes)?;
        if h.version != FORMAT_VERSION {
            return Err(FormatError::UnsupportedVersion { found: h.version });
        }
        let needed = h.file_len();
        if bytes.len() < needed {
            return Err(FormatError::Truncated { needed, got: bytes.len() });
        }
        if bytes.len() > needed {
            return Err(FormatError::TrailingBytes { extra: bytes.len() - needed });
        }
        let (content, trailer) = bytes.split_at(needed - CRC_LEN);
        let stored = u32::from_le_bytes([trailer[0], trailer[1], trailer[2], trailer[3]]);
        let computed = crc32(content);
        if stored != computed {
            return Err(FormatError::BadCrc { stored, computed });
        }
        Ok((h, &content[HEADER_LEN..]))
    }

    /// Checks that a model with this header fits an evaluator of scalar `T` and capacities
    /// `N, M, S, K`.
    pub fn check_fits<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
        &self,
    ) -> Result<(), FormatError> {
        if ScalarKind::from_byte(self.scalar) != Some(T::KIND) {
            return Err(FormatError::ScalarMismatch { found: self.scalar, expected: T::KIND as u8 });
        }
        if self.dim as usize != N {
            return Err(FormatError::DimensionMismatch { found: self.dim as usize, expected: N });
        }
        let cap = |what, needed: usize, capacity: usize| {
            if needed > capacity {
                Err(FormatError::CapacityExceeded(CapacityError { what, needed, capacity }))
            } else {
                Ok(())
            }
        };
        cap(Capacity::Classes, self.classes as usize, M)?;
        cap(Capacity::Centres, self.centres as usize, S)?;
        cap(Capacity::Components, self.components as usize, K)
    }
}

impl<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize> Model<T, N, M, S, K> {
    /// An upper bound of the encoded length of any model of this type, header and CRC included.
    pub const MAX_BYTES: usize = {
        let t = core::mem::size_of::<T>();
        let varint = 10; // postcard's worst case for a usize length
        let component = t * (2 + N + 2 * N * N);
        let base = 1 + t * N * N + varint + K * component;
        let centre = t * (2 * N + 2);
        let class = varint + LABEL_CAPACITY + t * (2 * N + 2 + N * N) + varint + S * centre + base;
        HEADER_LEN + CRC_LEN + 2 * t + varint + M * class
    };

    /// The header this model is written with.
    pub fn header(&self, body_len: usize) -> Header {
        Header {
            version: FORMAT_VERSION,
            scalar: T::KIND as u8,
            dim: N as u8,
            classes: self.classes.len() as u8,
            components: self.max_components() as u8,
            centres: self.max_centres() as u16,
            body_len: body_len as u32,
        }
    }

    /// Validates the model and writes the file into `out`; returns the bytes used.
    pub fn to_bytes(&self, out: &mut [u8]) -> Result<usize, FormatError> {
        self.validate()?;
        if N > u8::MAX as usize || M > u8::MAX as usize || K > u8::MAX as usize || S > u16::MAX as usize {
            return Err(FormatError::HeaderMismatch("capacity too large for the header"));
        }
        if out.len() < HEADER_LEN + CRC_LEN {
            return Err(FormatError::BufferTooSmall { needed: Self::MAX_BYTES });
        }
        let room = out.len() - CRC_LEN;
        let body_len = postcard::to_slice(self, &mut out[HEADER_LEN..room])
            .map_err(|_| FormatError::BufferTooSmall { needed: Self::MAX_BYTES })?
            .len();
        self.header(body_len).emit(&mut out[..HEADER_LEN]);
        let end = HEADER_LEN + body_len;
        let crc = crc32(&out[..end]);
        out[end..end + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
        Ok(end + CRC_LEN)
    }

    /// Parses and validates a model file, returning the model by value: [`Model::read_into`]
    /// into a new model. Every check of the spec runs before a model is returned; no input makes
    /// this panic. The value passes through the stack (a `profile::Standard<f32, 3>` is 728 kB):
    /// for large capacities decode into a model that lives elsewhere with [`Model::read_into`]
    /// (e.g. into a `Model::boxed()`, feature `std`).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, FormatError> {
        let mut model = Self::new(T::ZERO, T::ZERO);
        model.read_into(bytes)?;
        Ok(model)
    }
}

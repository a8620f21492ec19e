//! Ed25519 keys and signed model images for the model flash (`docs/model-flash.md`).
//!
//! - `asvm keygen -o KEY` writes the secret key to `KEY` as PKCS#8 PEM (`-----BEGIN PRIVATE
//!   KEY-----`, what `openssl pkey -in KEY` reads; mode 0600, never overwritten) and the 32-byte
//!   raw public key to `KEY.pub` (what the firmware trusts, e.g. via `include_bytes!`). Both are
//!   written or neither. A secret key is recognised by its content, so a public key given as
//!   `--key` is refused rather than used as a seed.
//! - `asvm sign MODEL --key KEY -o SIGNED` writes `MODEL ‖ "ASIG" ‖ Ed25519(MODEL)`: the model
//!   file unchanged, then a 68-byte trailer with the signature over all of its bytes.

use std::io::Read;
use std::path::{Path, PathBuf};

use asvm_core::Header;
use ed25519_compact::{KeyPair, PublicKey, SecretKey, Seed, Signature};

use crate::error::{Result, TrainError};
use crate::model_io::read_model;
use crate::outputs::Outputs;

/// Magic at the start of the signature trailer.
pub const SIG_MAGIC: [u8; 4] = *b"ASIG";
/// Bytes the signature trailer adds: magic + 64-byte Ed25519 signature.
pub const SIG_TRAILER_LEN: usize = 4 + 64;
/// Bytes of the secret key file (the Ed25519 seed).
pub const SECRET_LEN: usize = 32;
/// Bytes of the public key file.
pub const PUBLIC_LEN: usize = 32;

/// The public key file next to `key`: `KEY.pub`.
pub fn public_path(key: &Path) -> PathBuf {
    let mut p = key.as_os_str().to_owned();
    p.push(".pub");
    p.into()
}

/// A fresh key pair from 32 bytes of the OS's randomness (`/dev/urandom`).
pub fn generate() -> Result<KeyPair> {
    let path = Path::new("/dev/urandom");
    let mut seed = [0u8; SECRET_LEN];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut seed)).map_err(|e| TrainError::io(path, e))?;
    Ok(KeyPair::from_seed(Seed::new(seed)))
}

/// The key pair of a seed.
pub fn keypair_from_seed(seed: [u8; SECRET_LEN]) -> KeyPair {
    KeyPair::from_seed(Seed::new(seed))
}

/// Writes `key` (PKCS#8 PEM, mode 0600) and `key.pub` (32 raw bytes), both created new (an
/// existing file is an error; neither is ever replaced) and both or neither. Returns the public
/// key's path.
pub fn write_keypair(key: &Path, kp: &KeyPair) -> Result<PathBuf> {
    let pub_path = public_path(key);
    let mut outs = Outputs::new();
    outs.output(key, "--output").output(&pub_path, "the public key");
    outs.check()?;
    outs.put_new(key, kp.sk.to_pem().as_bytes(), 0o600)?;
    outs.put_new(&pub_path, &kp.pk[..], 0o644)?;
    outs.commit()?;
    Ok(pub_path)
}

/// `asvm keygen -o KEY`.
pub fn keygen(key: &Path) -> Result<PathBuf> {
    write_keypair(key, &generate()?)
}

/// Reads a secret key file (PKCS#8 PEM, as [`write_keypair`] writes).
pub fn read_secret(path: &Path) -> Result<KeyPair> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    let bad = |msg: String| TrainError::Dataset { path: path.into(), msg };
    let text = std::str::from_utf8(&bytes).ok().filter(|t| t.contains("-----BEGIN PRIVATE KEY-----"));
    let Some(text) = text else {
        return Err(bad(if bytes.len() == PUBLIC_LEN {
            format!(
                "not a secret key: {PUBLIC_LEN} raw bytes, as a public key (KEY.pub) is; give the key file \
                 `asvm keygen` wrote without .pub (secret keys are PEM since this version; make a new pair)"
            )
        } else {
            format!("not a secret key: expected a PEM 'PRIVATE KEY' (from `asvm keygen`), found {} bytes", bytes.len())
        }));
    };
    let sk = SecretKey::from_pem(text).map_err(|e| bad(format!("not an Ed25519 secret key: {e}")))?;
    Ok(KeyPair { pk: sk.public_key(), sk })
}

/// Reads a public key file (32 bytes).
pub fn read_public(path: &Path) -> Result<PublicKey> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    PublicKey::from_slice(&bytes).map_err(|_| TrainError::Dataset {
        path: path.into(),
        msg: format!("not an asvm public key: {} bytes, expected {PUBLIC_LEN}", bytes.len()),
    })
}

/// The signed image of a model file. The model's framing (magic, version, length, CRC) is checked
/// first; an image that is already signed is refused.
pub fn sign_model(model: &[u8], kp: &KeyPair) -> std::result::Result<Vec<u8>, String> {
    if let Ok(h) = Header::parse(model) {
        if model.len() == h.file_len() + SIG_TRAILER_LEN && model[h.file_len()..h.file_len() + 4] == SIG_MAGIC {
            return Err("already signed".into());
        }
    }
    Header::check_framing(model).map_err(|e| e.to_string())?;
    let sig = kp.sk.sign(model, None);
    let mut out = Vec::with_capacity(model.len() + SIG_TRAILER_LEN);
    out.extend_from_slice(model);
    out.extend_from_slice(&SIG_MAGIC);
    out.extend_from_slice(&sig[..]);
    Ok(out)
}

/// Checks a signed image against a public key: the model framing, the trailer and the signature.
/// Returns the model file's length.
pub fn verify_signed(image: &[u8], pk: &PublicKey) -> std::result::Result<usize, String> {
    let h = Header::parse(image).map_err(|e| e.to_string())?;
    let n = h.file_len();
    if image.len() != n + SIG_TRAILER_LEN || image[n..n + 4] != SIG_MAGIC {
        return Err("not a signed model image (no signature trailer)".into());
    }
    Header::check_framing(&image[..n]).map_err(|e| e.to_string())?;
    let sig = Signature::from_slice(&image[n + 4..]).map_err(|_| "malformed signature".to_string())?;
    pk.verify(&image[..n], &sig).map_err(|_| "signature does not verify".to_string())?;
    Ok(n)
}

/// The model file inside `image`: the bytes before a signature trailer when `image` is a signed
/// image (the model's header, then exactly [`SIG_TRAILER_LEN`] bytes starting with
/// [`SIG_MAGIC`]), with `true`; otherwise `image` itself, with `false`. Nothing is verified:
/// [`verify_signed`] checks the signature.
pub fn model_of_image(image: &[u8]) -> (&[u8], bool) {
    if let Ok(h) = Header::parse(image) {
        let n = h.file_len();
        if image.len() == n + SIG_TRAILER_LEN && image[n..n + 4] == SIG_MAGIC {
            return (&image[..n], true);
        }
    }
    (image, false)
}

/// `asvm sign MODEL --key KEY -o SIGNED`: checks the model as every reader does (the whole
/// format, not only its framing), signs, and writes atomically. The output may be neither input.
pub fn sign_file(model: &Path, key: &Path, output: &Path) -> Result<usize> {
    let mut outs = Outputs::new();
    outs.input(model).input(key).output(output, "--output");
    outs.check()?;
    let kp = read_secret(key)?;
    let bytes = std::fs::read(model).map_err(|e| TrainError::io(model, e))?;
    if !model_of_image(&bytes).1 {
        let (_, h) = read_model(model)?;
        crate::model_io::check_model(&bytes, &h, model)?;
    }
    let signed = sign_model(&bytes, &kp).map_err(|msg| TrainError::Dataset { path: model.into(), msg })?;
    outs.put(output, &signed)?;
    outs.commit()?;
    Ok(signed.len())
}

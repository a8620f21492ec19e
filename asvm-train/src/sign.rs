//! Ed25519 keys and signed model images for the model flash (`docs/model-flash.md`).
//!
//! - `asvm keygen -o KEY` writes the secret key to `KEY` as PKCS#8 PEM (`-----BEGIN PRIVATE
//!   KEY-----`, what `openssl pkey -in KEY` reads; mode 0600, never overwritten) and the public key
//!   to `KEY.pub` as SubjectPublicKeyInfo PEM (`-----BEGIN PUBLIC KEY-----`, what `openssl pkey
//!   -pubin -in KEY.pub` reads; byte for byte what `openssl pkey -in KEY -pubout` prints). Both are
//!   written or neither. A secret key is recognised by its content, so a public key given as
//!   `--key` is refused rather than used as a seed.
//! - Every reader of a public key file ([`read_public`]: `asvm verify --key`, the Python
//!   package's `asvm.load(key=)`; and `asvm-firmware --trusted-key`) takes that PEM, and also the
//!   32 raw bytes that `KEY.pub` held before (older key pairs keep working). Firmware that compiles
//!   its key in takes the 32 raw bytes (`TrustedKey::from_bytes`): `openssl pkey -pubin -in
//!   KEY.pub -outform DER | tail -c 32` (the DER is a fixed 12-byte prefix and the key).
//! - `asvm sign MODEL --key KEY -o SIGNED` writes `MODEL ‖ "ASIG" ‖ Ed25519(MODEL)`: the model
//!   file unchanged, then a 68-byte trailer with the signature over all of its bytes.
//! - Every command that reads a model file reads a signed image too ([`split_image`], through
//!   `model_io::read_model`), without verifying it; `asvm verify MODEL --key KEY.pub`
//!   ([`verify_file`]) checks the signature.

use std::io::Read;
use std::path::{Path, PathBuf};

use asvm_core::Header;
use ed25519_compact::{KeyPair, PublicKey, SecretKey, Seed, Signature};

use crate::error::{Result, TrainError};
use crate::outputs::Outputs;

/// Magic at the start of the signature trailer.
pub const SIG_MAGIC: [u8; 4] = *b"ASIG";
/// Bytes the signature trailer adds: magic + 64-byte Ed25519 signature.
pub const SIG_TRAILER_LEN: usize = SIG_MAGIC.len() + SIG_LEN;
/// Bytes of the secret key file (the Ed25519 seed).
pub const SECRET_LEN: usize = 32;
/// Bytes of a raw public key (what `KEY.pub` held before it was PEM; still read).
pub const PUBLIC_LEN: usize = 32;
/// Bytes of an Ed25519 signature.
pub const SIG_LEN: usize = 64;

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

/// Writes `key` (PKCS#8 PEM, mode 0600) and `key.pub` (SubjectPublicKeyInfo PEM, [`public_pem`]),
/// both created new (an existing file is an error; neither is ever replaced) and both or neither.
/// Returns the public key's path.
pub fn write_keypair(key: &Path, kp: &KeyPair) -> Result<PathBuf> {
    let pub_path = public_path(key);
    let mut outs = Outputs::new();
    outs.output(key, "--output").output(&pub_path, "the public key");
    outs.check()?;
    outs.put_new(key, kp.sk.to_pem().as_bytes(), 0o600)?;
    outs.put_new(&pub_path, public_pem(&kp.pk).as_bytes(), 0o644)?;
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
        let public = std::str::from_utf8(&bytes).is_ok_and(|t| t.contains("-----BEGIN PUBLIC KEY-----"));
        return Err(bad(if public {
            "not a secret key: a PEM public key (KEY.pub); give the key file `asvm keygen` wrote without .pub".into()
        } else if bytes.len() == PUBLIC_LEN {
            format!(
                "not a secret key: {PUBLIC_LEN} raw bytes, as an older public key (KEY.pub) is; give the key \
                 file `asvm keygen` wrote without .pub (secret keys are PEM since this version; make a new pair)"
            )
        } else {
            format!("not a secret key: expected a PEM 'PRIVATE KEY' (from `asvm keygen`), found {} bytes", bytes.len())
        }));
    };
    let sk = SecretKey::from_pem(text).map_err(|source| TrainError::Key {
        path: path.into(),
        what: "not an Ed25519 secret key".into(),
        source,
    })?;
    Ok(KeyPair { pk: sk.public_key(), sk })
}

/// The public key file's contents: SubjectPublicKeyInfo PEM (`-----BEGIN PUBLIC KEY-----`, one
/// base64 line of the 44-byte DER), as `openssl pkey -pubout` writes it.
pub fn public_pem(pk: &PublicKey) -> String {
    pk.to_pem()
}

/// Reads a public key file: PEM (`-----BEGIN PUBLIC KEY-----`, [`public_pem`]) or the 32 raw
/// bytes of older key pairs. Anything else is an error saying what the file is instead.
pub fn read_public(path: &Path) -> Result<PublicKey> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    if let Ok(raw) = <[u8; PUBLIC_LEN]>::try_from(&bytes[..]) {
        return Ok(PublicKey::new(raw));
    }
    let bad = |msg: String| TrainError::Dataset { path: path.into(), msg };
    let text = std::str::from_utf8(&bytes).unwrap_or("");
    if text.contains("-----BEGIN PUBLIC KEY-----") {
        PublicKey::from_pem(text).map_err(|source| TrainError::Key {
            path: path.into(),
            what: "not an Ed25519 public key".into(),
            source,
        })
    } else if text.contains("PRIVATE KEY-----") {
        Err(bad("a secret key, not a public key: give KEY.pub, the file `asvm keygen` wrote beside it".into()))
    } else {
        Err(bad(format!(
            "not a public key: expected a PEM 'PUBLIC KEY' (KEY.pub from `asvm keygen`) or {PUBLIC_LEN} raw bytes, \
             found {} bytes",
            bytes.len()
        )))
    }
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The signed image of a model file. The model's framing (magic, version, length, CRC) is checked
/// first; an image that is already signed is refused.
pub fn sign_model(model: &[u8], kp: &KeyPair) -> std::result::Result<Vec<u8>, String> {
    if trailer_at(model).is_some() {
        return Err("already signed".into());
    }
    Header::check_framing(model).map_err(|e| e.to_string())?;
    let sig = kp.sk.sign(model, None);
    let mut out = Vec::with_capacity(model.len() + SIG_TRAILER_LEN);
    out.extend_from_slice(model);
    out.extend_from_slice(&SIG_MAGIC);
    out.extend_from_slice(&sig[..]);
    Ok(out)
}

/// Checks a signed image against a public key: the trailer, the signature, then the model's
/// framing (the firmware's order: a byte changed after signing is a signature that does not
/// verify). Returns the model file's length.
pub fn verify_signed(image: &[u8], pk: &PublicKey) -> std::result::Result<usize, String> {
    let n = trailer_at(image).ok_or_else(|| "not a signed model image (no signature trailer)".to_string())?;
    if !signature_verifies(image, n, pk) {
        return Err("signature does not verify".into());
    }
    Header::check_framing(&image[..n]).map_err(|e| e.to_string())?;
    Ok(n)
}

/// True if the trailer of `image` at `n` ([`trailer_at`]) holds `pk`'s signature of `image[..n]`.
fn signature_verifies(image: &[u8], n: usize, pk: &PublicKey) -> bool {
    Signature::from_slice(&image[n + 4..]).is_ok_and(|sig| pk.verify(&image[..n], &sig).is_ok())
}

/// The model file inside `image`: the bytes before a signature trailer when `image` is a signed
/// image (the model's header, then exactly [`SIG_TRAILER_LEN`] bytes starting with
/// [`SIG_MAGIC`]), with `true`; otherwise `image` itself, with `false`. Nothing is verified:
/// [`verify_signed`] checks the signature.
pub fn model_of_image(image: &[u8]) -> (&[u8], bool) {
    match trailer_at(image) {
        Some(n) => (&image[..n], true),
        None => (image, false),
    }
}

/// Where the signature trailer of `image` starts: the model's length from its header, if exactly
/// [`SIG_TRAILER_LEN`] bytes starting with [`SIG_MAGIC`] follow it (nothing else is checked).
fn trailer_at(image: &[u8]) -> Option<usize> {
    let n = Header::parse(image).ok()?.file_len();
    (image.len() == n + SIG_TRAILER_LEN && image[n..n + 4] == SIG_MAGIC).then_some(n)
}

/// The model file and, for a signed image, its (unverified) signature: what every command that
/// reads a model file reads ([`crate::model_io::read_model`]). A file is a signed image when its
/// model's header is followed by exactly [`SIG_TRAILER_LEN`] bytes starting with [`SIG_MAGIC`];
/// the model before the trailer must then pass the framing checks (magic, version, length, CRC).
/// Anything else must be a model file by itself: more bytes after a model than a trailer, a cut
/// trailer, or a trailer without its magic is an error.
pub fn split_image(image: &[u8]) -> std::result::Result<(&[u8], Option<&[u8; SIG_LEN]>), String> {
    if let Ok(h) = Header::parse(image) {
        let n = h.file_len();
        if let Some(extra) = image.get(n..).filter(|e| !e.is_empty()) {
            if let Some(sig) = extra.strip_prefix(&SIG_MAGIC).and_then(|s| <&[u8; SIG_LEN]>::try_from(s).ok()) {
                Header::check_framing(&image[..n]).map_err(|e| format!("the model of a signed image: {e}"))?;
                return Ok((&image[..n], Some(sig)));
            }
            if extra.starts_with(&SIG_MAGIC) {
                return Err(format!(
                    "{} bytes after the model starting with 'ASIG': not a signature trailer ('ASIG' and a \
                     {SIG_LEN}-byte signature, {SIG_TRAILER_LEN} bytes)",
                    extra.len()
                ));
            }
        }
    }
    Header::check_framing(image).map_err(|e| e.to_string())?;
    Ok((image, None))
}

/// `asvm verify MODEL --key PUB`: the signature of the signed image MODEL verifies with the public
/// key in PUB, and the model passes every check of the format. Returns the line to print (the
/// key, the model's length, CRC-32 and SHA-512 as in its fit report's `model_file`). An unsigned
/// model, a signature that does not verify (another key, or a byte changed after signing) and a
/// malformed file are errors naming the file ([`TrainError::Dataset`], exit status 2).
pub fn verify_file(model: &Path, key: &Path) -> Result<String> {
    let pk = read_public(key)?;
    let image = std::fs::read(model).map_err(|e| TrainError::io(model, e))?;
    let bad = |msg: String| TrainError::Dataset { path: model.into(), msg };
    // The signature first, as the firmware does: a changed byte is a signature that does not verify.
    let Some(n) = trailer_at(&image) else {
        return Err(bad(match split_image(&image) {
            Ok(_) => "not signed: a model file without a signature trailer (`asvm sign` writes one)".into(),
            Err(e) => format!("not a signed model image: {e}"),
        }));
    };
    if !signature_verifies(&image, n, &pk) {
        return Err(bad(format!(
            "the signature does not verify with {} (signed with another key, or changed after signing)",
            key.display()
        )));
    }
    let (h, _) = Header::check_framing(&image[..n]).map_err(|e| bad(e.to_string()))?;
    crate::model_io::check_model(&image[..n], &h, model)?;
    let crc = u32::from_le_bytes(image[n - 4..n].try_into().expect("4 bytes"));
    Ok(format!(
        "{}: signature OK: Ed25519 key {} ({}), model {n} bytes, CRC-32 {crc:08x}, SHA-512 {}",
        model.display(),
        key.display(),
        hex(&pk[..]),
        crate::analysis::report::model_digest(&image[..n])
    ))
}

/// `asvm sign MODEL --key KEY -o SIGNED`: checks the model as every reader does (the whole
/// format, not only its framing), signs, and writes atomically. The output may be neither input;
/// a signed image is refused.
pub fn sign_file(model: &Path, key: &Path, output: &Path) -> Result<usize> {
    let mut outs = Outputs::new();
    outs.input(model).input(key).output(output, "--output");
    outs.check()?;
    let kp = read_secret(key)?;
    let f = crate::model_io::read_model_file(model)?;
    let bad = |msg: String| TrainError::Dataset { path: model.into(), msg };
    if f.signature.is_some() {
        return Err(bad("already signed".into()));
    }
    crate::model_io::check_model(&f.bytes, &f.header, model)?;
    let signed = sign_model(&f.bytes, &kp).map_err(bad)?;
    outs.put(output, &signed)?;
    outs.commit()?;
    Ok(signed.len())
}

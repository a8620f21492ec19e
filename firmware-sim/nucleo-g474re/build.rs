//! Puts `memory.x` where cortex-m-rt's `link.x` finds it, and compiles in the trusted public key.
//!
//! `ASVM_TRUSTED_KEY` names the key file: the PEM `KEY.pub` of `asvm keygen`, or its 32 raw bytes.
//! Without it the firmware trusts the all-zero key, which verifies no signature: it then refuses
//! every model (a build for size reports and CI, not for a robot).
use std::{env, fs, path::PathBuf};

fn key_bytes(path: &str) -> [u8; 32] {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("ASVM_TRUSTED_KEY={path}: {e}"));
    if let Ok(raw) = <[u8; 32]>::try_from(bytes.as_slice()) {
        return raw;
    }
    let text = std::str::from_utf8(&bytes).unwrap_or_else(|_| panic!("ASVM_TRUSTED_KEY={path}: not PEM, not 32 bytes"));
    let pk = ed25519_compact::PublicKey::from_pem(text)
        .unwrap_or_else(|e| panic!("ASVM_TRUSTED_KEY={path}: not an Ed25519 PEM public key: {e}"));
    *pk
}

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    fs::write(out.join("memory.x"), include_bytes!("memory.x")).expect("write memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=ASVM_TRUSTED_KEY");
    let key = match env::var("ASVM_TRUSTED_KEY") {
        Ok(path) if !path.is_empty() => {
            println!("cargo:rerun-if-changed={path}");
            key_bytes(&path)
        }
        _ => [0; 32],
    };
    let text = format!("/// The Ed25519 public key models must be signed with (build.rs).\npub const TRUSTED_KEY: [u8; 32] = {key:?};\n");
    fs::write(out.join("trusted_key.rs"), text).expect("write trusted_key.rs");
}

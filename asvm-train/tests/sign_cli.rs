//! `asvm keygen` / `asvm sign`, and that the firmware's verifier accepts what they write.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;

use asvm_core::{BaseDs, Centre, Class, Model};
use asvm_firmware::flash::{verify_image, ModelProfile, StandardProfile, TrustedKey};
use asvm_train::sign::{
    keypair_from_seed, public_path, read_public, read_secret, sign_model, verify_signed, write_keypair,
};

/// A standby bank for `verify_image`'s decode, on the heap.
fn bank() -> Box<<StandardProfile as ModelProfile>::Model> {
    <<StandardProfile as ModelProfile>::Model>::boxed()
}

fn model_file() -> Vec<u8> {
    let mut m: Box<Model<f32, 3, 2, 8, 1>> = Box::new(Model::new(0.05, 0.1));
    let a = [[-1.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 0.0, -1.5]];
    let p = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut c = Class::new("grasp", [0.1, 0.2, 0.3], 2.0, 0.1, [0.0; 3], BaseDs::linear(a, p).unwrap()).unwrap();
    c.set_centres(&[Centre::new([0.5, 0.2, 0.3], 0.5, 0.2, [-1.0, 0.0, 0.0])]).unwrap();
    m.push_class(c).unwrap();
    let mut out = vec![0u8; Model::<f32, 3, 2, 8, 1>::MAX_BYTES];
    let n = m.to_bytes(&mut out).unwrap();
    out.truncate(n);
    out
}

fn asvm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_asvm")).args(args).output().unwrap()
}

fn one_line_error(out: &std::process::Output) -> String {
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.starts_with("asvm: error: "), "{err}");
    err
}

#[test]
fn signed_images_verify_on_the_host_and_in_the_firmware() {
    let model = model_file();
    let kp = keypair_from_seed([3; 32]);
    let signed = sign_model(&model, &kp).unwrap();
    assert_eq!(&signed[..model.len()], &model[..]);
    assert_eq!(&signed[model.len()..model.len() + 4], b"ASIG");
    assert_eq!(signed.len(), model.len() + 68);
    assert_eq!(verify_signed(&signed, &kp.pk), Ok(model.len()));
    // The firmware's check decodes the model into its standby model.
    let mut standby = asvm_core::profile::Standard::<f32, 3>::boxed();
    assert_eq!(
        verify_image::<StandardProfile>(&signed, &TrustedKey::from_bytes(*kp.pk), &mut standby),
        Ok(model.len())
    );
    // Another key, a flipped bit, an unsigned file, signing twice.
    let other = keypair_from_seed([4; 32]);
    assert!(verify_signed(&signed, &other.pk).is_err());
    assert!(verify_image::<StandardProfile>(&signed, &TrustedKey::from_bytes(*other.pk), &mut standby).is_err());
    let mut bad = signed.clone();
    bad[20] ^= 1;
    assert!(verify_signed(&bad, &kp.pk).is_err());
    assert!(verify_signed(&model, &kp.pk).is_err());
    assert_eq!(sign_model(&signed, &kp), Err("already signed".to_string()));
    assert!(sign_model(&model[..model.len() - 1], &kp).is_err());
    // Deterministic (RFC 8032).
    assert_eq!(sign_model(&model, &kp).unwrap(), signed);
}

#[test]
fn keygen_and_sign_commands() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("model.key");
    let k = key.to_str().unwrap();
    let out = asvm(&["keygen", "-o", k]);
    assert!(out.status.success(), "{out:?}");
    let secret = std::fs::read(&key).unwrap();
    let public = std::fs::read(public_path(&key)).unwrap();
    assert!(secret.starts_with(b"-----BEGIN PRIVATE KEY-----\n"), "PKCS#8 PEM");
    assert!(public.starts_with(b"-----BEGIN PUBLIC KEY-----\n"), "SubjectPublicKeyInfo PEM");
    assert_eq!(std::fs::metadata(&key).unwrap().permissions().mode() & 0o777, 0o600);
    let public: [u8; 32] = *read_public(&public_path(&key)).unwrap();
    assert_eq!(&read_secret(&key).unwrap().pk[..], &public[..]);
    // Never overwrites a key.
    let err = one_line_error(&asvm(&["keygen", "-o", k]));
    assert!(err.contains("exists"), "{err}");
    assert_eq!(std::fs::read(&key).unwrap(), secret);

    let model = dir.path().join("m.asvm");
    std::fs::write(&model, model_file()).unwrap();
    let signed = dir.path().join("m.signed");
    let out = asvm(&["sign", model.to_str().unwrap(), "--key", k, "-o", signed.to_str().unwrap()]);
    assert!(out.status.success(), "{out:?}");
    let image = std::fs::read(&signed).unwrap();
    let pk = read_public(&public_path(&key)).unwrap();
    assert_eq!(verify_signed(&image, &pk), Ok(model_file().len()));
    assert_eq!(
        verify_image::<StandardProfile>(&image, &TrustedKey::from_bytes(public), &mut bank()),
        Ok(model_file().len())
    );

    // Errors: one line, exit 2, nothing written.
    let none = dir.path().join("none");
    let cases: [(&[&str], &str); 4] = [
        (&["sign", none.to_str().unwrap(), "--key", k, "-o", none.to_str().unwrap()], "none"),
        (
            &["sign", model.to_str().unwrap(), "--key", model.to_str().unwrap(), "-o", none.to_str().unwrap()],
            "secret key",
        ),
        (&["sign", signed.to_str().unwrap(), "--key", k, "-o", none.to_str().unwrap()], "already signed"),
        (&["sign", key.to_str().unwrap(), "--key", k, "-o", none.to_str().unwrap()], "m"),
    ];
    for (args, needle) in cases {
        let err = one_line_error(&asvm(args));
        assert!(err.contains(needle), "{err}");
        assert!(!Path::new(&none).exists());
    }
}

#[test]
fn write_keypair_refuses_existing_public_key() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("k");
    std::fs::write(public_path(&key), b"x").unwrap();
    assert!(write_keypair(&key, &keypair_from_seed([1; 32])).is_err());
    assert!(!key.exists());
}

//! Signed models (issue #17, item 6; docs/model-flash.md), through the built `asvm`: every command
//! that reads a model file reads `asvm sign`'s image too and prints what it prints for the model;
//! a damaged trailer is refused (exit 2, naming the file); `asvm verify` accepts the signer's key
//! and nothing else; `KEY.pub` is the PEM public key openssl reads, and openssl verifies the
//! signature.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use asvm_train::sign::{keypair_from_seed, public_path, read_public, write_keypair};

const BIN: &str = env!("CARGO_BIN_EXE_asvm");

fn asvm(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN).current_dir(dir).args(args).output().unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(dir: &Path, args: &[&str]) -> String {
    let o = asvm(dir, args);
    assert_eq!(o.status.code(), Some(0), "asvm {args:?}: {}", stderr(&o));
    stdout(&o)
}

/// Every file below `dir` (relative path, bytes), sorted.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push((p.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut v = vec![];
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// Runs and asserts exit 2, one `asvm: error:` line naming `file`, and no file written or
/// changed; returns the message.
fn refused(dir: &Path, args: &[&str], file: &str) -> String {
    let before = snapshot(dir);
    let o = asvm(dir, args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "asvm {args:?}: {e}");
    assert!(e.starts_with("asvm: error: ") && e.trim_end().lines().count() == 1, "asvm {args:?}: {e}");
    assert!(e.contains(file), "asvm {args:?} does not name {file}: {e}");
    assert_eq!(snapshot(dir), before, "asvm {args:?} wrote something");
    e
}

/// In `dir`: a small 2-D model `m.asvm` (with `m.asvm.report.json`) fitted on `d.csv`, a key
/// pair `key`/`key.pub`, and `m.signed`.
fn signed_2d(dir: &Path) {
    ok(dir, &["example", "curved-2d", "--demos", "2", "--samples", "20", "-o", "d.csv"]);
    ok(dir, &["fit", "d.csv", "-o", "m.asvm", "--sigma", "0.5", "--no-certify"]);
    ok(dir, &["keygen", "-o", "key"]);
    ok(dir, &["sign", "m.asvm", "--key", "key", "-o", "m.signed"]);
    std::fs::write(dir.join("p.csv"), "x0,x1\n0.5,0.5\n-0.3,0.9\n0.1,-1.2\n2,2\n").unwrap();
}

fn read(dir: &Path, f: &str) -> Vec<u8> {
    std::fs::read(dir.join(f)).unwrap()
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap()
}

#[test]
fn every_command_reads_a_signed_model_as_its_model() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    signed_2d(d);
    let model = read(d, "m.asvm");
    let image = read(d, "m.signed");
    assert_eq!(&image[..model.len()], &model[..]);
    let sig_hex: String = image[model.len() + 4..].iter().map(|b| format!("{b:02x}")).collect();

    // inspect: the model's text, the file's name, and a line saying it is signed (not verified).
    let plain = ok(d, &["inspect", "m.asvm"]);
    let signed = ok(d, &["inspect", "m.signed"]);
    let line = format!("signed (not verified; asvm verify checks it): Ed25519 signature {sig_hex}\n");
    assert!(signed.contains(&line), "{signed}");
    assert!(!plain.contains("signed"), "{plain}");
    assert_eq!(signed.replacen(&line, "", 1).replacen("m.signed:", "m.asvm:", 1), plain);
    // inspect --json: the model's JSON plus "signed" and "signature"; an unsigned model has neither.
    let mut j = json(&ok(d, &["inspect", "m.signed", "--json"]));
    let plain_json = json(&ok(d, &["inspect", "m.asvm", "--json"]));
    assert_eq!(j["signed"], true);
    assert_eq!(j["signature"].as_str(), Some(sig_hex.as_str()));
    assert!(plain_json.get("signed").is_none() && plain_json.get("signature").is_none(), "{plain_json}");
    // The signed image's JSON is what the schema of `asvm inspect --json` declares (its objects
    // are closed: an undeclared key would fail).
    let schema = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/schemas/inspect.schema.json");
    let schema = json(&std::fs::read_to_string(schema).unwrap());
    let errors: Vec<String> =
        jsonschema::draft202012::new(&schema).unwrap().iter_errors(&j).map(|e| format!("{e}")).collect();
    assert!(errors.is_empty(), "{errors:?}");
    let o = j.as_object_mut().unwrap();
    o.remove("signed");
    o.remove("signature");
    assert_eq!(j, plain_json);

    // eval and simulate: the same output, byte for byte.
    assert_eq!(ok(d, &["eval", "m.signed", "p.csv"]), ok(d, &["eval", "m.asvm", "p.csv"]));
    let sim = |m: &str, t: &str| {
        let out = ok(d, &["simulate", m, "p.csv", "--steps", "300", "--trajectories", t]);
        (out, read(d, t))
    };
    assert_eq!(sim("m.signed", "ts.csv"), sim("m.asvm", "tp.csv"));

    // report: the same files. The fit report of the model is the signed image's too (it names
    // the model by the SHA-512 of the model's bytes).
    std::fs::copy(d.join("m.asvm.report.json"), d.join("m.signed.report.json")).unwrap();
    let rs = asvm(d, &["report", "m.signed", "d.csv", "-o", "rs"]);
    assert_eq!(rs.status.code(), Some(0), "{}", stderr(&rs));
    assert!(!stderr(&rs).contains("belongs to another model"), "{}", stderr(&rs));
    ok(d, &["report", "m.asvm", "d.csv", "-o", "rp"]);
    let (s, p) = (snapshot(&d.join("rs")), snapshot(&d.join("rp")));
    assert!(s.iter().any(|(f, _)| f == Path::new("report.json")) && s.len() >= 2, "{:?}", s.iter().map(|x| &x.0));
    assert_eq!(s, p, "report on the signed image differs");
}

#[test]
fn robot_reads_a_signed_model() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    ok(d, &["example", "curved-3d", "--demos", "2", "--samples", "20", "-o", "d3.csv"]);
    ok(d, &["fit", "d3.csv", "-o", "m3.asvm", "--sigma", "0.5", "--no-certify", "--base-ds", "linear"]);
    ok(d, &["keygen", "-o", "key"]);
    ok(d, &["sign", "m3.asvm", "--key", "key", "-o", "m3.signed"]);
    ok(d, &["robot", "m3.signed", "--scenario", "static", "-o", "rs"]);
    ok(d, &["robot", "m3.asvm", "--scenario", "static", "-o", "rp"]);
    assert_eq!(read(d, "rs/trajectory.csv"), read(d, "rp/trajectory.csv"));
    let summary = |dir: &str| {
        let mut v = json(&String::from_utf8(read(d, &format!("{dir}/summary.json"))).unwrap());
        let o = v.as_object_mut().unwrap();
        assert!(o.remove("wall_s").is_some() && o.remove("realtime_factor").is_some(), "{o:?}");
        v
    };
    assert_eq!(summary("rs"), summary("rp"));
}

#[test]
fn a_damaged_trailer_is_refused_by_every_reader() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    signed_2d(d);
    let model = read(d, "m.asvm");
    let image = read(d, "m.signed");
    let n = model.len();
    let mut cases: Vec<(&str, Vec<u8>, &str)> = vec![];
    let mut no_magic = image.clone();
    no_magic[n] ^= 0x20; // "aSIG"
    cases.push(("no-magic.signed", no_magic, "68 unexpected bytes after the CRC"));
    let mut garbage = image.clone();
    garbage.push(0);
    cases.push(("garbage.signed", garbage, "69 bytes after the model starting with 'ASIG'"));
    cases.push(("cut.signed", image[..image.len() - 1].to_vec(), "67 bytes after the model starting with 'ASIG'"));
    let mut twice = image.clone();
    twice.extend_from_slice(&image[n..]);
    cases.push(("twice.signed", twice, "136 bytes after the model starting with 'ASIG'"));
    cases.push(("junk.asvm", [&model[..], b"junk"].concat(), "4 unexpected bytes after the CRC"));
    let mut model_changed = image.clone();
    model_changed[n - 10] ^= 1;
    cases.push(("changed.signed", model_changed, "the model of a signed image: CRC"));
    for (name, bytes, why) in &cases {
        std::fs::write(d.join(name), bytes).unwrap();
        for args in [
            vec!["inspect", name],
            vec!["inspect", name, "--json"],
            vec!["eval", name, "p.csv"],
            vec!["simulate", name, "p.csv", "--steps", "10"],
            vec!["report", name, "d.csv", "-o", "r"],
            vec!["sign", name, "--key", "key", "-o", "again.signed"],
        ] {
            let e = refused(d, &args, name);
            assert!(e.contains(why), "asvm {args:?}: {e}");
        }
    }
    // A changed signature still frames: it is read (not verified), and `asvm verify` refuses it.
    let mut sig_changed = image.clone();
    *sig_changed.last_mut().unwrap() ^= 1;
    std::fs::write(d.join("sig.signed"), &sig_changed).unwrap();
    assert_eq!(ok(d, &["eval", "sig.signed", "p.csv"]), ok(d, &["eval", "m.asvm", "p.csv"]));
    let e = refused(d, &["verify", "sig.signed", "--key", "key.pub"], "sig.signed");
    assert!(e.contains("does not verify"), "{e}");
}

#[test]
fn verify_accepts_the_signer_only() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    signed_2d(d);
    ok(d, &["keygen", "-o", "other"]);
    let model = read(d, "m.asvm");
    let image = read(d, "m.signed");
    let n = model.len();
    let fit: serde_json::Value = json(&String::from_utf8(read(d, "m.asvm.report.json")).unwrap());
    let sha = fit["model_file"]["sha512"].as_str().unwrap().to_string();
    let pk = read_public(&d.join("key.pub")).unwrap();
    let pk_hex: String = pk.iter().map(|b| format!("{b:02x}")).collect();
    let crc = u32::from_le_bytes(model[n - 4..].try_into().unwrap());

    // The signer's key: one line naming the image, the key (file and bytes), length, CRC, SHA-512.
    let out = ok(d, &["verify", "m.signed", "--key", "key.pub"]);
    let want = format!("m.signed: signature OK: Ed25519 key key.pub ({pk_hex}), model {n} bytes, CRC-32 {crc:08x}");
    assert_eq!(out, format!("{want}, SHA-512 {sha}\n"));
    // The 32 raw bytes of an older KEY.pub are still a public key.
    std::fs::write(d.join("raw.pub"), &pk[..]).unwrap();
    assert!(
        ok(d, &["verify", "m.signed", "--key", "raw.pub"]).starts_with("m.signed: signature OK: Ed25519 key raw.pub")
    );

    // Another key; a byte changed in the model (its CRC repaired: only the signature can tell);
    // a byte changed in the signature; an unsigned model; garbage after the model.
    let e = refused(d, &["verify", "m.signed", "--key", "other.pub"], "m.signed");
    assert!(e.contains("the signature does not verify with other.pub"), "{e}");
    let mut changed = image.clone();
    let eps = (fit["epsilon"].as_f64().unwrap() as f32).to_le_bytes();
    let at = changed.windows(4).position(|w| w == eps).expect("ε in the file");
    changed[at..at + 4].copy_from_slice(&(f32::from_le_bytes(eps) * 1.5).to_le_bytes());
    let crc = asvm_core::format::crc32(&changed[..n - 4]);
    changed[n - 4..n].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(d.join("changed.signed"), &changed).unwrap();
    ok(d, &["inspect", "changed.signed"]);
    let e = refused(d, &["verify", "changed.signed", "--key", "key.pub"], "changed.signed");
    assert!(e.contains("does not verify"), "{e}");
    let mut flipped = image.clone();
    flipped[n + 4 + 10] ^= 0x80;
    std::fs::write(d.join("flipped.signed"), &flipped).unwrap();
    let e = refused(d, &["verify", "flipped.signed", "--key", "key.pub"], "flipped.signed");
    assert!(e.contains("does not verify"), "{e}");
    let e = refused(d, &["verify", "m.asvm", "--key", "key.pub"], "m.asvm");
    assert!(e.contains("not signed"), "{e}");
    std::fs::write(d.join("junk.signed"), [&image[..], b"x"].concat()).unwrap();
    let e = refused(d, &["verify", "junk.signed", "--key", "key.pub"], "junk.signed");
    assert!(e.contains("not a signed model image"), "{e}");

    // Keys that are not public keys, and missing files: bad input naming the file.
    let e = refused(d, &["verify", "m.signed", "--key", "key"], "key");
    assert!(e.contains("a secret key, not a public key"), "{e}");
    let e = refused(d, &["verify", "m.signed", "--key", "m.asvm"], "m.asvm");
    assert!(e.contains("not a public key"), "{e}");
    refused(d, &["verify", "m.signed", "--key", "none.pub"], "none.pub");
    refused(d, &["verify", "none.signed", "--key", "key.pub"], "none.signed");
}

/// The PEM public key of seed [7; 32], as `openssl pkey -pubout` prints it for the PKCS#8 key
/// `302e020100300506032b657004220420 ‖ 07×32` (computed with OpenSSL 3.0, not with this code).
const SEED7_PUBLIC_PEM: &str = concat!(
    "-----BEGIN PUBLIC KEY-----\n",
    "MCowBQYDK2VwAyEA6kpsY+KcUgq+9VB7Ey7F+ZVHdq6+vnuSQh7qaRRG0iw=\n",
    "-----END PUBLIC KEY-----\n"
);

#[test]
fn the_public_key_of_a_fixed_seed_is_pinned() {
    let d = tempfile::tempdir().unwrap();
    let key = d.path().join("k");
    write_keypair(&key, &keypair_from_seed([7; 32])).unwrap();
    assert_eq!(String::from_utf8(std::fs::read(public_path(&key)).unwrap()).unwrap(), SEED7_PUBLIC_PEM);
    // The raw key is the last 32 bytes of the 44-byte DER.
    let pk = read_public(&public_path(&key)).unwrap();
    assert_eq!(
        pk.iter().map(|b| format!("{b:02x}")).collect::<String>(),
        "ea4a6c63e29c520abef5507b132ec5f9954776aebebe7b92421eea691446d22c"
    );
}

fn openssl(dir: &Path, args: &[&str]) -> Output {
    Command::new("openssl").current_dir(dir).args(args).output().unwrap()
}

#[test]
fn openssl_reads_the_keys_and_verifies_the_signature() {
    if Command::new("openssl").arg("version").output().is_err() {
        println!("note: openssl is not on PATH: its half of this test is skipped");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    signed_2d(d);
    let o = openssl(d, &["pkey", "-pubin", "-in", "key.pub", "-noout"]);
    assert!(o.status.success(), "openssl pkey -pubin: {}", stderr(&o));
    // openssl derives from the secret key exactly the public key file keygen wrote.
    let o = openssl(d, &["pkey", "-in", "key", "-pubout"]);
    assert!(o.status.success(), "openssl pkey -pubout: {}", stderr(&o));
    assert_eq!(o.stdout, read(d, "key.pub"));
    let o = openssl(d, &["pkey", "-pubin", "-in", "key.pub", "-text", "-noout"]);
    assert!(stdout(&o).starts_with("ED25519 Public-Key:"), "{}", stdout(&o));

    // The signature (the image's last 64 bytes) over the model file (the bytes before the trailer).
    let image = read(d, "m.signed");
    let n = read(d, "m.asvm").len();
    std::fs::write(d.join("sig.bin"), &image[n + 4..]).unwrap();
    let verify = |sig: &str, key: &str| {
        openssl(d, &["pkeyutl", "-verify", "-pubin", "-inkey", key, "-rawin", "-in", "m.asvm", "-sigfile", sig])
    };
    let o = verify("sig.bin", "key.pub");
    assert!(o.status.success(), "openssl pkeyutl -verify: {} {}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("Signature Verified Successfully"), "{}", stdout(&o));
    ok(d, &["keygen", "-o", "other"]);
    assert!(!verify("sig.bin", "other.pub").status.success(), "openssl accepted another key");
    let mut bad = image[n + 4..].to_vec();
    bad[0] ^= 1;
    std::fs::write(d.join("bad.bin"), &bad).unwrap();
    assert!(!verify("bad.bin", "key.pub").status.success(), "openssl accepted a changed signature");
}

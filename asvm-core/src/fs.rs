//! Whole-file writes that never leave a half-written file (feature `std`, no platform crate: the
//! trainer and the Linux programs alike): [`write_atomic`], the workspace's one atomic write, used by
//! the Linux programs' status files and by every file `asvm` writes (`asvm_train::outputs` stages
//! its sets of files through the same temporaries, [`atomic_tmp`]).
//!
//! Temporaries are hidden files beside their destination, `.asvm-tmp-PID-N[.EXT]` ([`TMP_PREFIX`],
//! the process id, a per-process counter, the destination's extension): unique per write, so two
//! writers (threads or processes) never share one, and no user file is ever taken for one. A
//! process killed mid-write leaves its temporary behind; `asvm` removes those of dead processes
//! from the folders it writes into.

extern crate std;

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The start of every temporary's name.
pub const TMP_PREFIX: &str = ".asvm-tmp-";

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// The folder a file is in (`.` for a bare name).
#[must_use]
pub fn folder_of(p: &Path) -> &Path {
    p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// A fresh temporary name in `dir`, with extension `ext` if given (for writers that pick the
/// format by it).
#[must_use]
pub fn tmp_in(dir: &Path, ext: Option<&str>) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let pid = std::process::id();
    match ext {
        Some(e) => dir.join(std::format!("{TMP_PREFIX}{pid}-{n}.{e}")),
        None => dir.join(std::format!("{TMP_PREFIX}{pid}-{n}")),
    }
}

/// A fresh temporary for `dest`: in its folder (so the rename stays on one file system), with its
/// extension when that is short and alphanumeric.
#[must_use]
pub fn atomic_tmp(dest: &Path) -> PathBuf {
    let ext = dest
        .extension()
        .and_then(|e| e.to_str())
        .filter(|e| !e.is_empty() && e.len() <= 16 && e.chars().all(|c| c.is_ascii_alphanumeric()));
    tmp_in(folder_of(dest), ext)
}

/// Whether `p` exists and is neither a regular file nor a folder (a device such as `/dev/null`,
/// a FIFO, a socket): renaming over it would replace the special file itself.
#[must_use]
pub fn is_special(p: &Path) -> bool {
    std::fs::metadata(p).is_ok_and(|m| !m.is_file() && !m.is_dir())
}

/// Writes `bytes` to `path` atomically: into a fresh temporary in the same folder
/// ([`atomic_tmp`]), synced to the disk, then renamed over `path` (and the folder synced), so
/// `path` holds either its old contents or all of `bytes`, never a part. On failure the temporary
/// is removed and `path` is untouched. A special file (`/dev/null`, a FIFO: [`is_special`]) is
/// written to, as a shell redirection would, not replaced.
///
/// # Errors
/// The temporary cannot be created, written or synced (a missing or read-only folder, a full
/// disk), or the rename fails (`path` is a folder, say).
pub fn write_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    write_atomic_bytes(path, bytes.as_ref(), true)
}

/// [`write_atomic`] without the syncs: the file is still replaced whole, but after a power loss
/// it may hold the old contents. For status snapshots rewritten every 100 ms inside a real-time
/// loop, where an fsync on a slow disk would make ticks late.
///
/// # Errors
/// As [`write_atomic`].
pub fn replace_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    write_atomic_bytes(path, bytes.as_ref(), false)
}

fn write_atomic_bytes(path: &Path, bytes: &[u8], sync: bool) -> io::Result<()> {
    if is_special(path) {
        let mut f = OpenOptions::new().write(true).open(path)?;
        f.write_all(bytes)?;
        return f.flush();
    }
    let tmp = atomic_tmp(path);
    let res = (|| {
        let mut f = OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        f.write_all(bytes)?;
        if sync {
            f.sync_all()?;
        }
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    // The rename itself on the disk (best effort: not every platform opens folders).
    if sync {
        if let Ok(d) = File::open(folder_of(path)) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(std::format!("asvm-fs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        v.sort();
        v
    }

    #[test]
    fn writes_and_replaces_leaving_no_temporary() {
        let d = scratch("replace");
        let p = d.join("status.json");
        write_atomic(&p, b"{\"a\":1}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{\"a\":1}");
        write_atomic(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        replace_atomic(&p, b"[1]").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"[1]");
        assert_eq!(names(&d), ["status.json"]);
        assert!(replace_atomic(&d.join("missing").join("s.json"), b"x").is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// A write that fails (the destination is a folder: the rename fails after the temporary
    /// was written) leaves the old file intact and no temporary; so does one into a missing
    /// folder.
    #[test]
    fn a_failing_write_leaves_the_old_file_intact() {
        let d = scratch("fail");
        let p = d.join("model.asvm");
        write_atomic(&p, b"old contents").unwrap();
        std::fs::create_dir(d.join("sub")).unwrap();
        std::fs::write(d.join("sub").join("x"), b"x").unwrap();
        assert!(write_atomic(&d.join("sub"), b"new").is_err());
        assert!(write_atomic(&d.join("missing").join("model.asvm"), b"new").is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old contents");
        assert_eq!(names(&d), ["model.asvm", "sub"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// Read-only folder: the temporary cannot be made, the old file stays (not as root, who may
    /// write anyway).
    #[cfg(unix)]
    #[test]
    fn a_read_only_folder_keeps_the_old_file() {
        use std::os::unix::fs::PermissionsExt;
        let d = scratch("ro");
        let p = d.join("m.asvm");
        write_atomic(&p, b"old").unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o555)).unwrap();
        let probe = OpenOptions::new().write(true).create_new(true).open(d.join("probe"));
        if probe.is_err() {
            assert!(write_atomic(&p, b"new").is_err());
            assert_eq!(std::fs::read(&p).unwrap(), b"old");
            assert_eq!(names(&d), ["m.asvm"]);
        }
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o755)).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn temporaries_are_fresh_hidden_and_beside_the_file() {
        let a = atomic_tmp(Path::new("out/m.asvm"));
        let b = atomic_tmp(Path::new("out/m.asvm"));
        assert_ne!(a, b);
        assert_eq!(a.parent(), Some(Path::new("out")));
        let name = a.file_name().unwrap().to_str().unwrap();
        assert!(name.starts_with(TMP_PREFIX) && name.ends_with(".asvm"), "{name}");
        assert_eq!(atomic_tmp(Path::new("m")).parent(), Some(Path::new(".")));
        assert!(atomic_tmp(Path::new("a.we ird")).extension().is_none());
    }

    #[cfg(unix)]
    #[test]
    fn a_special_file_is_written_to_not_replaced() {
        let null = Path::new("/dev/null");
        write_atomic(null, b"discarded").unwrap();
        assert!(is_special(null));
    }
}

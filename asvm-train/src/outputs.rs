//! The files a command writes, made safe: an output never replaces an input or another output
//! of the same command, and all outputs of one command appear together or not at all.
//!
//! A command plans its outputs first ([`Outputs::input`], [`Outputs::output`],
//! [`Outputs::check`]: before any work, so a refusal costs nothing), then stages each file
//! ([`Outputs::put`], [`Outputs::put_with`]) into a temporary beside its destination, and finally
//! [`Outputs::commit`]s: with every temporary written and synced, the folders are locked
//! (`flock`, so concurrent commands writing into one folder take turns and one command's files
//! are never mixed with another's) and the temporaries renamed into place. Dropping an
//! uncommitted set removes its temporaries and any folder it made.
//!
//! Temporaries are named `.asvm-tmp-PID-N[.EXT]`, short whatever the destination's name (the
//! extension is kept for writers that pick the format by it): [`asvm_core::fs::atomic_tmp`],
//! the same names [`asvm_core::fs::write_atomic`] (one file) writes through. A run killed
//! before it commits leaves them behind; the next command writing into that folder removes the
//! ones whose process no longer exists ([`clean_stale`]).
//!
//! An output that is a special file (`/dev/null`, a FIFO) is written to, not renamed over.
//!
//! Files that must never be replaced (secret keys) are put with [`Outputs::put_new`]: they are
//! hard-linked into place, which fails if the name exists, and a failure undoes the files of the
//! set already placed.

use std::collections::HashSet;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

pub use asvm_core::fs::folder_of;
use asvm_core::fs::{atomic_tmp, is_special, tmp_in, TMP_PREFIX};

use crate::error::{Result, TrainError};

/// The identity of a path for collision checks: the canonical folder and the file name, and the
/// file's (device, inode) when it exists (catches hard links and symbolic links).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Identity {
    Name(PathBuf),
    Inode(u64, u64),
}

fn identities(p: &Path) -> Vec<Identity> {
    let mut ids = vec![];
    let parent = folder_of(p);
    if let (Ok(dir), Some(name)) = (std::fs::canonicalize(parent), p.file_name()) {
        ids.push(Identity::Name(dir.join(name)));
    } else {
        ids.push(Identity::Name(std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())));
    }
    #[cfg(unix)]
    if let Ok(m) = std::fs::metadata(p) {
        use std::os::unix::fs::MetadataExt;
        ids.push(Identity::Inode(m.dev(), m.ino()));
    }
    ids
}

struct Staged {
    dest: PathBuf,
    tmp: PathBuf,
    no_replace: bool,
}

/// A folder of files staged for a destination folder.
struct StagedDir {
    dest: PathBuf,
    tmp: PathBuf,
}

/// The planned and staged outputs of one command.
#[derive(Default)]
pub struct Outputs {
    inputs: Vec<PathBuf>,
    planned: Vec<(PathBuf, &'static str)>,
    staged: Vec<Staged>,
    staged_dirs: Vec<StagedDir>,
    made_dirs: Vec<PathBuf>,
    create_dirs: bool,
    committed: bool,
}

fn param(msg: String) -> TrainError {
    TrainError::Parameter(msg)
}

impl Outputs {
    /// An empty set whose outputs' folders must exist.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty set that makes missing folders of its outputs when it commits (and removes them
    /// again if the commit fails).
    pub fn creating_dirs() -> Self {
        let mut o = Self::default();
        o.create_dirs = true;
        o
    }

    /// Registers a file the command reads: no output may name it.
    pub fn input(&mut self, p: &Path) -> &mut Self {
        self.inputs.push(p.to_path_buf());
        self
    }

    /// Registers a file the command will write, `what` naming it in messages (`--output`,
    /// `--report`).
    pub fn output(&mut self, p: &Path, what: &'static str) -> &mut Self {
        self.planned.push((p.to_path_buf(), what));
        self
    }

    /// Checks the plan: every output is a file name in a folder that exists (or will be made),
    /// is not an existing folder, and names neither an input nor another output. Removes stale
    /// temporaries of killed runs from the outputs' folders.
    pub fn check(&self) -> Result<()> {
        let mut input_ids: HashSet<Identity> = HashSet::new();
        for i in &self.inputs {
            input_ids.extend(identities(i));
        }
        let mut seen: Vec<(HashSet<Identity>, &Path, &str)> = vec![];
        for (p, what) in &self.planned {
            let name = p.file_name().ok_or_else(|| param(format!("{what} {}: not a file name", p.display())))?;
            if name.len() > 255 {
                return Err(param(format!("{what} {}: the file name is longer than 255 bytes", p.display())));
            }
            if p.is_dir() {
                return Err(param(format!("{what} {}: is a folder, not a file", p.display())));
            }
            let dir = folder_of(p);
            if !self.create_dirs && !dir.is_dir() {
                return Err(param(format!("{what} {}: folder {} does not exist", p.display(), dir.display())));
            }
            let ids: HashSet<Identity> = identities(p).into_iter().collect();
            if let Some(i) = self.inputs.iter().find(|i| identities(i).iter().any(|id| ids.contains(id))) {
                return Err(param(format!(
                    "{what} {} is the input {}: refusing to overwrite an input",
                    p.display(),
                    i.display()
                )));
            }
            if let Some((_, q, w)) = seen.iter().find(|(s, _, _)| !s.is_disjoint(&ids)) {
                return Err(param(format!(
                    "{what} {} and {w} {} are the same file: give them different names",
                    p.display(),
                    q.display()
                )));
            }
            seen.push((ids, p, what));
        }
        let dirs: HashSet<PathBuf> = self.planned.iter().map(|(p, _)| folder_of(p).to_path_buf()).collect();
        for d in dirs {
            clean_stale(&d);
        }
        Ok(())
    }

    fn make_dirs(&mut self, dir: &Path) -> Result<()> {
        if dir.is_dir() || !self.create_dirs {
            return Ok(());
        }
        let mut missing = vec![];
        let mut d = Some(dir);
        while let Some(x) = d.filter(|x| !x.as_os_str().is_empty() && !x.exists()) {
            missing.push(x.to_path_buf());
            d = x.parent();
        }
        for m in missing.into_iter().rev() {
            std::fs::create_dir(&m).map_err(|e| TrainError::io(&m, e))?;
            self.made_dirs.push(m);
        }
        Ok(())
    }

    fn tmp_for(&mut self, dest: &Path) -> Result<PathBuf> {
        self.make_dirs(folder_of(dest))?;
        Ok(atomic_tmp(dest))
    }

    /// Stages `bytes` for `dest`.
    pub fn put(&mut self, dest: &Path, bytes: &[u8]) -> Result<()> {
        self.put_mode(dest, bytes, None, false)
    }

    /// Stages `bytes` for `dest`, a file that must not exist and is never replaced, with unix
    /// permissions `mode`.
    pub fn put_new(&mut self, dest: &Path, bytes: &[u8], mode: u32) -> Result<()> {
        if dest.exists() {
            return Err(param(format!("{}: exists; refusing to overwrite a key", dest.display())));
        }
        self.put_mode(dest, bytes, Some(mode), true)
    }

    fn put_mode(&mut self, dest: &Path, bytes: &[u8], mode: Option<u32>, no_replace: bool) -> Result<()> {
        let tmp = self.tmp_for(dest)?;
        let res = (|| {
            let mut opts = std::fs::OpenOptions::new();
            opts.write(true).create_new(true);
            #[cfg(unix)]
            {
                use std::os::unix::fs::OpenOptionsExt;
                opts.mode(mode.unwrap_or(0o666));
            }
            let mut f = opts.open(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()
        })();
        self.staged.push(Staged { dest: dest.to_path_buf(), tmp: tmp.clone(), no_replace });
        res.map_err(|e| TrainError::io(dest, e))
    }

    /// Stages `dest` through a writer that creates the file at the path it is given (a plotting
    /// library, say); the path has `dest`'s extension.
    pub fn put_with(&mut self, dest: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        let tmp = self.tmp_for(dest)?;
        self.staged.push(Staged { dest: dest.to_path_buf(), tmp: tmp.clone(), no_replace: false });
        write(&tmp)?;
        File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| TrainError::io(dest, e))
    }

    /// A hidden folder inside `dest` (made if missing) for a writer that puts several files (and
    /// subfolders) into one folder; at [`Outputs::commit`] each file in it moves to the same place
    /// under `dest`.
    pub fn staging_dir(&mut self, dest: &Path) -> Result<PathBuf> {
        if dest.exists() && !dest.is_dir() {
            return Err(param(format!("{}: exists and is not a folder", dest.display())));
        }
        self.make_dirs(dest)?;
        if !dest.is_dir() {
            return Err(param(format!("{}: no such folder", dest.display())));
        }
        clean_stale(dest);
        let tmp = tmp_in(dest, None);
        std::fs::create_dir(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        self.staged_dirs.push(StagedDir { dest: dest.to_path_buf(), tmp: tmp.clone() });
        Ok(tmp)
    }

    /// Moves the files of the staged folders into place (called under the locks).
    fn commit_dirs(&mut self) -> Result<()> {
        let mut input_ids: HashSet<Identity> = HashSet::new();
        for i in &self.inputs {
            input_ids.extend(identities(i));
        }
        let mut moves: Vec<(PathBuf, PathBuf)> = vec![];
        for sd in &self.staged_dirs {
            let mut stack = vec![sd.tmp.clone()];
            while let Some(d) = stack.pop() {
                for e in std::fs::read_dir(&d).map_err(|e| TrainError::io(&d, e))?.flatten() {
                    let p = e.path();
                    if p.is_dir() {
                        stack.push(p);
                        continue;
                    }
                    let rel = p.strip_prefix(&sd.tmp).expect("inside the staging folder");
                    let dest = sd.dest.join(rel);
                    if identities(&dest).iter().any(|id| input_ids.contains(id)) {
                        return Err(param(format!("{} is an input: refusing to overwrite it", dest.display())));
                    }
                    if dest.is_dir() {
                        return Err(param(format!("{}: is a folder, not a file", dest.display())));
                    }
                    moves.push((p, dest));
                }
            }
        }
        for (from, to) in moves {
            let dir = folder_of(&to).to_path_buf();
            if !dir.is_dir() {
                std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
            }
            std::fs::rename(&from, &to).map_err(|e| TrainError::io(&to, e))?;
        }
        Ok(())
    }

    /// Renames every staged file into place, under a lock of each folder involved.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        let mut dirs: Vec<PathBuf> = self.staged.iter().map(|s| folder_of(&s.dest).to_path_buf()).collect();
        dirs.extend(self.staged_dirs.iter().map(|s| s.dest.clone()));
        dirs.sort();
        dirs.dedup();
        let _locks: Vec<DirLock> = dirs.iter().map(|d| DirLock::take(d)).collect::<Result<_>>()?;
        self.commit_dirs()?;
        let mut placed: Vec<&Path> = vec![];
        for s in &self.staged {
            let r = if is_special(&s.dest) {
                write_through(&s.tmp, &s.dest)
            } else if s.no_replace {
                std::fs::hard_link(&s.tmp, &s.dest).and_then(|_| std::fs::remove_file(&s.tmp))
            } else {
                std::fs::rename(&s.tmp, &s.dest)
            };
            if let Err(e) = r {
                // Undo only what cannot have replaced anything: files linked new.
                for p in placed {
                    let _ = std::fs::remove_file(p);
                }
                return Err(TrainError::io(&s.dest, e));
            }
            if s.no_replace {
                placed.push(&s.dest);
            }
        }
        for d in &dirs {
            if let Ok(f) = File::open(d) {
                let _ = f.sync_all();
            }
        }
        self.committed = true;
        Ok(self.staged.iter().map(|s| s.dest.clone()).collect())
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        for s in &self.staged {
            if !self.committed || s.no_replace {
                let _ = std::fs::remove_file(&s.tmp);
            }
        }
        for sd in &self.staged_dirs {
            let _ = std::fs::remove_dir_all(&sd.tmp);
        }
        if !self.committed {
            for d in self.made_dirs.iter().rev() {
                let _ = std::fs::remove_dir(d);
            }
        }
    }
}

/// Copies a staged temporary into a special file (written to, as a shell redirection would) and
/// removes the temporary.
fn write_through(tmp: &Path, dest: &Path) -> std::io::Result<()> {
    let mut from = File::open(tmp)?;
    let mut to = std::fs::OpenOptions::new().write(true).open(dest)?;
    std::io::copy(&mut from, &mut to)?;
    to.flush()?;
    std::fs::remove_file(tmp)
}

/// An exclusive `flock` of a folder, released when dropped.
struct DirLock(File);

impl DirLock {
    fn take(dir: &Path) -> Result<DirLock> {
        let f = File::open(dir).map_err(|e| TrainError::io(dir, e))?;
        f.lock().map_err(|e| TrainError::io(dir, e))?;
        Ok(DirLock(f))
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        let _ = self.0.unlock();
    }
}

/// Whether process `pid` exists (Linux's `/proc`; without it every process counts as alive, so
/// nothing is removed).
fn process_alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.join("self").exists() || proc.join(pid.to_string()).exists()
}

/// The process id in a temporary's name, if it is one.
fn tmp_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix(TMP_PREFIX)?;
    let (pid, tail) = rest.split_once('-')?;
    let counter = tail.split('.').next()?;
    if counter.is_empty() || !counter.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    pid.parse().ok()
}

/// Removes the temporaries in `dir` left by runs that no longer exist. Returns how many.
pub fn clean_stale(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut n = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(tmp_pid) else { continue };
        if pid == std::process::id() || process_alive(pid) {
            continue;
        }
        let p = e.path();
        let removed = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        n += usize::from(removed.is_ok());
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_are_recognised() {
        assert_eq!(tmp_pid(".asvm-tmp-123-4"), Some(123));
        assert_eq!(tmp_pid(".asvm-tmp-123-4.png"), Some(123));
        assert_eq!(tmp_pid(".asvm-tmp-123-"), None);
        assert_eq!(tmp_pid(".asvm-tmp-x-1"), None);
        assert_eq!(tmp_pid("model.asvm"), None);
    }

    #[test]
    fn an_output_naming_an_input_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.csv");
        std::fs::write(&p, "x").unwrap();
        let mut o = Outputs::new();
        o.input(&p).output(&d.path().join(".").join("a.csv"), "--output");
        assert!(o.check().unwrap_err().to_string().contains("refusing to overwrite an input"));
    }

    #[test]
    fn a_hard_link_of_an_input_is_the_input() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.csv");
        std::fs::write(&p, "x").unwrap();
        std::fs::hard_link(&p, d.path().join("b.csv")).unwrap();
        let mut o = Outputs::new();
        o.input(&p).output(&d.path().join("b.csv"), "--output");
        assert!(o.check().is_err());
    }

    #[test]
    fn two_outputs_with_one_name_are_refused() {
        let d = tempfile::tempdir().unwrap();
        let mut o = Outputs::new();
        o.output(&d.path().join("m"), "--output").output(&d.path().join("m"), "--report");
        assert!(o.check().unwrap_err().to_string().contains("same file"));
    }

    #[test]
    fn dropped_uncommitted_leaves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let mut o = Outputs::creating_dirs();
        o.put(&d.path().join("new/sub/a"), b"1").unwrap();
        drop(o);
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }

    #[test]
    fn commit_places_all() {
        let d = tempfile::tempdir().unwrap();
        let mut o = Outputs::new();
        o.put(&d.path().join("a"), b"1").unwrap();
        o.put(&d.path().join("b.png"), b"2").unwrap();
        o.commit().unwrap();
        let mut names: Vec<_> =
            std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        names.sort();
        assert_eq!(names, ["a", "b.png"]);
    }

    #[test]
    fn stale_temporaries_of_dead_processes_are_removed() {
        let d = tempfile::tempdir().unwrap();
        // A pid above the kernel's maximum (4194304) cannot be alive.
        std::fs::write(d.path().join(".asvm-tmp-99999999-0"), "x").unwrap();
        let mine = format!(".asvm-tmp-{}-0", std::process::id());
        std::fs::write(d.path().join(&mine), "x").unwrap();
        std::fs::write(d.path().join("keep"), "x").unwrap();
        assert_eq!(clean_stale(d.path()), 1);
        assert!(d.path().join(&mine).exists() && d.path().join("keep").exists());
    }
}

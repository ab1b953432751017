//! Output folders that appear whole or not at all, guarded against a second writer, and the
//! process-wide list of temporary paths a signal handler removes.
//!
//! An [`OutputDir`] for `parent/name` takes the lock `parent/.name.lock` (created exclusively,
//! holding the PID), builds the folder as `parent/.name.staging-PID` and, on
//! [`OutputDir::commit`], renames it into place: an old `parent/name` is renamed aside to
//! `parent/.name.old-PID` first and deleted after. Dropped without a commit (an error, a
//! panic) the staging folder and the lock are removed. Temporary names carry the PID of
//! their writer: [`remove_stale`] deletes those of processes that no longer run
//! (`/proc/PID` absent), so a killed run leaves nothing behind for long.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// Temporary files and folders of this process, removed by [`remove_registered`].
static REGISTERED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn registry() -> MutexGuard<'static, Vec<PathBuf>> {
    REGISTERED.lock().unwrap_or_else(|e| e.into_inner())
}

/// Records `path` (a temporary file or folder about to be created) for [`remove_registered`].
/// Register before creating, so a signal between the two cannot leak it.
pub fn register(path: &Path) {
    registry().push(path.to_path_buf());
}

/// Forgets `path` (renamed into place or removed).
pub fn unregister(path: &Path) {
    let mut r = registry();
    if let Some(i) = r.iter().rposition(|p| p == path) {
        r.swap_remove(i);
    }
}

/// Removes every registered temporary file and folder, for a signal handler that then exits.
/// The registry stays locked in the returned guard: hold it until the process exits, so no
/// other thread registers (and creates) a new temporary path in between.
pub fn remove_registered() -> MutexGuard<'static, Vec<PathBuf>> {
    let mut r = registry();
    // Files inside staging folders go with them; lock files last, so a waiting writer never
    // sees a free lock beside a half-removed folder.
    r.sort_by_key(|p| is_lock(p));
    for p in r.iter() {
        if p.is_dir() {
            let _ = std::fs::remove_dir_all(p);
        } else {
            let _ = std::fs::remove_file(p);
        }
    }
    r.clear();
    r
}

fn is_lock(p: &Path) -> bool {
    p.extension().is_some_and(|e| e == "lock")
}

/// Why an output location cannot be used: bad input, with the path.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The location cannot hold results.
    #[error("output `{path}`: {problem}")]
    BadLocation {
        /// The path given or the part of it at fault.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// Another running process writes the same folder.
    #[error("output `{path}` is being written by process {pid} (lock `{lock}`); wait for it to finish, or choose another `--out`")]
    Locked {
        /// The folder.
        path: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// The process holding it.
        pid: u32,
    },
    /// Creating, writing or renaming failed.
    #[error("output `{path}`: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Kernel file systems: never a place for results.
const KERNEL_ROOTS: [&str; 3] = ["/proc", "/sys", "/dev"];

/// Checks, before any work, that results can be written under `out`: the nearest existing
/// ancestor is a folder, not under `/proc`, `/sys` or `/dev`, and a file can be created in it
/// (a probe file, removed at once). Creates nothing that stays.
pub fn probe(out: &Path) -> Result<(), OutputError> {
    let bad = |path: &Path, problem: String| OutputError::BadLocation {
        path: path.to_path_buf(),
        problem,
    };
    let absolute = if out.is_absolute() {
        out.to_path_buf()
    } else {
        std::env::current_dir().map_err(io(out))?.join(out)
    };
    let mut existing = absolute.as_path();
    loop {
        match std::fs::metadata(existing) {
            Ok(m) if m.is_dir() => break,
            Ok(_) => {
                let problem = if existing == absolute {
                    "is a file, not a folder".to_string()
                } else {
                    format!("`{}` is a file, not a folder", existing.display())
                };
                return Err(bad(out, problem));
            }
            // Missing, or a file met on the way (`/dev/null/x`): look at the parent.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound || e.raw_os_error() == Some(20) => {
                existing = existing.parent().unwrap_or(Path::new("/"));
            }
            Err(e) => return Err(bad(out, format!("`{}`: {e}", existing.display()))),
        }
    }
    let real = existing
        .canonicalize()
        .unwrap_or_else(|_| existing.to_path_buf());
    if let Some(root) = KERNEL_ROOTS.iter().find(|r| real.starts_with(r)) {
        return Err(bad(
            out,
            format!("is under {root}, a kernel file system, not a place for results"),
        ));
    }
    let probe = existing.join(format!(".colift.probe-{}", std::process::id()));
    register(&probe);
    let made = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe);
    let result = match made {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(bad(
            out,
            format!(
                "cannot create files in `{}`: {}",
                existing.display(),
                why(&e)
            ),
        )),
    };
    unregister(&probe);
    result
}

/// An I/O error in words (read-only file system, permission denied, ..).
fn why(e: &std::io::Error) -> String {
    match e.raw_os_error() {
        Some(30) => "read-only file system".into(),
        Some(13) | Some(1) => "no write permission".into(),
        _ => e.to_string(),
    }
}

/// Whether process `pid` runs as the same program as this one (`/proc/PID/comm` names
/// it), so a PID reused by an unrelated process does not hold a stale lock forever. On
/// systems without `/proc` every PID is taken as running, so nothing of another process is
/// removed.
pub fn is_running(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let Ok(me) = std::fs::read_to_string("/proc/self/comm") else {
        return true;
    };
    match std::fs::read_to_string(format!("/proc/{pid}/comm")) {
        Ok(comm) => comm == me,
        // Gone, or a process we may not look at (then taken as running).
        Err(e) => e.kind() != std::io::ErrorKind::NotFound,
    }
}

/// The PID a temporary name carries (`.x.tmp-PID`, `.x.staging-PID`, `.x.old-PID`), if any.
fn temp_pid(name: &str) -> Option<u32> {
    if !name.starts_with('.') {
        return None;
    }
    [".tmp-", ".staging-", ".old-", ".probe-"]
        .iter()
        .find_map(|tag| name.rsplit_once(tag).map(|(_, pid)| pid))
        .and_then(|pid| pid.parse().ok())
}

/// Removes, from folder `dir`, the temporary files and folders of processes that no longer
/// run; returns what it removed. A missing folder holds nothing.
pub fn remove_stale(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return vec![];
    };
    let mut removed = vec![];
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(temp_pid) else {
            continue;
        };
        if is_running(pid) {
            continue;
        }
        let p = e.path();
        let gone = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        if gone.is_ok() {
            removed.push(p);
        }
    }
    removed
}

/// An output folder under construction (see the module documentation).
pub struct OutputDir {
    target: PathBuf,
    staging: PathBuf,
    /// Where an old folder (or old entries) go while the new one is renamed in.
    aside: PathBuf,
    lock: PathBuf,
    /// Commit moves the staging folder's entries into `target`, not the folder itself.
    contents: bool,
    notes: Vec<String>,
    committed: bool,
}

impl OutputDir {
    /// Locks `target` against other writers, removes stale temporary paths beside it and
    /// creates its staging folder. [`OutputDir::notes`] says what was cleaned up.
    pub fn begin(target: &Path) -> Result<Self, OutputError> {
        let name = target
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| OutputError::BadLocation {
                path: target.to_path_buf(),
                problem: "has no folder name".into(),
            })?
            .to_string();
        let parent = target
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        Self::open(target, parent, &name, false)
    }

    /// For entries of a folder shared with other commands: the lock `folder/.NAME.lock`, the
    /// staging folder `folder/.NAME.staging-PID`, and [`OutputDir::commit`] moves each entry
    /// of the staging folder into `folder` (replacing the old entry of its name; entries this
    /// writer did not write stay). Each entry appears whole; a reader between two renames
    /// may see new and old entries side by side.
    pub fn begin_contents(folder: &Path, name: &str) -> Result<Self, OutputError> {
        Self::open(folder, folder, name, true)
    }

    fn open(target: &Path, parent: &Path, name: &str, contents: bool) -> Result<Self, OutputError> {
        std::fs::create_dir_all(parent).map_err(io(parent))?;
        let pid = std::process::id();
        let lock = parent.join(format!(".{name}.lock"));
        let mut notes = vec![];
        take_lock(target, &lock, &mut notes)?;
        let mut dir = OutputDir {
            target: target.to_path_buf(),
            staging: parent.join(format!(".{name}.staging-{pid}")),
            aside: parent.join(format!(".{name}.old-{pid}")),
            lock,
            notes,
            contents,
            committed: false,
        };
        let mut stale = remove_stale(parent);
        if !contents && target.is_dir() {
            stale.extend(remove_stale(target));
        }
        for p in stale {
            dir.notes.push(format!(
                "removed `{}` of a process that no longer runs",
                p.display()
            ));
        }
        register(&dir.staging);
        let _ = std::fs::remove_dir_all(&dir.staging);
        std::fs::create_dir(&dir.staging).map_err(io(&dir.staging))?;
        Ok(dir)
    }

    /// Where to write: the staging folder.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The final folder.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// What [`OutputDir::begin`] cleaned up (stale locks and temporary paths).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Renames the staging folder into place, replacing an old folder (or, from
    /// [`OutputDir::begin_contents`], each of its entries), and releases the lock.
    pub fn commit(self) -> Result<(), OutputError> {
        if self.contents {
            self.commit_contents()
        } else {
            self.commit_folder()
        }
    }

    fn commit_folder(mut self) -> Result<(), OutputError> {
        let old = self.aside.clone();
        let had_old = self.target.exists();
        if had_old {
            register(&old);
            std::fs::rename(&self.target, &old).map_err(io(&self.target))?;
        }
        if let Err(e) = std::fs::rename(&self.staging, &self.target) {
            if had_old {
                let _ = std::fs::rename(&old, &self.target);
                unregister(&old);
            }
            return Err(io(&self.target)(e));
        }
        self.committed = true;
        unregister(&self.staging);
        if had_old {
            let _ = std::fs::remove_dir_all(&old);
            unregister(&old);
        }
        Ok(())
    }

    fn commit_contents(mut self) -> Result<(), OutputError> {
        std::fs::create_dir_all(&self.target).map_err(io(&self.target))?;
        let entries = std::fs::read_dir(&self.staging).map_err(io(&self.staging))?;
        let old = self.aside.clone();
        register(&old);
        std::fs::create_dir(&old).map_err(io(&old))?;
        for e in entries {
            let e = e.map_err(io(&self.staging))?;
            let dest = self.target.join(e.file_name());
            if dest.exists() {
                std::fs::rename(&dest, old.join(e.file_name())).map_err(io(&dest))?;
            }
            std::fs::rename(e.path(), &dest).map_err(io(&dest))?;
        }
        self.committed = true;
        let _ = std::fs::remove_dir_all(&old);
        unregister(&old);
        let _ = std::fs::remove_dir_all(&self.staging);
        unregister(&self.staging);
        Ok(())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
            unregister(&self.staging);
        }
        let _ = std::fs::remove_file(&self.lock);
        unregister(&self.lock);
    }
}

/// Creates `lock` exclusively with this PID; a lock of a process that no longer runs is
/// broken (with a note), one of a running process is [`OutputError::Locked`].
fn take_lock(target: &Path, lock: &Path, notes: &mut Vec<String>) -> Result<(), OutputError> {
    let pid = std::process::id();
    for _ in 0..3 {
        register(lock);
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(lock)
        {
            Ok(mut f) => {
                writeln!(f, "{pid}").map_err(io(lock))?;
                return Ok(());
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                unregister(lock);
                let text = std::fs::read_to_string(lock).unwrap_or_default();
                match text.trim().parse::<u32>() {
                    Ok(holder) if holder != pid && is_running(holder) => {
                        return Err(OutputError::Locked {
                            path: target.to_path_buf(),
                            lock: lock.to_path_buf(),
                            pid: holder,
                        })
                    }
                    // A lock being written this instant reads empty: treat it as held.
                    Err(_) if text.is_empty() => {
                        return Err(OutputError::Locked {
                            path: target.to_path_buf(),
                            lock: lock.to_path_buf(),
                            pid: 0,
                        })
                    }
                    _ => {
                        let _ = std::fs::remove_file(lock);
                        notes.push(format!(
                            "broke the stale lock `{}` of process {} (no longer running)",
                            lock.display(),
                            text.trim()
                        ));
                    }
                }
            }
            Err(e) => {
                unregister(lock);
                return Err(io(lock)(e));
            }
        }
    }
    Err(OutputError::Locked {
        path: target.to_path_buf(),
        lock: lock.to_path_buf(),
        pid: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_carry_their_pid() {
        assert_eq!(temp_pid(".a.csv.tmp-123"), Some(123));
        assert_eq!(temp_pid(".fig3.staging-7"), Some(7));
        assert_eq!(temp_pid("a.csv.tmp-123"), None);
        assert_eq!(temp_pid(".fig3.lock"), None);
    }
}

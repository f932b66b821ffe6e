//! One writer per run directory: an advisory lock (`flock`) on the run directory itself, held
//! for the whole life of the process that trains the run and released by the kernel when that
//! process ends, however it ends (SIGKILL included).
//!
//! The lock is taken on the directory, not on a file name inside it, so that nothing a user or a
//! sync tool does to the directory's entries (deleting or replacing `.pcmarl-lock`, `rm -rf
//! run/.??*`) lets a second writer in. `DIR/.pcmarl-lock` only records who holds the run (pid and
//! command line), for a refused writer's message; it is written atomically (a symbolic link
//! there is replaced, never followed) and only once the directory is known to be a run
//! ([`RunLock::record`]).
//!
//! Where the file system cannot lock a directory (some NFS mounts answer `flock` on a directory
//! descriptor with an error), the lock falls back to `flock` on `.pcmarl-lock` itself, opened
//! without following links and checked to be the file at that name once locked; there a file
//! replaced while the run trains is caught at the next checkpoint ([`RunLock::verify`]).
//! Either way the lock is only as wide as the file system's `flock`: on a file system where it
//! is local to a node (NFS mounted `nolock`, Lustre `localflock`) two nodes do not see each
//! other's locks.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Read;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// Name of the holder record inside a run directory.
pub const LOCK_FILE: &str = ".pcmarl-lock";

/// A held lock; dropping it releases the directory.
#[derive(Debug)]
pub struct RunLock {
    _held: File,
    /// The locked record file's inode, where the lock fell back to the file.
    file_inode: Option<(u64, u64)>,
    path: PathBuf,
}

/// The directory is being written by another process.
#[derive(Debug, thiserror::Error)]
#[error("{dir} is in use by another pcmarl process ({holder}); a run directory has one writer at a time: wait for that process to end, or stop it, then resume")]
pub struct Busy {
    /// The run directory.
    pub dir: String,
    /// Who holds it, as recorded in the lock file.
    pub holder: String,
}

impl RunLock {
    /// Takes the lock of `dir` (which must exist), or refuses at once if another process holds
    /// it. Writes nothing.
    pub fn acquire(dir: &Path) -> anyhow::Result<RunLock> {
        let path = dir.join(LOCK_FILE);
        let record = path.clone();
        let busy = move || Busy {
            dir: dir.display().to_string(),
            holder: holder(&record),
        };
        let handle = OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_DIRECTORY)
            .open(dir)
            .map_err(|e| anyhow::anyhow!("cannot open run directory {}: {e}", dir.display()))?;
        match handle.try_lock() {
            Ok(()) => Ok(RunLock {
                _held: handle,
                file_inode: None,
                path,
            }),
            Err(TryLockError::WouldBlock) => Err(busy().into()),
            Err(TryLockError::Error(_)) => Self::acquire_file(dir, path, busy),
        }
    }

    /// The fallback: `flock` on the record file, opened without following a link, and checked
    /// to be the file the name points to once locked (so a file swapped in between is caught).
    fn acquire_file(dir: &Path, path: PathBuf, busy: impl Fn() -> Busy) -> anyhow::Result<Self> {
        for _ in 0..8 {
            let file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .custom_flags(libc::O_NOFOLLOW)
                .open(&path)
                .map_err(|e| {
                    anyhow::anyhow!(
                        "cannot open the lock file {} (it must be a regular file, not a link): {e}",
                        path.display()
                    )
                })?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => return Err(busy().into()),
                Err(TryLockError::Error(e)) => {
                    anyhow::bail!("cannot lock {}: {e}", dir.display())
                }
            }
            let held = file.metadata()?;
            if !held.is_file() {
                anyhow::bail!("the lock file {} is not a regular file", path.display());
            }
            let inode = (held.dev(), held.ino());
            if inode_at(&path) == Some(inode) {
                return Ok(RunLock {
                    _held: file,
                    file_inode: Some(inode),
                    path,
                });
            }
        }
        anyhow::bail!(
            "the lock file {} keeps being replaced by another process",
            path.display()
        )
    }

    /// Writes the holder record (this process's pid and command line) into the lock file,
    /// atomically. Called once the directory is known to be a run.
    pub fn record(&self) -> anyhow::Result<()> {
        if self.file_inode.is_some() {
            // The record is the locked file itself; replacing it would drop the lock.
            return Ok(());
        }
        let command: Vec<String> = std::env::args().collect();
        let record = format!("pid {}: {}", std::process::id(), command.join(" "));
        durable::write(&self.path, record.as_bytes())
            .map_err(|e| anyhow::anyhow!("cannot write the lock file: {e}"))
    }

    /// Checks that the lock still guards the run: always true for a directory lock; for the
    /// file fallback, that the locked file is still the one at `.pcmarl-lock`.
    pub fn verify(&self) -> anyhow::Result<()> {
        match self.file_inode {
            Some(inode) if inode_at(&self.path) != Some(inode) => anyhow::bail!(
                "the lock file {} was removed or replaced while this run trained, so another process may be writing the run too; this process stops here (its last checkpoint is kept)",
                self.path.display()
            ),
            _ => Ok(()),
        }
    }

    /// The lock file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the lock is on the directory itself (false: the file fallback).
    pub fn on_directory(&self) -> bool {
        self.file_inode.is_none()
    }
}

fn inode_at(path: &Path) -> Option<(u64, u64)> {
    std::fs::symlink_metadata(path)
        .ok()
        .map(|m| (m.dev(), m.ino()))
}

/// Who holds the run, as its record says (a link or anything but a regular file is not read).
fn holder(path: &Path) -> String {
    let mut text = String::new();
    if let Ok(mut f) = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path)
    {
        if f.metadata().is_ok_and(|m| m.is_file()) {
            let _ = f.by_ref().take(4096).read_to_string(&mut text);
        }
    }
    match text.trim() {
        "" => "pid unknown".to_string(),
        t => t.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pcmarl-lock-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_second_writer_is_refused_with_the_holders_pid_until_the_first_is_gone() {
        let dir = scratch("second");
        let first = RunLock::acquire(&dir).unwrap();
        assert!(first.on_directory());
        first.record().unwrap();
        let e = RunLock::acquire(&dir).unwrap_err().to_string();
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        assert!(e.contains("one writer"), "{e}");
        drop(first);
        let again = RunLock::acquire(&dir).unwrap();
        assert!(again.path().ends_with(LOCK_FILE));
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Defect 2 of the second probe: removing or replacing the record while a run holds the
    /// lock let a second writer in.
    #[test]
    fn deleting_or_replacing_the_lock_file_lets_no_second_writer_in() {
        let dir = scratch("replaced");
        let first = RunLock::acquire(&dir).unwrap();
        first.record().unwrap();
        std::fs::remove_file(dir.join(LOCK_FILE)).unwrap();
        assert!(RunLock::acquire(&dir)
            .unwrap_err()
            .downcast_ref::<Busy>()
            .is_some());
        std::fs::write(dir.join(LOCK_FILE), "someone else").unwrap();
        assert!(RunLock::acquire(&dir)
            .unwrap_err()
            .downcast_ref::<Busy>()
            .is_some());
        first.verify().unwrap();
        drop(first);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Defect 3: a `.pcmarl-lock` that is a symbolic link had its target overwritten.
    #[test]
    fn a_lock_file_that_is_a_link_is_replaced_and_its_target_kept() {
        let dir = scratch("link");
        let precious = dir.join("precious.txt");
        std::fs::write(&precious, "precious").unwrap();
        std::os::unix::fs::symlink(&precious, dir.join(LOCK_FILE)).unwrap();
        let lock = RunLock::acquire(&dir).unwrap();
        lock.record().unwrap();
        assert_eq!(std::fs::read_to_string(&precious).unwrap(), "precious");
        let meta = std::fs::symlink_metadata(dir.join(LOCK_FILE)).unwrap();
        assert!(meta.is_file());
        drop(lock);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn acquiring_writes_nothing_until_recorded() {
        let dir = scratch("nothing");
        let lock = RunLock::acquire(&dir).unwrap();
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        drop(lock);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_file_fallback_catches_a_replaced_file() {
        let dir = scratch("fallback");
        let path = dir.join(LOCK_FILE);
        let lock = RunLock::acquire_file(&dir, path.clone(), || Busy {
            dir: String::new(),
            holder: String::new(),
        })
        .unwrap();
        lock.verify().unwrap();
        std::fs::remove_file(&path).unwrap();
        std::fs::write(&path, "other").unwrap();
        let e = lock.verify().unwrap_err().to_string();
        assert!(e.contains("removed or replaced"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! One writer per run directory: an advisory lock on `DIR/.pcmarl-lock`, held for the whole
//! life of the process that trains the run and released by the kernel when that process ends,
//! however it ends (SIGKILL included). The file records the holder's pid and command line, so
//! a refused writer can say who holds the run.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Name of the lock file inside a run directory.
pub const LOCK_FILE: &str = ".pcmarl-lock";

/// A held lock; dropping it releases the directory.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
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
    /// Takes the lock of `dir` (which must exist), or refuses at once if another process holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<RunLock> {
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| anyhow::anyhow!("cannot open the lock file {}: {e}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let holder = match text.trim() {
                    "" => "pid unknown".to_string(),
                    t => t.to_string(),
                };
                return Err(Busy {
                    dir: dir.display().to_string(),
                    holder,
                }
                .into());
            }
            Err(TryLockError::Error(e)) => {
                anyhow::bail!("cannot lock {}: {e}", path.display())
            }
        }
        let command: Vec<String> = std::env::args().collect();
        let record = format!("pid {}: {}", std::process::id(), command.join(" "));
        file.set_len(0)
            .and_then(|_| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(record.as_bytes()))
            .map_err(|e| anyhow::anyhow!("cannot write the lock file {}: {e}", path.display()))?;
        Ok(RunLock { _file: file, path })
    }

    /// The lock file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_with_the_holders_pid_until_the_first_is_gone() {
        let dir = std::env::temp_dir().join(format!("pcmarl-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = RunLock::acquire(&dir).unwrap();
        let e = RunLock::acquire(&dir).unwrap_err().to_string();
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        assert!(e.contains("one writer"), "{e}");
        drop(first);
        let again = RunLock::acquire(&dir).unwrap();
        assert!(again.path().ends_with(LOCK_FILE));
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

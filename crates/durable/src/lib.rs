//! Whole files or none.
//!
//! Every file the workspace writes for a user — run directories' small files, reports, figures,
//! rendered frames — goes through [`write`] or [`write_with`]: the bytes go to a temporary file
//! beside the target ([`temporary`]), are flushed to disk, and the temporary is renamed over the
//! target, whose directory is then flushed too. A reader (or a later run after a kill or a full
//! disk) sees the old file or the new one, never part of one, and a failed write removes its
//! temporary. A symbolic link at the target is replaced, never followed.

use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// A write that failed: which file, and the operating system's reason (once).
#[derive(Debug)]
pub struct Error {
    /// The file that was to be written.
    pub path: PathBuf,
    /// Why it could not be.
    pub source: io::Error,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot write {}: {}", self.path.display(), self.source)
    }
}

impl std::error::Error for Error {}

/// The temporary file beside `path` that an atomic write goes through (`DIR/.NAME.tmp`).
pub fn temporary(path: &Path) -> PathBuf {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    path.with_file_name(format!(".{name}.tmp"))
}

/// Writes `bytes` to `path` atomically (see the crate's doc).
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    write_with(path, |w| w.write_all(bytes))
}

/// Writes `path` atomically from what `fill` writes into a buffered writer: `fill` streams the
/// contents (an encoder, a CSV writer), and the file appears whole under its name only when
/// `fill` returned `Ok` and the bytes are on disk.
pub fn write_with<F>(path: &Path, fill: F) -> Result<(), Error>
where
    F: FnOnce(&mut BufWriter<File>) -> io::Result<()>,
{
    let tmp = temporary(path);
    let fail = |source: io::Error| {
        let _ = std::fs::remove_file(&tmp);
        Error {
            path: path.to_path_buf(),
            source,
        }
    };
    let file = File::create(&tmp).map_err(fail)?;
    let mut w = BufWriter::new(file);
    let written = fill(&mut w)
        .and_then(|()| w.flush())
        .and_then(|()| w.get_ref().sync_all());
    drop(w);
    written.map_err(fail)?;
    rename(&tmp, path)
}

/// Renames the finished temporary `tmp` to `path` and makes the rename durable (the directory
/// is flushed). On failure the temporary is removed.
pub fn rename(tmp: &Path, path: &Path) -> Result<(), Error> {
    std::fs::rename(tmp, path).map_err(|source| {
        let _ = std::fs::remove_file(tmp);
        Error {
            path: path.to_path_buf(),
            source,
        }
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("durable-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_failed_fill_leaves_the_old_file_and_no_temporary() {
        let dir = scratch("fail");
        let p = dir.join("a.csv");
        write(&p, b"old\n").unwrap();
        let e = write_with(&p, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("cannot write {}: disk full", p.display())
        );
        assert_eq!(std::fs::read(&p).unwrap(), b"old\n");
        assert!(!temporary(&p).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_symlink_at_the_target_is_replaced_not_followed() {
        let dir = scratch("link");
        let precious = dir.join("precious.txt");
        std::fs::write(&precious, b"precious").unwrap();
        let p = dir.join("out.txt");
        std::os::unix::fs::symlink(&precious, &p).unwrap();
        write(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&precious).unwrap(), b"precious");
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert!(!std::fs::symlink_metadata(&p)
            .unwrap()
            .file_type()
            .is_symlink());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_directory_is_an_error_naming_the_file() {
        let p = Path::new("/nonexistent-durable-dir/x.png");
        let e = write(p, b"x").unwrap_err();
        assert!(e
            .to_string()
            .starts_with("cannot write /nonexistent-durable-dir/x.png: "));
        assert_eq!(e.to_string().matches("os error").count(), 1, "{e}");
    }

    proptest! {
        #[test]
        fn whatever_is_written_is_read_back_whole(
            first in proptest::collection::vec(any::<u8>(), 0..4096),
            second in proptest::collection::vec(any::<u8>(), 0..4096),
            fail_second in any::<bool>(),
        ) {
            let dir = scratch("prop");
            let p = dir.join("f.bin");
            write(&p, &first).unwrap();
            let r = write_with(&p, |w| {
                w.write_all(&second)?;
                if fail_second { Err(io::Error::other("stop")) } else { Ok(()) }
            });
            prop_assert_eq!(r.is_err(), fail_second);
            let expect = if fail_second { &first } else { &second };
            prop_assert_eq!(&std::fs::read(&p).unwrap(), expect);
            let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
            prop_assert_eq!(names.len(), 1);
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}

//! Writing a run directory's small files atomically, and removing what killed writes leave.

use std::path::{Path, PathBuf};

/// The temporary file beside `path` that an atomic write goes through (`DIR/.NAME.tmp`).
pub fn temporary(path: &Path) -> PathBuf {
    durable::temporary(path)
}

/// Writes `bytes` to `path` through a temporary file ([`durable::write`]): a reader sees the old
/// file or the new one, never half of one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    Ok(durable::write(path, bytes)?)
}

/// Renames `tmp` to `path` and makes the rename durable ([`durable::rename`]).
pub fn rename_durably(tmp: &Path, path: &Path) -> anyhow::Result<()> {
    Ok(durable::rename(tmp, path)?)
}

/// The files pcmarl writes into a run directory (the temporaries of atomic writes go through
/// `.NAME.tmp` beside each).
pub const OWN_FILES: [&str; 9] = [
    super::CONFIG_FILE,
    super::EPISODES_FILE,
    super::SUMMARY_FILE,
    super::EVALUATIONS_FILE,
    super::monitor::ROUNDS_FILE,
    crate::checkpoint::FILE,
    super::lock::LOCK_FILE,
    "eval.csv",
    "eval.json",
];

/// Names older versions wrote their temporaries under.
const LEGACY_TEMPORARIES: [&str; 4] = [
    "checkpoint.safetensors.tmp",
    "config.tmp",
    "summary.tmp",
    "episodes.tmp",
];

/// Whether `name` is the temporary of one of pcmarl's own writes (and of nothing else).
pub fn is_own_temporary(name: &str) -> bool {
    LEGACY_TEMPORARIES.contains(&name)
        || OWN_FILES
            .iter()
            .any(|own| name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) == Some(own))
}

/// Removes the temporary files that pcmarl's own writes, killed half-way, left in the run
/// directory `dir` (only [`is_own_temporary`] names, only regular files, only in `dir` itself;
/// another program's `.x.tmp` is left alone). Call it only once `dir` is known to be a run.
/// Returns how many bytes were freed.
pub fn remove_stale_temporaries(dir: &Path) -> anyhow::Result<u64> {
    let mut freed = 0;
    let entries = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("cannot read run directory {}: {e}", dir.display()))?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Ok(meta) = entry.metadata() else { continue };
        if is_own_temporary(&name) && meta.is_file() {
            std::fs::remove_file(entry.path())
                .map_err(|e| anyhow::anyhow!("cannot remove {}: {e}", entry.path().display()))?;
            freed += meta.len();
        }
    }
    Ok(freed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_temporaries_are_removed_and_nothing_else() {
        let dir = std::env::temp_dir().join(format!("pcmarl-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join(".sub.tmp")).unwrap();
        for name in [
            ".checkpoint.safetensors.tmp",
            "checkpoint.safetensors.tmp",
            "..pcmarl-lock.tmp",
            "keep.tmp",
            ".draft.tmp",
            ".main.rs.tmp",
            "episodes.csv",
            ".tmp",
        ] {
            std::fs::write(dir.join(name), b"12345").unwrap();
        }
        assert_eq!(remove_stale_temporaries(&dir).unwrap(), 15);
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                ".draft.tmp",
                ".main.rs.tmp",
                ".sub.tmp",
                ".tmp",
                "episodes.csv",
                "keep.tmp"
            ]
        );
        write_atomic(&dir.join("a.txt"), b"hello").unwrap();
        assert_eq!(std::fs::read(dir.join("a.txt")).unwrap(), b"hello");
        assert!(!temporary(&dir.join("a.txt")).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

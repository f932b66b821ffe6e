//! Large files written once, front to back, past the page cache (`O_DIRECT` on Linux) where
//! the file system takes it, and through it elsewhere.
//!
//! A checkpoint of a full buffer is half a gigabyte. Written through the page cache, every
//! checkpoint takes that much fresh cache memory, which the kernel fills page by page; on the
//! virtual machines measured here that ran at 0.3–0.5 GB/s, against 2.3 GB/s for the same
//! bytes sent to the disk directly (`dd … oflag=direct`). The last checkpoint of a run is
//! written while training waits, so this is the run's time. A checkpoint is read back rarely
//! (resume, eval), so caching it buys nothing.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;

/// Direct transfers are whole blocks of this many bytes, from memory aligned to it (enough for
/// the logical block size of every common device).
const BLOCK: usize = 4096;
/// Bytes gathered before each direct write.
const CHUNK: usize = 8 << 20;

/// A new file written in order: [`SequentialFile::write_all`] as often as needed, then
/// [`SequentialFile::finish`], which makes it durable.
pub struct SequentialFile {
    file: File,
    /// Whether writes still bypass the page cache.
    direct: bool,
    /// `CHUNK + BLOCK` bytes, of which `CHUNK` from `start` on are aligned to `BLOCK`.
    staging: Vec<u8>,
    start: usize,
    filled: usize,
    /// Bytes written to the file so far.
    written: u64,
}

impl SequentialFile {
    /// Creates (or truncates) `path`, direct where the file system allows it.
    pub fn create(path: &Path) -> io::Result<SequentialFile> {
        let (file, direct) = match open_direct(path) {
            Some(f) => (f, true),
            None => (File::create(path)?, false),
        };
        let staging = vec![0u8; CHUNK + BLOCK];
        let start = staging.as_ptr().align_offset(BLOCK);
        Ok(SequentialFile {
            file,
            direct,
            staging,
            start,
            filled: 0,
            written: 0,
        })
    }

    /// Appends `bytes`.
    pub fn write_all(&mut self, mut bytes: &[u8]) -> io::Result<()> {
        if !self.direct {
            self.written += bytes.len() as u64;
            return self.file.write_all(bytes);
        }
        while !bytes.is_empty() {
            let n = bytes.len().min(CHUNK - self.filled);
            let at = self.start + self.filled;
            self.staging[at..at + n].copy_from_slice(&bytes[..n]);
            self.filled += n;
            bytes = &bytes[n..];
            if self.filled == CHUNK {
                self.flush_staging(CHUNK)?;
            }
        }
        Ok(())
    }

    /// Writes what is left, fsyncs the file and returns it.
    pub fn finish(mut self) -> io::Result<File> {
        if self.direct && self.filled > 0 {
            // The last partial block goes out padded, and the file is cut back to its length.
            let len = self.written + self.filled as u64;
            let padded = self.filled.next_multiple_of(BLOCK);
            let at = self.start + self.filled;
            self.staging[at..self.start + padded].fill(0);
            self.flush_staging(padded)?;
            self.file.set_len(len)?;
            self.written = len;
        }
        self.file.sync_all()?;
        Ok(self.file)
    }

    /// Sends the first `len` staged bytes (a multiple of `BLOCK`, or everything staged when
    /// buffered) to the file. A file system that refuses a direct write (`EINVAL`) gets this
    /// and every later write through the page cache instead.
    fn flush_staging(&mut self, len: usize) -> io::Result<()> {
        let bytes = &self.staging[self.start..self.start + len];
        match self.file.write_all(bytes) {
            Err(e) if e.kind() == io::ErrorKind::InvalidInput && self.direct => {
                // Part of the chunk may have gone out before the refusal: write all of it
                // again, from where it starts.
                self.direct = false;
                clear_direct(&self.file)?;
                self.file.seek(SeekFrom::Start(self.written))?;
                let staged = &self.staging[self.start..self.start + self.filled];
                self.file.write_all(staged)?;
            }
            r => r?,
        }
        // A padded tail counts only its real bytes (see `finish`).
        self.written += self.filled.min(len) as u64;
        self.filled = 0;
        Ok(())
    }
}

#[cfg(target_os = "linux")]
fn open_direct(path: &Path) -> Option<File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .custom_flags(libc::O_DIRECT)
        .open(path)
        .ok()
}

#[cfg(not(target_os = "linux"))]
fn open_direct(_: &Path) -> Option<File> {
    None
}

/// Turns `O_DIRECT` off on an open file.
#[cfg(target_os = "linux")]
fn clear_direct(file: &File) -> io::Result<()> {
    use std::os::fd::AsRawFd;
    let fd = file.as_raw_fd();
    // SAFETY: fcntl on a descriptor this function borrows; no memory is passed.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    // SAFETY: as above.
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_DIRECT) } < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

#[cfg(not(target_os = "linux"))]
fn clear_direct(_: &File) -> io::Result<()> {
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any mix of write sizes (empty, one byte, across chunk boundaries, a tail that is not
    /// a whole block) gives exactly the bytes written, directly or not.
    #[test]
    fn files_hold_exactly_what_was_written() {
        let dir = std::env::temp_dir().join(format!("pcmarl-unbuffered-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut state = 7u64;
        let mut byte = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 56) as u8
        };
        for sizes in [
            vec![],
            vec![1],
            vec![BLOCK],
            vec![0, 3, CHUNK - 3, 1, BLOCK + 5],
            vec![CHUNK, CHUNK + 1, 17],
        ] {
            let path = dir.join("f");
            let mut f = SequentialFile::create(&path).unwrap();
            let mut expected = Vec::new();
            for n in &sizes {
                let part: Vec<u8> = (0..*n).map(|_| byte()).collect();
                f.write_all(&part).unwrap();
                expected.extend(part);
            }
            let direct = f.direct;
            f.finish().unwrap();
            let got = std::fs::read(&path).unwrap();
            assert!(got == expected, "sizes {sizes:?} (direct: {direct})");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

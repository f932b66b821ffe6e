//! Reading and writing a report's files: atomic writes, and CSV files read whole.

use std::fs;
use std::path::Path;

use crate::error::ReportError;

/// Writes `contents` to `path` atomically (through [`durable`]: the old file or the new one,
/// never part of one), naming the path on failure.
pub(crate) fn write_file(path: &Path, contents: &[u8]) -> Result<(), ReportError> {
    Ok(durable::write(path, contents)?)
}

/// Reads a CSV file a report wrote, refusing one that does not end with a newline: every
/// line the report writes ends with one, so the file was cut (a full disk, a killed copy).
pub(crate) fn read_whole_csv(path: &Path) -> Result<String, ReportError> {
    let text = fs::read_to_string(path).map_err(|e| ReportError::io(path, e))?;
    if !text.is_empty() && !text.ends_with('\n') {
        return Err(ReportError::Csv {
            path: path.to_path_buf(),
            line: text.lines().count() as u64,
            message: "the file does not end with a newline: it was cut (a full disk, or a \
                      killed write or copy); rebuild the report from the run directories"
                .to_string(),
        });
    }
    Ok(text)
}

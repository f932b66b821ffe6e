//! TensorBoard event files in `DIR/tb/`, written in TensorBoard's own format with no
//! dependency on it: a file of TFRecord records, each an `Event` protobuf.
//!
//! A record is the data's length (u64, little-endian), the masked CRC32C of those 8 bytes, the
//! data, and the masked CRC32C of the data. The first event of a file carries
//! `file_version = "brain.Event:2"`; every later one a step and a `Summary` of scalars. Only
//! the fields pcmarl writes are encoded (and decoded, for resuming and for tests):
//!
//! ```text
//! Event   { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5; }
//! Summary { repeated Value value = 1; }
//! Value   { string tag = 1; float simple_value = 2; }
//! ```
//!
//! Each process that trains a run writes a file of its own (`events.out.tfevents.<unix
//! time>.<hostname>`, as TensorBoard's writers name theirs). When a run resumes from a
//! checkpoint at episode D, the files of earlier processes are first cut back to their events
//! of steps below D (a killed process may have written beyond its last checkpoint), so that
//! every step appears once per tag however often the run was killed.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::bail;

/// The directory of a run's event files (`DIR/tb`, the `--logdir` of one run).
pub const DIR: &str = "tb";

/// The start of every event file's name.
pub const FILE_PREFIX: &str = "events.out.tfevents.";

/// The `file_version` of the first event of a file.
pub const FILE_VERSION: &str = "brain.Event:2";

/// One event: the file header (`file_version` set, no scalars) or scalars at a step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Event {
    /// Seconds since the Unix epoch.
    pub wall_time: f64,
    /// The step (for pcmarl: the episode, numbered as in episodes.csv).
    pub step: i64,
    /// Set on a file's first event only.
    pub file_version: Option<String>,
    /// Tagged scalar values.
    pub scalars: Vec<(String, f32)>,
}

/// TFRecord's masked CRC32C: the checksum rotated right by 15 bits plus a constant.
pub fn masked_crc(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Appends `data` to `out` as one TFRecord record.
pub fn push_record(out: &mut Vec<u8>, data: &[u8]) {
    let len = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
}

/// How reading a file's records ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordsEnd {
    /// At the end of the bytes.
    Clean,
    /// At a record cut short (a write killed half-way).
    Torn,
    /// At a record whose checksum does not match, at this byte offset.
    Damaged(usize),
}

/// The whole records at the start of `bytes`, each with the offset just past it, and how the
/// reading ended.
pub fn records(bytes: &[u8]) -> (Vec<(&[u8], usize)>, RecordsEnd) {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let rest = &bytes[at..];
        if rest.len() < 12 {
            return (out, RecordsEnd::Torn);
        }
        let (len_bytes, len_crc) = (&rest[..8], u32_at(rest, 8));
        if masked_crc(len_bytes) != len_crc {
            return (out, RecordsEnd::Damaged(at));
        }
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes"));
        let end = usize::try_from(len)
            .ok()
            .and_then(|l| l.checked_add(16))
            .filter(|&end| end <= rest.len());
        let Some(end) = end else {
            return (out, RecordsEnd::Torn);
        };
        let data = &rest[12..end - 4];
        if masked_crc(data) != u32_at(rest, end - 4) {
            return (out, RecordsEnd::Damaged(at));
        }
        at += end;
        out.push((data, at));
    }
    (out, RecordsEnd::Clean)
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"))
}

// Protobuf wire types.
const VARINT: u64 = 0;
const FIXED64: u64 = 1;
const LENGTH_DELIMITED: u64 = 2;
const FIXED32: u64 = 5;

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn put_key(out: &mut Vec<u8>, field: u64, wire: u64) {
    put_varint(out, (field << 3) | wire);
}

fn put_bytes(out: &mut Vec<u8>, field: u64, data: &[u8]) {
    put_key(out, field, LENGTH_DELIMITED);
    put_varint(out, data.len() as u64);
    out.extend_from_slice(data);
}

impl Event {
    /// The event's protobuf bytes (fields at their default value left out, as protobuf does;
    /// a scalar's value is always written).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        if self.wall_time != 0.0 {
            put_key(&mut out, 1, FIXED64);
            out.extend_from_slice(&self.wall_time.to_le_bytes());
        }
        if self.step != 0 {
            put_key(&mut out, 2, VARINT);
            put_varint(&mut out, self.step as u64);
        }
        if let Some(v) = &self.file_version {
            put_bytes(&mut out, 3, v.as_bytes());
        }
        if !self.scalars.is_empty() {
            let mut summary = Vec::new();
            let mut value = Vec::new();
            for (tag, v) in &self.scalars {
                value.clear();
                put_bytes(&mut value, 1, tag.as_bytes());
                put_key(&mut value, 2, FIXED32);
                value.extend_from_slice(&v.to_le_bytes());
                put_bytes(&mut summary, 1, &value);
            }
            put_bytes(&mut out, 5, &summary);
        }
        out
    }

    /// Decodes an event's protobuf bytes (fields other than the four above are skipped).
    pub fn decode(bytes: &[u8]) -> Result<Event, String> {
        let mut event = Event::default();
        for field in Fields(bytes) {
            match field? {
                (1, Wire::Fixed64(v)) => event.wall_time = f64::from_bits(v),
                (2, Wire::Varint(v)) => event.step = v as i64,
                (3, Wire::Bytes(b)) => event.file_version = Some(text(b)?),
                (5, Wire::Bytes(summary)) => {
                    for value in Fields(summary) {
                        if let (1, Wire::Bytes(value)) = value? {
                            event.scalars.push(decode_value(value)?);
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(event)
    }
}

fn decode_value(bytes: &[u8]) -> Result<(String, f32), String> {
    let (mut tag, mut value) = (String::new(), None);
    for field in Fields(bytes) {
        match field? {
            (1, Wire::Bytes(b)) => tag = text(b)?,
            (2, Wire::Fixed32(v)) => value = Some(f32::from_bits(v)),
            _ => {}
        }
    }
    let value = value.ok_or_else(|| format!("the value of {tag:?} is not a simple_value"))?;
    Ok((tag, value))
}

fn text(bytes: &[u8]) -> Result<String, String> {
    String::from_utf8(bytes.to_vec()).map_err(|_| "a string field is not UTF-8".to_string())
}

/// A decoded field's value.
enum Wire<'a> {
    Varint(u64),
    Fixed64(u64),
    Bytes(&'a [u8]),
    Fixed32(u32),
}

/// The fields of a protobuf message, as (field number, value).
struct Fields<'a>(&'a [u8]);

impl<'a> Fields<'a> {
    fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&b, rest) = self.0.split_first().ok_or("a varint is cut short")?;
            self.0 = rest;
            v |= u64::from(b & 0x7f) << shift;
            if b < 0x80 {
                return Ok(v);
            }
        }
        Err("a varint is longer than 10 bytes".into())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if n > self.0.len() {
            return Err("a field is cut short".into());
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }

    fn field(&mut self) -> Result<(u64, Wire<'a>), String> {
        let key = self.varint()?;
        let value = match key & 7 {
            VARINT => Wire::Varint(self.varint()?),
            FIXED64 => Wire::Fixed64(u64::from_le_bytes(self.take(8)?.try_into().expect("8"))),
            LENGTH_DELIMITED => {
                let n = usize::try_from(self.varint()?).map_err(|_| "a length is too large")?;
                Wire::Bytes(self.take(n)?)
            }
            FIXED32 => Wire::Fixed32(u32::from_le_bytes(self.take(4)?.try_into().expect("4"))),
            other => return Err(format!("unsupported protobuf wire type {other}")),
        };
        Ok((key >> 3, value))
    }
}

impl<'a> Iterator for Fields<'a> {
    type Item = Result<(u64, Wire<'a>), String>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.0.is_empty() {
            return None;
        }
        let field = self.field();
        if field.is_err() {
            self.0 = &[];
        }
        Some(field)
    }
}

/// The event files in `dir` (a run's `tb/`), in name order, which is the order they were
/// written in. Anything there under an event file's name that is not a regular file is an
/// error (a link is never followed).
pub fn event_files(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => bail!("cannot read {}: {e}", dir.display()),
    };
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| anyhow::anyhow!("cannot read {}: {e}", dir.display()))?;
        if !entry.file_name().to_string_lossy().starts_with(FILE_PREFIX) {
            continue;
        }
        let path = entry.path();
        let is_file = std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file());
        if !is_file {
            bail!(
                "{} is not a regular file (a link or a directory); {} holds pcmarl's event files only, so remove it",
                path.display(),
                dir.display()
            );
        }
        files.push(path);
    }
    files.sort();
    Ok(files)
}

/// Every event of the event files in `dir`, file by file in name order. A damaged record is
/// an error; a record cut short at the end of a file (a killed write) ends that file.
pub fn read_dir(dir: &Path) -> anyhow::Result<Vec<Event>> {
    let mut events = Vec::new();
    for path in event_files(dir)? {
        let bytes = read(&path)?;
        let (records, end) = records(&bytes);
        if let RecordsEnd::Damaged(at) = end {
            bail!("{}: damaged record at byte {at}", path.display());
        }
        for (data, _) in records {
            events.push(decode(&path, data)?);
        }
    }
    Ok(events)
}

fn read(path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))
}

fn decode(path: &Path, data: &[u8]) -> anyhow::Result<Event> {
    Event::decode(data).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// Cuts the event file at `path` back to its events of steps below `steps` (its header kept)
/// and syncs it; removes it if no scalars are left. Events are in step order in a file, so
/// this keeps a prefix: the file is truncated in place, which a reader (a TensorBoard
/// watching the run) sees as a file that stopped growing. Where a damaged record comes
/// first, the file is cut there, and a note says so.
fn cut_back(path: &Path, steps: usize) -> anyhow::Result<()> {
    let bytes = read(path)?;
    let (records, end) = records(&bytes);
    let mut damaged = match end {
        RecordsEnd::Damaged(at) => Some(at),
        RecordsEnd::Clean | RecordsEnd::Torn => None,
    };
    let (mut keep, mut scalars_kept) = (0, false);
    for (data, after) in records {
        let Ok(event) = Event::decode(data) else {
            damaged = Some(keep);
            break;
        };
        if event.file_version.is_none() && event.step >= steps as i64 {
            damaged = None;
            break;
        }
        scalars_kept |= !event.scalars.is_empty();
        keep = after;
    }
    if let Some(at) = damaged {
        eprintln!(
            "note: {}: damaged record at byte {at}; its TensorBoard events from there on are dropped",
            path.display()
        );
    }
    if !scalars_kept {
        return std::fs::remove_file(path)
            .map_err(|e| anyhow::anyhow!("cannot remove {}: {e}", path.display()));
    }
    if keep < bytes.len() {
        let file = OpenOptions::new()
            .write(true)
            .open(path)
            .and_then(|f| f.set_len(keep as u64).and_then(|()| f.sync_all()));
        file.map_err(|e| anyhow::anyhow!("cannot truncate {}: {e}", path.display()))?;
    }
    Ok(())
}

/// This machine's name as it may appear in a file name (`localhost` when unknown).
fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is writable for its whole length, which is what is passed.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let len = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let name: String = String::from_utf8_lossy(&buf[..len])
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if ok && !name.is_empty() {
        name
    } else {
        "localhost".into()
    }
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The event file this process writes, open for appending.
pub struct EventLog {
    path: PathBuf,
    writer: BufWriter<File>,
    record: Vec<u8>,
}

impl EventLog {
    /// Opens a new event file in `run_dir/tb/` for a run whose checkpoint holds `episodes`
    /// episodes, after cutting the files of earlier processes back to steps below `episodes`.
    pub fn open(run_dir: &Path, episodes: usize) -> anyhow::Result<EventLog> {
        let dir = run_dir.join(DIR);
        for path in event_files(&dir)? {
            cut_back(&path, episodes)?;
        }
        std::fs::create_dir_all(&dir)
            .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        let wall_time = now();
        let base = format!("{FILE_PREFIX}{}.{}", wall_time as u64, hostname());
        let (path, file) = (0..100)
            .find_map(|n| {
                let name = if n == 0 {
                    base.clone()
                } else {
                    format!("{base}.{n}")
                };
                let path = dir.join(name);
                match OpenOptions::new().append(true).create_new(true).open(&path) {
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => None,
                    opened => Some((path, opened)),
                }
            })
            .ok_or_else(|| {
                anyhow::anyhow!("{} has 100 event files named {base}…", dir.display())
            })?;
        let file = file.map_err(|e| anyhow::anyhow!("cannot create {}: {e}", path.display()))?;
        let mut log = EventLog {
            path,
            writer: BufWriter::new(file),
            record: Vec::new(),
        };
        log.append(&Event {
            wall_time,
            file_version: Some(FILE_VERSION.into()),
            ..Event::default()
        })?;
        log.flush()?;
        Ok(log)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends the scalars of `step`, stamped with the time now.
    pub fn scalars(&mut self, step: usize, scalars: Vec<(String, f32)>) -> anyhow::Result<()> {
        self.append(&Event {
            wall_time: now(),
            step: step as i64,
            file_version: None,
            scalars,
        })
    }

    fn append(&mut self, event: &Event) -> anyhow::Result<()> {
        self.record.clear();
        push_record(&mut self.record, &event.encode());
        self.writer
            .write_all(&self.record)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.path.display()))
    }

    /// Hands what was appended to the file (for a TensorBoard watching the run).
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.writer
            .flush()
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.path.display()))
    }

    /// Flushes and syncs what was appended (at a checkpoint).
    pub fn sync(&mut self) -> anyhow::Result<()> {
        self.flush()?;
        self.writer
            .get_ref()
            .sync_data()
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The reference values come from TensorBoard 2.22's own code: its `masked_crc32c`, its
    /// `event_pb2.Event(...).SerializeToString()` and its `RecordWriter`.
    #[test]
    fn bytes_are_tensorboards() {
        assert_eq!(masked_crc(b""), 0xa282_ead8);
        assert_eq!(masked_crc(b"123456789"), 0xc78a_b0e5);
        let header = Event {
            wall_time: 1.5,
            file_version: Some(FILE_VERSION.into()),
            ..Event::default()
        };
        assert_eq!(
            hex(&header.encode()),
            "09000000000000f83f1a0d627261696e2e4576656e743a32"
        );
        let mut record = Vec::new();
        push_record(&mut record, &header.encode());
        assert_eq!(
            hex(&record),
            "1800000000000000a37f4b2209000000000000f83f1a0d627261696e2e4576656e743a322a28646c"
        );
        let scalars = Event {
            wall_time: 2.25,
            step: 300,
            file_version: None,
            scalars: vec![("return/all".into(), -2.5), ("a".into(), 1.0)],
        };
        assert_eq!(
            hex(&scalars.encode()),
            "09000000000000024010ac022a1d0a110a0a72657475726e2f616c6c15000020c00a080a0161150000803f"
        );
        let negative = Event {
            wall_time: 2.25,
            step: -1,
            ..Event::default()
        };
        assert_eq!(
            hex(&negative.encode()),
            "09000000000000024010ffffffffffffffffff01"
        );
        for e in [header, scalars, negative] {
            assert_eq!(Event::decode(&e.encode()).unwrap(), e);
        }
    }

    #[test]
    fn records_stop_at_a_torn_or_damaged_record() {
        let mut bytes = Vec::new();
        push_record(&mut bytes, b"first");
        push_record(&mut bytes, b"");
        push_record(&mut bytes, b"third");
        let (all, end) = records(&bytes);
        assert_eq!(end, RecordsEnd::Clean);
        let data: Vec<&[u8]> = all.iter().map(|(d, _)| *d).collect();
        assert_eq!(data, [&b"first"[..], b"", b"third"]);
        assert_eq!(all[2].1, bytes.len());
        let (torn, end) = records(&bytes[..bytes.len() - 1]);
        assert_eq!((torn.len(), end), (2, RecordsEnd::Torn));
        let (torn, end) = records(&bytes[..all[1].1 + 5]);
        assert_eq!((torn.len(), end), (2, RecordsEnd::Torn));
        let mut damaged = bytes.clone();
        damaged[all[0].1 + 14] ^= 1; // the second record's data CRC
        assert_eq!(records(&damaged).1, RecordsEnd::Damaged(all[0].1));
        damaged[3] ^= 1; // the first record's length
        assert_eq!(records(&damaged), (vec![], RecordsEnd::Damaged(0)));
        assert!(Event::decode(&[0x0a, 0x05, b'a']).is_err());
        assert!(Event::decode(&[0xff; 11]).is_err());
    }

    #[test]
    fn reopening_cuts_earlier_files_back_to_the_checkpoint() {
        let run = std::env::temp_dir().join(format!("pcmarl-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        std::fs::create_dir_all(&run).unwrap();
        let steps_of = |run: &Path| -> Vec<i64> {
            read_dir(&run.join(DIR))
                .unwrap()
                .iter()
                .filter(|e| e.file_version.is_none())
                .map(|e| e.step)
                .collect()
        };
        let mut log = EventLog::open(&run, 0).unwrap();
        for step in 0..10 {
            log.scalars(step, vec![("x".into(), step as f32)]).unwrap();
        }
        log.sync().unwrap();
        let first = log.path().to_path_buf();
        drop(log);
        // A half-written record at the end, as a kill during a write leaves.
        let mut f = OpenOptions::new().append(true).open(&first).unwrap();
        f.write_all(&[7, 0, 0]).unwrap();
        drop(f);
        let mut log = EventLog::open(&run, 6).unwrap();
        assert_ne!(log.path(), first);
        for step in 6..8 {
            log.scalars(step, vec![("x".into(), step as f32)]).unwrap();
        }
        drop(log);
        assert_eq!(steps_of(&run), [0, 1, 2, 3, 4, 5, 6, 7]);
        // Back to before either: the second file loses its scalars and goes.
        drop(EventLog::open(&run, 3).unwrap());
        assert_eq!(steps_of(&run), [0, 1, 2]);
        assert_eq!(event_files(&run.join(DIR)).unwrap().len(), 2);
        std::fs::remove_dir_all(&run).unwrap();
    }
}

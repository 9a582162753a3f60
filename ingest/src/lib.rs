//! `ingest` reads every test-run log into one table per axis, whatever the
//! container: MCAP, Parquet or CSV, plus live capture from the table over UDP
//! ([`live`]). The principal type is [`RunLog`]: a polars `DataFrame` with
//! `t` first, the run metadata, and every warning the reader raised. The
//! contract for names and units is `docs/log-format.md`.
//!
//! ```
//! use std::collections::BTreeMap;
//! let t: Vec<f64> = (0..400).map(|i| i as f64 / 4000.0).collect();
//! let demand: Vec<f64> = t.iter().map(|t| (6.0 * t).sin()).collect();
//! let log = ingest::RunLog::from_columns(
//!     "inner",
//!     BTreeMap::from([("table".to_string(), "fms-2".to_string())]),
//!     vec![("t".into(), t), ("demand_pos".into(), demand.clone()), ("pos".into(), demand)],
//! )?;
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("run.mcap");
//! ingest::write(&path, &[log])?;
//! let back = ingest::read(&path, Some("inner"))?;
//! assert_eq!(back.len(), 400);
//! assert_eq!(back.meta["table"], "fms-2");
//! # Ok::<(), ingest::IngestError>(())
//! ```

pub mod csv;
mod error;
#[doc(hidden)]
pub mod fuzzing;
pub mod live;
pub mod mcap;
mod parallel;
pub mod parquet;
mod parquet_fast;
mod runlog;
mod thrift_pages;

use std::path::Path;

pub use error::{IngestError, Warning};
pub use runlog::{REQUIRED, RunLog, SIGNALS, Source, unit_of};

/// The three containers, chosen by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Mcap,
    Parquet,
    Csv,
}

impl Format {
    /// The format of a path by its extension (case-insensitive).
    pub fn of(path: &Path) -> Result<Format, IngestError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("mcap") => Ok(Format::Mcap),
            Some("parquet") => Ok(Format::Parquet),
            Some("csv") => Ok(Format::Csv),
            _ => Err(IngestError::UnsupportedFormat {
                file: path.display().to_string(),
            }),
        }
    }
}

/// Reads one axis of a log. `axis: None` takes the file's only axis (an
/// MCAP file with several axes then is an error that lists them).
pub fn read(path: &Path, axis: Option<&str>) -> Result<RunLog, IngestError> {
    match Format::of(path)? {
        // Streamed chunk by chunk: memory is the table, not the file.
        Format::Mcap => mcap::read(path, axis),
        // Read in blocks of lines by one thread per core.
        Format::Csv => csv::read(path, axis),
        // Column chunks read and decoded on every core.
        Format::Parquet => parquet::read(path, axis),
    }
}

/// Below this size a file is read on the calling thread.
const PARALLEL_READ_BYTES: u64 = 8 << 20;

/// Reads a whole file. A large one is read in one range per core at once:
/// copying out of the page cache (and faulting in the buffer) is most of
/// the cost of a read, and it splits.
pub(crate) fn read_file(path: &Path) -> std::io::Result<Vec<u8>> {
    #[cfg(unix)]
    {
        use std::io::Read;
        use std::os::unix::fs::FileExt;
        let mut f = std::fs::File::open(path)?;
        let len = f.metadata()?.len();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        if len < PARALLEL_READ_BYTES || threads == 1 {
            let mut buf = Vec::with_capacity(len as usize);
            f.read_to_end(&mut buf)?;
            return Ok(buf);
        }
        let len = usize::try_from(len).map_err(|_| std::io::ErrorKind::OutOfMemory)?;
        let mut buf = vec![0u8; len];
        let piece = len.div_ceil(threads);
        let f = &f;
        std::thread::scope(|s| {
            let parts: Vec<_> = buf
                .chunks_mut(piece)
                .enumerate()
                .map(|(k, part)| s.spawn(move || f.read_exact_at(part, (k * piece) as u64)))
                .collect();
            parts
                .into_iter()
                .try_for_each(|h| h.join().expect("a read does not panic"))
        })?;
        Ok(buf)
    }
    #[cfg(not(unix))]
    {
        std::fs::read(path)
    }
}

/// [`read`] on bytes already in memory (`path` names them in messages).
pub fn read_bytes(
    format: Format,
    path: &Path,
    bytes: &[u8],
    axis: Option<&str>,
) -> Result<RunLog, IngestError> {
    match format {
        Format::Mcap => mcap::read_bytes(path, bytes, axis),
        Format::Parquet => parquet::read_bytes(path, bytes, axis),
        Format::Csv => csv::read_bytes(path, bytes, axis),
    }
}

/// Reads every axis of a log (CSV and Parquet hold one).
pub fn read_all(path: &Path) -> Result<Vec<RunLog>, IngestError> {
    match Format::of(path)? {
        Format::Mcap => mcap::read_all(path),
        _ => Ok(vec![read(path, None)?]),
    }
}

/// Writes logs, the format chosen by extension; CSV and Parquet take exactly one axis.
pub fn write(path: &Path, logs: &[RunLog]) -> Result<(), IngestError> {
    let format = Format::of(path)?;
    let one = |name: &'static str| -> Result<&RunLog, IngestError> {
        match logs {
            [l] => Ok(l),
            _ => Err(IngestError::OneAxisOnly {
                file: path.display().to_string(),
                format: name,
                count: logs.len(),
            }),
        }
    };
    // Write beside the target and rename at the end: an error part-way
    // leaves no partial file under the name asked for (and an existing file
    // of that name untouched).
    let mut tmp_name = path.file_name().unwrap_or_default().to_os_string();
    tmp_name.push(format!(".partial-{}", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    let written = match format {
        Format::Mcap => mcap::write(&tmp, logs),
        Format::Parquet => one("Parquet").and_then(|l| parquet::write(&tmp, l)),
        Format::Csv => one("CSV").and_then(|l| csv::write(&tmp, l)),
    };
    match written {
        Ok(()) => {
            std::fs::rename(&tmp, path).map_err(|e| IngestError::io(path, "rename into place", e))
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

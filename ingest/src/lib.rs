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
//! let log = fmscope_ingest::RunLog::from_columns(
//!     "inner",
//!     BTreeMap::from([("table".to_string(), "fms-2".to_string())]),
//!     vec![("t".into(), t), ("demand_pos".into(), demand.clone()), ("pos".into(), demand)],
//! )?;
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("run.mcap");
//! fmscope_ingest::write(&path, &[log])?;
//! let back = fmscope_ingest::read(&path, Some("inner"))?;
//! assert_eq!(back.len(), 400);
//! assert_eq!(back.meta["table"], "fms-2");
//! # Ok::<(), fmscope_ingest::IngestError>(())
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
mod parquet_footer;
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

    /// The container of a file from its first bytes, whatever its name:
    /// MCAP and Parquet by their magic, text as CSV; anything else is
    /// refused with what was looked for.
    pub fn sniff(head: &[u8]) -> Result<Format, String> {
        if head.starts_with(b"\x89MCAP") {
            return Ok(Format::Mcap);
        }
        if head.starts_with(b"PAR1") {
            return Ok(Format::Parquet);
        }
        let probe = &head[..head.len().min(4096)];
        let text = match std::str::from_utf8(probe) {
            Ok(_) => true,
            // A multi-byte character cut by the probe's end is still text.
            Err(e) => e.error_len().is_none() && e.valid_up_to() + 4 > probe.len(),
        };
        if text && !probe.is_empty() && !probe.contains(&0) {
            return Ok(Format::Csv);
        }
        Err(
            "the content is not MCAP (no \\x89MCAP magic), Parquet (no PAR1 magic) or CSV text"
                .into(),
        )
    }

    /// The format's name as stored and shown: `mcap`, `parquet` or `csv`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Mcap => "mcap",
            Format::Parquet => "parquet",
            Format::Csv => "csv",
        }
    }

    /// The format of a [`Format::name`].
    pub fn named(name: &str) -> Option<Format> {
        [Format::Mcap, Format::Parquet, Format::Csv]
            .into_iter()
            .find(|f| f.name() == name)
    }
}

/// [`read_bytes`] in the format the bytes themselves show
/// ([`Format::sniff`]), for content whose name says nothing reliable (an
/// upload): `name` only names it in messages.
pub fn read_any(name: &str, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    let format = Format::sniff(bytes).map_err(|why| IngestError::UnrecognisedContent {
        file: name.to_string(),
        why,
    })?;
    read_bytes(format, Path::new(name), bytes, axis)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inv_format_is_detected_from_the_content_not_the_name() {
        assert_eq!(Format::sniff(b"\x89MCAP0\r\n...").unwrap(), Format::Mcap);
        assert_eq!(Format::sniff(b"PAR1\x15\x04").unwrap(), Format::Parquet);
        assert_eq!(Format::sniff(b"t,pos\n0,1\n").unwrap(), Format::Csv);
        // A UTF-8 character cut at the end of the 4 kB probe is still text.
        let mut text = "a".repeat(4095).into_bytes();
        text.extend("é".as_bytes());
        assert_eq!(Format::sniff(&text).unwrap(), Format::Csv);
        assert!(Format::sniff(&[0, 1, 2, 0xff]).is_err());
        assert!(Format::sniff(b"").is_err());
    }

    #[test]
    fn inv_a_format_is_named_back_by_its_name() {
        for f in [Format::Mcap, Format::Parquet, Format::Csv] {
            assert_eq!(Format::named(f.name()), Some(f));
        }
        assert_eq!(Format::named("hdf5"), None);
    }
}

//! The one error type of the crate. Every message names the file (or the
//! in-memory origin), the channel or column, and a row or byte offset.

use std::path::Path;

/// Where an error was found: a file path, or `(in memory)` for
/// [`crate::RunLog::from_columns`] and the live codec.
pub(crate) fn origin(path: &Path) -> String {
    path.display().to_string()
}

/// Everything that can go wrong reading, writing or capturing a run log.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("{file}: {op} failed: {source}")]
    Io {
        file: String,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: unsupported file extension (expected .mcap, .parquet or .csv)")]
    UnsupportedFormat { file: String },
    #[error("{file}: {why}")]
    UnrecognisedContent { file: String, why: String },
    #[error("{file}: {format} holds one axis, {count} given")]
    OneAxisOnly {
        file: String,
        format: &'static str,
        count: usize,
    },
    #[error("{file}: wrong magic at byte offset {offset}: expected {expected}, found {found}")]
    BadMagic {
        file: String,
        offset: u64,
        expected: &'static str,
        found: String,
    },
    #[error("{file}: truncated at byte offset {offset}: {detail}")]
    Truncated {
        file: String,
        offset: u64,
        detail: String,
    },
    #[error("{file}: malformed {what} at byte offset {offset}: {detail}")]
    Malformed {
        file: String,
        what: String,
        offset: u64,
        detail: String,
    },
    #[error("{file}: axis `{axis}` has no required signal `{signal}` (signals found: {found})")]
    MissingSignal {
        file: String,
        axis: String,
        signal: &'static str,
        found: String,
    },
    #[error("{file}: axis `{axis}` is not in the file (axes found: {found})")]
    AxisNotFound {
        file: String,
        axis: String,
        found: String,
    },
    #[error("{file}: the file holds several axes ({found}); name one")]
    AxisRequired { file: String, found: String },
    #[error("{file}: no axis found (no channel with topic /fms/<axis>/<source>)")]
    NoAxis { file: String },
    #[error(
        "{file}: column `{column}` row {row}: time {t_s} s is not after the previous {prev_s} s (times must strictly increase)"
    )]
    NonMonotonicTime {
        file: String,
        column: String,
        row: usize,
        t_s: f64,
        prev_s: f64,
    },
    #[error("{file}: column `{column}` row {row}: value {value} is not finite")]
    NonFinite {
        file: String,
        column: String,
        row: usize,
        value: f64,
    },
    #[error("{file}: column `{column}` has {len} rows but `t` has {expected}")]
    LengthMismatch {
        file: String,
        column: String,
        len: usize,
        expected: usize,
    },
    #[error("{file}: column `{column}` appears twice")]
    DuplicateColumn { file: String, column: String },
    #[error(
        "{file}: channel `{channel}` (id {channel_id}) has message encoding `{encoding}`; only `json` is read"
    )]
    UnknownEncoding {
        file: String,
        channel: String,
        channel_id: u16,
        encoding: String,
    },
    #[error("{file}: {location}: {detail}")]
    Parse {
        file: String,
        location: String,
        detail: String,
    },
    #[error("{file}: axis `{axis}`: no complete sample remains ({why})")]
    NoSamples {
        file: String,
        axis: String,
        why: String,
    },
    #[error("{file}: cannot write: {detail}")]
    Unwritable { file: String, detail: String },
    #[error("{file}: MCAP record at byte offset {offset}: {source}")]
    Mcap {
        file: String,
        offset: u64,
        #[source]
        source: mcap::McapError,
    },
    #[error("{file}: parquet: {detail}")]
    Parquet { file: String, detail: String },
    #[error("live packet from {peer}, byte offset {offset}: {detail}")]
    Packet {
        peer: String,
        offset: usize,
        detail: String,
    },
}

impl IngestError {
    pub(crate) fn io(path: &Path, op: &'static str, source: std::io::Error) -> Self {
        IngestError::Io {
            file: origin(path),
            op,
            source,
        }
    }
}

/// A soft problem: part of the input was dropped or left missing, and this
/// says exactly what. Readers return these alongside the sound part.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Warning {
    /// The file (or origin) the warning is about.
    pub file: String,
    /// Channel, column or section (`channel /fms/inner/demand`, `column pos`, `file`).
    pub location: String,
    /// What was dropped or left missing, with rows / byte offsets.
    pub message: String,
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}: {}", self.file, self.location, self.message)
    }
}

//! The viewer's errors: each names the address, file or entity and what was
//! expected.

/// Everything that can go wrong while recording.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// `--connect` to an address where no viewer accepts connections.
    #[error(
        "no rerun viewer is listening at {url} ({detail}); start one with `rerun` (it listens on 127.0.0.1:9876), or write a file with --save"
    )]
    NoViewer { url: String, detail: String },
    /// An address that is not a rerun proxy URL.
    #[error(
        "`{url}` is not a rerun viewer address: expected rerun+http://HOST:PORT/proxy or HOST:PORT"
    )]
    BadUrl { url: String },
    /// Data sent to a viewer that was not taken within the time allowed.
    #[error(
        "the viewer at {url} did not take the recording within {seconds} s ({detail}); data may be lost"
    )]
    Flush {
        url: String,
        seconds: u64,
        detail: String,
    },
    /// rerun refused a stream or a sink.
    #[error("rerun: {0}")]
    Rerun(#[from] rerun::RecordingStreamError),
    /// rerun could not serialise a component.
    #[error("rerun serialisation: {0}")]
    Serialization(#[from] rerun::SerializationError),
    /// Columns of different lengths for one entity.
    #[error("entity {entity}: {what} has {got} samples, the time column {expected}")]
    Length {
        entity: String,
        what: &'static str,
        got: usize,
        expected: usize,
    },
    /// A file could not be written or read.
    #[error("{path}: {detail}")]
    Io { path: String, detail: String },
}

/// The crate's result.
pub type Result<T> = std::result::Result<T, ViewerError>;

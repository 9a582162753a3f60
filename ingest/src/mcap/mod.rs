//! MCAP: channels `/fms/<axis>/<source>`, JSON messages (flat objects of
//! signal name → number, `t` from `log_time` in ns), run metadata in a
//! Metadata record named `run`.
//!
//! The reader walks the records itself ([`walk_records`]: file order,
//! chunks decompressed and flattened, each record with its byte offset) and
//! parses record bodies with the `mcap` crate. It keeps the sound part of a
//! damaged file: a truncated tail, a chunk with a bad CRC or unknown
//! compression, a channel with an unknown encoding are dropped with a
//! [`Warning`] that gives the byte offset and what was lost.
//!
//! # Alignment of channels with different rates
//! The time base of an axis is the sorted union of the `log_time`s of all its
//! channels. At a base time where a channel has a message, its values are
//! taken as they are. Between two consecutive messages of a channel that are
//! at most 1.5× that channel's median message interval apart, its signals
//! are interpolated linearly. Elsewhere — before its first message, after
//! its last, and inside a gap longer than 1.5× its median interval — its
//! signals are left missing (never extrapolated, never bridged), and a
//! warning says how many rows and which gaps. Rows where a required signal
//! (`demand_pos`, `pos`) is missing are dropped, with a warning.
//!
//! Laid out by concern: `records` walks a file's records (chunks
//! decompressed on a second thread), `read` gathers the channels' messages
//! and its `table` makes one table per axis of them, `align` puts a
//! channel's signals on the time base, `write` encodes a table as channels
//! and messages (the file writer and the live logger's sink).

use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Metadata, op};

use crate::error::{IngestError, Warning, origin};
use crate::runlog::{RawColumn, RowLabel, RunLog, Source, contract_rank, unit_of};

mod align;
mod read;
mod records;
mod write;

use align::*;
pub use read::*;
pub use records::*;
pub use write::*;

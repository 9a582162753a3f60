//! Live capture from the table over UDP.
//!
//! - [`Packet`], [`encode`], [`decode`]: the sans-io codec (no sockets).
//! - [`Logger`]: listens on a UDP socket and writes chunked MCAP as it goes.
//! - [`Sender`]: sends rows (the controller's side, or the simulated axis).
//!
//! # Packet format (version 1, all integers little-endian)
//! ```text
//! offset size  field
//! 0      4     magic "FMSL"
//! 4      1     version = 1
//! 5      1     kind: 1 Announce, 2 Samples, 3 End
//! 6      2     reserved, 0
//! 8      4     sequence: packet counter of this sender, from 0, +1 per packet
//! 12     ...   payload (by kind, below)
//! end-4  4     CRC-32 (IEEE) of every byte before it
//!
//! Announce: u16 axis length, axis (UTF-8), u16 signal count S,
//!           S × (u16 name length, name (UTF-8))      -- the signals, without `t`
//! Samples:  u64 index of the first sample in the run, u16 S, u16 sample count K,
//!           K × (u64 t in ns since the run started, S × f64 values in announced order)
//! End:      u64 number of samples in the run
//! ```
//! One packet carries one sample (K = 1) or a batch. The sender repeats the
//! Announce every [`SenderOptions::announce_every`] packets and sends End 3
//! times, so losing one of them loses nothing. The sample index makes every
//! loss exact: the logger reports each missing index range.
//!
//! # Worst-case loss after `kill -9` of the logger
//! The logger closes and flushes an MCAP chunk at least every
//! [`LoggerOptions::flush_samples`] samples and every
//! [`LoggerOptions::flush_ms`] milliseconds. A reader recovers everything up
//! to the last complete chunk, so at most the samples of one open chunk are
//! lost: fewer than `flush_samples` samples and no more than `flush_ms` of
//! received data (defaults 1000 samples, 250 ms: 0.25 s at 4 kHz), plus what
//! still sat unread in the socket's receive buffer.

mod logger;
mod packet;
mod sender;

pub use logger::*;
pub use packet::*;
pub use sender::*;

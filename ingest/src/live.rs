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

use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

use crate::error::{IngestError, origin};
use crate::mcap::McapSink;
use crate::runlog::RunLog;

const MAGIC: &[u8; 4] = b"FMSL";
const VERSION: u8 = 1;
const HEADER: usize = 12;
/// Most signals one packet may carry.
pub const MAX_SIGNALS: usize = 1024;
/// Largest UDP payload the sender builds.
pub const MAX_PACKET_BYTES: usize = 65_000;

/// One telemetry packet.
#[derive(Debug, Clone, PartialEq)]
pub enum Packet {
    Announce {
        sequence: u32,
        axis: String,
        signals: Vec<String>,
    },
    Samples {
        sequence: u32,
        first_sample: u64,
        n_signals: usize,
        /// One time per sample, ns since the run started.
        t_ns: Vec<u64>,
        /// Row-major: sample k's values are `values[k*n_signals..(k+1)*n_signals]`.
        values: Vec<f64>,
    },
    End {
        sequence: u32,
        total_samples: u64,
    },
}

/// Why a datagram is not a valid packet, and where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PacketError {
    pub offset: usize,
    pub detail: String,
}

impl std::fmt::Display for PacketError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "byte offset {}: {}", self.offset, self.detail)
    }
}

/// Appends the encoding of `p` to `out` (cleared first).
pub fn encode(p: &Packet, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(MAGIC);
    out.push(VERSION);
    let (kind, seq) = match p {
        Packet::Announce { sequence, .. } => (1u8, *sequence),
        Packet::Samples { sequence, .. } => (2, *sequence),
        Packet::End { sequence, .. } => (3, *sequence),
    };
    out.push(kind);
    out.extend_from_slice(&[0, 0]);
    out.extend_from_slice(&seq.to_le_bytes());
    let put_str = |out: &mut Vec<u8>, s: &str| {
        let b = &s.as_bytes()[..s.len().min(u16::MAX as usize)];
        out.extend_from_slice(&(b.len() as u16).to_le_bytes());
        out.extend_from_slice(b);
    };
    match p {
        Packet::Announce { axis, signals, .. } => {
            put_str(out, axis);
            out.extend_from_slice(&(signals.len() as u16).to_le_bytes());
            for s in signals {
                put_str(out, s);
            }
        }
        Packet::Samples {
            first_sample,
            n_signals,
            t_ns,
            values,
            ..
        } => {
            out.extend_from_slice(&first_sample.to_le_bytes());
            out.extend_from_slice(&(*n_signals as u16).to_le_bytes());
            out.extend_from_slice(&(t_ns.len() as u16).to_le_bytes());
            for (k, t) in t_ns.iter().enumerate() {
                out.extend_from_slice(&t.to_le_bytes());
                for v in &values[k * n_signals..(k + 1) * n_signals] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        Packet::End { total_samples, .. } => out.extend_from_slice(&total_samples.to_le_bytes()),
    }
    let crc = crc32fast::hash(out);
    out.extend_from_slice(&crc.to_le_bytes());
}

struct Rd<'a> {
    b: &'a [u8],
    p: usize,
}

impl<'a> Rd<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], PacketError> {
        match self.b.get(self.p..self.p.saturating_add(n)) {
            Some(s) => {
                self.p += n;
                Ok(s)
            }
            None => Err(PacketError {
                offset: self.p,
                detail: format!(
                    "packet ends inside {what} ({n} bytes needed, {} left)",
                    self.b.len() - self.p
                ),
            }),
        }
    }
    fn u16(&mut self, what: &str) -> Result<u16, PacketError> {
        Ok(u16::from_le_bytes(
            self.take(2, what)?.try_into().expect("2"),
        ))
    }
    fn u64(&mut self, what: &str) -> Result<u64, PacketError> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8"),
        ))
    }
    fn string(&mut self, what: &str) -> Result<String, PacketError> {
        let n = self.u16(what)? as usize;
        let at = self.p;
        let b = self.take(n, what)?;
        String::from_utf8(b.to_vec()).map_err(|_| PacketError {
            offset: at,
            detail: format!("{what} is not UTF-8"),
        })
    }
}

/// Decodes one datagram, checking magic, version, CRC and every length.
pub fn decode(buf: &[u8]) -> Result<Packet, PacketError> {
    let err = |offset, detail: String| Err(PacketError { offset, detail });
    if buf.len() < HEADER + 4 {
        return err(
            buf.len(),
            format!("{} bytes is shorter than the 16-byte minimum", buf.len()),
        );
    }
    if &buf[..4] != MAGIC {
        return err(
            0,
            format!("wrong magic {:02X?}, expected \"FMSL\"", &buf[..4]),
        );
    }
    if buf[4] != VERSION {
        return err(
            4,
            format!("version {} not supported (this reader: {VERSION})", buf[4]),
        );
    }
    let body = &buf[..buf.len() - 4];
    let crc = u32::from_le_bytes(buf[buf.len() - 4..].try_into().expect("4"));
    let got = crc32fast::hash(body);
    if crc != got {
        return err(
            buf.len() - 4,
            format!("CRC mismatch (expected {crc:08X}, got {got:08X})"),
        );
    }
    let sequence = u32::from_le_bytes(buf[8..12].try_into().expect("4"));
    let mut r = Rd { b: body, p: HEADER };
    let p = match buf[5] {
        1 => {
            let axis = r.string("axis")?;
            let n = r.u16("signal count")? as usize;
            if n > MAX_SIGNALS {
                return err(r.p - 2, format!("{n} signals, more than {MAX_SIGNALS}"));
            }
            let mut signals = Vec::with_capacity(n);
            for i in 0..n {
                signals.push(r.string(&format!("signal name {i}"))?);
            }
            Packet::Announce {
                sequence,
                axis,
                signals,
            }
        }
        2 => {
            let first_sample = r.u64("first sample index")?;
            let n_signals = r.u16("signal count")? as usize;
            let k = r.u16("sample count")? as usize;
            let need = k * (8 + 8 * n_signals);
            if body.len() - r.p != need {
                return err(
                    r.p,
                    format!(
                        "{k} samples of {n_signals} signals need {need} bytes, {} present",
                        body.len() - r.p
                    ),
                );
            }
            let mut t_ns = Vec::with_capacity(k);
            let mut values = Vec::with_capacity(k * n_signals);
            for _ in 0..k {
                t_ns.push(r.u64("time")?);
                for _ in 0..n_signals {
                    values.push(f64::from_le_bytes(
                        r.take(8, "value")?.try_into().expect("8"),
                    ));
                }
            }
            Packet::Samples {
                sequence,
                first_sample,
                n_signals,
                t_ns,
                values,
            }
        }
        3 => Packet::End {
            sequence,
            total_samples: r.u64("sample total")?,
        },
        k => return err(5, format!("unknown packet kind {k}")),
    };
    if r.p != body.len() {
        return err(
            r.p,
            format!("{} unexpected bytes after the payload", body.len() - r.p),
        );
    }
    Ok(p)
}

/// How a [`Sender`] paces its packets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// As fast as the socket takes them.
    Unpaced,
    /// Each batch leaves when its last sample's time has passed since the start.
    Realtime,
    /// At most this many samples per second.
    SamplesPerSec(f64),
}

/// Sender settings.
#[derive(Debug, Clone)]
pub struct SenderOptions {
    /// Samples per packet (default 20: 200 packets/s at 4 kHz); capped so a packet fits a datagram.
    pub batch_samples: usize,
    pub pace: Pace,
    /// Repeat the Announce every this many packets (default 100).
    pub announce_every: u32,
}

impl Default for SenderOptions {
    fn default() -> Self {
        SenderOptions {
            batch_samples: 20,
            pace: Pace::Unpaced,
            announce_every: 100,
        }
    }
}

/// Sends rows of a fixed signal list (announced up front) as telemetry packets.
pub struct Sender {
    sock: UdpSocket,
    axis: String,
    /// Signals without `t`, in packet order.
    names: Vec<String>,
    /// Where `t` is in a row, and where each packet signal is.
    t_at: usize,
    picks: Vec<usize>,
    opts: SenderOptions,
    seq: u32,
    next_sample: u64,
    t_ns: Vec<u64>,
    values: Vec<f64>,
    buf: Vec<u8>,
    start: Instant,
    target: String,
}

impl Sender {
    /// Prepares to send rows whose columns are `signals` (must include `t`,
    /// seconds since the run started) to `target`, and announces them.
    pub fn connect(
        target: SocketAddr,
        axis: &str,
        signals: &[String],
        mut opts: SenderOptions,
    ) -> Result<Sender, IngestError> {
        let tgt = target.to_string();
        let perr = |detail: String| IngestError::Packet {
            peer: tgt.clone(),
            offset: 0,
            detail,
        };
        let t_at = signals
            .iter()
            .position(|s| s == "t")
            .ok_or_else(|| perr("the signal list has no `t`".into()))?;
        let picks: Vec<usize> = (0..signals.len()).filter(|&i| i != t_at).collect();
        if picks.len() > MAX_SIGNALS {
            return Err(perr(format!(
                "{} signals, more than {MAX_SIGNALS}",
                picks.len()
            )));
        }
        let per_sample = 8 + 8 * picks.len();
        opts.batch_samples = opts
            .batch_samples
            .clamp(1, (MAX_PACKET_BYTES - 40) / per_sample);
        let bind: SocketAddr = if target.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        }
        .parse()
        .expect("addr");
        let sock =
            UdpSocket::bind(bind).map_err(|e| IngestError::io(Path::new(&tgt), "bind", e))?;
        sock.connect(target)
            .map_err(|e| IngestError::io(Path::new(&tgt), "connect", e))?;
        let mut s = Sender {
            sock,
            axis: axis.into(),
            names: picks.iter().map(|&i| signals[i].clone()).collect(),
            t_at,
            picks,
            opts,
            seq: 0,
            next_sample: 0,
            t_ns: Vec::new(),
            values: Vec::new(),
            buf: Vec::with_capacity(MAX_PACKET_BYTES),
            start: Instant::now(),
            target: tgt,
        };
        s.announce()?;
        Ok(s)
    }

    fn send(&mut self, p: &Packet) -> Result<(), IngestError> {
        encode(p, &mut self.buf);
        self.seq = self.seq.wrapping_add(1);
        loop {
            match self.sock.send(&self.buf) {
                Ok(_) => return Ok(()),
                // Nobody listening yet (ICMP port unreachable) loses only this packet.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::yield_now(),
                Err(e) => return Err(IngestError::io(Path::new(&self.target), "send", e)),
            }
        }
    }

    fn announce(&mut self) -> Result<(), IngestError> {
        let p = Packet::Announce {
            sequence: self.seq,
            axis: self.axis.clone(),
            signals: self.names.clone(),
        };
        self.send(&p)
    }

    /// Queues one sample (`row` in the `signals` order given to [`Sender::connect`]).
    pub fn send_row(&mut self, row: &[f64]) -> Result<(), IngestError> {
        if row.len() != self.picks.len() + 1 {
            return Err(IngestError::Packet {
                peer: self.target.clone(),
                offset: 0,
                detail: format!(
                    "row of {} values, {} signals announced",
                    row.len(),
                    self.picks.len() + 1
                ),
            });
        }
        let t = row[self.t_at];
        let ns = (t * 1e9).round();
        if !(0.0..1.8e19).contains(&ns) {
            return Err(IngestError::Packet {
                peer: self.target.clone(),
                offset: 0,
                detail: format!(
                    "sample {}: t = {t} s cannot be sent (0 ≤ t, ns in u64)",
                    self.next_sample + self.t_ns.len() as u64
                ),
            });
        }
        self.t_ns.push(ns as u64);
        self.values.extend(self.picks.iter().map(|&i| row[i]));
        if self.t_ns.len() >= self.opts.batch_samples {
            self.flush_batch()?;
        }
        Ok(())
    }

    /// Sends every row of a log (its columns in table order).
    pub fn send_log(&mut self, log: &RunLog) -> Result<(), IngestError> {
        let cols: Vec<Vec<f64>> = log
            .signals()
            .iter()
            .map(|n| {
                log.column_with_gaps(n)
                    .unwrap_or_default()
                    .into_iter()
                    .map(|v| v.unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        let mut row = vec![0.0; cols.len()];
        for r in 0..log.len() {
            for (c, col) in cols.iter().enumerate() {
                row[c] = col[r];
            }
            self.send_row(&row)?;
        }
        Ok(())
    }

    fn flush_batch(&mut self) -> Result<(), IngestError> {
        if self.t_ns.is_empty() {
            return Ok(());
        }
        match self.opts.pace {
            Pace::Unpaced => {}
            Pace::Realtime => {
                let due = Duration::from_nanos(*self.t_ns.last().expect("non-empty"));
                if let Some(wait) = due.checked_sub(self.start.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            Pace::SamplesPerSec(r) if r > 0.0 => {
                let due =
                    Duration::from_secs_f64((self.next_sample + self.t_ns.len() as u64) as f64 / r);
                if let Some(wait) = due.checked_sub(self.start.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            Pace::SamplesPerSec(_) => {}
        }
        if self.opts.announce_every > 0
            && self.seq.is_multiple_of(self.opts.announce_every)
            && self.seq > 0
        {
            self.announce()?;
        }
        let p = Packet::Samples {
            sequence: self.seq,
            first_sample: self.next_sample,
            n_signals: self.picks.len(),
            t_ns: std::mem::take(&mut self.t_ns),
            values: std::mem::take(&mut self.values),
        };
        self.send(&p)?;
        if let Packet::Samples {
            t_ns, mut values, ..
        } = p
        {
            self.next_sample += t_ns.len() as u64;
            let mut t_ns = t_ns;
            t_ns.clear();
            values.clear();
            self.t_ns = t_ns;
            self.values = values;
        }
        Ok(())
    }

    /// Sends the last partial batch and the End packet (3 times); returns the samples sent.
    pub fn finish(mut self) -> Result<u64, IngestError> {
        self.flush_batch()?;
        for _ in 0..3 {
            let p = Packet::End {
                sequence: self.seq,
                total_samples: self.next_sample,
            };
            self.send(&p)?;
        }
        Ok(self.next_sample)
    }
}

/// Logger settings.
#[derive(Debug, Clone)]
pub struct LoggerOptions {
    /// Close and flush a chunk at least every this many samples (default 1000).
    pub flush_samples: usize,
    /// ... and at least every this many ms while samples are pending (default 250).
    pub flush_ms: u64,
    /// Stop when nothing arrived for this long after the first packet (default: never).
    pub idle_timeout: Option<Duration>,
    /// Stop after this long in all (default: never; an End packet also stops).
    pub max_duration: Option<Duration>,
    /// Run metadata for the `run` record (`axis` comes from the Announce).
    pub meta: BTreeMap<String, String>,
    /// Receive buffer to ask the OS for (default 8 MiB; the OS may cap it).
    pub recv_buffer_bytes: usize,
    /// Stop, finishing the file, once this flag is set (e.g. by Ctrl-C);
    /// checked every 20 ms.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Where to hand a copy of what is written, as it is written (e.g. a
    /// live viewer on another thread; default none). A receiver that has
    /// gone away is ignored: the capture goes on.
    pub tap: Option<std::sync::mpsc::Sender<Tapped>>,
}

/// What the logger hands to [`LoggerOptions::tap`].
#[derive(Debug, Clone, PartialEq)]
pub enum Tapped {
    /// The first Announce: the axis and its signals, in the order of each
    /// sample's values.
    Announce { axis: String, signals: Vec<String> },
    /// Samples just written: times [ns since the run started] and values
    /// row-major (one per announced signal per sample; NaN where a sample
    /// lacks a signal). Duplicates are not handed on; late packets are.
    Samples { t_ns: Vec<u64>, values: Vec<f64> },
}

impl Default for LoggerOptions {
    fn default() -> Self {
        LoggerOptions {
            flush_samples: 1000,
            flush_ms: 250,
            idle_timeout: None,
            max_duration: None,
            meta: BTreeMap::new(),
            recv_buffer_bytes: 8 << 20,
            stop: None,
            tap: None,
        }
    }
}

/// Counters, shown as progress and returned at the end.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoggerStats {
    pub packets: u64,
    pub samples_written: u64,
    /// Samples missing so far (sample indices never received).
    pub samples_missing: u64,
    /// Packets that arrived after a later one and filled a gap.
    pub out_of_order: u64,
    /// Packets whose samples were already written.
    pub duplicates: u64,
    /// Datagrams that failed to decode (bad magic, CRC, lengths).
    pub bad_packets: u64,
    /// Sample packets that came before any Announce (their samples count as missing).
    pub before_announce: u64,
    pub chunks_flushed: u64,
}

/// Why the logger stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndReason {
    EndPacket,
    IdleTimeout,
    MaxDuration,
    /// The `stop` flag of the options was set.
    Stopped,
}

/// What a capture ended with.
#[derive(Debug, Clone)]
pub struct LoggerReport {
    pub stats: LoggerStats,
    /// Missing sample index ranges `[start, end)`, in order.
    pub gaps: Vec<(u64, u64)>,
    /// The sample total the sender announced in its End packet.
    pub total_announced: Option<u64>,
    pub ended_by: EndReason,
    pub first_bad_packet: Option<String>,
}

/// Receives telemetry on a UDP socket and writes chunked MCAP as it goes.
pub struct Logger {
    sock: UdpSocket,
    opts: LoggerOptions,
}

impl Logger {
    pub fn bind(addr: SocketAddr, opts: LoggerOptions) -> Result<Logger, IngestError> {
        let a = addr.to_string();
        let s2 = socket2::Socket::new(
            socket2::Domain::for_address(addr),
            socket2::Type::DGRAM,
            Some(socket2::Protocol::UDP),
        )
        .map_err(|e| IngestError::io(Path::new(&a), "socket", e))?;
        // Best effort: the OS may grant less.
        let _ = s2.set_recv_buffer_size(opts.recv_buffer_bytes);
        s2.bind(&addr.into())
            .map_err(|e| IngestError::io(Path::new(&a), "bind", e))?;
        let sock: UdpSocket = s2.into();
        sock.set_read_timeout(Some(Duration::from_millis(20)))
            .map_err(|e| IngestError::io(Path::new(&a), "set timeout", e))?;
        Ok(Logger { sock, opts })
    }

    pub fn local_addr(&self) -> Result<SocketAddr, IngestError> {
        self.sock
            .local_addr()
            .map_err(|e| IngestError::io(Path::new("udp socket"), "local_addr", e))
    }

    /// Captures until an End packet (or a timeout of the options), writing
    /// `out` as it goes; `progress` is called about every 100 ms.
    pub fn run(
        self,
        out: &Path,
        mut progress: impl FnMut(&LoggerStats),
    ) -> Result<LoggerReport, IngestError> {
        let file = origin(out);
        let mut st = LoggerStats::default();
        let mut sink: Option<(
            McapSink<std::io::BufWriter<std::fs::File>>,
            crate::mcap::SinkChannel,
            usize,
        )> = None;
        let mut next_expected = 0u64;
        let mut missing: BTreeMap<u64, u64> = BTreeMap::new();
        let mut pending = 0usize;
        let mut last_flush = Instant::now();
        let start = Instant::now();
        let mut last_packet: Option<Instant> = None;
        let mut last_progress = Instant::now();
        let mut total_announced = None;
        let mut first_bad = None;
        let mut announced_axis = String::new();
        let mut buf = vec![0u8; 65_536];
        let flush_every = Duration::from_millis(self.opts.flush_ms);
        let ended_by = loop {
            if self
                .opts
                .stop
                .as_ref()
                .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
            {
                break EndReason::Stopped;
            }
            if let Some(m) = self.opts.max_duration
                && start.elapsed() >= m
            {
                break EndReason::MaxDuration;
            }
            if let (Some(idle), Some(lp)) = (self.opts.idle_timeout, last_packet)
                && lp.elapsed() >= idle
            {
                break EndReason::IdleTimeout;
            }
            if pending > 0 && last_flush.elapsed() >= flush_every {
                if let Some((s, _, _)) = sink.as_mut() {
                    s.flush()?;
                    st.chunks_flushed += 1;
                }
                pending = 0;
                last_flush = Instant::now();
            }
            if last_progress.elapsed() >= Duration::from_millis(100) {
                st.samples_missing = missing.iter().map(|(a, b)| b - a).sum();
                progress(&st);
                last_progress = Instant::now();
            }
            let (n, peer) = match self.sock.recv_from(&mut buf) {
                Ok(x) => x,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    continue;
                }
                Err(e) => return Err(IngestError::io(out, "receive", e)),
            };
            last_packet = Some(Instant::now());
            st.packets += 1;
            let packet = match decode(&buf[..n]) {
                Ok(p) => p,
                Err(e) => {
                    st.bad_packets += 1;
                    first_bad.get_or_insert_with(|| format!("from {peer}: {e}"));
                    continue;
                }
            };
            match packet {
                Packet::Announce { axis, signals, .. } => {
                    if let Some((_, ch, _)) = &sink
                        && (ch.names != signals || announced_axis != axis)
                    {
                        st.bad_packets += 1;
                        first_bad.get_or_insert_with(|| {
                            format!("from {peer}: an Announce of axis `{axis}` with other signals than the first; ignored")
                        });
                    }
                    if sink.is_none() {
                        announced_axis = axis.clone();
                        let f = std::fs::File::create(out)
                            .map_err(|e| IngestError::io(out, "create", e))?;
                        let mut s = McapSink::new(
                            &file,
                            std::io::BufWriter::with_capacity(1 << 20, f),
                            64 << 20,
                        )?;
                        s.metadata(&axis, &self.opts.meta)?;
                        let n = signals.len();
                        if let Some(tap) = &self.opts.tap {
                            let _ = tap.send(Tapped::Announce {
                                axis: axis.clone(),
                                signals: signals.clone(),
                            });
                        }
                        let ch = s.channel(&axis, "live", signals)?;
                        s.flush()?;
                        sink = Some((s, ch, n));
                    }
                }
                Packet::Samples {
                    first_sample,
                    n_signals,
                    t_ns,
                    values,
                    ..
                } => {
                    let Some((s, ch, n)) = sink.as_mut() else {
                        st.before_announce += 1;
                        continue;
                    };
                    if n_signals != *n {
                        st.bad_packets += 1;
                        first_bad.get_or_insert_with(|| {
                            format!("from {peer}: {n_signals} signals, {} announced", n)
                        });
                        continue;
                    }
                    let (a, b) = (first_sample, first_sample + t_ns.len() as u64);
                    if a >= next_expected {
                        if a > next_expected {
                            missing.insert(next_expected, a);
                        }
                        next_expected = b;
                    } else {
                        // A late packet: it must fall inside a recorded gap.
                        let hole = missing.range(..=a).next_back().map(|(s, e)| (*s, *e));
                        match hole {
                            Some((s0, e0)) if b <= e0 => {
                                missing.remove(&s0);
                                if s0 < a {
                                    missing.insert(s0, a);
                                }
                                if b < e0 {
                                    missing.insert(b, e0);
                                }
                                st.out_of_order += 1;
                            }
                            _ => {
                                st.duplicates += 1;
                                continue;
                            }
                        }
                    }
                    for (k, &t) in t_ns.iter().enumerate() {
                        let row = &values[k * n_signals..(k + 1) * n_signals];
                        s.sample(
                            ch,
                            (a + k as u64) as u32,
                            t,
                            row.iter().map(|v| v.is_finite().then_some(*v)),
                        )?;
                        st.samples_written += 1;
                        pending += 1;
                        if pending >= self.opts.flush_samples {
                            s.flush()?;
                            st.chunks_flushed += 1;
                            pending = 0;
                            last_flush = Instant::now();
                        }
                    }
                    if let Some(tap) = &self.opts.tap {
                        let _ = tap.send(Tapped::Samples { t_ns, values });
                    }
                }
                Packet::End { total_samples, .. } => {
                    if total_samples > next_expected {
                        missing.insert(next_expected, total_samples);
                    }
                    total_announced = Some(total_samples);
                    break EndReason::EndPacket;
                }
            }
        };
        st.samples_missing = missing.iter().map(|(a, b)| b - a).sum();
        if let Some((mut s, _, _)) = sink {
            let gaps: Vec<String> = missing
                .iter()
                .take(20)
                .map(|(a, b)| format!("{a}..{b}"))
                .collect();
            let mut cap = BTreeMap::from([
                (
                    "samples_written".to_string(),
                    st.samples_written.to_string(),
                ),
                (
                    "samples_missing".to_string(),
                    st.samples_missing.to_string(),
                ),
                (
                    "out_of_order_packets".to_string(),
                    st.out_of_order.to_string(),
                ),
                ("duplicate_packets".to_string(), st.duplicates.to_string()),
                ("bad_packets".to_string(), st.bad_packets.to_string()),
            ]);
            cap.insert("missing_sample_ranges".into(), gaps.join(" "));
            s.flush()?;
            s.capture_metadata(cap)?;
            s.finish()?;
        }
        progress(&st);
        Ok(LoggerReport {
            stats: st,
            gaps: missing.into_iter().collect(),
            total_announced,
            ended_by,
            first_bad_packet: first_bad,
        })
    }
}

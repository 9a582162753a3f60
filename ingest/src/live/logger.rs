//! The receiving side: [`Logger`] captures packets into chunked MCAP and accounts for every lost sample.

use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

use super::{Packet, decode};
use crate::error::{IngestError, origin};
use crate::mcap::McapSink;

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
        let mut cap = Capture::new(&self.opts, out);
        let start = Instant::now();
        let mut last_packet: Option<Instant> = None;
        let mut last_progress = Instant::now();
        let mut buf = vec![0u8; 65_536];
        let ended_by = loop {
            if let Some(reason) = self.time_to_stop(start, last_packet) {
                break reason;
            }
            cap.flush_if_due()?;
            if last_progress.elapsed() >= Duration::from_millis(100) {
                cap.count_missing();
                progress(&cap.st);
                last_progress = Instant::now();
            }
            let Some((n, peer)) = self.receive(&mut buf, out)? else {
                continue;
            };
            last_packet = Some(Instant::now());
            if let Some(reason) = cap.datagram(&buf[..n], peer)? {
                break reason;
            }
        };
        cap.finish(ended_by, progress)
    }

    /// Why to stop before the next receive, if it is time: the stop flag,
    /// the whole duration, or silence since the last packet.
    fn time_to_stop(&self, start: Instant, last_packet: Option<Instant>) -> Option<EndReason> {
        if self
            .opts
            .stop
            .as_ref()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
        {
            return Some(EndReason::Stopped);
        }
        if let Some(m) = self.opts.max_duration
            && start.elapsed() >= m
        {
            return Some(EndReason::MaxDuration);
        }
        if let (Some(idle), Some(lp)) = (self.opts.idle_timeout, last_packet)
            && lp.elapsed() >= idle
        {
            return Some(EndReason::IdleTimeout);
        }
        None
    }

    /// One datagram and who sent it, or `None` when the read timed out or
    /// was interrupted (the loop then checks its clocks again).
    fn receive(
        &self,
        buf: &mut [u8],
        out: &Path,
    ) -> Result<Option<(usize, SocketAddr)>, IngestError> {
        match self.sock.recv_from(buf) {
            Ok(x) => Ok(Some(x)),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(IngestError::io(out, "receive", e)),
        }
    }
}

/// The file being written, opened by the first Announce.
struct Open {
    sink: McapSink<std::io::BufWriter<std::fs::File>>,
    ch: crate::mcap::SinkChannel,
    /// The announced signal count, which every Samples packet must match.
    n_signals: usize,
    axis: String,
}

/// A capture's state between datagrams: the open file, the counters and
/// the sample indices still missing.
struct Capture<'a> {
    opts: &'a LoggerOptions,
    out: &'a Path,
    st: LoggerStats,
    open: Option<Open>,
    /// The index after the highest sample received so far.
    next_expected: u64,
    /// Missing sample ranges, start → end.
    missing: BTreeMap<u64, u64>,
    /// Samples written since the last chunk was closed.
    pending: usize,
    last_flush: Instant,
    flush_every: Duration,
    total_announced: Option<u64>,
    first_bad: Option<String>,
}

impl<'a> Capture<'a> {
    fn new(opts: &'a LoggerOptions, out: &'a Path) -> Self {
        Capture {
            opts,
            out,
            st: LoggerStats::default(),
            open: None,
            next_expected: 0,
            missing: BTreeMap::new(),
            pending: 0,
            last_flush: Instant::now(),
            flush_every: Duration::from_millis(opts.flush_ms),
            total_announced: None,
            first_bad: None,
        }
    }

    /// Closes the open chunk once its samples have waited `flush_ms`.
    fn flush_if_due(&mut self) -> Result<(), IngestError> {
        if self.pending > 0 && self.last_flush.elapsed() >= self.flush_every {
            if let Some(o) = self.open.as_mut() {
                o.sink.flush()?;
                self.st.chunks_flushed += 1;
            }
            self.pending = 0;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    fn count_missing(&mut self) {
        self.st.samples_missing = self.missing.iter().map(|(a, b)| b - a).sum();
    }

    /// Counts a packet that cannot be used, keeping the first one's story.
    fn bad(&mut self, why: impl FnOnce() -> String) {
        self.st.bad_packets += 1;
        self.first_bad.get_or_insert_with(why);
    }

    /// Takes one datagram: announces, writes samples or ends (then `Some`).
    fn datagram(
        &mut self,
        bytes: &[u8],
        peer: SocketAddr,
    ) -> Result<Option<EndReason>, IngestError> {
        self.st.packets += 1;
        let packet = match decode(bytes) {
            Ok(p) => p,
            Err(e) => {
                self.bad(|| format!("from {peer}: {e}"));
                return Ok(None);
            }
        };
        match packet {
            Packet::Announce { axis, signals, .. } => self.announce(axis, signals, peer)?,
            Packet::Samples {
                first_sample,
                n_signals,
                t_ns,
                values,
                ..
            } => self.samples(first_sample, n_signals, t_ns, values, peer)?,
            Packet::End { total_samples, .. } => {
                if total_samples > self.next_expected {
                    self.missing.insert(self.next_expected, total_samples);
                }
                self.total_announced = Some(total_samples);
                return Ok(Some(EndReason::EndPacket));
            }
        }
        Ok(None)
    }

    /// The first Announce opens the file; a later one must say the same.
    fn announce(
        &mut self,
        axis: String,
        signals: Vec<String>,
        peer: SocketAddr,
    ) -> Result<(), IngestError> {
        let Some(o) = &self.open else {
            self.open = Some(self.open_file(axis, signals)?);
            return Ok(());
        };
        if o.ch.names != signals || o.axis != axis {
            self.bad(|| {
                format!("from {peer}: an Announce of axis `{axis}` with other signals than the first; ignored")
            });
        }
        Ok(())
    }

    /// Creates the MCAP file with the run metadata and the axis's channel.
    fn open_file(&self, axis: String, signals: Vec<String>) -> Result<Open, IngestError> {
        let out = self.out;
        let f = std::fs::File::create(out).map_err(|e| IngestError::io(out, "create", e))?;
        let mut s = McapSink::new(
            &origin(out),
            std::io::BufWriter::with_capacity(1 << 20, f),
            64 << 20,
        )?;
        s.metadata(&axis, &self.opts.meta)?;
        let n_signals = signals.len();
        if let Some(tap) = &self.opts.tap {
            let _ = tap.send(Tapped::Announce {
                axis: axis.clone(),
                signals: signals.clone(),
            });
        }
        let ch = s.channel(&axis, "live", signals)?;
        s.flush()?;
        Ok(Open {
            sink: s,
            ch,
            n_signals,
            axis,
        })
    }

    /// Writes a Samples packet unless it comes before the Announce, has
    /// another signal count, or repeats samples already written.
    fn samples(
        &mut self,
        first_sample: u64,
        n_signals: usize,
        t_ns: Vec<u64>,
        values: Vec<f64>,
        peer: SocketAddr,
    ) -> Result<(), IngestError> {
        let Some(n) = self.open.as_ref().map(|o| o.n_signals) else {
            self.st.before_announce += 1;
            return Ok(());
        };
        if n_signals != n {
            self.bad(|| format!("from {peer}: {n_signals} signals, {} announced", n));
            return Ok(());
        }
        if !self.place(first_sample, first_sample + t_ns.len() as u64) {
            return Ok(());
        }
        self.write(first_sample, n_signals, &t_ns, &values)?;
        if let Some(tap) = &self.opts.tap {
            let _ = tap.send(Tapped::Samples { t_ns, values });
        }
        Ok(())
    }

    /// Accounts for samples `[a, b)` against the gaps; false when they were
    /// written already (a duplicate).
    fn place(&mut self, a: u64, b: u64) -> bool {
        if a >= self.next_expected {
            if a > self.next_expected {
                self.missing.insert(self.next_expected, a);
            }
            self.next_expected = b;
            return true;
        }
        // A late packet: it must fall inside a recorded gap.
        let hole = self.missing.range(..=a).next_back().map(|(s, e)| (*s, *e));
        match hole {
            Some((s0, e0)) if b <= e0 => {
                self.missing.remove(&s0);
                if s0 < a {
                    self.missing.insert(s0, a);
                }
                if b < e0 {
                    self.missing.insert(b, e0);
                }
                self.st.out_of_order += 1;
                true
            }
            _ => {
                self.st.duplicates += 1;
                false
            }
        }
    }

    /// Writes samples from index `a` on, closing a chunk every `flush_samples`.
    fn write(
        &mut self,
        a: u64,
        n_signals: usize,
        t_ns: &[u64],
        values: &[f64],
    ) -> Result<(), IngestError> {
        let Some(o) = self.open.as_mut() else {
            return Ok(());
        };
        for (k, &t) in t_ns.iter().enumerate() {
            let row = &values[k * n_signals..(k + 1) * n_signals];
            o.sink.sample(
                &o.ch,
                (a + k as u64) as u32,
                t,
                row.iter().map(|v| v.is_finite().then_some(*v)),
            )?;
            self.st.samples_written += 1;
            self.pending += 1;
            if self.pending >= self.opts.flush_samples {
                o.sink.flush()?;
                self.st.chunks_flushed += 1;
                self.pending = 0;
                self.last_flush = Instant::now();
            }
        }
        Ok(())
    }

    /// Closes the file with a `capture` record of what was lost, and reports.
    fn finish(
        mut self,
        ended_by: EndReason,
        mut progress: impl FnMut(&LoggerStats),
    ) -> Result<LoggerReport, IngestError> {
        self.count_missing();
        if let Some(Open { mut sink, .. }) = self.open.take() {
            let cap = self.capture_metadata();
            sink.flush()?;
            sink.capture_metadata(cap)?;
            sink.finish()?;
        }
        progress(&self.st);
        Ok(LoggerReport {
            stats: self.st,
            gaps: self.missing.into_iter().collect(),
            total_announced: self.total_announced,
            ended_by,
            first_bad_packet: self.first_bad,
        })
    }

    /// The counters and the first missing ranges, for the `capture` record.
    fn capture_metadata(&self) -> BTreeMap<String, String> {
        let st = &self.st;
        let gaps: Vec<String> = self
            .missing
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
        cap
    }
}

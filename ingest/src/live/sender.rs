//! The sending side: [`Sender`] packs rows into Samples packets and paces them.

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

use super::{MAX_PACKET_BYTES, MAX_SIGNALS, Packet, encode};
use crate::error::IngestError;
use crate::runlog::RunLog;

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

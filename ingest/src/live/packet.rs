//! The sans-io codec of the telemetry packets: [`Packet`], [`encode`], [`decode`].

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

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

use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Metadata, op};

use crate::error::{IngestError, Warning, origin};
use crate::runlog::{RawColumn, RowLabel, RunLog, Source, contract_rank, unit_of};

/// The MCAP file magic, at both ends of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Largest decompressed chunk accepted (a guard against a corrupt size
/// field making the reader allocate without bound).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// One record as [`walk_records`] found it.
#[derive(Debug, Clone, Copy)]
pub struct RecordRef<'a> {
    /// Byte offset in the file of the record (of its chunk, for records inside one).
    pub offset: u64,
    /// Byte offset inside the decompressed chunk, for records inside one.
    pub in_chunk: Option<u64>,
    pub opcode: u8,
    /// The record body (after opcode and length).
    pub body: &'a [u8],
}

fn opname(opcode: u8) -> String {
    let n = match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "MessageIndex",
        op::CHUNK_INDEX => "ChunkIndex",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "AttachmentIndex",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "MetadataIndex",
        op::SUMMARY_OFFSET => "SummaryOffset",
        op::DATA_END => "DataEnd",
        _ => return format!("opcode 0x{opcode:02x}"),
    };
    format!("{n} (0x{opcode:02x})")
}

struct Cur<'a> {
    b: &'a [u8],
    p: usize,
}

impl<'a> Cur<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.p..self.p.checked_add(n)?)?;
        self.p += n;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
}

/// Largest record outside a chunk that is held in memory to be read (a
/// Schema, Channel, Message or Metadata record; bigger ones are skipped
/// with a warning). Records the reader does not need (attachments, indexes)
/// are skipped whatever their size, without being read.
pub const MAX_RECORD_BYTES: u64 = MAX_CHUNK_BYTES;

/// Largest compressed chunk payload read into memory: the largest accepted
/// uncompressed size plus what a codec may add to data it cannot shrink.
const MAX_COMPRESSED_BYTES: u64 = MAX_CHUNK_BYTES + (MAX_CHUNK_BYTES >> 6) + (64 << 10);

/// Skips shorter than this are read and discarded (keeping the read
/// buffer); longer ones seek.
const SKIP_BY_SEEK: u64 = 256 << 10;

/// The records the table reader needs: everything else is skipped unread.
pub fn table_records(opcode: u8) -> bool {
    matches!(
        opcode,
        op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA | op::CHUNK | op::FOOTER
    )
}

/// A byte source with a known length and the position read so far.
struct Src<'p, R> {
    r: R,
    path: &'p Path,
    off: u64,
    len: u64,
}

impl<R: Read + Seek> Src<'_, R> {
    fn read_exact(&mut self, buf: &mut [u8]) -> Result<(), IngestError> {
        self.r
            .read_exact(buf)
            .map_err(|e| IngestError::io(self.path, "read", e))?;
        self.off += buf.len() as u64;
        Ok(())
    }
    /// Reads `n` bytes into `buf` (replacing its contents, keeping its allocation).
    fn read_into(&mut self, buf: &mut Vec<u8>, n: u64) -> Result<(), IngestError> {
        let n = usize::try_from(n).expect("sizes are bounded before reading");
        buf.clear();
        buf.resize(n, 0);
        self.read_exact(buf)
    }
    fn skip(&mut self, n: u64) -> Result<(), IngestError> {
        let res = if n < SKIP_BY_SEEK {
            std::io::copy(&mut (&mut self.r).take(n), &mut std::io::sink()).and_then(|got| {
                if got == n {
                    Ok(())
                } else {
                    Err(std::io::ErrorKind::UnexpectedEof.into())
                }
            })
        } else {
            i64::try_from(n)
                .map_err(|_| std::io::ErrorKind::InvalidInput.into())
                .and_then(|n| self.r.seek(std::io::SeekFrom::Current(n)).map(|_| ()))
        };
        res.map_err(|e| IngestError::io(self.path, "read", e))?;
        self.off += n;
        Ok(())
    }
    fn remain(&self) -> u64 {
        self.len - self.off
    }
}

/// The fields of a Chunk record before its records.
struct ChunkHead {
    start: u64,
    end: u64,
    uncompressed_size: u64,
    crc: u32,
    compression: Result<String, usize>,
    size: u64,
}

/// Reads a chunk record's header fields (`len` is the record's length):
/// `None` if they do not fit the record. A compression name longer than
/// 1 KiB is not read (`Err(its length)`): no codec has such a name.
fn chunk_head<R: Read + Seek>(
    src: &mut Src<'_, R>,
    len: u64,
) -> Result<Option<(ChunkHead, u64)>, IngestError> {
    if len < 32 {
        return Ok(None);
    }
    let mut fixed = [0u8; 32];
    src.read_exact(&mut fixed)?;
    let u64_at = |i: usize| u64::from_le_bytes(fixed[i..i + 8].try_into().expect("8 bytes"));
    let clen = u64::from(u32::from_le_bytes(fixed[28..32].try_into().expect("4")));
    if 32 + clen + 8 > len {
        return Ok(None);
    }
    let compression = if clen <= 1024 {
        let mut name = vec![0u8; clen as usize];
        src.read_exact(&mut name)?;
        match String::from_utf8(name) {
            Ok(s) => Ok(s),
            Err(_) => return Ok(None),
        }
    } else {
        src.skip(clen)?;
        Err(clen as usize)
    };
    let mut size = [0u8; 8];
    src.read_exact(&mut size)?;
    let size = u64::from_le_bytes(size);
    let used = 32 + clen + 8;
    if size > len - used {
        return Ok(None);
    }
    Ok(Some((
        ChunkHead {
            start: u64_at(0),
            end: u64_at(8),
            uncompressed_size: u64_at(16),
            crc: u32::from_le_bytes(fixed[24..28].try_into().expect("4")),
            compression,
            size,
        },
        len - used - size,
    )))
}

/// Why a chunk cannot be decompressed, known from its header alone.
fn refuse_chunk(h: &ChunkHead) -> Option<String> {
    if h.uncompressed_size > MAX_CHUNK_BYTES {
        return Some(format!(
            "claims {} uncompressed bytes, more than the {} accepted",
            h.uncompressed_size, MAX_CHUNK_BYTES
        ));
    }
    match &h.compression {
        Ok(c) if matches!(c.as_str(), "" | "zstd" | "lz4") => {}
        Ok(other) => return Some(format!("unknown compression `{other}`")),
        Err(n) => return Some(format!("unknown compression (a {n}-byte name)")),
    }
    if h.size > MAX_COMPRESSED_BYTES {
        return Some(format!(
            "holds {} compressed bytes, more than the {MAX_COMPRESSED_BYTES} accepted",
            h.size
        ));
    }
    None
}

/// Decompresses a chunk's records (`data`, as stored; taken, to be the
/// result itself when uncompressed) and checks their size and CRC.
fn decompress(
    h: &ChunkHead,
    data: &mut Vec<u8>,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> Result<Vec<u8>, String> {
    let n = h.uncompressed_size as usize;
    let out: Vec<u8> = match h.compression.as_deref() {
        Ok("") => std::mem::take(data),
        Ok("zstd") => {
            let d = match zstd {
                Some(d) => d,
                None => {
                    zstd.insert(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?)
                }
            };
            d.decompress(data, n).map_err(|e| format!("zstd: {e}"))?
        }
        Ok("lz4") => {
            let mut out = Vec::with_capacity(n);
            lz4::Decoder::new(&data[..])
                .and_then(|d| d.take(n as u64 + 1).read_to_end(&mut out))
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        _ => unreachable!("refuse_chunk checked the compression"),
    };
    if out.len() != n {
        return Err(format!(
            "decompressed to {} bytes, header says {n}",
            out.len()
        ));
    }
    if h.crc != 0 {
        let got = crc32fast::hash(&out);
        if got != h.crc {
            return Err(format!(
                "CRC mismatch (expected {:08X}, got {got:08X})",
                h.crc
            ));
        }
    }
    Ok(out)
}

/// How [`walk_records`] ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WalkEnd {
    /// Reached the Footer record.
    Footer,
    /// The file ended after a complete record but without a Footer.
    NoFooter { offset: u64 },
    /// The file ended inside a record at `offset`.
    Truncated { offset: u64 },
    /// The visitor asked to stop.
    Stopped,
}

/// What the reading side of a walk hands on, in file order.
enum Item {
    /// A warning (location, message).
    Warn(String, String),
    /// A top-level record (its offset, opcode and body).
    Record(u64, u8, Vec<u8>),
    /// The decompressed records of the chunk at this offset.
    Chunk(u64, Vec<u8>),
}

/// Files from this size on are walked by two threads: one reads and
/// decompresses chunks while the other visits the records of the last.
pub const PIPELINE_BYTES: u64 = 4 << 20;

/// Chunks decompressed ahead of the visitor at most (the pipeline's memory).
const AHEAD: usize = 2;

/// Visits every record in file order, chunks decompressed and their records
/// flattened in place, streaming from `src` (a buffered file, or a
/// `Cursor` over bytes): memory is a few chunks (compressed and
/// decompressed) or one record, whatever the size of the file. A file of
/// [`PIPELINE_BYTES`] or more is read and decompressed on a second thread,
/// at most two chunks ahead of `visit`. Only the top-level records for
/// which `wants(opcode)` holds are read and visited (the others are
/// skipped unread); every record inside a chunk is visited. `visit` returns
/// `false` to stop. Damage that leaves the rest readable (a chunk that
/// fails its CRC or cannot be decompressed) becomes a warning and the walk
/// goes on; a cut or garbled record ends the walk with a warning. Only a
/// file that does not start with the magic is an error.
pub fn walk_records<R: Read + Seek + Send>(
    path: &Path,
    src: R,
    warnings: &mut Vec<Warning>,
    wants: impl Fn(u8) -> bool + Sync,
    visit: impl FnMut(&RecordRef<'_>) -> Result<bool, IngestError>,
) -> Result<WalkEnd, IngestError> {
    walk_records_with(path, src, warnings, wants, visit, None)
}

/// [`walk_records`] with the choice of pipeline forced (`Some(true)`: two
/// threads whatever the size); for the tests.
#[doc(hidden)]
pub fn walk_records_with<R: Read + Seek + Send>(
    path: &Path,
    src: R,
    warnings: &mut Vec<Warning>,
    wants: impl Fn(u8) -> bool + Sync,
    mut visit: impl FnMut(&RecordRef<'_>) -> Result<bool, IngestError>,
    pipeline: Option<bool>,
) -> Result<WalkEnd, IngestError> {
    let file = origin(path);
    let mut src = src;
    let len = src
        .seek(std::io::SeekFrom::End(0))
        .and_then(|n| src.seek(std::io::SeekFrom::Start(0)).map(|_| n))
        .map_err(|e| IngestError::io(path, "read", e))?;
    let mut src = Src {
        r: src,
        path,
        off: 0,
        len,
    };
    let mut magic = vec![0u8; len.min(MAGIC.len() as u64) as usize];
    src.read_exact(&mut magic)?;
    if magic.as_slice() != MAGIC {
        if magic.len() < MAGIC.len() && MAGIC.starts_with(&magic) {
            return Err(IngestError::Truncated {
                file,
                offset: magic.len() as u64,
                detail: "the file ends inside the MCAP magic".into(),
            });
        }
        return Err(IngestError::BadMagic {
            file,
            offset: 0,
            expected: "89 4D 43 41 50 30 0D 0A (\\x89MCAP0\\r\\n)",
            found: format!("{magic:02X?}"),
        });
    }
    // The visiting side: `Ok(false)` once the visitor stops.
    let mut take = |item: Item, warnings: &mut Vec<Warning>| -> Result<bool, IngestError> {
        match item {
            Item::Warn(location, message) => {
                warnings.push(Warning {
                    file: file.clone(),
                    location,
                    message,
                });
                Ok(true)
            }
            Item::Record(offset, opcode, body) => visit(&RecordRef {
                offset,
                in_chunk: None,
                opcode,
                body: &body,
            }),
            Item::Chunk(off, data) => {
                let mut p = 0usize;
                while p < data.len() {
                    let warn = |w: &mut Vec<Warning>, message: String| {
                        w.push(Warning {
                            file: file.clone(),
                            location: format!("chunk at byte offset {off}"),
                            message,
                        })
                    };
                    if data.len() - p < 9 {
                        warn(
                            warnings,
                            format!(
                                "ends inside a record header at chunk offset {p}; dropped the last {} bytes of the chunk",
                                data.len() - p
                            ),
                        );
                        break;
                    }
                    let iop = data[p];
                    let ilen = u64::from_le_bytes(data[p + 1..p + 9].try_into().expect("8"));
                    if ilen > (data.len() - p - 9) as u64 {
                        warn(
                            warnings,
                            format!(
                                "record {} at chunk offset {p} claims {ilen} bytes, only {} remain; dropped the rest of the chunk",
                                opname(iop),
                                data.len() - p - 9
                            ),
                        );
                        break;
                    }
                    let r = RecordRef {
                        offset: off,
                        in_chunk: Some(p as u64),
                        opcode: iop,
                        body: &data[p + 9..p + 9 + ilen as usize],
                    };
                    if !visit(&r)? {
                        return Ok(false);
                    }
                    p += 9 + ilen as usize;
                }
                Ok(true)
            }
        }
    };
    let pipeline = pipeline.unwrap_or(len >= PIPELINE_BYTES && crate::parallel::threads() >= 2);
    if !pipeline {
        let mut failed = None;
        let end = produce(&mut src, &wants, &mut |item| match take(item, warnings) {
            Ok(go) => go,
            Err(e) => {
                failed = Some(e);
                false
            }
        })?;
        return match failed {
            Some(e) => Err(e),
            None => Ok(end),
        };
    }
    let (tx, rx) = std::sync::mpsc::sync_channel::<Item>(AHEAD);
    std::thread::scope(|s| {
        let wants = &wants;
        let reader = s.spawn(move || produce(&mut src, wants, &mut |item| tx.send(item).is_ok()));
        let mut visited = Ok(true);
        for item in rx.iter() {
            visited = take(item, warnings);
            if !matches!(visited, Ok(true)) {
                break;
            }
        }
        // Dropping the receiver stops the reader at its next item.
        drop(rx);
        let end = reader.join().expect("the MCAP reader does not panic");
        match visited {
            Err(e) => Err(e),
            Ok(false) => Ok(WalkEnd::Stopped),
            Ok(true) => end,
        }
    })
}

/// The reading side of [`walk_records`]: reads the records after the
/// magic, decompresses chunks, and hands everything on in file order to
/// `emit` (false: stop). Returns how the file ended.
fn produce<R: Read + Seek>(
    src: &mut Src<'_, R>,
    wants: &(impl Fn(u8) -> bool + Sync),
    emit: &mut dyn FnMut(Item) -> bool,
) -> Result<WalkEnd, IngestError> {
    let mut compressed = Vec::new();
    let mut zstd = None;
    loop {
        let off = src.off;
        let remain = src.remain();
        if remain == 0 {
            emit(Item::Warn(
                "file".into(),
                format!(
                    "no Footer record: the file ends at byte offset {off} after its last complete record (an interrupted capture?); everything up to there was read"
                ),
            ));
            return Ok(WalkEnd::NoFooter { offset: off });
        }
        if remain < 9 {
            emit(Item::Warn(
                "file".into(),
                format!(
                    "truncated at byte offset {off}: {remain} bytes left, too few for a record header; dropped them"
                ),
            ));
            return Ok(WalkEnd::Truncated { offset: off });
        }
        let mut head = [0u8; 9];
        src.read_exact(&mut head)?;
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if len > remain - 9 {
            emit(Item::Warn(
                "file".into(),
                format!(
                    "truncated at byte offset {off}: record {} claims {len} bytes but only {} remain; dropped the last {remain} bytes of the file",
                    opname(opcode),
                    remain - 9
                ),
            ));
            return Ok(WalkEnd::Truncated { offset: off });
        }
        let go = if opcode == op::CHUNK && wants(op::CHUNK) {
            let Some((head, padding)) = chunk_head(src, len)? else {
                emit(Item::Warn(
                    format!("chunk at byte offset {off}"),
                    format!(
                        "chunk header is malformed ({len}-byte record); stopped reading here, dropped the last {remain} bytes of the file"
                    ),
                ));
                return Ok(WalkEnd::Truncated { offset: off });
            };
            let data = match refuse_chunk(&head) {
                Some(why) => {
                    src.skip(head.size + padding)?;
                    Err(why)
                }
                None => {
                    src.read_into(&mut compressed, head.size)?;
                    src.skip(padding)?;
                    decompress(&head, &mut compressed, &mut zstd)
                }
            };
            match data {
                Err(why) => emit(Item::Warn(
                    format!("chunk at byte offset {off}"),
                    format!(
                        "{why}: dropped this chunk ({} compressed bytes, messages with log_time {}..={} ns)",
                        head.size, head.start, head.end
                    ),
                )),
                Ok(data) => emit(Item::Chunk(off, data)),
            }
        } else if wants(opcode) {
            if len > MAX_RECORD_BYTES {
                src.skip(len)?;
                emit(Item::Warn(
                    format!("{} record at byte offset {off}", opname(opcode)),
                    format!(
                        "claims {len} bytes, more than the {MAX_RECORD_BYTES} held in memory: skipped it"
                    ),
                ))
            } else {
                let mut body = Vec::new();
                src.read_into(&mut body, len)?;
                emit(Item::Record(off, opcode, body))
            }
        } else {
            src.skip(len)?;
            true
        };
        if !go {
            return Ok(WalkEnd::Stopped);
        }
        if opcode == op::FOOTER {
            return Ok(WalkEnd::Footer);
        }
    }
}

/// Splits `/fms/<axis>/<source>` into `(axis, source)`.
pub fn parse_topic(topic: &str) -> Option<(&str, &str)> {
    let rest = topic.strip_prefix("/fms/")?;
    let (axis, source) = rest.split_once('/')?;
    (!axis.is_empty() && !source.is_empty() && !source.contains('/')).then_some((axis, source))
}

/// One channel's messages as read.
struct Chan {
    topic: String,
    axis: Option<String>,
    encoding: String,
    schema_id: u16,
    keys: Vec<String>,
    times: Vec<u64>,
    /// Per key, one value per message; NaN marks "absent in that message".
    values: Vec<Vec<f64>>,
    skipped: usize,
    bad_messages: usize,
    first_bad: Option<String>,
    non_numeric: BTreeMap<String, usize>,
    non_finite: usize,
    t_key: usize,
}

impl Chan {
    fn slot(&mut self, pos: usize, key: &[u8]) -> usize {
        if let Some(k) = self.keys.get(pos)
            && k.as_bytes() == key
        {
            return pos;
        }
        if let Some(i) = self.keys.iter().position(|k| k.as_bytes() == key) {
            return i;
        }
        self.keys.push(String::from_utf8_lossy(key).into_owned());
        let mut v = Vec::with_capacity(self.times.capacity());
        v.resize(self.times.len(), f64::NAN);
        self.values.push(v);
        self.keys.len() - 1
    }

    /// Decodes one JSON message body: a flat object of numbers. Returns an
    /// error text for a body that is not such an object.
    fn push(&mut self, log_time: u64, data: &[u8]) -> Result<(), String> {
        self.times.push(log_time);
        let n = self.times.len();
        if fast_json(self, data).is_none() {
            // Undo any partial fast-path writes, then take the general path.
            for v in &mut self.values {
                v.truncate(n - 1);
                v.resize(n, f64::NAN);
            }
            let obj: serde_json::Map<String, serde_json::Value> = serde_json::from_slice(data)
                .map_err(|e| {
                    self.times.pop();
                    for v in &mut self.values {
                        v.truncate(n - 1);
                    }
                    format!("not a JSON object: {e}")
                })?;
            for (pos, (k, v)) in obj.iter().enumerate() {
                match v {
                    serde_json::Value::Number(x) => {
                        let x = x.as_f64().unwrap_or(f64::NAN);
                        let s = self.slot(pos, k.as_bytes());
                        self.store(s, x);
                    }
                    serde_json::Value::Null => {}
                    _ => *self.non_numeric.entry(k.clone()).or_default() += 1,
                }
            }
        }
        for v in &mut self.values {
            if v.len() < n {
                v.push(f64::NAN);
            }
        }
        Ok(())
    }

    fn store(&mut self, slot: usize, x: f64) {
        let n = self.times.len();
        let v = &mut self.values[slot];
        if !x.is_finite() {
            self.non_finite += 1;
        }
        let x = if x.is_finite() { x } else { f64::NAN };
        if v.len() < n {
            v.push(x);
        } else {
            v[n - 1] = x;
        }
    }
}

/// The fast path for the common `{"key":number,...}` body (no escapes, no
/// nesting). Returns `None` to fall back to serde_json.
fn fast_json(ch: &mut Chan, d: &[u8]) -> Option<()> {
    let mut p = 0;
    let ws = |p: &mut usize| {
        while *p < d.len() && d[*p].is_ascii_whitespace() {
            *p += 1;
        }
    };
    ws(&mut p);
    if d.get(p)? != &b'{' {
        return None;
    }
    p += 1;
    ws(&mut p);
    if d.get(p)? == &b'}' {
        p += 1;
        ws(&mut p);
        return (p == d.len()).then_some(());
    }
    let mut pos = 0;
    loop {
        if d.get(p)? != &b'"' {
            return None;
        }
        let ks = p + 1;
        let ke = ks + d[ks..].iter().position(|&b| b == b'"' || b == b'\\')?;
        if d[ke] == b'\\' {
            return None;
        }
        let key = &d[ks..ke];
        p = ke + 1;
        ws(&mut p);
        if d.get(p)? != &b':' {
            return None;
        }
        p += 1;
        ws(&mut p);
        let vs = p;
        while p < d.len() && matches!(d[p], b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E') {
            p += 1;
        }
        if vs == p {
            if d[p..].starts_with(b"null") {
                p += 4;
            } else {
                return None;
            }
        } else {
            // JSON numbers start with '-' or a digit.
            if !(d[vs] == b'-' || d[vs].is_ascii_digit()) {
                return None;
            }
            let x: f64 = crate::csv::number(&d[vs..p])?;
            let s = ch.slot(pos, key);
            ch.store(s, x);
        }
        pos += 1;
        ws(&mut p);
        match d.get(p)? {
            b',' => {
                p += 1;
                ws(&mut p);
            }
            b'}' => {
                p += 1;
                ws(&mut p);
                return (p == d.len()).then_some(());
            }
            _ => return None,
        }
    }
}

struct Reading {
    schemas: BTreeMap<u16, (String, String)>,
    chans: BTreeMap<u16, Chan>,
    /// `run` metadata without an `axis` key (applies to every axis).
    meta_all: BTreeMap<String, String>,
    meta_axis: BTreeMap<String, BTreeMap<String, String>>,
    orphan_messages: BTreeMap<u16, (usize, u64)>,
}

/// Reads every axis of an MCAP file, streaming from `src` (`only` restricts to one).
fn read_axes<R: Read + Seek + Send>(
    path: &Path,
    src: R,
    only: Option<&str>,
) -> Result<(Vec<String>, Vec<RunLog>), IngestError> {
    let file = origin(path);
    let mut warnings = Vec::new();
    let mut st = Reading {
        schemas: BTreeMap::new(),
        chans: BTreeMap::new(),
        meta_all: BTreeMap::new(),
        meta_axis: BTreeMap::new(),
        orphan_messages: BTreeMap::new(),
    };
    let mut stop_warning: Option<Warning> = None;
    let malformed = |r: &RecordRef<'_>, e: String| Warning {
        file: file.clone(),
        location: format!("{} record at byte offset {}", opname(r.opcode), r.offset),
        message: match r.in_chunk {
            Some(c) => format!("{e} (at offset {c} inside the chunk); stopped reading here"),
            None => format!("{e}; stopped reading here"),
        },
    };
    walk_records(path, src, &mut warnings, table_records, |r| {
        match r.opcode {
            op::SCHEMA => match mcap::parse_record(r.opcode, r.body) {
                Ok(mcap::records::Record::Schema { header, .. }) => {
                    st.schemas.insert(header.id, (header.name, header.encoding));
                }
                Ok(_) => {}
                Err(e) => {
                    stop_warning = Some(malformed(r, e.to_string()));
                    return Ok(false);
                }
            },
            op::CHANNEL => match mcap::parse_record(r.opcode, r.body) {
                Ok(mcap::records::Record::Channel(c)) => {
                    if st.chans.contains_key(&c.id) {
                        return Ok(true);
                    }
                    let axis = parse_topic(&c.topic).map(|(a, _)| a.to_string());
                    st.chans.insert(
                        c.id,
                        Chan {
                            topic: c.topic,
                            axis,
                            encoding: c.message_encoding,
                            schema_id: c.schema_id,
                            keys: Vec::new(),
                            times: Vec::new(),
                            values: Vec::new(),
                            skipped: 0,
                            bad_messages: 0,
                            first_bad: None,
                            non_numeric: BTreeMap::new(),
                            non_finite: 0,
                            t_key: 0,
                        },
                    );
                }
                Ok(_) => {}
                Err(e) => {
                    stop_warning = Some(malformed(r, e.to_string()));
                    return Ok(false);
                }
            },
            op::MESSAGE => {
                let mut c = Cur { b: r.body, p: 0 };
                let (Some(id), Some(_seq), Some(log_time), Some(_pub)) =
                    (c.u16(), c.u32(), c.u64(), c.u64())
                else {
                    stop_warning = Some(malformed(
                        r,
                        format!(
                            "message record of {} bytes is shorter than its 22-byte header",
                            r.body.len()
                        ),
                    ));
                    return Ok(false);
                };
                let data = &r.body[22..];
                let Some(ch) = st.chans.get_mut(&id) else {
                    let e = st.orphan_messages.entry(id).or_insert((0, r.offset));
                    e.0 += 1;
                    return Ok(true);
                };
                let wanted = match (&ch.axis, only) {
                    (Some(a), Some(o)) => a == o,
                    (Some(_), None) => true,
                    (None, _) => false,
                };
                if !wanted || ch.encoding != "json" {
                    ch.skipped += 1;
                    return Ok(true);
                }
                if let Err(e) = ch.push(log_time, data) {
                    ch.bad_messages += 1;
                    if ch.first_bad.is_none() {
                        ch.first_bad = Some(format!(
                            "message with log_time {log_time} ns in the record at byte offset {}{}: {e}",
                            r.offset,
                            r.in_chunk
                                .map(|c| format!(" (chunk offset {c})"))
                                .unwrap_or_default()
                        ));
                    }
                }
            }
            op::METADATA => match mcap::parse_record(r.opcode, r.body) {
                Ok(mcap::records::Record::Metadata(m)) if m.name == "capture" => {
                    // The live logger's loss report, as `capture_<key>` metadata.
                    for (k, v) in m.metadata {
                        st.meta_all.insert(format!("capture_{k}"), v);
                    }
                }
                Ok(mcap::records::Record::Metadata(m)) if m.name == "run" => {
                    match m.metadata.get("axis") {
                        Some(a) => st
                            .meta_axis
                            .entry(a.clone())
                            .or_default()
                            .extend(m.metadata),
                        None => st.meta_all.extend(m.metadata),
                    }
                }
                Ok(_) => {}
                Err(e) => {
                    stop_warning = Some(malformed(r, e.to_string()));
                    return Ok(false);
                }
            },
            _ => {}
        }
        Ok(true)
    })?;
    warnings.extend(stop_warning);
    for (id, (n, off)) in &st.orphan_messages {
        warnings.push(Warning {
            file: file.clone(),
            location: format!("channel id {id}"),
            message: format!(
                "{n} messages (first in the record at byte offset {off}) refer to a channel that is never defined: dropped"
            ),
        });
    }
    let mut axes: Vec<String> = st.chans.values().filter_map(|c| c.axis.clone()).collect();
    axes.sort();
    axes.dedup();
    for c in st.chans.values() {
        if c.axis.is_none() {
            warnings.push(Warning {
                file: file.clone(),
                location: format!("channel {}", c.topic),
                message: format!(
                    "topic is not /fms/<axis>/<source>: its {} messages were not read",
                    c.skipped
                ),
            });
        }
    }
    let mut logs = Vec::new();
    for axis in &axes {
        if only.is_some_and(|o| o != axis) {
            continue;
        }
        logs.push(assemble(&file, axis, &mut st, &warnings)?);
    }
    Ok((axes, logs))
}

fn assemble(
    file: &str,
    axis: &str,
    st: &mut Reading,
    file_warnings: &[Warning],
) -> Result<RunLog, IngestError> {
    let mut warnings = file_warnings.to_vec();
    let warn = |w: &mut Vec<Warning>, loc: String, msg: String| {
        w.push(Warning {
            file: file.into(),
            location: loc,
            message: msg,
        })
    };
    let mut ids: Vec<u16> = st
        .chans
        .iter()
        .filter(|(_, c)| c.axis.as_deref() == Some(axis))
        .map(|(id, _)| *id)
        .collect();
    ids.sort_by(|a, b| st.chans[a].topic.cmp(&st.chans[b].topic).then(a.cmp(b)));
    let mut unknown_encoding: Option<IngestError> = None;
    let mut used = Vec::new();
    for id in ids {
        let ch = st.chans.get_mut(&id).expect("id from map");
        if ch.encoding != "json" {
            warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "message encoding `{}` is not `json`: dropped its {} messages",
                    ch.encoding, ch.skipped
                ),
            );
            unknown_encoding.get_or_insert(IngestError::UnknownEncoding {
                file: file.into(),
                channel: ch.topic.clone(),
                channel_id: id,
                encoding: ch.encoding.clone(),
            });
            continue;
        }
        match st.schemas.get(&ch.schema_id) {
            Some((_, enc)) if enc == "jsonschema" => {}
            Some((name, enc)) => warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "schema `{name}` has encoding `{enc}`, expected `jsonschema`; read the JSON messages anyway"
                ),
            ),
            None => warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                "no jsonschema schema; read the JSON messages anyway".into(),
            ),
        }
        if ch.bad_messages > 0 {
            warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "dropped {} messages that are not flat JSON objects; first: {}",
                    ch.bad_messages,
                    ch.first_bad.as_deref().unwrap_or("")
                ),
            );
        }
        for (k, n) in &ch.non_numeric {
            warn(
                &mut warnings,
                format!("channel {} key {k}", ch.topic),
                format!("value is not a number in {n} messages: left missing there"),
            );
        }
        if ch.non_finite > 0 {
            warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "{} values overflow f64 (not finite): left missing",
                    ch.non_finite
                ),
            );
        }
        if let Some(ti) = ch.keys.iter().position(|k| k == "t") {
            ch.t_key = ti;
            warn(
                &mut warnings,
                format!("channel {} key t", ch.topic),
                "a message key `t` is ignored: time comes from log_time".into(),
            );
            ch.keys.remove(ti);
            ch.values.remove(ti);
        }
        if ch.times.is_empty() {
            continue;
        }
        sort_dedup(ch, file, &mut warnings);
        used.push(id);
    }
    // Which channel supplies each signal: the first by topic.
    let mut owner: BTreeMap<String, u16> = BTreeMap::new();
    let mut first_seen: BTreeMap<String, usize> = BTreeMap::new();
    for &id in &used {
        let ch = &st.chans[&id];
        for k in &ch.keys {
            if let Some(first) = owner.get(k) {
                warn(
                    &mut warnings,
                    format!("channel {} key {k}", ch.topic),
                    format!(
                        "signal also on channel {}: kept that one, dropped this one",
                        st.chans[first].topic
                    ),
                );
            } else {
                owner.insert(k.clone(), id);
                first_seen.insert(k.clone(), first_seen.len());
            }
        }
    }
    // One channel, or channels all at the same times (as `write` and the
    // logger make them): the first one's times are the base (moved, not
    // copied), the others' are dropped at once. Otherwise the sorted union.
    let same_times = !used.is_empty()
        && used[1..]
            .iter()
            .all(|id| st.chans[id].times == st.chans[&used[0]].times);
    let shared = same_times.then(|| {
        for id in &used[1..] {
            st.chans.get_mut(id).expect("used").times = Vec::new();
        }
        let ch = &st.chans[&used[0]];
        (ch.times.len(), median_interval_ns(&ch.times))
    });
    // Sources before the times are taken over by the table.
    let sources = used
        .iter()
        .map(|id| {
            let ch = &st.chans[id];
            let (samples, median_interval_s) =
                shared.unwrap_or_else(|| (ch.times.len(), median_interval_ns(&ch.times)));
            Source {
                name: ch.topic.clone(),
                signals: ch
                    .keys
                    .iter()
                    .filter(|k| owner.get(*k) == Some(id))
                    .cloned()
                    .collect(),
                samples,
                median_interval_s,
            }
        })
        .collect();
    let base: Vec<u64> = if same_times {
        let ch = st.chans.get_mut(&used[0]).expect("used");
        std::mem::take(&mut ch.times)
    } else {
        let mut b: Vec<u64> = used
            .iter()
            .flat_map(|id| st.chans[id].times.iter().copied())
            .collect();
        b.sort_unstable();
        b.dedup();
        b
    };
    let mut names: Vec<&String> = owner.keys().collect();
    // Contract signals in the contract's order, then the others as first seen.
    names.sort_by_key(|n| (contract_rank(n), first_seen[n.as_str()]));
    let mut aligned: BTreeMap<u16, Vec<RawColumn>> = BTreeMap::new();
    for &id in &used {
        let ch = st.chans.get_mut(&id).expect("used");
        let mine: Vec<usize> = (0..ch.keys.len())
            .filter(|&k| owner.get(&ch.keys[k]) == Some(&id))
            .collect();
        let tc: &[u64] = if ch.times.is_empty() {
            &base
        } else {
            &ch.times
        };
        let cols = align(
            file,
            &ch.topic,
            &ch.keys,
            &mut ch.values,
            tc,
            &mine,
            &base,
            &mut warnings,
        );
        aligned.insert(id, cols);
        // Sources are made and the signals placed: the times can go.
        ch.times = Vec::new();
    }
    // The time column reuses the base's buffer (u64 ns → f64 s in place).
    let t_s: Vec<f64> = base.into_iter().map(|ns| ns as f64 / 1e9).collect();
    let mut columns = vec![RawColumn::full("t".into(), t_s)];
    for name in names {
        let id = owner[name];
        let cols = aligned.get_mut(&id).expect("aligned");
        let i = cols
            .iter()
            .position(|c| &c.name == name)
            .expect("aligned col");
        columns.push(cols.swap_remove(i));
    }
    drop(aligned);
    let mut meta = st.meta_all.clone();
    if let Some(m) = st.meta_axis.get(axis) {
        meta.extend(m.clone());
    }
    let result = RunLog::from_raw(
        file,
        axis.into(),
        meta,
        columns,
        RowLabel::Time,
        warnings,
        Some(sources),
    );
    match (result, unknown_encoding) {
        (Err(IngestError::MissingSignal { .. }), Some(e)) => Err(e),
        (r, _) => r,
    }
}

/// Sorts a channel's messages by log_time (MCAP allows any file order) and
/// drops repeated log_times, keeping the first in file order.
fn sort_dedup(ch: &mut Chan, file: &str, warnings: &mut Vec<Warning>) {
    let sorted = ch.times.windows(2).all(|w| w[0] < w[1]);
    if sorted {
        return;
    }
    let mut idx: Vec<usize> = (0..ch.times.len()).collect();
    idx.sort_by_key(|&i| ch.times[i]);
    let mut keep = Vec::with_capacity(idx.len());
    let mut dups = Vec::new();
    for i in idx {
        match keep.last() {
            Some(&j) if ch.times[j] == ch.times[i] => dups.push(ch.times[i]),
            _ => keep.push(i),
        }
    }
    if !dups.is_empty() {
        let shown: Vec<String> = dups.iter().take(5).map(|t| format!("{t} ns")).collect();
        warnings.push(Warning {
            file: file.into(),
            location: format!("channel {}", ch.topic),
            message: format!(
                "dropped {} messages whose log_time repeats an earlier message's (kept the first): {}{}",
                dups.len(),
                shown.join(", "),
                if dups.len() > 5 { " ..." } else { "" }
            ),
        });
    }
    ch.times = keep.iter().map(|&i| ch.times[i]).collect();
    for v in &mut ch.values {
        *v = keep.iter().map(|&i| v[i]).collect();
    }
}

/// The median interval of message times in ns, in seconds (as
/// `median_interval` of the times in seconds, without holding them).
fn median_interval_ns(ns: &[u64]) -> Option<f64> {
    crate::runlog::median_of(ns.len().checked_sub(1)?, || {
        ns.windows(2).map(|w| w[1] as f64 / 1e9 - w[0] as f64 / 1e9)
    })
}

/// Puts a channel's signals `keys` (indices into `names`/`values`, its
/// messages at times `tc`) on the time base (see the module docs). Where
/// the channel's times are the base, its value buffers are moved, not copied.
#[allow(clippy::too_many_arguments)]
fn align(
    file: &str,
    topic: &str,
    names: &[String],
    values: &mut [Vec<f64>],
    tc: &[u64],
    keys: &[usize],
    base: &[u64],
    warnings: &mut Vec<Warning>,
) -> Vec<RawColumn> {
    if tc == base {
        return keys
            .iter()
            .map(|&k| {
                let mut v = std::mem::take(&mut values[k]);
                let valid = v
                    .iter()
                    .any(|x| x.is_nan())
                    .then(|| v.iter().map(|x| !x.is_nan()).collect());
                if valid.is_some() {
                    for x in &mut v {
                        if x.is_nan() {
                            *x = 0.0;
                        }
                    }
                }
                RawColumn {
                    name: names[k].clone(),
                    values: v,
                    valid,
                    finite: false,
                }
            })
            .collect();
    }
    let mut dts: Vec<u64> = tc.windows(2).map(|w| w[1] - w[0]).collect();
    let median = if dts.is_empty() {
        0
    } else {
        let m = dts.len() / 2;
        *dts.select_nth_unstable(m).1
    };
    let max_step = median.saturating_add(median / 2);
    let mut cols: Vec<RawColumn> = keys
        .iter()
        .map(|&k| RawColumn {
            name: names[k].clone(),
            values: Vec::with_capacity(base.len()),
            valid: Some(Vec::with_capacity(base.len())),
            finite: false,
        })
        .collect();
    let (mut before, mut after, mut in_gaps) = (0usize, 0usize, 0usize);
    let mut gaps: Vec<(u64, u64)> = Vec::new();
    let mut j = 0usize;
    for &b in base {
        while j + 1 < tc.len() && tc[j + 1] <= b {
            j += 1;
        }
        // tc[j] <= b < tc[j+1] (when both exist)
        let exact = tc[j] == b;
        let (lo, hi, w) = if exact {
            (j, j, 0.0)
        } else if b < tc[0] {
            before += 1;
            push_missing(&mut cols);
            continue;
        } else if j + 1 >= tc.len() {
            after += 1;
            push_missing(&mut cols);
            continue;
        } else if tc[j + 1] - tc[j] > max_step {
            in_gaps += 1;
            if gaps.last() != Some(&(tc[j], tc[j + 1])) {
                gaps.push((tc[j], tc[j + 1]));
            }
            push_missing(&mut cols);
            continue;
        } else {
            (j, j + 1, (b - tc[j]) as f64 / (tc[j + 1] - tc[j]) as f64)
        };
        for (c, &k) in cols.iter_mut().zip(keys) {
            let (a, z) = (values[k][lo], values[k][hi]);
            let v = if exact { a } else { a + (z - a) * w };
            let ok = !v.is_nan();
            c.values.push(if ok { v } else { 0.0 });
            c.valid.as_mut().expect("some").push(ok);
        }
    }
    let sig: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
    let sig = sig.join(", ");
    if before + after > 0 {
        warnings.push(Warning {
            file: file.into(),
            location: format!("channel {topic}"),
            message: format!(
                "{before} rows before its first message (t={} s) and {after} after its last (t={} s) have no value for {sig}: left missing, not extrapolated",
                tc[0] as f64 / 1e9,
                tc[tc.len() - 1] as f64 / 1e9
            ),
        });
    }
    if in_gaps > 0 {
        let shown: Vec<String> = gaps
            .iter()
            .take(5)
            .map(|(a, b)| format!("{} s..{} s", *a as f64 / 1e9, *b as f64 / 1e9))
            .collect();
        warnings.push(Warning {
            file: file.into(),
            location: format!("channel {topic}"),
            message: format!(
                "{} gaps longer than 1.5× its median interval of {} s ({}{}): {in_gaps} rows have no value for {sig}: left missing, not interpolated",
                gaps.len(),
                median as f64 / 1e9,
                shown.join(", "),
                if gaps.len() > 5 { ", ..." } else { "" }
            ),
        });
    }
    cols
}

fn push_missing(cols: &mut [RawColumn]) {
    for c in cols {
        c.values.push(0.0);
        c.valid.as_mut().expect("some").push(false);
    }
}

/// The file, buffered for the record walk (1 MiB reads).
fn open(path: &Path) -> Result<std::io::BufReader<std::fs::File>, IngestError> {
    let f = std::fs::File::open(path).map_err(|e| IngestError::io(path, "read", e))?;
    Ok(std::io::BufReader::with_capacity(1 << 20, f))
}

/// Reads one axis of an MCAP file; with `axis: None` the file must hold one
/// axis. The file is streamed chunk by chunk ([`walk_records`]): memory is
/// the output columns plus one chunk, not the file.
pub fn read(path: &Path, axis: Option<&str>) -> Result<RunLog, IngestError> {
    read_from(path, open(path)?, axis)
}

/// [`read`] on bytes in memory (`path` names them in messages).
pub fn read_bytes(path: &Path, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    read_from(path, std::io::Cursor::new(bytes), axis)
}

/// [`read`] from any seekable source (`path` names it in messages).
pub fn read_from<R: Read + Seek + Send>(
    path: &Path,
    src: R,
    axis: Option<&str>,
) -> Result<RunLog, IngestError> {
    let file = origin(path);
    let (axes, mut logs) = read_axes(path, src, axis)?;
    match axis {
        Some(a) if logs.is_empty() => {
            if axes.is_empty() {
                // Distinguish "no such axis" from "no axis at all".
                return Err(IngestError::AxisNotFound {
                    file,
                    axis: a.into(),
                    found: "none".into(),
                });
            }
            Err(IngestError::AxisNotFound {
                file,
                axis: a.into(),
                found: axes.join(", "),
            })
        }
        Some(_) => Ok(logs.remove(0)),
        None if logs.len() == 1 => Ok(logs.remove(0)),
        None if logs.is_empty() => Err(IngestError::NoAxis { file }),
        None => Err(IngestError::AxisRequired {
            file,
            found: axes.join(", "),
        }),
    }
}

/// Reads every axis of an MCAP file, sorted by axis name.
pub fn read_all(path: &Path) -> Result<Vec<RunLog>, IngestError> {
    read_all_from(path, open(path)?)
}

/// [`read_all`] on bytes in memory.
pub fn read_all_bytes(path: &Path, bytes: &[u8]) -> Result<Vec<RunLog>, IngestError> {
    read_all_from(path, std::io::Cursor::new(bytes))
}

/// [`read_all`] from any seekable source.
pub fn read_all_from<R: Read + Seek + Send>(
    path: &Path,
    src: R,
) -> Result<Vec<RunLog>, IngestError> {
    let (_, logs) = read_axes(path, src, None)?;
    if logs.is_empty() {
        return Err(IngestError::NoAxis { file: origin(path) });
    }
    Ok(logs)
}

/// Which source channel a signal goes to when writing: the demand side
/// (`demand_*`, `command_*`) or everything measured and internal.
pub fn source_of(signal: &str) -> &'static str {
    if signal.starts_with("demand_") || signal.starts_with("command_") {
        "demand"
    } else {
        "measured"
    }
}

/// Appends `s` as a JSON string literal.
pub(crate) fn json_str(out: &mut Vec<u8>, s: &str) {
    out.push(b'"');
    for ch in s.chars() {
        match ch {
            '"' => out.extend_from_slice(b"\\\""),
            '\\' => out.extend_from_slice(b"\\\\"),
            c if (c as u32) < 0x20 => {
                out.extend_from_slice(format!("\\u{:04x}", c as u32).as_bytes())
            }
            c => {
                let mut b = [0u8; 4];
                out.extend_from_slice(c.encode_utf8(&mut b).as_bytes());
            }
        }
    }
    out.push(b'"');
}

/// The `jsonschema` of a channel: an object of numbers, units in descriptions.
pub(crate) fn schema_for(names: &[String]) -> Vec<u8> {
    let mut props = serde_json::Map::new();
    for n in names {
        let mut p = serde_json::Map::new();
        p.insert("type".into(), "number".into());
        if let Some(u) = unit_of(n) {
            p.insert("description".into(), format!("unit: {u}").into());
        }
        props.insert(n.clone(), p.into());
    }
    let s = serde_json::json!({"type": "object", "properties": props});
    serde_json::to_vec(&s).expect("a JSON value serialises")
}

/// Encodes one sample's values as a flat JSON object; `None` values are omitted.
pub(crate) fn encode_json(
    out: &mut Vec<u8>,
    names: &[String],
    values: impl Iterator<Item = Option<f64>>,
) -> bool {
    out.clear();
    out.push(b'{');
    let mut buf = ryu::Buffer::new();
    let mut any = false;
    for (n, v) in names.iter().zip(values) {
        let Some(v) = v else { continue };
        if any {
            out.push(b',');
        }
        json_str(out, n);
        out.push(b':');
        out.extend_from_slice(buf.format_finite(v).as_bytes());
        any = true;
    }
    out.push(b'}');
    any
}

/// A chunked, compressed MCAP writer for fmscope channels, used by
/// [`write`] and by the live logger. Chunks are closed at `chunk_bytes`
/// or when [`McapSink::flush`] is called.
pub struct McapSink<W: Write + Seek> {
    w: mcap::Writer<W>,
    file: String,
    json: Vec<u8>,
}

/// A channel opened on a [`McapSink`].
#[derive(Debug, Clone)]
pub struct SinkChannel {
    pub id: u16,
    pub names: Vec<String>,
}

impl<W: Write + Seek> McapSink<W> {
    pub fn new(file: &str, w: W, chunk_bytes: u64) -> Result<Self, IngestError> {
        let w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(chunk_bytes))
            .library("fmscope-ingest")
            .create(w)
            .map_err(|e| IngestError::Mcap {
                file: file.into(),
                offset: 0,
                source: e,
            })?;
        Ok(McapSink {
            w,
            file: file.into(),
            json: Vec::with_capacity(512),
        })
    }

    fn err(&self, e: mcap::McapError) -> IngestError {
        IngestError::Mcap {
            file: self.file.clone(),
            offset: 0,
            source: e,
        }
    }

    /// Writes the `run` metadata record of one axis (`axis` key included).
    pub fn metadata(
        &mut self,
        axis: &str,
        meta: &BTreeMap<String, String>,
    ) -> Result<(), IngestError> {
        let mut m = meta.clone();
        m.insert("axis".into(), axis.into());
        self.w
            .write_metadata(&Metadata {
                name: "run".into(),
                metadata: m,
            })
            .map_err(|e| self.err(e))
    }

    /// Writes a `capture` metadata record (the live logger's loss report).
    pub fn capture_metadata(&mut self, m: BTreeMap<String, String>) -> Result<(), IngestError> {
        self.w
            .write_metadata(&Metadata {
                name: "capture".into(),
                metadata: m,
            })
            .map_err(|e| self.err(e))
    }

    /// Opens channel `/fms/<axis>/<source>` carrying `names` (no `t`).
    pub fn channel(
        &mut self,
        axis: &str,
        source: &str,
        names: Vec<String>,
    ) -> Result<SinkChannel, IngestError> {
        let schema = self
            .w
            .add_schema(
                &format!("fmscope.{source}"),
                "jsonschema",
                &schema_for(&names),
            )
            .map_err(|e| self.err(e))?;
        let id = self
            .w
            .add_channel(
                schema,
                &format!("/fms/{axis}/{source}"),
                "json",
                &BTreeMap::new(),
            )
            .map_err(|e| self.err(e))?;
        Ok(SinkChannel { id, names })
    }

    /// Writes one sample; returns false (and writes nothing) if all values are missing.
    pub fn sample(
        &mut self,
        ch: &SinkChannel,
        sequence: u32,
        log_time_ns: u64,
        values: impl Iterator<Item = Option<f64>>,
    ) -> Result<bool, IngestError> {
        let mut json = std::mem::take(&mut self.json);
        let any = encode_json(&mut json, &ch.names, values);
        let r = if any {
            self.w.write_to_known_channel(
                &MessageHeader {
                    channel_id: ch.id,
                    sequence,
                    log_time: log_time_ns,
                    publish_time: log_time_ns,
                },
                &json,
            )
        } else {
            Ok(())
        };
        self.json = json;
        r.map_err(|e| self.err(e))?;
        Ok(any)
    }

    /// Closes the current chunk and flushes it to the file, so that a reader
    /// finds everything written so far even if the writer dies next.
    pub fn flush(&mut self) -> Result<(), IngestError> {
        self.w.flush().map_err(|e| self.err(e))
    }

    /// Writes the summary and footer.
    pub fn finish(mut self) -> Result<W, IngestError> {
        self.w.finish().map_err(|e| self.err(e))?;
        Ok(self.w.into_inner())
    }
}

/// `t` in seconds → MCAP log_time in ns, refusing what cannot be stored.
pub(crate) fn to_ns(file: &str, t: &[f64]) -> Result<Vec<u64>, IngestError> {
    let mut out = Vec::with_capacity(t.len());
    for (row, &x) in t.iter().enumerate() {
        let ns = (x * 1e9).round();
        if !(0.0..1.8e19).contains(&ns) {
            return Err(IngestError::Unwritable {
                file: file.into(),
                detail: format!(
                    "column `t` row {row}: {x} s is outside 0..1.8e10 s (MCAP log_time is unsigned ns)"
                ),
            });
        }
        let ns = ns as u64;
        if out.last().is_some_and(|&p| p >= ns) {
            return Err(IngestError::Unwritable {
                file: file.into(),
                detail: format!(
                    "column `t` row {row}: {x} s is within 1 ns of the previous time (MCAP log_time resolution)"
                ),
            });
        }
        out.push(ns);
    }
    Ok(out)
}

/// Writes logs (one or several axes) as chunked zstd MCAP: per axis a `run`
/// metadata record, a `demand` channel (demand_*/command_*) and a `measured`
/// channel (all other signals, unknown ones included).
pub fn write(path: &Path, logs: &[RunLog]) -> Result<(), IngestError> {
    let file = origin(path);
    for (i, l) in logs.iter().enumerate() {
        if parse_topic(&format!("/fms/{}/x", l.axis)).is_none() {
            return Err(IngestError::Unwritable {
                file,
                detail: format!(
                    "axis name `{}` cannot be part of a topic /fms/<axis>/<source>",
                    l.axis
                ),
            });
        }
        if logs[..i].iter().any(|m| m.axis == l.axis) {
            return Err(IngestError::Unwritable {
                file,
                detail: format!("axis `{}` given twice", l.axis),
            });
        }
    }
    let f = std::fs::File::create(path).map_err(|e| IngestError::io(path, "create", e))?;
    let mut sink = McapSink::new(
        &file,
        std::io::BufWriter::with_capacity(1 << 20, f),
        512 << 10,
    )?;
    for log in logs {
        sink.metadata(&log.axis, &log.meta)?;
        let ns = to_ns(&file, log.t_s())?;
        let mut groups: Vec<(&str, Vec<String>)> = vec![("demand", vec![]), ("measured", vec![])];
        for s in log.signals().into_iter().skip(1) {
            let g = if source_of(&s) == "demand" { 0 } else { 1 };
            groups[g].1.push(s);
        }
        // Rows interleaved across channels, so a cut file keeps whole rows.
        let mut chans = Vec::new();
        for (source, names) in groups {
            if names.is_empty() {
                continue;
            }
            let cols: Vec<Vec<Option<f64>>> = names
                .iter()
                .map(|n| log.column_with_gaps(n).expect("column exists"))
                .collect();
            chans.push((sink.channel(&log.axis, source, names)?, cols));
        }
        for (row, &t) in ns.iter().enumerate() {
            for (ch, cols) in &chans {
                sink.sample(ch, row as u32, t, cols.iter().map(|c| c[row]))?;
            }
        }
    }
    let mut w = sink.finish()?;
    w.flush().map_err(|e| IngestError::io(path, "write", e))
}

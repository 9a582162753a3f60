//! Walking an MCAP file's records in file order, chunks decompressed and flattened, each record with its byte offset.

use super::*;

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

pub(super) fn opname(opcode: u8) -> String {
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

pub(super) struct Cur<'a> {
    pub(super) b: &'a [u8],
    pub(super) p: usize,
}

impl<'a> Cur<'a> {
    pub(super) fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.p..self.p.checked_add(n)?)?;
        self.p += n;
        Some(s)
    }
    pub(super) fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    pub(super) fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    pub(super) fn u64(&mut self) -> Option<u64> {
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
pub(super) const MAX_COMPRESSED_BYTES: u64 = MAX_CHUNK_BYTES + (MAX_CHUNK_BYTES >> 6) + (64 << 10);

/// Skips shorter than this are read and discarded (keeping the read
/// buffer); longer ones seek.
pub(super) const SKIP_BY_SEEK: u64 = 256 << 10;

/// The records the table reader needs: everything else is skipped unread.
pub fn table_records(opcode: u8) -> bool {
    matches!(
        opcode,
        op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA | op::CHUNK | op::FOOTER
    )
}

/// A byte source with a known length and the position read so far.
pub(super) struct Src<'p, R> {
    pub(super) r: R,
    pub(super) path: &'p Path,
    pub(super) off: u64,
    pub(super) len: u64,
}

impl<R: Read + Seek> Src<'_, R> {
    pub(super) fn read_exact(&mut self, buf: &mut [u8]) -> Result<(), IngestError> {
        self.r
            .read_exact(buf)
            .map_err(|e| IngestError::io(self.path, "read", e))?;
        self.off += buf.len() as u64;
        Ok(())
    }
    /// Reads `n` bytes into `buf` (replacing its contents, keeping its allocation).
    pub(super) fn read_into(&mut self, buf: &mut Vec<u8>, n: u64) -> Result<(), IngestError> {
        let n = usize::try_from(n).expect("sizes are bounded before reading");
        buf.clear();
        buf.resize(n, 0);
        self.read_exact(buf)
    }
    pub(super) fn skip(&mut self, n: u64) -> Result<(), IngestError> {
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
    pub(super) fn remain(&self) -> u64 {
        self.len - self.off
    }
}

/// The fields of a Chunk record before its records.
pub(super) struct ChunkHead {
    pub(super) start: u64,
    pub(super) end: u64,
    pub(super) uncompressed_size: u64,
    pub(super) crc: u32,
    pub(super) compression: Result<String, usize>,
    pub(super) size: u64,
}

/// Reads a chunk record's header fields (`len` is the record's length):
/// `None` if they do not fit the record. A compression name longer than
/// 1 KiB is not read (`Err(its length)`): no codec has such a name.
pub(super) fn chunk_head<R: Read + Seek>(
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
pub(super) fn refuse_chunk(h: &ChunkHead) -> Option<String> {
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
pub(super) fn decompress(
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
pub(super) enum Item {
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
pub(super) const AHEAD: usize = 2;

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
    visit: impl FnMut(&RecordRef<'_>) -> Result<bool, IngestError>,
    pipeline: Option<bool>,
) -> Result<WalkEnd, IngestError> {
    let file = origin(path);
    let mut src = after_magic(path, &file, src)?;
    let mut v = Visiting { file, visit };
    let pipeline = pipeline.unwrap_or(src.len >= PIPELINE_BYTES && crate::parallel::threads() >= 2);
    if pipeline {
        walk_on_two_threads(&mut src, &wants, &mut v, warnings)
    } else {
        walk_on_one_thread(&mut src, &wants, &mut v, warnings)
    }
}

/// `src` with its length known, read past the magic; a file that does not
/// start with the magic is an error.
fn after_magic<'p, R: Read + Seek>(
    path: &'p Path,
    file: &str,
    mut src: R,
) -> Result<Src<'p, R>, IngestError> {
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
                file: file.into(),
                offset: magic.len() as u64,
                detail: "the file ends inside the MCAP magic".into(),
            });
        }
        return Err(IngestError::BadMagic {
            file: file.into(),
            offset: 0,
            expected: "89 4D 43 41 50 30 0D 0A (\\x89MCAP0\\r\\n)",
            found: format!("{magic:02X?}"),
        });
    }
    Ok(src)
}

/// Reads and visits in turn on the calling thread.
fn walk_on_one_thread<R: Read + Seek, F: FnMut(&RecordRef<'_>) -> Result<bool, IngestError>>(
    src: &mut Src<'_, R>,
    wants: &(impl Fn(u8) -> bool + Sync),
    v: &mut Visiting<F>,
    warnings: &mut Vec<Warning>,
) -> Result<WalkEnd, IngestError> {
    let mut failed = None;
    let end = produce(src, wants, &mut |item| match v.take(item, warnings) {
        Ok(go) => go,
        Err(e) => {
            failed = Some(e);
            false
        }
    })?;
    match failed {
        Some(e) => Err(e),
        None => Ok(end),
    }
}

/// Reads and decompresses on a second thread, at most [`AHEAD`] items
/// ahead of the visits on this one.
fn walk_on_two_threads<
    R: Read + Seek + Send,
    F: FnMut(&RecordRef<'_>) -> Result<bool, IngestError>,
>(
    src: &mut Src<'_, R>,
    wants: &(impl Fn(u8) -> bool + Sync),
    v: &mut Visiting<F>,
    warnings: &mut Vec<Warning>,
) -> Result<WalkEnd, IngestError> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<Item>(AHEAD);
    std::thread::scope(|s| {
        let reader = s.spawn(move || produce(src, wants, &mut |item| tx.send(item).is_ok()));
        let mut visited = Ok(true);
        for item in rx.iter() {
            visited = v.take(item, warnings);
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

/// The visiting side of the walk: records to `visit`, damage to the warnings.
struct Visiting<F> {
    file: String,
    visit: F,
}

impl<F: FnMut(&RecordRef<'_>) -> Result<bool, IngestError>> Visiting<F> {
    /// Takes one item of the reading side; `Ok(false)` once the visitor stops.
    fn take(&mut self, item: Item, warnings: &mut Vec<Warning>) -> Result<bool, IngestError> {
        match item {
            Item::Warn(location, message) => {
                warnings.push(Warning {
                    file: self.file.clone(),
                    location,
                    message,
                });
                Ok(true)
            }
            Item::Record(offset, opcode, body) => (self.visit)(&RecordRef {
                offset,
                in_chunk: None,
                opcode,
                body: &body,
            }),
            Item::Chunk(off, data) => self.chunk(off, &data, warnings),
        }
    }

    /// Visits the records of the decompressed chunk at `off`, in order; a
    /// cut record drops the rest of the chunk, with a warning.
    fn chunk(
        &mut self,
        off: u64,
        data: &[u8],
        warnings: &mut Vec<Warning>,
    ) -> Result<bool, IngestError> {
        let mut p = 0usize;
        while p < data.len() {
            let warn = |w: &mut Vec<Warning>, message: String| {
                w.push(Warning {
                    file: self.file.clone(),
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
            if !(self.visit)(&r)? {
                return Ok(false);
            }
            p += 9 + ilen as usize;
        }
        Ok(true)
    }
}

/// The reading side of [`walk_records`]: reads the records after the
/// magic, decompresses chunks, and hands everything on in file order to
/// `emit` (false: stop). Returns how the file ended.
pub(super) fn produce<R: Read + Seek>(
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

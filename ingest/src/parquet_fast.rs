//! The fast path of the Parquet reader, for the files fmscope and polars
//! write: every column a flat `DOUBLE` (required or optional), PLAIN data
//! pages (v1 or v2), uncompressed or zstd. Each column chunk is read on its
//! own (a file is never held whole), its pages are walked with
//! `thrift_pages`, and their values are decompressed and copied straight
//! into the output column, the chunks spread over the cores. polars' own
//! decoder holds the file, a buffer per page and an array per row group,
//! and then the columns are copied once more to be contiguous.
//!
//! It makes every check the polars path makes before polars decodes
//! (`parquet::implausible`, through `parquet_footer`) and more, and on anything it does not handle
//! or does not like (another type or codec, a dictionary page, a size that
//! does not add up) it returns `None`: the caller then reads the file the
//! polars way, which refuses a bad file with exactly the message it always
//! gave.

use std::ops::Range;
use std::sync::Mutex;

use polars::prelude::*;
use polars_parquet::parquet::compression::Compression;
use polars_parquet::parquet::metadata::FileMetadata;
use polars_parquet::parquet::schema::types::PhysicalType;

use crate::runlog::RawColumn;
use crate::thrift_pages::{check_chunk, page_header};

/// Where the bytes come from.
#[derive(Clone, Copy)]
pub(crate) enum PqSrc<'a> {
    Mem(&'a [u8]),
    #[cfg(unix)]
    File(&'a std::fs::File),
}

impl PqSrc<'_> {
    /// `range` of the source: borrowed from memory, or read into `buf`.
    fn get<'b>(&'b self, range: Range<u64>, buf: &'b mut Vec<u8>) -> Option<&'b [u8]> {
        match self {
            PqSrc::Mem(b) => b.get(range.start as usize..range.end as usize),
            #[cfg(unix)]
            PqSrc::File(f) => {
                use std::os::unix::fs::FileExt;
                buf.clear();
                buf.resize(usize::try_from(range.end - range.start).ok()?, 0);
                f.read_exact_at(buf, range.start).ok()?;
                Some(buf)
            }
        }
    }
}

/// Largest table the fast path builds relative to the file: a footer
/// claiming far more rows than the file can hold goes to the polars path
/// (and its checks) instead of making this allocate.
const MAX_TABLE_PER_FILE_BYTE: u64 = 64;

/// What a read gives: the columns and the key-value metadata.
pub(crate) type Read = (Vec<RawColumn>, Vec<(String, String)>);

/// The columns and key-value metadata of a simple file, or `None` (see the
/// module docs).
pub(crate) fn read(src: PqSrc<'_>, len: u64) -> Option<Read> {
    let (md, schema) = footer(src, len)?;
    let md: &FileMetadata = &md;
    if crate::parquet_footer::rows_problem(md).is_some()
        || crate::parquet_footer::sum_problem(md).is_some()
    {
        return None;
    }
    let (names, optional) = flat_doubles(md, &schema)?;
    let ncol = names.len();
    let rows = md.num_rows;
    if (rows as u64).saturating_mul(8 * ncol as u64)
        > len.saturating_mul(MAX_TABLE_PER_FILE_BYTE) + (256 << 20)
    {
        return None;
    }
    let mut columns: Vec<Vec<f64>> = (0..ncol)
        .map(|_| crate::parallel::zeroed_column(rows))
        .collect();
    let tasks = chunk_tasks(md, len, &optional, &mut columns)?;
    let results = decode_chunks(src, len, tasks)?;
    let out = raw_columns(md, columns, names, results);
    let kv = crate::parquet_footer::key_values(md);
    Some((out, kv))
}

/// The footer as polars parses it, and the Arrow schema, once the magic at
/// both ends, the footer's length and its Thrift check hold.
fn footer(
    src: PqSrc<'_>,
    len: u64,
) -> Option<(std::sync::Arc<FileMetadata>, std::sync::Arc<ArrowSchema>)> {
    let mut buf = Vec::new();
    if len < 12
        || src.get(0..4, &mut buf)? != b"PAR1"
        || src.get(len - 4..len, &mut buf)? != b"PAR1"
    {
        return None;
    }
    let footer_len = u64::from(u32::from_le_bytes(
        src.get(len - 8..len - 4, &mut buf)?.try_into().ok()?,
    ));
    if footer_len + 12 > len {
        return None;
    }
    // A footer polars' decoder would choke on goes to the polars path,
    // which refuses it with the reason.
    let footer = src.get(len - 8 - footer_len..len - 8, &mut buf)?;
    if crate::thrift_pages::check_footer(footer).is_err() {
        return None;
    }
    // polars parses the footer (its Thrift decoder can panic on a bad one).
    std::panic::catch_unwind(|| -> Option<_> {
        let (md, schema) = match src {
            PqSrc::Mem(b) => {
                let mut r = ParquetReader::new(std::io::Cursor::new(b));
                (r.get_metadata().ok()?.clone(), r.schema().ok()?)
            }
            #[cfg(unix)]
            PqSrc::File(f) => {
                let mut r = ParquetReader::new(f.try_clone().ok()?);
                (r.get_metadata().ok()?.clone(), r.schema().ok()?)
            }
        };
        Some((md, schema))
    })
    .ok()?
}

/// Every column a flat DOUBLE, as Arrow Float64 under the same name: their
/// names, and which are optional.
fn flat_doubles(md: &FileMetadata, schema: &ArrowSchema) -> Option<(Vec<String>, Vec<bool>)> {
    let leaves = md.schema_descr.columns();
    if leaves.len() != schema.len() || leaves.is_empty() {
        return None;
    }
    let mut names = Vec::with_capacity(leaves.len());
    let mut optional = Vec::with_capacity(leaves.len());
    for (leaf, (name, field)) in leaves.iter().zip(schema.iter()) {
        let d = &leaf.descriptor;
        if d.primitive_type.physical_type != PhysicalType::Double
            || d.max_rep_level != 0
            || !(0..=1).contains(&d.max_def_level)
            || leaf.path_in_schema.len() != 1
            || leaf.path_in_schema[0].as_str() != name.as_str()
            || field.dtype != ArrowDataType::Float64
        {
            return None;
        }
        names.push(name.to_string());
        optional.push(d.max_def_level == 1);
    }
    Some((names, optional))
}

/// One column chunk to decode, into its rows of the output column.
struct Task<'o> {
    range: Range<u64>,
    num_values: i64,
    zstd: bool,
    optional: bool,
    out: &'o mut [f64],
    slot: (usize, usize),
}

/// A decoded chunk: its (row group, column), validity and finiteness.
type Done = ((usize, usize), Option<Vec<bool>>, bool);

/// The chunks, checked as the polars path checks them, each with its share
/// of its column.
fn chunk_tasks<'o>(
    md: &FileMetadata,
    len: u64,
    optional: &[bool],
    columns: &'o mut [Vec<f64>],
) -> Option<Vec<Task<'o>>> {
    let ncol = columns.len();
    let mut shares: Vec<Vec<&mut [f64]>> = Vec::with_capacity(ncol);
    for col in columns.iter_mut() {
        let mut rest: &mut [f64] = col;
        let mut mine = Vec::with_capacity(md.row_groups.len());
        for rg in &md.row_groups {
            let (a, b) = rest.split_at_mut(rg.num_rows());
            mine.push(a);
            rest = b;
        }
        shares.push(mine);
    }
    let mut tasks = Vec::new();
    let mut shares: Vec<std::vec::IntoIter<&mut [f64]>> =
        shares.into_iter().map(|v| v.into_iter()).collect();
    for (g, rg) in md.row_groups.iter().enumerate() {
        if rg.n_columns() != ncol {
            return None;
        }
        for (c, col) in rg.parquet_columns().iter().enumerate() {
            let range = crate::parquet_footer::chunk_range(g, c, col, rg.num_rows(), len).ok()?;
            let zstd = match col.compression() {
                Compression::Uncompressed => false,
                Compression::Zstd => true,
                _ => return None,
            };
            tasks.push(Task {
                range,
                num_values: col.num_values(),
                zstd,
                optional: optional[c],
                out: shares[c].next()?,
                slot: (g, c),
            });
        }
    }
    Some(tasks)
}

/// Decodes the chunks on every core (a small file on the calling thread
/// alone); `None` once one of them fails.
fn decode_chunks(src: PqSrc<'_>, len: u64, tasks: Vec<Task<'_>>) -> Option<Vec<Done>> {
    let queue = Mutex::new(tasks.into_iter());
    let failed = std::sync::atomic::AtomicBool::new(false);
    let results: Mutex<Vec<Done>> = Mutex::new(Vec::new());
    let work = || {
        let mut scratch = Scratch::default();
        loop {
            if failed.load(std::sync::atomic::Ordering::Relaxed) {
                return;
            }
            let Some(t) = queue.lock().expect("queue").next() else {
                return;
            };
            let mut raw = std::mem::take(&mut scratch.chunk);
            let done = src.get(t.range.clone(), &mut raw).and_then(|bytes| {
                check_chunk(bytes, t.num_values).ok()?;
                decode_chunk(bytes, t.zstd, t.optional, t.out, &mut scratch)
            });
            scratch.chunk = raw;
            match done {
                Some((valid, finite)) => results
                    .lock()
                    .expect("results")
                    .push((t.slot, valid, finite)),
                None => failed.store(true, std::sync::atomic::Ordering::Relaxed),
            }
        }
    };
    // Small files (a fuzz input, a test log) on the calling thread alone.
    let helpers = if len < 1 << 20 {
        0
    } else {
        crate::parallel::threads() - 1
    };
    std::thread::scope(|s| {
        let work = &work;
        let helpers: Vec<_> = (0..helpers).map(|_| s.spawn(work)).collect();
        work();
        for h in helpers {
            h.join().expect("a chunk decoder does not panic");
        }
    });
    if failed.into_inner() {
        return None;
    }
    Some(results.into_inner().expect("results"))
}

/// The decoded columns with their names, each chunk's validity joined in
/// row-group order (`None` where no row is null).
fn raw_columns(
    md: &FileMetadata,
    columns: Vec<Vec<f64>>,
    names: Vec<String>,
    results: Vec<Done>,
) -> Vec<RawColumn> {
    let ncol = columns.len();
    let rows = md.num_rows;
    let ngroups = md.row_groups.len();
    let mut masks: Vec<Vec<Option<Vec<bool>>>> = (0..ncol).map(|_| vec![None; ngroups]).collect();
    let mut finite = vec![true; ncol];
    for ((g, c), valid, fin) in results {
        masks[c][g] = valid;
        finite[c] &= fin;
    }
    columns
        .into_iter()
        .zip(names)
        .zip(masks)
        .zip(finite)
        .map(|(((values, name), groups), finite)| {
            let valid = groups.iter().any(Option::is_some).then(|| {
                let mut m = Vec::with_capacity(rows);
                for (g, rg) in groups.iter().zip(&md.row_groups) {
                    match g {
                        Some(v) => m.extend_from_slice(v),
                        None => m.resize(m.len() + rg.num_rows(), true),
                    }
                }
                m
            });
            RawColumn {
                name,
                values,
                valid,
                finite,
            }
        })
        .collect()
}

/// Buffers one worker reuses from chunk to chunk.
#[derive(Default)]
struct Scratch {
    chunk: Vec<u8>,
    page: Vec<u8>,
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

impl Scratch {
    /// Decompresses `data` into the page buffer: exactly `n` bytes or `None`.
    fn unzstd(&mut self, data: &[u8], n: usize) -> Option<&[u8]> {
        let d = match &mut self.zstd {
            Some(d) => d,
            None => self.zstd.insert(zstd::bulk::Decompressor::new().ok()?),
        };
        self.page.clear();
        self.page.reserve(n);
        let got = d.decompress_to_buffer(data, &mut self.page).ok()?;
        (got == n && self.page.len() == n).then_some(&self.page[..])
    }
}

/// Decodes the pages of one column chunk into `out` (its rows of the
/// column): the validity of those rows if any is null, and whether every
/// value is finite; `None` if the chunk is not of the kind handled or does
/// not add up.
fn decode_chunk(
    chunk: &[u8],
    zstd: bool,
    optional: bool,
    out: &mut [f64],
    scratch: &mut Scratch,
) -> Option<(Option<Vec<bool>>, bool)> {
    let mut p = 0usize;
    let mut row = 0usize;
    let mut valid: Option<Vec<bool>> = None;
    let mut finite = true;
    while p < chunk.len() {
        let (h, hlen) = page_header(&chunk[p..]).ok()?;
        let body_at = p + hlen;
        let comp = usize::try_from(h.int(3)?).ok()?;
        let unc = usize::try_from(h.int(2)?).ok()?;
        let body = chunk.get(body_at..body_at.checked_add(comp)?)?;
        p = body_at + comp;
        // No page of PLAIN doubles is larger than its values plus their
        // levels: a bigger claim is not sized into a buffer.
        if unc > out.len().saturating_sub(row).saturating_mul(9) + 1024 {
            return None;
        }
        let (n, defs, values): (usize, &[u8], &[u8]) = match h.int(1)? {
            // DATA_PAGE (v1): levels and values compressed together.
            0 => {
                let d = h.sub(5)?;
                let n = usize::try_from(d.int(1)?).ok()?;
                if d.int(2)? != 0 || (optional && d.int(3)? != 3) {
                    return None;
                }
                let page = if zstd {
                    scratch.unzstd(body, unc)?
                } else {
                    (unc == comp).then_some(body)?
                };
                if optional {
                    let dlen = u32::from_le_bytes(page.get(..4)?.try_into().ok()?) as usize;
                    let defs = page.get(4..4usize.checked_add(dlen)?)?;
                    let values = &page[4 + dlen..];
                    place_optional(n, defs, values, out, &mut row, &mut valid, &mut finite)?;
                    continue;
                }
                (n, &[][..], page)
            }
            // DATA_PAGE_V2: levels uncompressed, then the values.
            3 => {
                let d = h.sub(8)?;
                let n = usize::try_from(d.int(1)?).ok()?;
                let nulls = usize::try_from(d.int(2)?).ok()?;
                let dlen = usize::try_from(d.int(5)?).ok()?;
                if d.int(3)? != n as i64 || d.int(4)? != 0 || d.int(6)? != 0 {
                    return None;
                }
                if !optional && (dlen != 0 || nulls != 0) {
                    return None;
                }
                let defs = body.get(..dlen)?;
                let rest = &body[dlen..];
                let compressed = d.int(7).unwrap_or(1) == 1;
                let vlen = unc.checked_sub(dlen)?;
                let values = if zstd && compressed {
                    scratch.unzstd(rest, vlen)?
                } else {
                    (vlen == rest.len()).then_some(rest)?
                };
                if optional {
                    if place_optional(n, defs, values, out, &mut row, &mut valid, &mut finite)?
                        != nulls
                    {
                        return None;
                    }
                    continue;
                }
                (n, defs, values)
            }
            _ => return None,
        };
        debug_assert!(defs.is_empty());
        // A required column: every level defined, the values back to back.
        let dst = out.get_mut(row..row.checked_add(n)?)?;
        finite &= copy_values(values, dst)?;
        row += n;
    }
    (row == out.len()).then_some((valid, finite))
}

/// Places one page of an optional column: `n` definition levels (RLE /
/// bit-packed hybrid, bit width 1) and the PLAIN values of the defined
/// ones. Returns the number of nulls.
fn place_optional(
    n: usize,
    defs: &[u8],
    values: &[u8],
    out: &mut [f64],
    row: &mut usize,
    valid: &mut Option<Vec<bool>>,
    finite: &mut bool,
) -> Option<usize> {
    let dst = out.get_mut(*row..row.checked_add(n)?)?;
    let start = *row;
    // The common page: one run of n ones, every value present.
    let mut r = Levels { b: defs, p: 0 };
    let all_present = match r.next_run()? {
        Run::Rle { count, value: 1 } => count == n,
        _ => false,
    };
    if all_present {
        *finite &= copy_values(values, dst)?;
        if let Some(v) = valid {
            v.resize(start + n, true);
        }
        *row += n;
        return Some(0);
    }
    let mut r = Levels { b: defs, p: 0 };
    let mut levels = Vec::with_capacity(n);
    while levels.len() < n {
        match r.next_run()? {
            Run::Rle { count, value } => {
                if value > 1 {
                    return None;
                }
                let take = count.min(n - levels.len());
                levels.resize(levels.len() + take, value == 1);
            }
            Run::Packed { bytes } => {
                for b in bytes {
                    for bit in 0..8 {
                        if levels.len() < n {
                            levels.push(b >> bit & 1 == 1);
                        }
                    }
                }
            }
        }
    }
    let present = levels.iter().filter(|x| **x).count();
    if values.len() != present * 8 {
        return None;
    }
    let mut vals = values.chunks_exact(8);
    for (d, &ok) in dst.iter_mut().zip(&levels) {
        if ok {
            *d = f64::from_le_bytes(vals.next()?.try_into().ok()?);
            *finite &= d.is_finite();
        }
    }
    let v = valid.get_or_insert_with(|| vec![true; start]);
    v.resize(start, true);
    v.extend_from_slice(&levels);
    *row += n;
    Some(n - present)
}

/// PLAIN doubles (little-endian) into `dst`, exactly as many as it holds;
/// whether all are finite (checked while they are in cache).
fn copy_values(values: &[u8], dst: &mut [f64]) -> Option<bool> {
    if values.len() != dst.len() * 8 {
        return None;
    }
    let mut finite = true;
    for (d, s) in dst.iter_mut().zip(values.chunks_exact(8)) {
        let x = f64::from_le_bytes(s.try_into().ok()?);
        finite &= x.is_finite();
        *d = x;
    }
    Some(finite)
}

enum Run<'a> {
    Rle { count: usize, value: u8 },
    Packed { bytes: &'a [u8] },
}

/// The RLE / bit-packed hybrid runs of bit-width-1 levels.
struct Levels<'a> {
    b: &'a [u8],
    p: usize,
}

impl<'a> Levels<'a> {
    fn next_run(&mut self) -> Option<Run<'a>> {
        let mut h = 0u64;
        for shift in (0..64).step_by(7) {
            let b = *self.b.get(self.p)?;
            self.p += 1;
            h |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                break;
            }
            if shift >= 56 {
                return None;
            }
        }
        let count = usize::try_from(h >> 1).ok()?;
        if h & 1 == 0 {
            let value = *self.b.get(self.p)?;
            self.p += 1;
            Some(Run::Rle { count, value })
        } else {
            // `count` groups of 8 values, one byte each at bit width 1.
            let bytes = self.b.get(self.p..self.p.checked_add(count)?)?;
            self.p += count;
            Some(Run::Packed { bytes })
        }
    }
}

//! CSV: optional leading `# key: value` metadata lines, a header row of
//! signal names, one row per sample, `.` as the decimal point. An empty
//! field is a missing value.
//!
//! A file is read in blocks of whole lines by one thread per core, each
//! over its own part of the file and into its own columns, which are then
//! joined. Memory is the columns (1.5 × while they are joined on two
//! cores) plus a few blocks, never the file; every message still names the
//! line (and column) as a reading from the top would, the first bad line in
//! the file winning.

use std::collections::BTreeMap;
use std::io::Write;
use std::ops::Range;
use std::path::Path;

use crate::error::{IngestError, Warning, origin};
use crate::runlog::{RawColumn, RowLabel, RunLog};

/// Where the bytes come from: memory, or a file read in blocks.
#[derive(Clone, Copy)]
enum Src<'a> {
    Mem(&'a [u8]),
    #[cfg(unix)]
    File(&'a std::fs::File),
}

/// Bytes read at once from a file (a line longer than this grows the block).
const BLOCK: usize = 4 << 20;

impl Src<'_> {
    /// Copies `range` of the source into `buf` (replacing its contents).
    fn read_range(&self, range: Range<u64>, buf: &mut Vec<u8>) -> std::io::Result<()> {
        match self {
            Src::Mem(b) => {
                buf.clear();
                buf.extend_from_slice(&b[range.start as usize..range.end as usize]);
                Ok(())
            }
            #[cfg(unix)]
            Src::File(f) => {
                use std::os::unix::fs::FileExt;
                buf.clear();
                buf.resize((range.end - range.start) as usize, 0);
                f.read_exact_at(buf, range.start)
            }
        }
    }

    /// Calls `f` on consecutive blocks of whole lines that together are
    /// `range` (which starts at a line start and ends just after a newline);
    /// stops early when `f` returns false.
    fn blocks(&self, range: Range<u64>, mut f: impl FnMut(&[u8]) -> bool) -> std::io::Result<()> {
        match self {
            Src::Mem(b) => {
                f(&b[range.start as usize..range.end as usize]);
                Ok(())
            }
            #[cfg(unix)]
            Src::File(file) => {
                use std::os::unix::fs::FileExt;
                let mut buf = vec![0u8; BLOCK.min((range.end - range.start) as usize)];
                let mut have = 0usize;
                let mut off = range.start;
                while off < range.end || have > 0 {
                    if have == buf.len() {
                        buf.resize(buf.len().max(1) * 2, 0);
                    }
                    let n = ((range.end - off) as usize).min(buf.len() - have);
                    file.read_exact_at(&mut buf[have..have + n], off)?;
                    off += n as u64;
                    have += n;
                    let end = if off == range.end {
                        have
                    } else {
                        match buf[..have].iter().rposition(|&b| b == b'\n') {
                            Some(i) => i + 1,
                            None => continue,
                        }
                    };
                    if !f(&buf[..end]) {
                        return Ok(());
                    }
                    buf.copy_within(end..have, 0);
                    have -= end;
                }
                Ok(())
            }
        }
    }

    /// The first line start at or after `pos` (`pos` itself when `pos` is
    /// `floor`, the start of the data), or `end`.
    fn line_start(&self, pos: u64, floor: u64, end: u64) -> std::io::Result<u64> {
        if pos <= floor {
            return Ok(floor);
        }
        let mut buf = Vec::new();
        let mut at = pos - 1;
        while at < end {
            let to = (at + 64 * 1024).min(end);
            self.read_range(at..to, &mut buf)?;
            if let Some(i) = buf.iter().position(|&b| b == b'\n') {
                return Ok(at + i as u64 + 1);
            }
            at = to;
        }
        Ok(end)
    }

    /// Just after the last newline in `range`, or `range.start` if none.
    fn after_last_newline(&self, range: Range<u64>) -> std::io::Result<u64> {
        let mut buf = Vec::new();
        let mut to = range.end;
        while to > range.start {
            let from = to.saturating_sub(64 * 1024).max(range.start);
            self.read_range(from..to, &mut buf)?;
            if let Some(i) = buf.iter().rposition(|&b| b == b'\n') {
                return Ok(from + i as u64 + 1);
            }
            to = from;
        }
        Ok(range.start)
    }
}

/// Reads a CSV log file, in blocks (see the module docs).
pub fn read(path: &Path, axis: Option<&str>) -> Result<RunLog, IngestError> {
    #[cfg(unix)]
    {
        let f = std::fs::File::open(path).map_err(|e| IngestError::io(path, "read", e))?;
        let len = f
            .metadata()
            .map_err(|e| IngestError::io(path, "read", e))?
            .len();
        read_src(path, Src::File(&f), len, axis)
    }
    #[cfg(not(unix))]
    {
        let bytes = std::fs::read(path).map_err(|e| IngestError::io(path, "read", e))?;
        read_bytes(path, &bytes, axis)
    }
}

/// Reads a CSV log held in memory (`path` names it in messages).
pub fn read_bytes(path: &Path, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    read_src(path, Src::Mem(bytes), bytes.len() as u64, axis)
}

/// What precedes the data: metadata, warnings, the column names.
struct Head {
    meta: BTreeMap<String, String>,
    warnings: Vec<Warning>,
    header: Vec<String>,
    /// Line number of the header row.
    header_line: usize,
    /// Byte offset where the data rows start.
    data_start: usize,
}

/// Reads the metadata lines and the header row from the start of the file
/// (`bytes`, the whole file when `complete`). `Ok(None)`: the header row
/// does not end inside `bytes`; read more.
fn parse_head(file: &str, bytes: &[u8], complete: bool) -> Result<Option<Head>, IngestError> {
    let mut warnings = Vec::new();
    let mut meta = BTreeMap::new();
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let header = loop {
        if pos >= bytes.len() {
            if !complete {
                return Ok(None);
            }
            return Err(IngestError::Parse {
                file: file.into(),
                location: format!("line {}", line_no + 1),
                detail: "no header row (the file is empty or holds only metadata)".into(),
            });
        }
        // The next line, without its `\n` / `\r\n`.
        let rest = &bytes[pos..];
        let line = match memchr::memchr(b'\n', rest) {
            Some(i) => &rest[..i],
            None if !complete => return Ok(None),
            None => rest,
        };
        pos += (line.len() + 1).min(rest.len());
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        line_no += 1;
        let text = std::str::from_utf8(line).map_err(|e| IngestError::Parse {
            file: file.into(),
            location: format!("line {line_no}"),
            detail: format!("not UTF-8 at byte {} of the line", e.valid_up_to()),
        })?;
        let trimmed = text.trim();
        if trimmed.is_empty() {
            continue;
        }
        if let Some(m) = trimmed.strip_prefix('#') {
            match m.split_once(':') {
                Some((k, v)) if !k.trim().is_empty() => {
                    meta.insert(k.trim().to_string(), v.trim().to_string());
                }
                _ => warnings.push(Warning {
                    file: file.into(),
                    location: format!("line {line_no}"),
                    message: format!("comment `{trimmed}` is not `# key: value`; ignored"),
                }),
            }
            continue;
        }
        break text
            .split(',')
            .map(|h| h.trim().trim_matches('"').to_string())
            .collect::<Vec<_>>();
    };
    Ok(Some(Head {
        meta,
        warnings,
        header,
        header_line: line_no,
        data_start: pos,
    }))
}

fn read_src(
    path: &Path,
    src: Src<'_>,
    len: u64,
    axis: Option<&str>,
) -> Result<RunLog, IngestError> {
    let file = origin(path);
    let io = |e: std::io::Error| IngestError::io(path, "read", e);
    // The head: read more of the file until the header row ends in it.
    let mut prefix = Vec::new();
    let mut want = 64u64 << 10;
    let Head {
        meta,
        mut warnings,
        header,
        header_line,
        data_start,
    } = loop {
        let n = want.min(len);
        let head = match src {
            Src::Mem(b) => &b[..n as usize],
            #[cfg(unix)]
            Src::File(_) => {
                src.read_range(0..n, &mut prefix).map_err(io)?;
                &prefix[..]
            }
        };
        if let Some(h) = parse_head(&file, head, n == len)? {
            break h;
        }
        want *= 4;
    };
    drop(prefix);
    for (i, h) in header.iter().enumerate() {
        if h.is_empty() {
            return Err(IngestError::Parse {
                file,
                location: format!("line {header_line} field {}", i + 1),
                detail: "empty column name in the header".into(),
            });
        }
        if header[..i].contains(h) {
            return Err(IngestError::DuplicateColumn {
                file,
                column: h.clone(),
            });
        }
    }
    let ncol = header.len();
    let first_data_line = header_line + 1;
    // The terminated lines are parsed in parallel pieces; a last line
    // without newline is judged on its own below.
    let data_start = data_start as u64;
    let cut = src.after_last_newline(data_start..len).map_err(io)?;
    let mut tail = Vec::new();
    src.read_range(cut..len, &mut tail).map_err(io)?;
    let Rows {
        mut values,
        mut valid,
        mut finite,
        lines,
        line_count,
    } = match parse_rows(src, data_start..cut, ncol).map_err(io)? {
        Ok(rows) => rows,
        Err((line, stop)) => {
            let line_no = first_data_line + line;
            return Err(match stop {
                Stop::Fields(n) => IngestError::Parse {
                    file,
                    location: format!("line {line_no}"),
                    detail: format!("expected {ncol} fields, found {n}"),
                },
                Stop::NotNumber { col, text } => IngestError::Parse {
                    file,
                    location: format!("line {line_no} column `{}`", header[col]),
                    detail: format!("`{text}` is not a number"),
                },
            });
        }
    };
    let mut lines: Option<Vec<usize>> =
        lines.map(|l| l.into_iter().map(|i| i + first_data_line).collect());
    let mut rows = values.first().map_or(0, Vec::len);
    let mut line_no = header_line + line_count;
    if !tail.is_empty() {
        let line = tail.strip_suffix(b"\r").unwrap_or(&tail);
        line_no += 1;
        if line.iter().all(|b| b.is_ascii_whitespace()) {
            if lines.is_none() {
                lines = Some((0..rows).map(|r| r + first_data_line).collect());
            }
        } else {
            let nfields = line.iter().filter(|&&b| b == b',').count() + 1;
            if nfields != ncol || !parses(line) {
                warnings.push(Warning {
                    file: file.clone(),
                    location: format!("line {line_no}"),
                    message: format!(
                        "last line is incomplete ({nfields} of {ncol} fields, no newline): the file is truncated; dropped this line"
                    ),
                });
            } else {
                warnings.push(Warning {
                    file: file.clone(),
                    location: format!("line {line_no}"),
                    message: "last line has no newline: kept it, but if the file was cut here its last value may be cut short".into(),
                });
                if let Some(l) = lines.as_mut() {
                    l.push(line_no);
                }
                for (c, field) in line.split(|&b| b == b',').enumerate() {
                    let f = trim(field);
                    let v = number(f);
                    values[c].push(v.unwrap_or(0.0));
                    finite[c] &= v.is_none_or(f64::is_finite);
                    match (&mut valid[c], v.is_some()) {
                        (Some(m), ok) => m.push(ok),
                        (None, false) => {
                            let mut m = vec![true; rows];
                            m.push(false);
                            valid[c] = Some(m);
                        }
                        (None, true) => {}
                    }
                }
                rows += 1;
            }
        }
    }
    debug_assert!(values.iter().all(|v| v.len() == rows));
    let columns = header
        .into_iter()
        .zip(values)
        .zip(valid)
        .zip(finite)
        .map(|(((name, values), valid), finite)| RawColumn {
            name,
            values,
            valid,
            finite,
        })
        .collect();
    let axis = pick_axis(&file, &meta, axis)?;
    RunLog::from_raw(
        &file,
        axis,
        meta,
        columns,
        match lines {
            Some(l) => RowLabel::Lines(l),
            None => RowLabel::Line {
                first_line: first_data_line,
            },
        },
        warnings,
        None,
    )
}

/// The data rows of a CSV body (whole lines, each ending in `\n`).
struct Rows {
    /// One buffer per column, one value per row (0.0 where missing).
    values: Vec<Vec<f64>>,
    /// Per column, which rows hold a value (`None`: all of them).
    valid: Vec<Option<Vec<bool>>>,
    /// Per column, whether every value parsed is finite.
    finite: Vec<bool>,
    /// The line of each row (0 = the first data line), kept only when blank
    /// lines shifted them.
    lines: Option<Vec<usize>>,
    /// Lines read, blank ones included.
    line_count: usize,
}

/// Why a data line is refused.
#[derive(Debug, Clone)]
enum Stop {
    /// The line has this many fields, not the header's.
    Fields(usize),
    /// Field `col` is not a number.
    NotNumber { col: usize, text: String },
}

/// Below this many bytes a body is parsed on the calling thread.
const PARALLEL_BYTES: u64 = 1 << 20;

/// Runs `f` on each item, one scoped thread per item beyond the first
/// (which runs on the calling thread); results in item order.
fn on_threads<T: Send, R: Send>(items: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    let f = &f;
    std::thread::scope(|s| {
        let mut items = items.into_iter();
        let first = items.next();
        let handles: Vec<_> = items.map(|x| s.spawn(move || f(x))).collect();
        let mut out: Vec<R> = first.map(f).into_iter().collect();
        out.extend(
            handles
                .into_iter()
                .map(|h| h.join().expect("a CSV piece does not panic")),
        );
        out
    })
}

/// Parses the whole lines of `body` into columns, in one piece per core
/// (split at line boundaries), each piece into its own column buffers; the
/// first piece's buffers then take the others' rows. The first refused
/// line in file order wins, as a reading from the top would find it:
/// `Ok(Err((line index from the first data line, why)))`.
fn parse_rows(
    src: Src<'_>,
    body: Range<u64>,
    ncol: usize,
) -> std::io::Result<Result<Rows, (usize, Stop)>> {
    let size = body.end - body.start;
    let threads = if size < PARALLEL_BYTES {
        1
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get()) as u64
    };
    // Piece boundaries: line starts near each even split.
    let mut bounds = vec![body.start];
    for k in 1..threads {
        let at = body.start + size * k / threads;
        let last = *bounds.last().expect("non-empty");
        let next = src.line_start(at.max(last), body.start, body.end)?;
        if next > last && next < body.end {
            bounds.push(next);
        }
    }
    bounds.push(body.end);
    let pieces: Vec<Range<u64>> = bounds.windows(2).map(|w| w[0]..w[1]).collect();
    let rows_guess = (size / threads / (8 * ncol as u64).max(1)) as usize;
    let outs: Vec<Piece> = on_threads(pieces, |p| {
        let mut piece = Piece::new(ncol, rows_guess);
        src.blocks(p, |b| piece.parse(b)).map(|()| piece)
    })
    .into_iter()
    .collect::<std::io::Result<_>>()?;
    let mut line0 = 0usize;
    for o in &outs {
        if let Some((line, stop)) = &o.stop {
            return Ok(Err((line0 + line, stop.clone())));
        }
        line0 += o.lines;
    }
    let rows: usize = outs.iter().map(|o| o.rows).sum();
    let valid = (0..ncol)
        .map(|c| {
            outs.iter().any(|o| o.valid[c].is_some()).then(|| {
                let mut m = Vec::with_capacity(rows);
                for o in &outs {
                    match &o.valid[c] {
                        Some(v) => m.extend_from_slice(v),
                        None => m.resize(m.len() + o.rows, true),
                    }
                }
                m
            })
        })
        .collect();
    let lines = outs.iter().any(|o| !o.blank.is_empty()).then(|| {
        let mut l = Vec::with_capacity(rows);
        let mut line0 = 0usize;
        for o in &outs {
            let mut b = o.blank.iter().peekable();
            for i in 0..o.lines {
                if b.peek() == Some(&&i) {
                    b.next();
                } else {
                    l.push(line0 + i);
                }
            }
            line0 += o.lines;
        }
        l
    });
    // The first piece's columns take the other pieces' rows: one copy of
    // those, a column per thread.
    let mut outs = outs.into_iter();
    let first = outs.next().expect("one piece at least");
    let rest: Vec<Piece> = outs.collect();
    let mut cols: Vec<(Vec<f64>, Vec<&[f64]>)> = first
        .values
        .into_iter()
        .enumerate()
        .map(|(c, v)| (v, rest.iter().map(|o| o.values[c].as_slice()).collect()))
        .collect();
    if !rest.is_empty() {
        let per = cols.len().div_ceil(threads as usize);
        std::thread::scope(|s| {
            for group in cols.chunks_mut(per.max(1)) {
                s.spawn(move || {
                    for (v, more) in group {
                        v.reserve_exact(more.iter().map(|m| m.len()).sum());
                        for m in more.iter() {
                            v.extend_from_slice(m);
                        }
                    }
                });
            }
        });
    }
    let values = cols.into_iter().map(|(v, _)| v).collect();
    let finite = (0..ncol)
        .map(|c| first.finite[c] && rest.iter().all(|o| o.finite[c]))
        .collect();
    Ok(Ok(Rows {
        values,
        valid,
        finite,
        lines,
        line_count: line0,
    }))
}

/// What one piece of lines gave so far.
struct Piece {
    rows: usize,
    /// Lines read (up to and including a refused one).
    lines: usize,
    /// Indices (in this piece) of blank lines.
    blank: Vec<usize>,
    values: Vec<Vec<f64>>,
    valid: Vec<Option<Vec<bool>>>,
    /// Per column, whether every value so far is finite.
    finite: Vec<bool>,
    stop: Option<(usize, Stop)>,
}

impl Piece {
    fn new(ncol: usize, rows_guess: usize) -> Piece {
        Piece {
            rows: 0,
            lines: 0,
            blank: Vec::new(),
            values: (0..ncol).map(|_| Vec::with_capacity(rows_guess)).collect(),
            valid: (0..ncol).map(|_| None).collect(),
            finite: vec![true; ncol],
            stop: None,
        }
    }

    /// Parses whole lines (`data` ends with a newline); false once a line
    /// is refused.
    fn parse(&mut self, data: &[u8]) -> bool {
        let mut p = 0usize;
        while p < data.len() {
            let end = memchr::memchr(b'\n', &data[p..]).map_or(data.len(), |i| p + i);
            let line = &data[p..end];
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            p = end + 1;
            let index = self.lines;
            self.lines += 1;
            if line.first().is_none_or(u8::is_ascii_whitespace)
                && line.iter().all(u8::is_ascii_whitespace)
            {
                self.blank.push(index);
                continue;
            }
            if let Err(stop) = parse_line(
                line,
                self.rows,
                &mut self.values,
                &mut self.valid,
                &mut self.finite,
            ) {
                self.stop = Some((index, stop));
                return false;
            }
            self.rows += 1;
        }
        true
    }
}

/// One data line as row `row`, pushed onto `out` (one buffer per column);
/// the line's field count is judged before any of its numbers. On an error
/// some columns may hold a value of this row: the caller stops.
fn parse_line(
    line: &[u8],
    row: usize,
    out: &mut [Vec<f64>],
    valid: &mut [Option<Vec<bool>>],
    finite: &mut [bool],
) -> Result<(), Stop> {
    let ncol = out.len();
    let fields = || memchr::memchr_iter(b',', line).count() + 1;
    let mut start = 0usize;
    for c in 0..ncol {
        let rest = &line[start..];
        // The usual field: a number that fills it, parsed in one pass.
        if let Some(b'0'..=b'9' | b'-' | b'.') = rest.first()
            && let Ok((v, n)) = fast_float2::parse_partial::<f64, _>(rest)
            && matches!(rest.get(n), None | Some(b','))
        {
            if (n == rest.len()) != (c + 1 == ncol) {
                return Err(Stop::Fields(fields()));
            }
            out[c].push(v);
            finite[c] &= v.is_finite();
            if let Some(m) = &mut valid[c] {
                m.push(true);
            }
            start += n + 1;
            continue;
        }
        let end = memchr::memchr(b',', rest).map_or(line.len(), |i| start + i);
        let last = end == line.len();
        if last != (c + 1 == ncol) {
            return Err(Stop::Fields(fields()));
        }
        let f = trim(&line[start..end]);
        let v = if f.is_empty() {
            None
        } else {
            match number(f) {
                Some(v) => Some(v),
                None => {
                    let n = fields();
                    if n != ncol {
                        return Err(Stop::Fields(n));
                    }
                    return Err(Stop::NotNumber {
                        col: c,
                        text: String::from_utf8_lossy(f).into_owned(),
                    });
                }
            }
        };
        out[c].push(v.unwrap_or(0.0));
        finite[c] &= v.is_none_or(f64::is_finite);
        match v {
            Some(_) => {
                if let Some(m) = &mut valid[c] {
                    m.push(true);
                }
            }
            None => valid[c].get_or_insert_with(|| vec![true; row]).push(false),
        }
        start = end + 1;
    }
    Ok(())
}

/// A field as a number, parsed exactly as `str::parse::<f64>` does. The
/// plain decimal form (`-12.5e-3`) takes a faster parser with the same
/// correctly rounded result; anything else (`inf`, `NaN`, garbage) goes
/// to the standard library.
pub(crate) fn number(f: &[u8]) -> Option<f64> {
    if is_plain_decimal(f)
        && let Ok(v) = fast_float2::parse::<f64, _>(f)
    {
        return Some(v);
    }
    std::str::from_utf8(f).ok()?.parse::<f64>().ok()
}

/// `[+-]? (digits | digits . digits? | . digits) ([eE] [+-]? digits)?`:
/// the decimal grammar `str::parse::<f64>` accepts, without inf/nan.
fn is_plain_decimal(f: &[u8]) -> bool {
    let mut i = 0;
    if matches!(f.first(), Some(b'+' | b'-')) {
        i += 1;
    }
    let int = f[i..].iter().take_while(|b| b.is_ascii_digit()).count();
    i += int;
    let mut frac = 0;
    if f.get(i) == Some(&b'.') {
        i += 1;
        frac = f[i..].iter().take_while(|b| b.is_ascii_digit()).count();
        i += frac;
    }
    if int + frac == 0 {
        return false;
    }
    if matches!(f.get(i), Some(b'e' | b'E')) {
        i += 1;
        if matches!(f.get(i), Some(b'+' | b'-')) {
            i += 1;
        }
        let exp = f[i..].iter().take_while(|b| b.is_ascii_digit()).count();
        if exp == 0 {
            return false;
        }
        i += exp;
    }
    i == f.len()
}

/// Whether every field of a line parses (used only for a last line without
/// newline, to tell a truncated number from a complete one).
fn parses(line: &[u8]) -> bool {
    line.split(|&b| b == b',').all(|f| {
        let f = trim(f);
        f.is_empty() || number(f).is_some()
    })
}

fn trim(f: &[u8]) -> &[u8] {
    let s = f
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(f.len());
    let e = f
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(s, |e| e + 1);
    &f[s..e.max(s)]
}

/// The axis of a one-axis file: its `axis` metadata, else the one asked
/// for, else `unnamed`. Asking for another axis than the file's is an error.
pub(crate) fn pick_axis(
    file: &str,
    meta: &BTreeMap<String, String>,
    wanted: Option<&str>,
) -> Result<String, IngestError> {
    match (meta.get("axis"), wanted) {
        (Some(have), Some(want)) if have != want => Err(IngestError::AxisNotFound {
            file: file.into(),
            axis: want.into(),
            found: have.clone(),
        }),
        (Some(have), _) => Ok(have.clone()),
        (None, Some(want)) => Ok(want.into()),
        (None, None) => Ok("unnamed".into()),
    }
}

/// Writes one axis as CSV: metadata lines (sorted by key, `axis` included),
/// header, rows; floats in shortest round-trip form, missing values empty.
pub fn write(path: &Path, log: &RunLog) -> Result<(), IngestError> {
    let file = origin(path);
    let mut meta = log.meta.clone();
    meta.insert("axis".into(), log.axis.clone());
    for (k, v) in &meta {
        if k.contains([':', '\n', '\r']) || v.contains(['\n', '\r']) || k.trim() != k {
            return Err(IngestError::Unwritable {
                file,
                detail: format!(
                    "metadata `{k}` cannot be a `# key: value` line (no `:` or newline in keys, no newline in values)"
                ),
            });
        }
    }
    let names = log.signals();
    for n in &names {
        if n.contains([',', '"', '\n', '\r']) || n.trim() != n {
            return Err(IngestError::Unwritable {
                file,
                detail: format!("column name `{n}` cannot be a CSV header field"),
            });
        }
    }
    let cols: Vec<Vec<Option<f64>>> = names
        .iter()
        .map(|n| log.column_with_gaps(n).unwrap_or_default())
        .collect();
    let f = std::fs::File::create(path).map_err(|e| IngestError::io(path, "create", e))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
    let mut out = Vec::with_capacity(1 << 16);
    for (k, v) in &meta {
        out.extend_from_slice(format!("# {k}: {v}\n").as_bytes());
    }
    out.extend_from_slice(names.join(",").as_bytes());
    out.push(b'\n');
    let mut buf = ryu::Buffer::new();
    for r in 0..log.len() {
        for (c, col) in cols.iter().enumerate() {
            if c > 0 {
                out.push(b',');
            }
            if let Some(v) = col[r] {
                out.extend_from_slice(buf.format_finite(v).as_bytes());
            }
        }
        out.push(b'\n');
        if out.len() > (1 << 16) - 512 {
            w.write_all(&out)
                .map_err(|e| IngestError::io(path, "write", e))?;
            out.clear();
        }
    }
    w.write_all(&out)
        .and_then(|_| w.flush())
        .map_err(|e| IngestError::io(path, "write", e))
}

#[cfg(test)]
mod tests {
    use super::{Stop, number, parse_line};

    /// The fast path parses exactly as `str::parse::<f64>`: same values
    /// (bit for bit) and the same refusals, on plain decimals of every
    /// length and on everything the standard parser also takes or refuses.
    #[test]
    fn inv_number_is_str_parse() {
        let mut cases: Vec<String> = [
            "0",
            "-0",
            "+1",
            "1.",
            ".5",
            "-.5e-3",
            "1e308",
            "1e309",
            "-1e-400",
            "4.9e-324",
            "2.2250738585072011e-308",
            "9007199254740993",
            "0.1",
            "123456789012345678901234567890",
            "1.7976931348623157e308",
            "1E5",
            "1e+5",
            "1e",
            "e5",
            ".",
            "-",
            "+",
            "1.2.3",
            "1e5.5",
            "inf",
            "-inf",
            "+infinity",
            "NaN",
            "nan",
            "0x10",
            "1_0",
            " 1",
            "1 ",
            "١",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        // Shortest round-trip forms and long digit strings of random doubles.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            if v.is_finite() {
                cases.push(format!("{v}"));
                cases.push(format!("{v:e}"));
                cases.push(format!("{:.25e}", v));
            }
            let small = (x % 2_000_000) as f64 / 997.0 - 1000.0;
            cases.push(format!("{small}"));
            cases.push(format!("{small:.30}"));
        }
        for c in &cases {
            let want = c.parse::<f64>().ok();
            let got = number(c.as_bytes());
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "`{c}`: fast {got:?}, std {want:?}"
            );
            // The same field inside a line, first and last: the one-pass
            // path of `parse_line` agrees (fields are trimmed first).
            let field = c.trim_matches(|ch: char| ch.is_ascii_whitespace());
            let want = field.parse::<f64>().ok();
            for (k, line) in [(0, format!("{c},7")), (1, format!("7,{c}"))] {
                let mut out = vec![Vec::new(), Vec::new()];
                let mut valid = vec![None, None];
                let got = parse_line(line.as_bytes(), 0, &mut out, &mut valid, &mut [true; 2]);
                match want {
                    Some(w) => {
                        assert!(got.is_ok(), "`{line}`: {got:?}");
                        assert_eq!(out[k][0].to_bits(), w.to_bits(), "`{line}`");
                    }
                    None => assert!(
                        matches!(got, Err(Stop::NotNumber { col, .. }) if col == k),
                        "`{line}`: {got:?}"
                    ),
                }
            }
        }
    }
}

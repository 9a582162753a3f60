//! CSV: optional leading `# key: value` metadata lines, a header row of
//! signal names, one row per sample, `.` as the decimal point. An empty
//! field is a missing value.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use crate::error::{IngestError, Warning, origin};
use crate::runlog::{RawColumn, RowLabel, RunLog};

/// Reads a CSV log held in memory (`path` names it in messages).
pub fn read_bytes(path: &Path, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    let file = origin(path);
    let mut warnings = Vec::new();
    let mut meta = BTreeMap::new();
    let mut pos = 0usize;
    let mut line_no = 0usize;
    // Splits off the next line (without its `\n` / `\r\n`); the flag tells
    // whether it was terminated by a newline.
    let next_line = |pos: &mut usize| -> Option<(&[u8], bool)> {
        if *pos >= bytes.len() {
            return None;
        }
        let rest = &bytes[*pos..];
        let (line, terminated) = match memchr(rest) {
            Some(i) => (&rest[..i], true),
            None => (rest, false),
        };
        *pos += line.len() + usize::from(terminated);
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        Some((line, terminated))
    };
    let header = loop {
        let Some((line, _)) = next_line(&mut pos) else {
            return Err(IngestError::Parse {
                file,
                location: format!("line {}", line_no + 1),
                detail: "no header row (the file is empty or holds only metadata)".into(),
            });
        };
        line_no += 1;
        let text = std::str::from_utf8(line).map_err(|e| IngestError::Parse {
            file: file.clone(),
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
                    file: file.clone(),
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
    let header_line = line_no;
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
    let data = &bytes[pos..];
    let cut = data.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let (body, tail) = data.split_at(cut);
    let Rows {
        mut values,
        mut valid,
        lines,
        line_count,
    } = match parse_rows(body, ncol) {
        Ok(rows) => rows,
        Err((line, stop)) => {
            let line_no = first_data_line + line;
            return Err(IngestError::Parse {
                file,
                location: match &stop {
                    Stop::Fields(_) => format!("line {line_no}"),
                    Stop::NotNumber { col, .. } => {
                        format!("line {line_no} column `{}`", header[*col])
                    }
                },
                detail: match stop {
                    Stop::Fields(n) => format!("expected {ncol} fields, found {n}"),
                    Stop::NotNumber { text, .. } => format!("`{text}` is not a number"),
                },
            });
        }
    };
    let mut lines: Option<Vec<usize>> =
        lines.map(|l| l.into_iter().map(|i| i + first_data_line).collect());
    let mut rows = values.first().map_or(0, Vec::len);
    let mut line_no = header_line + line_count;
    if !tail.is_empty() {
        let line = tail.strip_suffix(b"\r").unwrap_or(tail);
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
        .map(|((name, values), valid)| RawColumn {
            name,
            values,
            valid,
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
    /// The line of each row (0 = the first data line), kept only when blank
    /// lines shifted them.
    lines: Option<Vec<usize>>,
    /// Lines read, blank ones included.
    line_count: usize,
}

/// Why a data line is refused.
#[derive(Debug)]
enum Stop {
    /// The line has this many fields, not the header's.
    Fields(usize),
    /// Field `col` is not a number.
    NotNumber { col: usize, text: String },
}

/// Below this many bytes a body is parsed on the calling thread.
const PARALLEL_BYTES: usize = 1 << 20;

/// Parses whole lines into columns, in one piece per core (split at line
/// boundaries). The first refused line in file order wins, as a sequential
/// parse would find it: `Err((line index from the first data line, why))`.
fn parse_rows(body: &[u8], ncol: usize) -> Result<Rows, (usize, Stop)> {
    let threads = if body.len() < PARALLEL_BYTES {
        1
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    };
    // Piece boundaries: just after a newline near each even split.
    let mut bounds = vec![0usize];
    for k in 1..threads {
        let at = body.len() * k / threads;
        let last = *bounds.last().expect("non-empty");
        let next = body[at.max(last)..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(body.len(), |i| at.max(last) + i + 1);
        if next > last && next < body.len() {
            bounds.push(next);
        }
    }
    bounds.push(body.len());
    let pieces: Vec<&[u8]> = bounds.windows(2).map(|w| &body[w[0]..w[1]]).collect();
    // Each piece gets room for every row it can hold: no more than its lines,
    // and no more than bytes / ncol (a sound row has ncol - 1 commas and a
    // newline), so a long header over short lines cannot make it allocate
    // beyond eight times the file.
    let room: Vec<usize> = std::thread::scope(|s| {
        let counts: Vec<_> = pieces
            .iter()
            .map(|p| s.spawn(move || count_newlines(p).min(p.len() / ncol)))
            .collect();
        counts
            .into_iter()
            .map(|h| h.join().expect("counting does not panic"))
            .collect()
    });
    let total: usize = room.iter().sum();
    let mut values: Vec<Vec<f64>> = (0..ncol).map(|_| vec![0.0; total]).collect();
    // Per piece, per column: its share of each column buffer.
    let mut shares: Vec<Vec<&mut [f64]>> = (0..pieces.len()).map(|_| Vec::new()).collect();
    for col in values.iter_mut() {
        let mut rest: &mut [f64] = col;
        for (k, &r) in room.iter().enumerate() {
            let (mine, more) = rest.split_at_mut(r);
            shares[k].push(mine);
            rest = more;
        }
    }
    let outs: Vec<Piece> = std::thread::scope(|s| {
        let handles: Vec<_> = pieces
            .iter()
            .zip(shares)
            .map(|(p, mut out)| s.spawn(move || parse_piece(p, &mut out)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("parsing does not panic"))
            .collect()
    });
    let mut line0 = 0usize;
    for o in &outs {
        if let Some((line, stop)) = &o.stop {
            let stop = match stop {
                Stop::Fields(n) => Stop::Fields(*n),
                Stop::NotNumber { col, text } => Stop::NotNumber {
                    col: *col,
                    text: text.clone(),
                },
            };
            return Err((line0 + line, stop));
        }
        line0 += o.lines;
    }
    let rows: usize = outs.iter().map(|o| o.rows).sum();
    // Rows sit at the start of each piece's room; close the holes that blank
    // lines left (never for a file without blank lines).
    if rows != total {
        for col in values.iter_mut() {
            let mut to = 0usize;
            let mut from = 0usize;
            for (o, &r) in outs.iter().zip(&room) {
                col.copy_within(from..from + o.rows, to);
                to += o.rows;
                from += r;
            }
            col.truncate(rows);
            col.shrink_to_fit();
        }
    }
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
    Ok(Rows {
        values,
        valid,
        lines,
        line_count: line0,
    })
}

fn count_newlines(b: &[u8]) -> usize {
    // Summed in blocks so that the compiler vectorises the compare.
    b.chunks(4096)
        .map(|c| c.iter().filter(|&&x| x == b'\n').count())
        .sum()
}

/// What one piece of lines gave.
struct Piece {
    rows: usize,
    /// Lines read (up to and including a refused one).
    lines: usize,
    /// Indices (in this piece) of blank lines.
    blank: Vec<usize>,
    valid: Vec<Option<Vec<bool>>>,
    stop: Option<(usize, Stop)>,
}

/// Parses the whole lines of `data` into `out` (one slice per column, room
/// for every row), stopping at the first refused line.
fn parse_piece(data: &[u8], out: &mut [&mut [f64]]) -> Piece {
    let ncol = out.len();
    let mut piece = Piece {
        rows: 0,
        lines: 0,
        blank: Vec::new(),
        valid: (0..ncol).map(|_| None).collect(),
        stop: None,
    };
    let mut p = 0usize;
    while p < data.len() {
        let end = data[p..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(data.len(), |i| p + i);
        let line = &data[p..end];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        p = end + 1;
        let index = piece.lines;
        piece.lines += 1;
        if line.iter().all(|b| b.is_ascii_whitespace()) {
            piece.blank.push(index);
            continue;
        }
        if let Err(stop) = parse_line(line, piece.rows, out, &mut piece.valid) {
            piece.stop = Some((index, stop));
            return piece;
        }
        piece.rows += 1;
    }
    piece
}

/// One data line into row `row` of `out`; the line's field count is
/// checked before any of its numbers is judged.
fn parse_line(
    line: &[u8],
    row: usize,
    out: &mut [&mut [f64]],
    valid: &mut [Option<Vec<bool>>],
) -> Result<(), Stop> {
    let ncol = out.len();
    let fields = || line.iter().filter(|&&b| b == b',').count() + 1;
    let mut start = 0usize;
    for c in 0..ncol {
        let end = line[start..]
            .iter()
            .position(|&b| b == b',')
            .map_or(line.len(), |i| start + i);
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
        match v {
            Some(v) => {
                out[c][row] = v;
                if let Some(m) = &mut valid[c] {
                    m.push(true);
                }
            }
            // The buffer already holds 0.0 there.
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
fn number(f: &[u8]) -> Option<f64> {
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

fn memchr(s: &[u8]) -> Option<usize> {
    s.iter().position(|&b| b == b'\n')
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
    use super::number;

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
        }
    }
}

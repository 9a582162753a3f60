//! The terminated data lines, parsed in one piece per core and joined into columns.

use std::ops::Range;

use super::line::{Stop, parse_line};
use super::source::Src;

/// The data rows of a CSV body (whole lines, each ending in `\n`).
pub(super) struct Rows {
    /// One buffer per column, one value per row (0.0 where missing).
    pub(super) values: Vec<Vec<f64>>,
    /// Per column, which rows hold a value (`None`: all of them).
    pub(super) valid: Vec<Option<Vec<bool>>>,
    /// Per column, whether every value parsed is finite.
    pub(super) finite: Vec<bool>,
    /// The line of each row (0 = the first data line), kept only when blank
    /// lines shifted them.
    pub(super) lines: Option<Vec<usize>>,
    /// Lines read, blank ones included.
    pub(super) line_count: usize,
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
pub(super) fn parse_rows(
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
    let pieces = split_at_lines(src, &body, threads)?;
    let rows_guess = (size / threads / (8 * ncol as u64).max(1)) as usize;
    let outs: Vec<Piece> = on_threads(pieces, |p| {
        let mut piece = Piece::new(ncol, rows_guess);
        src.blocks(p, |b| piece.parse(b)).map(|()| piece)
    })
    .into_iter()
    .collect::<std::io::Result<_>>()?;
    if let Some(refused) = first_refusal(&outs) {
        return Ok(Err(refused));
    }
    let line_count = outs.iter().map(|o| o.lines).sum();
    let rows: usize = outs.iter().map(|o| o.rows).sum();
    let valid = join_valid(&outs, ncol, rows);
    let lines = join_lines(&outs, rows);
    let (values, finite) = join_values(outs, ncol, threads);
    Ok(Ok(Rows {
        values,
        valid,
        finite,
        lines,
        line_count,
    }))
}

/// `body` cut into up to `threads` pieces, each starting at the first line
/// start near its even split.
fn split_at_lines(
    src: Src<'_>,
    body: &Range<u64>,
    threads: u64,
) -> std::io::Result<Vec<Range<u64>>> {
    let size = body.end - body.start;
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
    Ok(bounds.windows(2).map(|w| w[0]..w[1]).collect())
}

/// The first refused line in file order: its index from the first data
/// line, and why.
fn first_refusal(outs: &[Piece]) -> Option<(usize, Stop)> {
    let mut line0 = 0usize;
    for o in outs {
        if let Some((line, stop)) = &o.stop {
            return Some((line0 + line, stop.clone()));
        }
        line0 += o.lines;
    }
    None
}

/// Per column, the pieces' validity masks end to end (`None` while every
/// piece has all its values).
fn join_valid(outs: &[Piece], ncol: usize, rows: usize) -> Vec<Option<Vec<bool>>> {
    (0..ncol)
        .map(|c| {
            outs.iter().any(|o| o.valid[c].is_some()).then(|| {
                let mut m = Vec::with_capacity(rows);
                for o in outs {
                    match &o.valid[c] {
                        Some(v) => m.extend_from_slice(v),
                        None => m.resize(m.len() + o.rows, true),
                    }
                }
                m
            })
        })
        .collect()
}

/// The line index of each row, when some piece had blank lines.
fn join_lines(outs: &[Piece], rows: usize) -> Option<Vec<usize>> {
    outs.iter().any(|o| !o.blank.is_empty()).then(|| {
        let mut l = Vec::with_capacity(rows);
        let mut line0 = 0usize;
        for o in outs {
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
    })
}

/// The columns and their finiteness: the first piece's columns take the
/// other pieces' rows, one copy of those, a column per thread.
fn join_values(outs: Vec<Piece>, ncol: usize, threads: u64) -> (Vec<Vec<f64>>, Vec<bool>) {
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
    (values, finite)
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

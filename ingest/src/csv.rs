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
//!
//! Laid out by concern: `source` reads the bytes, `head` the metadata and
//! header, `rows` the terminated data lines in parallel (each by `line`),
//! `last_line` a last line without newline, `write` the writer.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::{IngestError, origin};
use crate::runlog::{RawColumn, RowLabel, RunLog};

mod head;
mod last_line;
mod line;
mod rows;
mod source;
mod write;

use head::{Head, read_head};
use last_line::take_last_line;
use line::Stop;
pub(crate) use line::number;
use rows::{Rows, parse_rows};
use source::Src;
pub use write::write;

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

fn read_src(
    path: &Path,
    src: Src<'_>,
    len: u64,
    axis: Option<&str>,
) -> Result<RunLog, IngestError> {
    let file = origin(path);
    let io = |e: std::io::Error| IngestError::io(path, "read", e);
    let Head {
        meta,
        mut warnings,
        header,
        header_line,
        data_start,
    } = read_head(path, &file, src, len)?;
    let first_data_line = header_line + 1;
    // The terminated lines are parsed in parallel pieces; a last line
    // without newline is judged on its own below.
    let data_start = data_start as u64;
    let cut = src.after_last_newline(data_start..len).map_err(io)?;
    let mut tail = Vec::new();
    src.read_range(cut..len, &mut tail).map_err(io)?;
    let mut rows = match parse_rows(src, data_start..cut, header.len()).map_err(io)? {
        Ok(rows) => rows,
        Err((line, stop)) => return Err(refusal(file, &header, first_data_line + line, stop)),
    };
    rows.lines = rows
        .lines
        .take()
        .map(|l| l.into_iter().map(|i| i + first_data_line).collect());
    if !tail.is_empty() {
        let line_no = header_line + rows.line_count + 1;
        take_last_line(
            &mut rows,
            &tail,
            line_no,
            first_data_line,
            &file,
            &mut warnings,
        );
    }
    let row_label = match rows.lines.take() {
        Some(l) => RowLabel::Lines(l),
        None => RowLabel::Line {
            first_line: first_data_line,
        },
    };
    let columns = columns(header, rows);
    let axis = pick_axis(&file, &meta, axis)?;
    RunLog::from_raw(&file, axis, meta, columns, row_label, warnings, None)
}

/// The error for data line `line_no`, refused for `stop`.
fn refusal(file: String, header: &[String], line_no: usize, stop: Stop) -> IngestError {
    let ncol = header.len();
    match stop {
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
    }
}

/// The header's names with their parsed columns.
fn columns(header: Vec<String>, rows: Rows) -> Vec<RawColumn> {
    let Rows {
        values,
        valid,
        finite,
        ..
    } = rows;
    debug_assert!({
        let n = values.first().map_or(0, Vec::len);
        values.iter().all(|v| v.len() == n)
    });
    header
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
        .collect()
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

//! A last line without newline: kept when it is whole, dropped as truncated otherwise.

use super::line::{number, parses, trim};
use super::rows::Rows;
use crate::error::Warning;

/// Judges `tail`, the bytes after the last newline, as line `line_no`:
/// blank, it only fixes the rows' line labels; whole, it becomes the last
/// row; cut short, it is dropped. `rows.lines` holds line numbers here
/// (from `first_data_line`).
pub(super) fn take_last_line(
    rows: &mut Rows,
    tail: &[u8],
    line_no: usize,
    first_data_line: usize,
    file: &str,
    warnings: &mut Vec<Warning>,
) {
    let n_rows = rows.values.first().map_or(0, Vec::len);
    let ncol = rows.values.len();
    let line = tail.strip_suffix(b"\r").unwrap_or(tail);
    if line.iter().all(|b| b.is_ascii_whitespace()) {
        if rows.lines.is_none() {
            rows.lines = Some((0..n_rows).map(|r| r + first_data_line).collect());
        }
        return;
    }
    let nfields = line.iter().filter(|&&b| b == b',').count() + 1;
    if nfields != ncol || !parses(line) {
        warnings.push(Warning {
            file: file.into(),
            location: format!("line {line_no}"),
            message: format!(
                "last line is incomplete ({nfields} of {ncol} fields, no newline): the file is truncated; dropped this line"
            ),
        });
        return;
    }
    warnings.push(Warning {
        file: file.into(),
        location: format!("line {line_no}"),
        message: "last line has no newline: kept it, but if the file was cut here its last value may be cut short".into(),
    });
    if let Some(l) = rows.lines.as_mut() {
        l.push(line_no);
    }
    for (c, field) in line.split(|&b| b == b',').enumerate() {
        let f = trim(field);
        let v = number(f);
        rows.values[c].push(v.unwrap_or(0.0));
        rows.finite[c] &= v.is_none_or(f64::is_finite);
        match (&mut rows.valid[c], v.is_some()) {
            (Some(m), ok) => m.push(ok),
            (None, false) => {
                let mut m = vec![true; n_rows];
                m.push(false);
                rows.valid[c] = Some(m);
            }
            (None, true) => {}
        }
    }
}

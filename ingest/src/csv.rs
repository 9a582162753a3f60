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
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); ncol];
    let mut valid: Vec<Vec<bool>> = vec![Vec::new(); ncol];
    let mut any_missing = vec![false; ncol];
    let first_data_line = header_line + 1;
    let mut rows = 0usize;
    // Line number of each row, kept only once a blank line has shifted them.
    let mut lines: Option<Vec<usize>> = None;
    while let Some((line, terminated)) = next_line(&mut pos) {
        line_no += 1;
        if line.iter().all(|b| b.is_ascii_whitespace()) {
            if lines.is_none() {
                lines = Some((0..rows).map(|r| r + first_data_line).collect());
            }
            continue;
        }
        if let Some(l) = lines.as_mut() {
            l.push(line_no);
        }
        let nfields = line.iter().filter(|&&b| b == b',').count() + 1;
        if nfields != ncol || (!terminated && !parses(line)) {
            if !terminated {
                warnings.push(Warning {
                    file: file.clone(),
                    location: format!("line {line_no}"),
                    message: format!(
                        "last line is incomplete ({nfields} of {ncol} fields, no newline): the file is truncated; dropped this line"
                    ),
                });
                break;
            }
            return Err(IngestError::Parse {
                file,
                location: format!("line {line_no}"),
                detail: format!("expected {ncol} fields, found {nfields}"),
            });
        }
        if !terminated {
            warnings.push(Warning {
                file: file.clone(),
                location: format!("line {line_no}"),
                message: "last line has no newline: kept it, but if the file was cut here its last value may be cut short".into(),
            });
        }
        for (c, field) in line.split(|&b| b == b',').enumerate() {
            let f = trim(field);
            if f.is_empty() {
                values[c].push(0.0);
                valid[c].push(false);
                any_missing[c] = true;
                continue;
            }
            let v = std::str::from_utf8(f)
                .ok()
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| IngestError::Parse {
                    file: file.clone(),
                    location: format!("line {line_no} column `{}`", header[c]),
                    detail: format!("`{}` is not a number", String::from_utf8_lossy(f)),
                })?;
            values[c].push(v);
            valid[c].push(true);
        }
        rows += 1;
    }
    let columns = header
        .into_iter()
        .zip(values)
        .zip(valid)
        .zip(any_missing)
        .map(|(((name, values), valid), missing)| RawColumn {
            name,
            values,
            valid: missing.then_some(valid),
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

/// Whether every field of a line parses (used only for a last line without
/// newline, to tell a truncated number from a complete one).
fn parses(line: &[u8]) -> bool {
    line.split(|&b| b == b',').all(|f| {
        let f = trim(f);
        f.is_empty()
            || std::str::from_utf8(f)
                .ok()
                .and_then(|s| s.parse::<f64>().ok())
                .is_some()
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

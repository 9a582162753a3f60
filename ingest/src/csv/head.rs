//! The metadata lines and the header row that precede the data.

use std::collections::BTreeMap;
use std::path::Path;

use super::source::Src;
use crate::error::{IngestError, Warning};

/// What precedes the data: metadata, warnings, the column names.
pub(super) struct Head {
    pub(super) meta: BTreeMap<String, String>,
    pub(super) warnings: Vec<Warning>,
    pub(super) header: Vec<String>,
    /// Line number of the header row.
    pub(super) header_line: usize,
    /// Byte offset where the data rows start.
    pub(super) data_start: usize,
}

/// The head of a file of `len` bytes, its header's names checked: read
/// more of the file until the header row ends in it.
pub(super) fn read_head(
    path: &Path,
    file: &str,
    src: Src<'_>,
    len: u64,
) -> Result<Head, IngestError> {
    let mut prefix = Vec::new();
    let mut want = 64u64 << 10;
    let head = loop {
        let n = want.min(len);
        let head = match src {
            Src::Mem(b) => &b[..n as usize],
            #[cfg(unix)]
            Src::File(_) => {
                src.read_range(0..n, &mut prefix)
                    .map_err(|e| IngestError::io(path, "read", e))?;
                &prefix[..]
            }
        };
        if let Some(h) = parse_head(file, head, n == len)? {
            break h;
        }
        want *= 4;
    };
    drop(prefix);
    check_names(file, &head.header, head.header_line)?;
    Ok(head)
}

/// Every column needs a name, and its own.
fn check_names(file: &str, header: &[String], header_line: usize) -> Result<(), IngestError> {
    for (i, h) in header.iter().enumerate() {
        if h.is_empty() {
            return Err(IngestError::Parse {
                file: file.into(),
                location: format!("line {header_line} field {}", i + 1),
                detail: "empty column name in the header".into(),
            });
        }
        if header[..i].contains(h) {
            return Err(IngestError::DuplicateColumn {
                file: file.into(),
                column: h.clone(),
            });
        }
    }
    Ok(())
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

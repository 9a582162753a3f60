//! Writing one axis as CSV.

use std::io::Write;
use std::path::Path;

use crate::error::{IngestError, origin};
use crate::runlog::RunLog;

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

//! Parquet: one float64 column per signal, run metadata in the file's
//! key-value metadata under the log-format keys. Numeric columns of other
//! types are cast to f64; non-numeric columns are dropped with a warning.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use polars::prelude::*;

use crate::csv::pick_axis;
use crate::error::{IngestError, Warning, origin};
use crate::runlog::{RawColumn, RowLabel, RunLog};

const MAGIC: &[u8; 4] = b"PAR1";

/// Reads a Parquet log held in memory (`path` names it in messages).
pub fn read_bytes(path: &Path, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    let file = origin(path);
    if bytes.len() < 4 || &bytes[..4] != MAGIC {
        return Err(IngestError::BadMagic {
            file,
            offset: 0,
            expected: "PAR1",
            found: format!("{:02x?}", &bytes[..bytes.len().min(4)]),
        });
    }
    if bytes.len() < 12 || &bytes[bytes.len() - 4..] != MAGIC {
        return Err(IngestError::Truncated {
            file,
            offset: bytes.len() as u64,
            detail: "no `PAR1` footer magic at the end: the file is cut short (Parquet keeps its schema in the footer, so no row can be recovered)".into(),
        });
    }
    let footer_len = u32::from_le_bytes(
        bytes[bytes.len() - 8..bytes.len() - 4]
            .try_into()
            .expect("4 bytes"),
    ) as u64;
    if footer_len + 12 > bytes.len() as u64 {
        return Err(IngestError::Truncated {
            file,
            offset: bytes.len() as u64 - 8,
            detail: format!(
                "footer claims {footer_len} bytes but the file has {}",
                bytes.len()
            ),
        });
    }
    let pq_err = |e: PolarsError| IngestError::Parquet {
        file: file.clone(),
        detail: e.to_string(),
    };
    // polars is robust on malformed input in practice; the unwind guard
    // turns a panic deep in a decoder into an error instead of a crash.
    let result =
        std::panic::catch_unwind(|| -> PolarsResult<(DataFrame, Vec<(String, String)>)> {
            let mut reader = ParquetReader::new(Cursor::new(bytes));
            if let Some(why) = implausible(reader.get_metadata()?, bytes) {
                return Err(PolarsError::ComputeError(why.into()));
            }
            let kv = reader
                .get_metadata()?
                .key_value_metadata()
                .as_ref()
                .map(|kv| {
                    kv.iter()
                        .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                        .collect()
                })
                .unwrap_or_default();
            Ok((reader.finish()?, kv))
        });
    let (df, kv) = match result {
        Ok(r) => r.map_err(pq_err)?,
        Err(_) => {
            return Err(IngestError::Parquet {
                file,
                detail: "the Parquet decoder failed on malformed data".into(),
            });
        }
    };
    let mut meta = BTreeMap::new();
    let mut warnings = Vec::new();
    for (k, v) in kv {
        // Arrow's own schema blob is an implementation detail, not run metadata.
        if k == "ARROW:schema" {
            continue;
        }
        meta.insert(k, v);
    }
    let mut kept = Vec::with_capacity(df.width());
    for col in df.columns() {
        let name = col.name().to_string();
        if !col.dtype().is_primitive_numeric() && !col.dtype().is_bool() {
            warnings.push(Warning {
                file: file.clone(),
                location: format!("column {name}"),
                message: format!(
                    "type {} is not numeric: dropped this column ({} rows)",
                    col.dtype(),
                    col.len()
                ),
            });
            continue;
        }
        kept.push(col);
    }
    // Each column to one contiguous f64 buffer (polars holds one array per
    // row group): the columns spread over the cores.
    let columns = per_column_parallel(&kept, |col| to_raw(col).map_err(pq_err))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    let axis = pick_axis(&file, &meta, axis)?;
    RunLog::from_raw(&file, axis, meta, columns, RowLabel::Row, warnings, None)
}

/// One numeric column as f64 values plus a validity mask (`None`: no nulls),
/// copied once out of polars' per-row-group arrays.
fn to_raw(col: &Column) -> PolarsResult<RawColumn> {
    let cast = col.cast(&DataType::Float64)?;
    let ca = cast.as_materialized_series().f64()?;
    let mut values = Vec::with_capacity(ca.len());
    for arr in ca.downcast_iter() {
        values.extend_from_slice(arr.values().as_slice());
    }
    let valid = (ca.null_count() > 0).then(|| {
        let mut v = Vec::with_capacity(ca.len());
        for arr in ca.downcast_iter() {
            match arr.validity() {
                Some(b) => v.extend(b.iter()),
                None => v.resize(v.len() + arr.len(), true),
            }
        }
        // A null's slot holds whatever the writer left: make it 0.0.
        for (x, ok) in values.iter_mut().zip(&v) {
            if !ok {
                *x = 0.0;
            }
        }
        v
    });
    Ok(RawColumn {
        name: col.name().to_string(),
        values,
        valid,
    })
}

/// `f` over `items`, the items dealt round-robin to one scoped thread per
/// core; results in item order.
pub(crate) fn per_column_parallel<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(items.len());
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    let f = &f;
    let mut out: Vec<(usize, R)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                s.spawn(move || {
                    items
                        .iter()
                        .enumerate()
                        .skip(k)
                        .step_by(threads)
                        .map(|(i, x)| (i, f(x)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a column conversion does not panic"))
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

/// Most rows accepted from one file (18.6 h at 4 kHz): a guard against a
/// corrupt footer making the decoder allocate without bound.
pub const MAX_ROWS: usize = 1 << 28;

/// Checks the footer's sizes before any column is decoded (polars sizes
/// its buffers from them): a reason to refuse the file, or `None`.
fn implausible(md: &polars::io::parquet::read::FileMetadata, bytes: &[u8]) -> Option<String> {
    let file_len = bytes.len();
    if md.num_rows > MAX_ROWS {
        return Some(format!(
            "footer claims {} rows, more than the {MAX_ROWS} accepted",
            md.num_rows
        ));
    }
    let mut sum = 0usize;
    for (g, rg) in md.row_groups.iter().enumerate() {
        let rows = rg.num_rows();
        sum = sum.saturating_add(rows);
        for (c, col) in rg.parquet_columns().iter().enumerate() {
            let bad = |what: &str, v: i64| {
                Some(format!(
                    "row group {g} column chunk {c}: {what} {v} is impossible"
                ))
            };
            if col.num_values() < 0 || col.num_values() as u64 > rows as u64 {
                return bad(&format!("value count (for {rows} rows)"), col.num_values());
            }
            if col.compressed_size() < 0 || col.compressed_size() as u64 > file_len as u64 {
                return bad(
                    &format!("compressed size (file of {file_len} bytes)"),
                    col.compressed_size(),
                );
            }
            if col.uncompressed_size() < 0 || col.uncompressed_size() as u64 > 1 << 34 {
                return bad("uncompressed size", col.uncompressed_size());
            }
            if col.data_page_offset() < 0 || col.data_page_offset() as u64 >= file_len as u64 {
                return bad("data page offset", col.data_page_offset());
            }
            let start = col
                .dictionary_page_offset()
                .unwrap_or(col.data_page_offset());
            let end = start.saturating_add(col.compressed_size());
            if start < 0 || end as u64 > file_len as u64 {
                return bad("column chunk end", end);
            }
            if let Err(why) = crate::thrift_pages::check_chunk(
                &bytes[start as usize..end as usize],
                col.num_values(),
            ) {
                return Some(format!("row group {g} column chunk {c}: {why}"));
            }
        }
    }
    if sum != md.num_rows {
        return Some(format!(
            "footer claims {} rows but its row groups hold {sum}",
            md.num_rows
        ));
    }
    None
}

/// Writes one axis as Parquet (zstd), metadata (with `axis`) as key-value metadata.
pub fn write(path: &Path, log: &RunLog) -> Result<(), IngestError> {
    let file = origin(path);
    let mut meta = log.meta.clone();
    meta.insert("axis".into(), log.axis.clone());
    let kv = KeyValueMetadata::from_static(meta.into_iter().collect());
    let f = std::fs::File::create(path).map_err(|e| IngestError::io(path, "create", e))?;
    let mut df = log.frame.clone();
    ParquetWriter::new(f)
        .with_compression(ParquetCompression::Zstd(None))
        .with_key_value_metadata(Some(kv))
        .finish(&mut df)
        .map_err(|e| IngestError::Parquet {
            file,
            detail: e.to_string(),
        })?;
    Ok(())
}

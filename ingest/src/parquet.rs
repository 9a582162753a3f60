//! Parquet: one float64 column per signal, run metadata in the file's
//! key-value metadata under the log-format keys. Numeric columns of other
//! types are cast to f64; non-numeric columns are dropped with a warning.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use polars::prelude::*;

use crate::csv::pick_axis;
use crate::error::{IngestError, Warning, origin};
use crate::parquet_fast::PqSrc;
pub use crate::parquet_footer::MAX_ROWS;
use crate::parquet_footer::{chunk_range, key_values, rows_problem, sum_problem};
use crate::runlog::{RawColumn, RowLabel, RunLog};

const MAGIC: &[u8; 4] = b"PAR1";

/// Reads a Parquet log file. Files of flat f64 columns (what fmscope and
/// polars write) take the fast path (`parquet_fast`: column chunks read and
/// decoded straight into the columns, on every core); any other file, or
/// one the fast path does not like, is read whole and decoded by polars.
pub fn read(path: &Path, axis: Option<&str>) -> Result<RunLog, IngestError> {
    #[cfg(unix)]
    {
        let f = std::fs::File::open(path).map_err(|e| IngestError::io(path, "read", e))?;
        let len = f
            .metadata()
            .map_err(|e| IngestError::io(path, "read", e))?
            .len();
        if let Some((columns, kv)) = crate::parquet_fast::read(PqSrc::File(&f), len) {
            return finish(path, columns, kv, Vec::new(), axis);
        }
    }
    let bytes = crate::read_file(path).map_err(|e| IngestError::io(path, "read", e))?;
    read_polars(path, &bytes, axis)
}

/// Reads a Parquet log held in memory (`path` names it in messages).
pub fn read_bytes(path: &Path, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    if let Some((columns, kv)) = crate::parquet_fast::read(PqSrc::Mem(bytes), bytes.len() as u64) {
        return finish(path, columns, kv, Vec::new(), axis);
    }
    read_polars(path, bytes, axis)
}

/// [`read_bytes`] by polars' decoder alone (the reference the fast path is
/// tested against).
#[doc(hidden)]
pub fn read_bytes_polars(
    path: &Path,
    bytes: &[u8],
    axis: Option<&str>,
) -> Result<RunLog, IngestError> {
    read_polars(path, bytes, axis)
}

/// Whether the fast path reads these bytes (for the tests).
#[doc(hidden)]
pub fn fast_path_reads(bytes: &[u8]) -> bool {
    crate::parquet_fast::read(PqSrc::Mem(bytes), bytes.len() as u64).is_some()
}

/// The table from the columns and key-value metadata a reader found.
fn finish(
    path: &Path,
    columns: Vec<RawColumn>,
    kv: Vec<(String, String)>,
    warnings: Vec<Warning>,
    axis: Option<&str>,
) -> Result<RunLog, IngestError> {
    let file = origin(path);
    let mut meta = BTreeMap::new();
    for (k, v) in kv {
        // Arrow's own schema blob is an implementation detail, not run metadata.
        if k == "ARROW:schema" {
            continue;
        }
        meta.insert(k, v);
    }
    let axis = pick_axis(&file, &meta, axis)?;
    RunLog::from_raw(&file, axis, meta, columns, RowLabel::Row, warnings, None)
}

/// The polars path: checks, then polars decodes the file held in memory.
fn read_polars(path: &Path, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    let file = origin(path);
    check_frame(&file, bytes)?;
    let pq_err = |e: PolarsError| IngestError::Parquet {
        file: file.clone(),
        detail: e.to_string(),
    };
    // polars is robust on malformed input in practice; the unwind guard
    // turns a panic deep in a decoder into an error instead of a crash.
    let (df, kv, dropped) = match std::panic::catch_unwind(|| decode(bytes)) {
        Ok(r) => r.map_err(pq_err)?,
        Err(_) => {
            return Err(IngestError::Parquet {
                file,
                detail: "the Parquet decoder failed on malformed data".into(),
            });
        }
    };
    let (kept, warnings) = numeric_columns(&file, &df, dropped);
    // Each column to one contiguous f64 buffer (polars holds one array per
    // row group): the columns spread over the cores.
    let columns = crate::parallel::map(kept, |col| to_raw(col).map_err(pq_err))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    finish(path, columns, kv, warnings, axis)
}

/// The magic at both ends, a footer length that fits the file, and a
/// footer that parses: what must hold before polars sees the bytes.
fn check_frame(file: &str, bytes: &[u8]) -> Result<(), IngestError> {
    if bytes.len() < 4 || &bytes[..4] != MAGIC {
        return Err(IngestError::BadMagic {
            file: file.into(),
            offset: 0,
            expected: "PAR1",
            found: format!("{:02x?}", &bytes[..bytes.len().min(4)]),
        });
    }
    if bytes.len() < 12 || &bytes[bytes.len() - 4..] != MAGIC {
        return Err(IngestError::Truncated {
            file: file.into(),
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
            file: file.into(),
            offset: bytes.len() as u64 - 8,
            detail: format!(
                "footer claims {footer_len} bytes but the file has {}",
                bytes.len()
            ),
        });
    }
    let footer = &bytes[bytes.len() - 8 - footer_len as usize..bytes.len() - 8];
    if let Err(why) = crate::thrift_pages::check_footer(footer) {
        return Err(IngestError::Parquet {
            file: file.into(),
            detail: format!("the footer is malformed: {why}"),
        });
    }
    Ok(())
}

/// What polars decodes: the frame, the key-value metadata, and the columns
/// left out (name, why).
type Decoded = (DataFrame, Vec<(String, String)>, Vec<(String, String)>);

/// polars decodes the file's numeric columns, once the footer's sizes are
/// found plausible.
fn decode(bytes: &[u8]) -> PolarsResult<Decoded> {
    let mut reader = ParquetReader::new(Cursor::new(bytes));
    if let Some(why) = implausible(reader.get_metadata()?, bytes) {
        return Err(PolarsError::ComputeError(why.into()));
    }
    let schema = reader.schema()?;
    let (keep, dropped) = numeric_projection(&schema);
    let mut reader = reader.with_projection(Some(keep));
    let kv = key_values(reader.get_metadata()?);
    Ok((reader.finish()?, kv, dropped))
}

/// Only the numeric columns are decoded: a column of another type is
/// dropped with a warning, and one polars cannot even hold (a zoned
/// timestamp, in this build) must not cost the file. The indices to read,
/// and the columns left out (name, why).
fn numeric_projection(schema: &ArrowSchema) -> (Vec<usize>, Vec<(String, String)>) {
    let mut keep = Vec::new();
    let mut dropped = Vec::new();
    for (i, (name, field)) in schema.iter().enumerate() {
        match column_kind(&field.dtype) {
            Kind::Read => keep.push(i),
            Kind::NotNumeric => dropped.push((
                name.to_string(),
                format!("type {:?} is not numeric", field.dtype),
            )),
            Kind::Narrow => dropped.push((
                name.to_string(),
                format!(
                    "type {:?} is numeric, but not one this build decodes \
                         (32/64-bit integers, 32/64-bit floats, booleans)",
                    field.dtype
                ),
            )),
        }
    }
    (keep, dropped)
}

/// The frame's numeric columns, with a warning for each column left out
/// (at decoding, or not numeric in the frame).
fn numeric_columns<'a>(
    file: &str,
    df: &'a DataFrame,
    dropped: Vec<(String, String)>,
) -> (Vec<&'a Column>, Vec<Warning>) {
    let mut warnings: Vec<Warning> = dropped
        .into_iter()
        .map(|(name, why)| Warning {
            file: file.into(),
            location: format!("column {name}"),
            message: format!("{why}: dropped this column ({} rows)", df.height()),
        })
        .collect();
    let mut kept = Vec::with_capacity(df.width());
    for col in df.columns() {
        let name = col.name().to_string();
        if !col.dtype().is_primitive_numeric() && !col.dtype().is_bool() {
            warnings.push(Warning {
                file: file.into(),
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
    (kept, warnings)
}

/// How a Parquet column of Arrow type `t` is read.
enum Kind {
    /// As a signal, cast to f64.
    Read,
    /// Dropped: not a number.
    NotNumeric,
    /// Dropped: a number of a width this polars build (features trimmed
    /// for build time) cannot hold.
    Narrow,
}

fn column_kind(t: &ArrowDataType) -> Kind {
    use ArrowDataType as A;
    match t {
        A::Boolean | A::Int32 | A::Int64 | A::UInt32 | A::UInt64 | A::Float32 | A::Float64 => {
            Kind::Read
        }
        A::Int8 | A::Int16 | A::UInt8 | A::UInt16 | A::Float16 => Kind::Narrow,
        _ => Kind::NotNumeric,
    }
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
        finite: false,
    })
}

/// Checks the footer's sizes before any column is decoded (polars sizes
/// its buffers from them): a reason to refuse the file, or `None`.
fn implausible(md: &polars::io::parquet::read::FileMetadata, bytes: &[u8]) -> Option<String> {
    let file_len = bytes.len() as u64;
    if let Some(why) = rows_problem(md) {
        return Some(why);
    }
    for (g, rg) in md.row_groups.iter().enumerate() {
        for (c, col) in rg.parquet_columns().iter().enumerate() {
            let range = match chunk_range(g, c, col, rg.num_rows(), file_len) {
                Ok(r) => r,
                Err(why) => return Some(why),
            };
            if let Err(why) = crate::thrift_pages::check_chunk(
                &bytes[range.start as usize..range.end as usize],
                col.num_values(),
            ) {
                return Some(format!("row group {g} column chunk {c}: {why}"));
            }
        }
    }
    sum_problem(md)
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

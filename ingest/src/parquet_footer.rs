//! What both readers take from a Parquet footer before any column is
//! decoded: the checks of its claims, by which the polars path (`parquet`)
//! and the fast path (`parquet_fast`) refuse a file on the same grounds,
//! with the same words, and its key-value metadata; neither reader depends
//! on the other for it.

/// Most rows accepted from one file (18.6 h at 4 kHz): a guard against a
/// corrupt footer making the decoder allocate without bound.
pub const MAX_ROWS: usize = 1 << 28;

/// The footer's row count beyond [`MAX_ROWS`].
pub(crate) fn rows_problem(md: &polars::io::parquet::read::FileMetadata) -> Option<String> {
    (md.num_rows > MAX_ROWS).then(|| {
        format!(
            "footer claims {} rows, more than the {MAX_ROWS} accepted",
            md.num_rows
        )
    })
}

/// The row groups' rows not adding up to the footer's count.
pub(crate) fn sum_problem(md: &polars::io::parquet::read::FileMetadata) -> Option<String> {
    let sum = md
        .row_groups
        .iter()
        .fold(0usize, |s, rg| s.saturating_add(rg.num_rows()));
    (sum != md.num_rows).then(|| {
        format!(
            "footer claims {} rows but its row groups hold {sum}",
            md.num_rows
        )
    })
}

/// The byte range of column chunk `c` of row group `g` (`rows` rows) in a
/// file of `file_len` bytes, after the footer's claims about it are checked.
pub(crate) fn chunk_range(
    g: usize,
    c: usize,
    col: &polars_parquet::parquet::metadata::ColumnChunkMetadata,
    rows: usize,
    file_len: u64,
) -> Result<std::ops::Range<u64>, String> {
    let bad =
        |what: &str, v: i64| format!("row group {g} column chunk {c}: {what} {v} is impossible");
    if col.num_values() < 0 || col.num_values() as u64 > rows as u64 {
        return Err(bad(
            &format!("value count (for {rows} rows)"),
            col.num_values(),
        ));
    }
    if col.compressed_size() < 0 || col.compressed_size() as u64 > file_len {
        return Err(bad(
            &format!("compressed size (file of {file_len} bytes)"),
            col.compressed_size(),
        ));
    }
    if col.uncompressed_size() < 0 || col.uncompressed_size() as u64 > 1 << 34 {
        return Err(bad("uncompressed size", col.uncompressed_size()));
    }
    if col.data_page_offset() < 0 || col.data_page_offset() as u64 >= file_len {
        return Err(bad("data page offset", col.data_page_offset()));
    }
    let start = col
        .dictionary_page_offset()
        .unwrap_or(col.data_page_offset());
    let end = start.saturating_add(col.compressed_size());
    if start < 0 || end as u64 > file_len {
        return Err(bad("column chunk end", end));
    }
    Ok(start as u64..end as u64)
}

/// The footer's key-value metadata, a key without value as an empty one.
pub(crate) fn key_values(md: &polars::io::parquet::read::FileMetadata) -> Vec<(String, String)> {
    md.key_value_metadata()
        .as_ref()
        .map(|kv| {
            kv.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default()
}

//! The fast Parquet path (`ingest/src/parquet_fast.rs`) against polars'
//! own decoder, on what `fmscope_ingest::write` makes and on pyarrow's page layouts
//! (`tests/data/parquet-pages`): the same table, bit for bit, the same
//! gaps, metadata and warnings; and files it does not handle go to polars.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use fmscope_ingest::RunLog;
use polars::prelude::{IntoColumn, NamedFrom, Series};

use crate::common::{make_log, tmp};

fn pages(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/parquet-pages")
        .join(name)
}

/// Every column's values (bits) and gaps, the metadata and the warnings.
fn assert_same(a: &RunLog, b: &RunLog, what: &str) {
    assert_eq!(a.signals(), b.signals(), "{what}");
    for s in a.signals() {
        let x = a.column_with_gaps(&s).unwrap();
        let y = b.column_with_gaps(&s).unwrap();
        let bits = |v: &[Option<f64>]| v.iter().map(|o| o.map(f64::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits(&x), bits(&y), "{what}: column {s}");
    }
    assert_eq!(a.meta, b.meta, "{what}");
    assert_eq!(a.warnings, b.warnings, "{what}");
    assert_eq!(a.sources, b.sources, "{what}");
}

fn both_ways(path: &Path, bytes: &[u8], fast: bool, what: &str) {
    assert_eq!(
        fmscope_ingest::parquet::fast_path_reads(bytes),
        fast,
        "{what}: fast path taken"
    );
    let polars = fmscope_ingest::parquet::read_bytes_polars(path, bytes, None).unwrap();
    let mem = fmscope_ingest::parquet::read_bytes(path, bytes, None).unwrap();
    assert_same(&mem, &polars, what);
    // From the file too (chunks read one by one).
    let file = fmscope_ingest::read(path, None).unwrap();
    assert_same(&file, &polars, what);
}

#[test]
fn val_parquet_fast_path_matches_polars_on_ingest_files() {
    let dir = tmp();
    // Complete columns: tiny, huge, negative and irrational values.
    let p = dir.path().join("full.parquet");
    let log = make_log("inner", 300_000);
    fmscope_ingest::write(&p, std::slice::from_ref(&log)).unwrap();
    both_ways(
        &p,
        &std::fs::read(&p).unwrap(),
        true,
        "fmscope_ingest::write, complete",
    );
    // A column with gaps (nulls), as a multi-rate MCAP read back gives.
    let n = 50_000;
    let t: Vec<f64> = (0..n).map(|i| i as f64 / 4000.0).collect();
    let pos: Vec<f64> = t.iter().map(|t| (3.0 * t).sin()).collect();
    let mut log = RunLog::from_columns(
        "outer",
        BTreeMap::new(),
        vec![
            ("t".into(), t),
            ("demand_pos".into(), pos.clone()),
            ("pos".into(), pos),
        ],
    )
    .unwrap();
    let dp: Vec<Option<f64>> = (0..n)
        .map(|i| (i % 11 != 0 && !(20_000..21_000).contains(&i)).then_some(i as f64 * 0.5))
        .collect();
    log.frame
        .with_column(Series::new("dp".into(), dp).into_column())
        .unwrap();
    let p = dir.path().join("gaps.parquet");
    fmscope_ingest::write(&p, std::slice::from_ref(&log)).unwrap();
    both_ways(
        &p,
        &std::fs::read(&p).unwrap(),
        true,
        "fmscope_ingest::write, gaps",
    );
}

#[test]
fn val_parquet_fast_path_matches_polars_on_pyarrow_page_layouts() {
    for (name, fast) in [
        ("v2_zstd.parquet", true),
        ("v2_plain.parquet", true),
        ("v1_zstd.parquet", true),
        ("v1_snappy.parquet", false),
        ("v2_dictionary.parquet", false),
    ] {
        let p = pages(name);
        let bytes = std::fs::read(&p).unwrap();
        both_ways(&p, &bytes, fast, name);
        let log = fmscope_ingest::read(&p, None).unwrap();
        assert_eq!(log.len(), 3000, "{name}");
        let dp = log.column_with_gaps("dp").unwrap();
        // make.py: dp missing at every 7th row (from row 3) and in 1000..1200.
        let missing = (0..3000)
            .filter(|i| i % 7 == 3 || (1000..1200).contains(i))
            .count();
        assert_eq!(dp.iter().filter(|v| v.is_none()).count(), missing, "{name}");
        assert_eq!(log.meta["table"], "fms-2", "{name}");
    }
}

#[test]
fn val_a_pyarrow_footer_with_every_field_polars_reads_passes_the_footer_walk() {
    // make.py's footer_rich.parquet: statistics, a page index, sorting
    // columns and seven logical types. The footer walk that guards polars'
    // decoder (thrift_pages::check_footer) must accept all of it: the
    // numeric columns read, the others are dropped with a warning each,
    // and none of them (a zoned timestamp, an int8, which this polars build
    // cannot hold) costs the file.
    let p = pages("footer_rich.parquet");
    let log = fmscope_ingest::read(&p, None).unwrap();
    assert_eq!(log.len(), 3000);
    let signals = log.signals();
    for s in ["t", "demand_pos", "pos", "dp", "vel", "ok"] {
        assert!(
            signals.iter().any(|x| x == s),
            "{s} missing from {signals:?}"
        );
    }
    let ok = log.column_with_gaps("ok").unwrap();
    assert_eq!(
        (ok[4], ok[5]),
        (Some(1.0), Some(0.0)),
        "bool column i % 2 == 0"
    );
    let w: Vec<String> = log.warnings.iter().map(|w| w.to_string()).collect();
    let has = |col: &str, what: &str| {
        w.iter()
            .any(|x| x.contains(&format!("column {col}")) && x.contains(what))
    };
    for s in ["label", "stamp", "gain", "day", "tod"] {
        assert!(
            has(s, "is not numeric: dropped this column (3000 rows)"),
            "{s}: {w:?}"
        );
    }
    assert!(
        has("mode", "Int8 is numeric, but not one this build decodes"),
        "{w:?}"
    );
    assert_eq!(log.meta["table"], "fms-2");
}

#[test]
fn inv_parquet_damage_reads_as_before_whichever_path() {
    // Every cut and a flipped byte in every 97th position: the fast path
    // either reads what polars reads or hands the file to the polars path,
    // so the result (value or error message) is the polars path's.
    let bytes = std::fs::read(pages("v2_zstd.parquet")).unwrap();
    let p = Path::new("damaged.parquet");
    let mut cases = Vec::new();
    for cut in (0..bytes.len()).step_by(997) {
        cases.push(bytes[..cut].to_vec());
    }
    for at in (0..bytes.len()).step_by(97) {
        let mut b = bytes.clone();
        b[at] ^= 0x5a;
        cases.push(b);
    }
    for b in &cases {
        let fast = fmscope_ingest::parquet::read_bytes(p, b, None);
        let polars = fmscope_ingest::parquet::read_bytes_polars(p, b, None);
        match (fast, polars) {
            (Ok(a), Ok(b)) => assert_same(&a, &b, "damaged"),
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
            (a, b) => panic!(
                "paths differ: {:?} vs {:?}",
                a.map(|l| l.len()),
                b.map(|l| l.len())
            ),
        }
    }
}

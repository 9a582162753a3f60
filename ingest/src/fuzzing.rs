//! The fuzz harness, shared by the cargo-fuzz targets (`ingest/fuzz/`) and
//! by a bounded mutation test in the normal test suite: each function reads
//! arbitrary bytes and checks what must hold for any input — no panic, and
//! a log that reads has only finite values and strictly increasing time.

use std::path::Path;

use crate::{Format, RunLog};

fn check(log: &RunLog) {
    let t = log.t_s();
    assert!(!t.is_empty(), "a log that reads has samples");
    assert!(t.windows(2).all(|w| w[0] < w[1]), "t strictly increasing");
    for name in log.signals() {
        let col = log.column_with_gaps(&name).expect("f64 column");
        assert!(
            col.iter().flatten().all(|v| v.is_finite()),
            "column {name} finite"
        );
    }
    for req in crate::REQUIRED {
        assert!(log.column(req).is_some(), "required {req} complete");
    }
}

/// MCAP bytes through both entry points.
pub fn mcap(data: &[u8]) {
    let p = Path::new("fuzz.mcap");
    if let Ok(log) = crate::read_bytes(Format::Mcap, p, data, None) {
        check(&log);
    }
    if let Ok(logs) = crate::mcap::read_all_bytes(p, data) {
        logs.iter().for_each(check);
    }
}

/// CSV bytes.
pub fn csv(data: &[u8]) {
    if let Ok(log) = crate::read_bytes(Format::Csv, Path::new("fuzz.csv"), data, None) {
        check(&log);
    }
}

/// Parquet bytes.
pub fn parquet(data: &[u8]) {
    if let Ok(log) = crate::read_bytes(Format::Parquet, Path::new("fuzz.parquet"), data, None) {
        check(&log);
    }
}

/// A live telemetry datagram: decode, and re-encode what decodes.
pub fn packet(data: &[u8]) {
    if let Ok(p) = crate::live::decode(data) {
        let mut b = Vec::new();
        crate::live::encode(&p, &mut b);
        let again = crate::live::decode(&b).expect("what decodes re-encodes");
        // NaN payloads compare unequal; compare the bytes instead.
        let mut b2 = Vec::new();
        crate::live::encode(&again, &mut b2);
        assert_eq!(b, b2, "encode(decode(x)) is stable");
    }
}

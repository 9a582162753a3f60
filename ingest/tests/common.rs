//! Shared fixtures: a deterministic multi-signal log.

use std::collections::BTreeMap;

use fmscope_ingest::RunLog;

/// `n` samples at 4 kHz of every contract signal plus plant internals, with
/// values that exercise float formatting (tiny, huge, negative, irrational).
pub fn make_log(axis: &str, n: usize) -> RunLog {
    let t: Vec<f64> = (0..n).map(|i| i as f64 / 4000.0).collect();
    let mut cols: Vec<(String, Vec<f64>)> = vec![("t".into(), t.clone())];
    let names = [
        "demand_pos",
        "demand_vel",
        "command_pos",
        "pos",
        "vel",
        "dp",
        "drive",
        "current",
        "oil_temp",
        "spool_pos",
        "flow_lpm",
        "true_pos",
    ];
    for (k, name) in names.iter().enumerate() {
        let v = t
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let base =
                    ((k + 1) as f64 * std::f64::consts::TAU * t).sin() * 10f64.powi(k as i32 - 6);
                if i % 97 == 13 {
                    -base / 3.0
                } else {
                    base + 1e-300 * k as f64
                }
            })
            .collect();
        cols.push((name.to_string(), v));
    }
    let meta = BTreeMap::from([
        ("table".to_string(), "fms-2".to_string()),
        ("started_at".to_string(), "2026-03-04T09:12:00Z".to_string()),
        ("test".to_string(), "sine 1 Hz 0.25 deg".to_string()),
        ("structure".to_string(), "pressure_rate".to_string()),
    ]);
    RunLog::from_columns(axis, meta, cols).expect("valid fixture")
}

pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

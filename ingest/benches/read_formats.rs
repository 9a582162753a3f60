//! Read speed of each format into the table, against the Python peers in the
//! same run: the PyPI `mcap` package (→ NumPy arrays) for MCAP, Python
//! polars for Parquet and CSV. Data: a 10-minute, 4 kHz, 12-signal run
//! (plus `t`), generated here. Run:
//!
//! ```text
//! scripts/setup && cargo bench -p fmscope-ingest --bench read_formats
//! ```
//! `FMSCOPE_BENCH_MINUTES` shortens the run (default 10).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

const PY: &str = r##"
import sys, time, json
import numpy as np
import polars as pl
from mcap.reader import make_reader
fmt, path = sys.argv[1], sys.argv[2]
# Imports are outside the timing: only the read is measured.
t0 = time.perf_counter()
if fmt == "mcap":
    chans = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            times, cols = chans.setdefault(channel.topic, ([], {}))
            times.append(message.log_time)
            for k, v in json.loads(message.data).items():
                cols.setdefault(k, []).append(v)
    arrays = {}
    for topic, (times, cols) in chans.items():
        arrays[topic] = {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}
        arrays[topic]["t"] = np.asarray(times, dtype=np.float64) / 1e9
    rows = max(len(a["t"]) for a in arrays.values())
else:
    if fmt == "parquet":
        df = pl.read_parquet(path)
    else:
        df = pl.read_csv(path, comment_prefix="#")
    rows = df.height
print(time.perf_counter() - t0, rows)
"##;

fn main() {
    // `cargo bench` passes --bench; nothing else is accepted.
    let minutes: f64 = std::env::var("FMSCOPE_BENCH_MINUTES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let rate_hz = 4000.0;
    let n = (minutes * 60.0 * rate_hz) as usize;
    let names = [
        "demand_pos",
        "demand_vel",
        "demand_acc",
        "command_pos",
        "command_vel",
        "command_acc",
        "pos",
        "vel",
        "dp",
        "dp_demand",
        "drive",
        "current",
    ];
    let t: Vec<f64> = (0..n).map(|i| i as f64 / rate_hz).collect();
    let mut cols = vec![("t".to_string(), t.clone())];
    for (k, name) in names.iter().enumerate() {
        let f = 0.1 + k as f64 * 0.37;
        // A smooth signal plus a deterministic small noise, like a sensor.
        let v = t
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                (std::f64::consts::TAU * f * t).sin() * 0.25
                    + ((i * 2_654_435_761) % 1000) as f64 * 1e-6
            })
            .collect();
        cols.push((name.to_string(), v));
    }
    let log = ingest::RunLog::from_columns(
        "inner",
        BTreeMap::from([("table".into(), "bench".into())]),
        cols,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    println!(
        "fmscope ingest read benchmark: {minutes} min × {rate_hz} Hz = {n} rows, 12 signals + t"
    );
    println!();
    println!(
        "| format | file MB | fmscope s | fmscope MB/s | fmscope rows/s | peer | peer s | peer rows/s | speed-up |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (ext, peer) in [
        ("mcap", "Python mcap 1.6 → NumPy"),
        ("parquet", "Python polars"),
        ("csv", "Python polars"),
    ] {
        let path = dir.path().join(format!("bench.{ext}"));
        ingest::write(&path, std::slice::from_ref(&log)).unwrap();
        let mb = std::fs::metadata(&path).unwrap().len() as f64 / 1e6;
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let s = Instant::now();
            let back = ingest::read(&path, None).unwrap();
            best = best.min(s.elapsed().as_secs_f64());
            assert_eq!(back.len(), n);
        }
        let (peer_s, peer_rows) = python(ext, &path);
        println!(
            "| {ext} | {mb:.1} | {best:.3} | {:.0} | {:.3e} | {peer} | {peer_s:.3} | {:.3e} | {:.1}× |",
            mb / best,
            n as f64 / best,
            peer_rows as f64 / peer_s,
            peer_s / best
        );
        assert_eq!(peer_rows, n, "the peer read every row");
    }
}

fn python(fmt: &str, path: &Path) -> (f64, usize) {
    let out = Command::new("python3")
        .args(["-c", PY, fmt, path.to_str().unwrap()])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "python peer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8(out.stdout).unwrap();
    let mut it = s.split_whitespace();
    let secs: f64 = it.next().unwrap().parse().unwrap();
    let rows: usize = it.next().unwrap().parse().unwrap();
    (secs, rows)
}

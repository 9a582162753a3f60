//! Read speed and peak memory of each format into the table, against the
//! peers in the same run: the `mcap` crate's own streaming reader
//! (`sans_io::LinearReader`, JSON by serde_json into columns) and the PyPI
//! `mcap` package (→ NumPy arrays) for MCAP, Python polars for Parquet and
//! CSV. Data: a 10-minute, 4 kHz, 12-signal run (plus `t`), generated here.
//! Every read runs in its own child process (this binary again, or
//! python3), which reports its time and its peak resident set (VmHWM)
//! beside its resident set before the read. Then a 2 GiB MCAP file is read
//! against the memory bound of `ingest/tests/memory.rs`. Run:
//!
//! ```text
//! scripts/setup && cargo bench -p fmscope-ingest --bench read_formats
//! ```
//! `FMSCOPE_BENCH_MINUTES` shortens the run (default 10);
//! `FMSCOPE_BENCH_BIG_MCAP_BYTES` sets the large file (default 2 GiB, 0
//! skips it); `FMSCOPE_BENCH_READERS=fmscope` runs only ours;
//! `FMSCOPE_BENCH_FORMATS=parquet,csv` only those formats; `FMSCOPE_BENCH_REPS`
//! sets the runs per reader (default 3).

#[allow(dead_code)]
#[path = "../tests/synthetic_mcap.rs"]
mod synthetic_mcap;

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use synthetic_mcap::{peak_bound, status_kb, write_synthetic_mcap};

const PY: &str = r##"
import sys, time, json
import numpy as np
import polars as pl
from mcap.reader import make_reader
def kb(field):
    for line in open("/proc/self/status"):
        if line.startswith(field + ":"):
            return int(line.split()[1])
fmt, path = sys.argv[1], sys.argv[2]
# Imports are outside the timing: only the read is measured.
before = kb("VmRSS")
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
    del chans
    rows = max(len(a["t"]) for a in arrays.values())
else:
    if fmt == "parquet":
        df = pl.read_parquet(path)
    else:
        df = pl.read_csv(path, comment_prefix="#")
    rows = df.height
secs = time.perf_counter() - t0
print("CHILD", secs, rows, before, kb("VmHWM"))
"##;

/// What one child read reported.
#[derive(Clone, Copy)]
struct Run {
    secs: f64,
    rows: usize,
    before_kb: u64,
    peak_kb: u64,
}

fn parse_child(out: std::process::Output, who: &str) -> Run {
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{who} failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("CHILD "))
        .unwrap_or_else(|| panic!("{who}: no report in {stdout}"));
    let f: Vec<&str> = line.split_whitespace().collect();
    Run {
        secs: f[0].parse().expect("secs"),
        rows: f[1].parse().expect("rows"),
        before_kb: f[2].parse().expect("kB"),
        peak_kb: f[3].parse().expect("kB"),
    }
}

/// The readers compared.
#[derive(Clone, Copy, PartialEq)]
enum Reader {
    Fmscope,
    McapCrate,
    Python,
}

fn run_child(reader: Reader, fmt: &str, path: &Path) -> Run {
    let out = match reader {
        Reader::Fmscope | Reader::McapCrate => Command::new(std::env::current_exe().unwrap())
            .args([
                "child",
                if reader == Reader::Fmscope {
                    "fmscope"
                } else {
                    "mcap-crate"
                },
                path.to_str().unwrap(),
            ])
            .output(),
        Reader::Python => Command::new("python3")
            .args(["-c", PY, fmt, path.to_str().unwrap()])
            .output(),
    }
    .expect("child starts");
    parse_child(out, fmt)
}

/// Best time of `n` runs, highest peak of them.
fn best_of(n: usize, reader: Reader, fmt: &str, path: &Path) -> Run {
    let runs: Vec<Run> = (0..n).map(|_| run_child(reader, fmt, path)).collect();
    let mut best = runs[0];
    for r in &runs {
        if r.secs < best.secs {
            best.secs = r.secs;
        }
        best.peak_kb = best.peak_kb.max(r.peak_kb);
        best.before_kb = best.before_kb.max(r.before_kb);
        assert_eq!(r.rows, best.rows);
    }
    best
}

/// The `mcap` crate's streaming reader, each JSON message decoded by
/// serde_json into per-topic columns (what the Python peer does).
fn mcap_crate_read(path: &Path) -> usize {
    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader};
    let mut file = std::fs::File::open(path).unwrap();
    let mut reader = LinearReader::new();
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    type Cols = (Vec<u64>, BTreeMap<String, Vec<f64>>);
    let mut chans: BTreeMap<String, Cols> = BTreeMap::new();
    while let Some(event) = reader.next_event() {
        match event.unwrap() {
            LinearReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).unwrap();
                reader.notify_read(n);
            }
            LinearReadEvent::Record { data, opcode } => match mcap::parse_record(opcode, data) {
                Ok(Record::Channel(c)) => {
                    topics.insert(c.id, c.topic);
                }
                Ok(Record::Message { header, data }) => {
                    let topic = &topics[&header.channel_id];
                    let (times, cols) = chans.entry(topic.clone()).or_default();
                    times.push(header.log_time);
                    let obj: serde_json::Map<String, serde_json::Value> =
                        serde_json::from_slice(&data).unwrap();
                    for (k, v) in obj {
                        cols.entry(k)
                            .or_default()
                            .push(v.as_f64().unwrap_or(f64::NAN));
                    }
                }
                Ok(_) => {}
                Err(e) => panic!("{e}"),
            },
        }
    }
    chans.values().map(|(t, _)| t.len()).max().unwrap_or(0)
}

fn child(reader: &str, path: &Path) {
    let before = status_kb("VmRSS");
    let s = Instant::now();
    let rows = match reader {
        "fmscope" => fmscope_ingest::read(path, None).unwrap().len(),
        "mcap-crate" => mcap_crate_read(path),
        other => panic!("unknown reader {other}"),
    };
    let secs = s.elapsed().as_secs_f64();
    println!("CHILD {secs} {rows} {before} {}", status_kb("VmHWM"));
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("child") {
        child(&args[2], Path::new(&args[3]));
        return;
    }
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
    let log = fmscope_ingest::RunLog::from_columns(
        "inner",
        BTreeMap::from([("table".into(), "bench".into())]),
        cols,
    )
    .unwrap();
    let table_mb = (n * 13 * 8) as f64 / 1e6;
    drop(t);
    let dir = tempfile::tempdir().unwrap();
    // FMSCOPE_BENCH_KEEP=DIR: write the files there and leave them (to
    // profile one reader with `read_formats child fmscope DIR/bench.csv`).
    let keep = std::env::var_os("FMSCOPE_BENCH_KEEP").map(std::path::PathBuf::from);
    let files = keep.clone().unwrap_or_else(|| dir.path().to_path_buf());
    let reps: usize = std::env::var("FMSCOPE_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    println!(
        "fmscope ingest read benchmark: {minutes} min × {rate_hz} Hz = {n} rows, 12 signals + t (table {table_mb:.0} MB as f64)"
    );
    println!(
        "each read in a child process; s = best of {reps} (Python mcap: 1 run); peak = the child's VmHWM (before the read in brackets)"
    );
    println!();
    println!(
        "| format | file MB | reader | s | MB/s | rows/s | peak RSS MB (before read) | fmscope speed-up |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let formats = std::env::var("FMSCOPE_BENCH_FORMATS").unwrap_or("mcap,parquet,csv".into());
    for ext in ["mcap", "parquet", "csv"] {
        if !formats.split(',').any(|f| f.trim() == ext) {
            continue;
        }
        let path = files.join(format!("bench.{ext}"));
        fmscope_ingest::write(&path, std::slice::from_ref(&log)).unwrap();
        let mb = std::fs::metadata(&path).unwrap().len() as f64 / 1e6;
        let mut readers = vec![(Reader::Fmscope, "fmscope", reps)];
        if std::env::var("FMSCOPE_BENCH_READERS").as_deref() == Ok("fmscope") {
        } else if ext == "mcap" {
            readers.push((
                Reader::McapCrate,
                "mcap crate 0.26 (LinearReader + serde_json)",
                reps,
            ));
            readers.push((Reader::Python, "Python mcap 1.6 → NumPy", 1));
        } else {
            readers.push((Reader::Python, "Python polars 2.2", reps));
        }
        let mut ours = None;
        for (reader, label, reps) in readers {
            let r = best_of(reps, reader, ext, &path);
            assert_eq!(r.rows, n, "{label} read every row");
            let ours_s = *ours.get_or_insert(r.secs);
            println!(
                "| {ext} | {mb:.1} | {label} | {:.3} | {:.0} | {:.3e} | {:.0} ({:.0}) | {} |",
                r.secs,
                mb / r.secs,
                n as f64 / r.secs,
                r.peak_kb as f64 * 1024.0 / 1e6,
                r.before_kb as f64 * 1024.0 / 1e6,
                if reader == Reader::Fmscope {
                    "—".to_string()
                } else {
                    format!("{:.2}×", r.secs / ours_s)
                }
            );
        }
        if keep.is_none() {
            std::fs::remove_file(&path).unwrap();
        }
    }
    drop(log);
    let big: u64 = std::env::var("FMSCOPE_BENCH_BIG_MCAP_BYTES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2 << 30);
    if big > 0 {
        let path = dir.path().join("big.mcap");
        let s = Instant::now();
        let rows = write_synthetic_mcap(&path, big);
        let gen_s = s.elapsed().as_secs_f64();
        let file = std::fs::metadata(&path).unwrap().len();
        let r = run_child(Reader::Fmscope, "mcap", &path);
        assert_eq!(r.rows, rows);
        let peak = (r.peak_kb - r.before_kb) * 1024;
        let table = (rows * 4 * 8) as u64;
        println!();
        println!(
            "large MCAP: {:.2} GB, {rows} rows (t + 3 signals, 2 channels, uncompressed chunks of 1000 rows; written in {gen_s:.0} s): read in {:.1} s ({:.0} MB/s), reader's peak RSS {:.0} MB = {:.2} × its {:.0} MB table (bound {:.0} MB: 1.25 × table + 32 MiB)",
            file as f64 / 1e9,
            r.secs,
            file as f64 / 1e6 / r.secs,
            peak as f64 / 1e6,
            peak as f64 / table as f64,
            table as f64 / 1e6,
            peak_bound(table) as f64 / 1e6
        );
        assert!(peak <= peak_bound(table), "over the memory bound");
    }
}

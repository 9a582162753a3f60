//! Peak memory of the streamed MCAP reader on a file far larger than its
//! table. The read runs in a child process (this test binary again, running
//! only `child_reads_mcap_and_reports_peak_rss`), so that the generator and
//! the other tests do not count: the child's VmHWM (peak resident set, from
//! /proc/self/status) minus its VmRSS before the read is the reader's.

use std::path::Path;
use std::process::Command;

use crate::synthetic_mcap::{peak_bound, status_kb, write_synthetic_mcap};

/// The child reads the file this variable names.
const CHILD_ENV: &str = "FMSCOPE_MEMORY_CHILD_MCAP";

/// MCAP file size to write (bytes); `FMSCOPE_MEMORY_TEST_BYTES` overrides.
/// 256 MiB here (writing 2 GB is slow on a shared disk:
/// docs/measurements.md); the benchmark `read_formats` reads a 2 GiB file
/// against the same bound.
const DEFAULT_FILE_BYTES: u64 = 256 << 20;

#[test]
#[ignore = "the child half of inv_mcap_peak_memory_is_the_table_plus_chunks, which runs it"]
fn child_reads_mcap_and_reports_peak_rss() {
    let Ok(path) = std::env::var(CHILD_ENV) else {
        return;
    };
    let before_kb = status_kb("VmRSS");
    let log = fmscope_ingest::read(Path::new(&path), None).expect("the synthetic file reads");
    let peak_kb = status_kb("VmHWM");
    let t = log.t_s();
    assert!(t.windows(2).all(|w| w[1] > w[0]));
    println!(
        "MEMCHILD rows={} columns={} before_kb={before_kb} peak_kb={peak_kb} warnings={}",
        log.len(),
        log.signals().len(),
        log.warnings.len()
    );
}

/// Runs the child on `path`: (rows, columns, reader's peak in bytes).
pub fn peak_of_child_read(path: &Path) -> (usize, usize, u64) {
    let exe = std::env::current_exe().expect("test binary");
    let out = Command::new(exe)
        .args([
            "--ignored",
            "--exact",
            "memory::child_reads_mcap_and_reports_peak_rss",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, path)
        .output()
        .expect("child runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "child failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .find_map(|l| l.find("MEMCHILD").map(|i| &l[i..]))
        .unwrap_or_else(|| panic!("no report from the child: {stdout}"));
    let field = |k: &str| -> u64 {
        line.split_whitespace()
            .find_map(|f| f.strip_prefix(k)?.strip_prefix('='))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {k} in {line}"))
    };
    assert_eq!(field("warnings"), 0, "{line}");
    (
        field("rows") as usize,
        field("columns") as usize,
        (field("peak_kb") - field("before_kb")) * 1024,
    )
}

/// The synthetic run (256 MiB of uncompressed chunks of 1000 rows here;
/// `FMSCOPE_MEMORY_TEST_BYTES=2147483648` or the benchmark for 2 GiB)
/// reads with a peak resident set within [`peak_bound`] of its table.
#[test]
fn inv_mcap_peak_memory_is_the_table_plus_chunks() {
    if !cfg!(target_os = "linux") {
        eprintln!("skipped: peak RSS is read from /proc (Linux only)");
        return;
    }
    let target = std::env::var("FMSCOPE_MEMORY_TEST_BYTES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(DEFAULT_FILE_BYTES);
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("big.mcap");
    let t0 = std::time::Instant::now();
    let written_rows = write_synthetic_mcap(&path, target);
    let gen_s = t0.elapsed().as_secs_f64();
    let file_bytes = std::fs::metadata(&path).expect("written").len();
    let t0 = std::time::Instant::now();
    let (rows, columns, peak) = peak_of_child_read(&path);
    let read_s = t0.elapsed().as_secs_f64();
    assert_eq!(rows, written_rows, "every row read");
    assert_eq!(columns, 4, "t, demand_pos, pos, dp");
    let table = (rows * columns * 8) as u64;
    let bound = peak_bound(table);
    eprintln!(
        "MCAP {:.2} GB ({rows} rows, written in {gen_s:.1} s): read in {read_s:.1} s, reader's peak RSS {:.0} MB = {:.2} × the {:.0} MB table (bound {:.0} MB)",
        file_bytes as f64 / 1e9,
        peak as f64 / 1e6,
        peak as f64 / table as f64,
        table as f64 / 1e6,
        bound as f64 / 1e6
    );
    assert!(
        peak <= bound,
        "peak RSS {peak} B over the bound {bound} B (table {table} B, file {file_bytes} B)"
    );
}

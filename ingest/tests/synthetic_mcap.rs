//! A large synthetic MCAP run written fast, and the process's memory
//! figures: shared by the memory test and the `read_formats` benchmark
//! (which includes this file by path).

use std::io::Write;
use std::path::Path;

/// A field of /proc/self/status in kB (`VmRSS`, `VmHWM`).
pub fn status_kb(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    s.lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or_else(|| panic!("no {field} in /proc/self/status"))
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

/// Writes a synthetic 4 kHz run of axis `inner` as MCAP with uncompressed
/// chunks of 1000 rows, the layout `fmscope_ingest::write` and the logger use: a
/// `demand` channel (`demand_pos`) and a `measured` channel (`pos`, `dp`),
/// one message each per row at the same log_time. Stops once the file
/// holds at least `target_bytes`; returns the rows written. Hand-rolled
/// (no compression, no index) so that 2 GB take seconds.
pub fn write_synthetic_mcap(path: &Path, target_bytes: u64) -> usize {
    let f = std::fs::File::create(path).expect("create");
    let mut w = std::io::BufWriter::with_capacity(4 << 20, f);
    let mut out = Vec::new();
    out.extend_from_slice(fmscope_ingest::mcap::MAGIC);
    let mut body = Vec::new();
    put_str(&mut body, "");
    put_str(&mut body, "fmscope memory test");
    record(&mut out, 0x01, &body);
    for (id, source, schema) in [
        (1u16, "demand", r#"{"type":"object"}"#),
        (2u16, "measured", r#"{"type":"object"}"#),
    ] {
        body.clear();
        body.extend_from_slice(&id.to_le_bytes());
        put_str(&mut body, &format!("fmscope.{source}"));
        put_str(&mut body, "jsonschema");
        put_str(&mut body, schema);
        record(&mut out, 0x03, &body);
        body.clear();
        body.extend_from_slice(&id.to_le_bytes());
        body.extend_from_slice(&id.to_le_bytes());
        put_str(&mut body, &format!("/fms/inner/{source}"));
        put_str(&mut body, "json");
        body.extend_from_slice(&0u32.to_le_bytes());
        record(&mut out, 0x04, &body);
    }
    w.write_all(&out).expect("write");
    let mut written = out.len() as u64;
    let rows_per_chunk = 1000usize;
    let mut records = Vec::with_capacity(256 << 10);
    let mut json = Vec::with_capacity(128);
    let mut ryu = ryu::Buffer::new();
    let mut row = 0usize;
    while written < target_bytes {
        records.clear();
        let t0 = row as u64 * 250_000;
        for _ in 0..rows_per_chunk {
            let t_ns = row as u64 * 250_000;
            let t = row as f64 / 4000.0;
            let demand = (std::f64::consts::TAU * 0.5 * t).sin() * 10.0;
            let pos = demand * 0.999 + ((row * 2_654_435_761) % 1000) as f64 * 1e-6;
            let dp = (std::f64::consts::TAU * 0.5 * t).cos() * 120.0;
            for (id, fields) in [
                (1u16, &[("demand_pos", demand)][..]),
                (2u16, &[("pos", pos), ("dp", dp)][..]),
            ] {
                json.clear();
                json.push(b'{');
                for (k, (name, v)) in fields.iter().enumerate() {
                    if k > 0 {
                        json.push(b',');
                    }
                    json.push(b'"');
                    json.extend_from_slice(name.as_bytes());
                    json.extend_from_slice(b"\":");
                    json.extend_from_slice(ryu.format_finite(*v).as_bytes());
                }
                json.push(b'}');
                records.push(0x05);
                records.extend_from_slice(&(22 + json.len() as u64).to_le_bytes());
                records.extend_from_slice(&id.to_le_bytes());
                records.extend_from_slice(&(row as u32).to_le_bytes());
                records.extend_from_slice(&t_ns.to_le_bytes());
                records.extend_from_slice(&t_ns.to_le_bytes());
                records.extend_from_slice(&json);
            }
            row += 1;
        }
        let t1 = (row as u64 - 1) * 250_000;
        let mut head = Vec::with_capacity(64);
        head.extend_from_slice(&t0.to_le_bytes());
        head.extend_from_slice(&t1.to_le_bytes());
        head.extend_from_slice(&(records.len() as u64).to_le_bytes());
        head.extend_from_slice(&0u32.to_le_bytes()); // CRC 0: not computed
        put_str(&mut head, "");
        head.extend_from_slice(&(records.len() as u64).to_le_bytes());
        let len = (head.len() + records.len()) as u64;
        w.write_all(&[0x06]).expect("write");
        w.write_all(&len.to_le_bytes()).expect("write");
        w.write_all(&head).expect("write");
        w.write_all(&records).expect("write");
        written += 9 + len;
    }
    out.clear();
    record(&mut out, 0x0F, &0u32.to_le_bytes());
    record(&mut out, 0x02, &[0u8; 20]);
    out.extend_from_slice(fmscope_ingest::mcap::MAGIC);
    w.write_all(&out).expect("write");
    w.flush().expect("flush");
    row
}

/// The most the MCAP reader may hold at once reading [`write_synthetic_mcap`]'s
/// file whose table (t, demand_pos, pos, dp as f64: 32 bytes a row) takes
/// `table_bytes`: 1.25 × the table plus 32 MiB, whatever the file's size.
/// Why: at its peak the reader holds the signal values (24 bytes a row,
/// moved into the table, never copied) and the first channel's log_times
/// (8 bytes a row; they become `t` in place; the second channel's, equal
/// to them, are dropped at once): 32 bytes a row, 1.0 × the table; and,
/// at most, one more 8-byte-a-row vector while it takes the median
/// message interval (only when the intervals take more than 32 distinct
/// values; here they do not): 1.25 × the table. Besides that: a few
/// chunks compressed and decompressed (under 200 kB each here; the
/// reading thread is at most two ahead), the 1 MiB read buffer and
/// allocator slack: the 32 MiB. A reader that held the file would need at
/// least its size.
pub fn peak_bound(table_bytes: u64) -> u64 {
    table_bytes + table_bytes / 4 + (32 << 20)
}

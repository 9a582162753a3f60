//! write → read returns the same values and metadata, in every format.

use std::collections::BTreeMap;
use std::path::Path;

use fmscope_ingest::RunLog;
use fmscope_ingest::mcap::McapSink;

use crate::common::{make_log, tmp};

/// Frames equal: same columns in the same order, values bit-identical, `t`
/// within `t_tol_s`.
fn assert_same(a: &RunLog, b: &RunLog, t_tol_s: f64) {
    assert_eq!(a.signals(), b.signals());
    assert_eq!(a.len(), b.len());
    for name in a.signals() {
        let (x, y) = (
            a.column_with_gaps(&name).unwrap(),
            b.column_with_gaps(&name).unwrap(),
        );
        for (i, (p, q)) in x.iter().zip(&y).enumerate() {
            match (p, q) {
                (Some(p), Some(q)) if name == "t" => {
                    assert!((p - q).abs() <= t_tol_s, "t row {i}: {p} vs {q}")
                }
                (Some(p), Some(q)) => {
                    assert_eq!(p.to_bits(), q.to_bits(), "{name} row {i}: {p} vs {q}")
                }
                (None, None) => {}
                _ => panic!("{name} row {i}: {p:?} vs {q:?}"),
            }
        }
    }
}

fn roundtrip(ext: &str, t_tol_s: f64) {
    let dir = tmp();
    let path = dir.path().join(format!("run.{ext}"));
    let log = make_log("inner", 5000);
    fmscope_ingest::write(&path, std::slice::from_ref(&log)).unwrap();
    let back = fmscope_ingest::read(&path, Some("inner")).unwrap();
    assert_same(&log, &back, t_tol_s);
    assert_eq!(back.meta, log.meta);
    assert!(back.warnings.is_empty(), "{:?}", back.warnings);
    // t is exact wherever the format stores f64; MCAP's ns base keeps i/4000 exact too.
    assert_eq!(back.t_s(), log.t_s());
}

#[test]
fn regress_roundtrip_csv() {
    roundtrip("csv", 0.0);
}

#[test]
fn regress_roundtrip_parquet() {
    roundtrip("parquet", 0.0);
}

#[test]
fn regress_roundtrip_mcap() {
    roundtrip("mcap", 0.5e-9);
}

#[test]
fn regress_roundtrip_mcap_two_axes() {
    let dir = tmp();
    let path = dir.path().join("two.mcap");
    let inner = make_log("inner", 3000);
    let mut outer = make_log("outer", 2000);
    outer
        .meta
        .insert("notes".into(), "outer axis, shorter".into());
    fmscope_ingest::write(&path, &[outer.clone(), inner.clone()]).unwrap();
    let all = fmscope_ingest::read_all(&path).unwrap();
    assert_eq!(all.len(), 2);
    assert_eq!(all[0].axis, "inner");
    assert_eq!(all[1].axis, "outer");
    assert_same(&inner, &all[0], 0.5e-9);
    assert_same(&outer, &all[1], 0.5e-9);
    assert_eq!(all[1].meta["notes"], "outer axis, shorter");
    assert!(!all[0].meta.contains_key("notes"));
    let one = fmscope_ingest::read(&path, Some("outer")).unwrap();
    assert_eq!(one.len(), 2000);
    let err = fmscope_ingest::read(&path, None).unwrap_err().to_string();
    assert!(
        err.contains("two.mcap") && err.contains("inner, outer"),
        "{err}"
    );
    for ext in ["csv", "parquet"] {
        let p = dir.path().join(format!("two.{ext}"));
        let e = fmscope_ingest::write(&p, &[inner.clone(), outer.clone()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("holds one axis, 2 given"), "{e}");
    }
}

/// Writes a multi-rate file by hand: `measured` (pos, vel) at 4 kHz,
/// `demand` (demand_pos) at 1 kHz, `slow` (oil_temp) at 10 Hz.
fn multirate_file(path: &Path, demand_gap: Option<(u64, u64)>) {
    let f = std::fs::File::create(path).unwrap();
    let mut sink = McapSink::new("test", std::io::BufWriter::new(f), 64 << 10).unwrap();
    sink.metadata("inner", &BTreeMap::from([("table".into(), "fms-1".into())]))
        .unwrap();
    let m = sink
        .channel("inner", "measured", vec!["pos".into(), "vel".into()])
        .unwrap();
    let d = sink
        .channel("inner", "demand", vec!["demand_pos".into()])
        .unwrap();
    let s = sink
        .channel("inner", "slow", vec!["oil_temp".into()])
        .unwrap();
    // 1 s of data; demand is a ramp, so linear interpolation is exact.
    for i in 0..4000u64 {
        let ns = i * 250_000;
        sink.sample(
            &m,
            i as u32,
            ns,
            [Some(i as f64), Some(-(i as f64))].into_iter(),
        )
        .unwrap();
        if i % 4 == 0 {
            let in_gap = demand_gap.is_some_and(|(a, b)| ns > a && ns < b);
            if !in_gap {
                sink.sample(&d, i as u32, ns, [Some(ns as f64 * 1e-6)].into_iter())
                    .unwrap();
            }
        }
        if i % 400 == 0 && !(1600..2400).contains(&i) {
            sink.sample(
                &s,
                i as u32,
                ns,
                [Some(40.0 + i as f64 / 400.0)].into_iter(),
            )
            .unwrap();
        }
    }
    sink.finish().unwrap();
}

#[test]
fn inv_multirate_alignment_interpolates_within_rate_and_keeps_gaps() {
    let dir = tmp();
    let path = dir.path().join("multi.mcap");
    multirate_file(&path, None);
    let log = fmscope_ingest::read(&path, None).unwrap();
    // Demand's last sample is at 3996 × 250 µs; the 3 measured rows after
    // it have no demand (no extrapolation) and are dropped.
    assert_eq!(log.len(), 3997);
    let t = log.t_s();
    let demand = log.column("demand_pos").unwrap();
    for (i, (&t, &d)) in t.iter().zip(demand).enumerate() {
        assert!((d - t * 1e3).abs() < 1e-9, "row {i}: demand {d} at t={t}");
    }
    assert_eq!(log.column("pos").unwrap()[5], 5.0);
    // oil_temp: 10 Hz with the 0.4 s and 0.5 s messages missing: the
    // 0.3→0.6 s interval is a gap, left missing; 0..0.3 s is interpolated.
    assert!(
        log.column("oil_temp").is_none(),
        "has gaps, so no complete slice"
    );
    let oil = log.column_with_gaps("oil_temp").unwrap();
    assert_eq!(oil[0], Some(40.0));
    assert!((oil[200].unwrap() - 40.5).abs() < 1e-12, "{:?}", oil[200]);
    let missing = oil.iter().filter(|v| v.is_none()).count();
    // Rows strictly inside (0.3 s, 0.6 s): 1199, plus after the last slow
    // sample at 0.9 s up to 0.999 s: 396.
    assert_eq!(missing, 1199 + 396);
    let w = log
        .warnings
        .iter()
        .map(|w| w.to_string())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        w.contains("channel /fms/inner/slow") && w.contains("1 gaps longer"),
        "{w}"
    );
    assert!(w.contains("column demand_pos: dropped 3 rows"), "{w}");
    assert_eq!(log.meta["table"], "fms-1");
    // And the aligned table round-trips through the writer.
    let again = dir.path().join("again.mcap");
    fmscope_ingest::write(&again, std::slice::from_ref(&log)).unwrap();
    let back = fmscope_ingest::read(&again, None).unwrap();
    assert_same(&log, &back, 0.5e-9);
}

#[test]
fn inv_multirate_gap_in_required_channel_drops_exactly_the_gap_rows() {
    let dir = tmp();
    let path = dir.path().join("gap.mcap");
    // Demand messages strictly inside (0.2 s, 0.3 s) are missing.
    multirate_file(&path, Some((200_000_000, 300_000_000)));
    let log = fmscope_ingest::read(&path, None).unwrap();
    // Rows strictly inside the 0.2→0.3 s demand gap: 399, plus 3 at the end.
    assert_eq!(log.len(), 4000 - 399 - 3);
    let t = log.t_s();
    assert!(!t.iter().any(|&t| t > 0.2 + 1e-12 && t < 0.3 - 1e-12));
    let w = log
        .warnings
        .iter()
        .map(|w| w.to_string())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(w.contains("0.2 s..0.3 s") && w.contains("399 rows"), "{w}");
}

#[test]
fn regress_unknown_columns_survive_every_format() {
    let dir = tmp();
    let log = make_log("inner", 100);
    for ext in ["csv", "parquet", "mcap"] {
        let p = dir.path().join(format!("u.{ext}"));
        fmscope_ingest::write(&p, std::slice::from_ref(&log)).unwrap();
        let back = fmscope_ingest::read(&p, None).unwrap();
        for name in ["spool_pos", "flow_lpm", "true_pos"] {
            assert_eq!(
                back.column(name).unwrap(),
                log.column(name).unwrap(),
                "{ext} {name}"
            );
        }
    }
}

/// `read_any` reads each container by its content, whatever the name says,
/// and refuses bytes of none with the name it was given.
#[test]
fn inv_read_any_reads_by_the_content_not_the_name() {
    let dir = tmp();
    let log = make_log("inner", 2000);
    for ext in ["csv", "parquet", "mcap"] {
        let path = dir.path().join(format!("run.{ext}"));
        fmscope_ingest::write(&path, std::slice::from_ref(&log)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        // Named as another format: the name must not decide.
        let back = fmscope_ingest::read_any("upload.bin", &bytes, Some("inner")).unwrap();
        // MCAP stores t in integer ns (as in `regress_roundtrip_mcap`).
        assert_same(&log, &back, if ext == "mcap" { 0.5e-9 } else { 0.0 });
    }
    let err = fmscope_ingest::read_any("upload.bin", &[0, 1, 2, 0xff], None)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("upload.bin: ") && err.contains("not MCAP"),
        "{err}"
    );
}

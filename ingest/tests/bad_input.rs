//! Bad input: an error naming file, channel/column and row/offset, or the
//! sound part plus a warning that says what was dropped. Never a panic.

use std::collections::BTreeMap;

use fmscope_ingest::mcap::McapSink;

use crate::common::{make_log, tmp};

fn warnings(log: &fmscope_ingest::RunLog) -> String {
    log.warnings
        .iter()
        .map(|w| w.to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn inv_truncated_mcap_reads_a_prefix_at_every_cut() {
    let dir = tmp();
    let full = dir.path().join("full.mcap");
    let log = make_log("inner", 20_000);
    fmscope_ingest::write(&full, std::slice::from_ref(&log)).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let cut_path = dir.path().join("cut.mcap");
    let mut some_ok = 0;
    let mut last_len = 0;
    for k in 1..40 {
        let cut = bytes.len() * k / 40;
        match fmscope_ingest::read_bytes(
            fmscope_ingest::Format::Mcap,
            &cut_path,
            &bytes[..cut],
            None,
        ) {
            Ok(back) => {
                some_ok += 1;
                assert!(back.len() < log.len(), "cut {cut}");
                assert!(
                    back.len() >= last_len,
                    "a longer prefix never reads fewer rows"
                );
                last_len = back.len();
                // The rows read are exactly the first rows of the original.
                assert_eq!(
                    back.column("pos").unwrap(),
                    &log.column("pos").unwrap()[..back.len()]
                );
                let w = warnings(&back);
                assert!(
                    w.contains("cut.mcap") && w.contains("byte offset"),
                    "cut {cut}: {w}"
                );
            }
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("cut.mcap"), "{e}");
                assert_eq!(
                    last_len, 0,
                    "errors only before the first complete chunk: {e}"
                );
            }
        }
    }
    // 1 MiB chunks of ~5 MB of JSON: every cut after the first chunk reads.
    assert!(
        some_ok >= 30,
        "most cuts keep a sound prefix ({some_ok} of 39)"
    );
}

#[test]
fn inv_wrong_magic_is_an_error_with_offset() {
    let dir = tmp();
    let p = dir.path().join("bad.mcap");
    std::fs::write(&p, b"PK\x03\x04 definitely not an mcap file").unwrap();
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("bad.mcap") && e.contains("wrong magic at byte offset 0"),
        "{e}"
    );
    let p = dir.path().join("bad.parquet");
    std::fs::write(&p, b"not parquet at all").unwrap();
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("bad.parquet") && e.contains("wrong magic at byte offset 0"),
        "{e}"
    );
}

#[test]
fn inv_bad_chunk_crc_drops_that_chunk_only() {
    let dir = tmp();
    let p = dir.path().join("crc.mcap");
    // Uncompressed chunks so that a flipped byte reaches the CRC check.
    let f = std::fs::File::create(&p).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(4096))
        .create(std::io::BufWriter::new(f))
        .unwrap();
    let sid = w.add_schema("s", "jsonschema", b"{}").unwrap();
    let cid = w
        .add_channel(sid, "/fms/inner/measured", "json", &BTreeMap::new())
        .unwrap();
    for i in 0..2000u64 {
        let body = format!("{{\"demand_pos\":{i},\"pos\":{i}}}");
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: 0,
                log_time: i * 1000,
                publish_time: 0,
            },
            body.as_bytes(),
        )
        .unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let mut bytes = std::fs::read(&p).unwrap();
    // Flip a digit in the middle of the file: inside some chunk's data.
    let mid = bytes.len() / 2;
    let at = mid
        + bytes[mid..]
            .iter()
            .position(|b| b.is_ascii_digit())
            .unwrap();
    bytes[at] = if bytes[at] == b'1' { b'2' } else { b'1' };
    std::fs::write(&p, &bytes).unwrap();
    let back = fmscope_ingest::read(&p, None).unwrap();
    let w = warnings(&back);
    assert!(
        w.contains("CRC mismatch") && w.contains("dropped this chunk"),
        "{w}"
    );
    assert!(back.len() < 2000 && back.len() > 1800, "{}", back.len());
    // What remains is sound: pos equals its time index.
    for (&t, &pos) in back.t_s().iter().zip(back.column("pos").unwrap()) {
        assert_eq!(pos, (t * 1e6).round());
    }
}

#[test]
fn inv_missing_required_signal_names_it() {
    let dir = tmp();
    let p = dir.path().join("nopos.csv");
    std::fs::write(&p, "# axis: inner\nt,demand_pos,vel\n0,1,2\n0.1,1,2\n").unwrap();
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("nopos.csv") && e.contains("`pos`") && e.contains("t, demand_pos, vel"),
        "{e}"
    );
    let e =
        fmscope_ingest::RunLog::from_columns("x", BTreeMap::new(), vec![("t".into(), vec![0.0])])
            .unwrap_err()
            .to_string();
    assert!(e.contains("`demand_pos`"), "{e}");
}

#[test]
fn inv_non_monotonic_and_duplicate_times_are_dropped_with_rows_named() {
    let dir = tmp();
    let p = dir.path().join("time.csv");
    std::fs::write(
        &p,
        "t,demand_pos,pos\n0,0,0\n1,1,1\n1,9,9\n0.5,9,9\n2,2,2\n",
    )
    .unwrap();
    let log = fmscope_ingest::read(&p, None).unwrap();
    assert_eq!(log.t_s(), &[0.0, 1.0, 2.0]);
    assert_eq!(log.column("pos").unwrap(), &[0.0, 1.0, 2.0]);
    let w = warnings(&log);
    assert!(
        w.contains("dropped 2 rows whose time repeats or goes backwards: line 4")
            && w.contains("line 5"),
        "{w}"
    );
    let e = fmscope_ingest::RunLog::from_columns(
        "x",
        BTreeMap::new(),
        vec![
            ("t".into(), vec![0.0, 1.0, 1.0]),
            ("demand_pos".into(), vec![0.0; 3]),
            ("pos".into(), vec![0.0; 3]),
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("row 2") && e.contains("column `t`"), "{e}");
}

#[test]
fn inv_nan_and_inf_never_reach_the_table() {
    let dir = tmp();
    let p = dir.path().join("nan.csv");
    std::fs::write(
        &p,
        "t,demand_pos,pos,vel\n0,0,0,1\n1,1,NaN,1\n2,2,2,inf\ninf,3,3,3\n4,4,4,4\n",
    )
    .unwrap();
    let log = fmscope_ingest::read(&p, None).unwrap();
    assert_eq!(log.t_s(), &[0.0, 2.0, 4.0]);
    assert_eq!(
        log.column_with_gaps("vel").unwrap(),
        vec![Some(1.0), None, Some(4.0)]
    );
    let w = warnings(&log);
    assert!(
        w.contains("column pos: dropped 1 rows") && w.contains("line 3 (NaN)"),
        "{w}"
    );
    assert!(
        w.contains("column vel: 1 non-finite values left missing: line 4 (inf)"),
        "{w}"
    );
    assert!(
        w.contains("column t: dropped 1 rows whose time is missing or not finite: line 5"),
        "{w}"
    );
    let e = fmscope_ingest::RunLog::from_columns(
        "x",
        BTreeMap::new(),
        vec![
            ("t".into(), vec![0.0, 1.0]),
            ("demand_pos".into(), vec![0.0, f64::NAN]),
            ("pos".into(), vec![0.0; 2]),
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("column `demand_pos` row 1"), "{e}");
}

#[test]
fn inv_unknown_encoding_is_named() {
    let dir = tmp();
    let p = dir.path().join("enc.mcap");
    let f = std::fs::File::create(&p).unwrap();
    let mut w = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(f))
        .unwrap();
    let sid = w.add_schema("s", "protobuf", b"\x00").unwrap();
    let cid = w
        .add_channel(sid, "/fms/inner/measured", "protobuf", &BTreeMap::new())
        .unwrap();
    for i in 0..10u64 {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: 0,
                log_time: i,
                publish_time: 0,
            },
            b"\x08\x01",
        )
        .unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let e = fmscope_ingest::read(&p, Some("inner"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("enc.mcap") && e.contains("/fms/inner/measured") && e.contains("`protobuf`"),
        "{e}"
    );
}

#[test]
fn inv_unknown_encoding_beside_a_sound_channel_is_a_warning() {
    let dir = tmp();
    let p = dir.path().join("mixed.mcap");
    let f = std::fs::File::create(&p).unwrap();
    let mut sink = McapSink::new("t", std::io::BufWriter::new(f), 1 << 16).unwrap();
    let m = sink
        .channel("inner", "measured", vec!["demand_pos".into(), "pos".into()])
        .unwrap();
    for i in 0..100u64 {
        sink.sample(&m, 0, i * 1000, [Some(1.0), Some(2.0)].into_iter())
            .unwrap();
    }
    let mut w = sink.finish().unwrap();
    std::io::Write::flush(&mut w).unwrap();
    drop(w);
    // Append nothing: instead write a second file with an extra cbor channel.
    let p2 = dir.path().join("mixed2.mcap");
    let f = std::fs::File::create(&p2).unwrap();
    let mut w = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(f))
        .unwrap();
    let sid = w.add_schema("s", "jsonschema", b"{}").unwrap();
    let good = w
        .add_channel(sid, "/fms/inner/measured", "json", &BTreeMap::new())
        .unwrap();
    let bad = w
        .add_channel(0, "/fms/inner/extra", "cbor", &BTreeMap::new())
        .unwrap();
    for i in 0..100u64 {
        let hdr = |c| mcap::records::MessageHeader {
            channel_id: c,
            sequence: 0,
            log_time: i * 1000,
            publish_time: 0,
        };
        w.write_to_known_channel(&hdr(good), br#"{"demand_pos":1,"pos":2}"#)
            .unwrap();
        w.write_to_known_channel(&hdr(bad), b"\xa0").unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let log = fmscope_ingest::read(&p2, None).unwrap();
    assert_eq!(log.len(), 100);
    let w = warnings(&log);
    assert!(w.contains("channel /fms/inner/extra: message encoding `cbor` is not `json`: dropped its 100 messages"), "{w}");
    assert_eq!(fmscope_ingest::read(&p, None).unwrap().len(), 100);
}

#[test]
fn inv_axis_not_in_file_lists_the_axes() {
    let dir = tmp();
    for ext in ["mcap", "csv", "parquet"] {
        let p = dir.path().join(format!("axes.{ext}"));
        fmscope_ingest::write(&p, &[make_log("inner", 10)]).unwrap();
        let e = fmscope_ingest::read(&p, Some("outer"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("axes.{ext}"))
                && e.contains("axis `outer` is not in the file")
                && e.contains("inner"),
            "{e}"
        );
    }
}

#[test]
fn inv_truncated_csv_and_parquet() {
    let dir = tmp();
    let log = make_log("inner", 1000);
    let p = dir.path().join("t.csv");
    fmscope_ingest::write(&p, std::slice::from_ref(&log)).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    // Cut inside the last line's last number but one field short.
    let cut = &bytes[..bytes.len() - 30];
    let back = fmscope_ingest::read_bytes(fmscope_ingest::Format::Csv, &p, cut, None).unwrap();
    assert_eq!(back.len(), 999);
    assert!(
        warnings(&back).contains("the file is truncated; dropped this line"),
        "{}",
        warnings(&back)
    );
    let p = dir.path().join("t.parquet");
    fmscope_ingest::write(&p, std::slice::from_ref(&log)).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let e = fmscope_ingest::read_bytes(
        fmscope_ingest::Format::Parquet,
        &p,
        &bytes[..bytes.len() / 2],
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("t.parquet") && e.contains("truncated at byte offset"),
        "{e}"
    );
}

#[test]
fn inv_csv_bad_number_names_line_and_column() {
    let dir = tmp();
    let p = dir.path().join("num.csv");
    std::fs::write(&p, "t,demand_pos,pos\n0,0,0\n1,1,1.2.3\n2,2,2\n").unwrap();
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("num.csv") && e.contains("line 3 column `pos`") && e.contains("`1.2.3`"),
        "{e}"
    );
}

#[test]
fn regress_polars_parquet_decoder_panic_becomes_an_error() {
    // Found by the parquet fuzz target: a mutated footer on which
    // polars-parquet 0.55.2 panics inside its thrift decoder.
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/regress_polars_thrift_panic.parquet");
    // The mutation typed Statistics.is_max_value_exact (a bool) as a list,
    // on which polars' `expect("thrift bool field")` panics; the footer walk
    // now refuses it before polars reads it.
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("regress_polars_thrift_panic.parquet")
            && e.contains("the footer is malformed")
            && e.contains("Statistics field 7 has Thrift type 9, the format gives it Bool"),
        "{e}"
    );
}

/// Writes `/fms/inner/measured` JSON messages `(log_time_ns, body)` with the
/// given compression (None = uncompressed) and chunking.
fn raw_mcap(
    path: &std::path::Path,
    compression: Option<mcap::Compression>,
    chunked: bool,
    msgs: &[(u64, String)],
) {
    let f = std::fs::File::create(path).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .use_chunks(chunked)
        .chunk_size(Some(2048))
        .create(std::io::BufWriter::new(f))
        .unwrap();
    let sid = w
        .add_schema("m", "jsonschema", br#"{"type":"object"}"#)
        .unwrap();
    let cid = w
        .add_channel(sid, "/fms/inner/measured", "json", &BTreeMap::new())
        .unwrap();
    for (t, body) in msgs {
        let h = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: 0,
            log_time: *t,
            publish_time: *t,
        };
        w.write_to_known_channel(&h, body.as_bytes()).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn regress_mcap_lz4_zstd_uncompressed_chunked_or_not_read_alike() {
    let dir = tmp();
    let msgs: Vec<(u64, String)> = (0..500u64)
        .map(|i| {
            (
                i * 1_000_000,
                format!(
                    r#"{{"demand_pos": {}, "pos": {}, "x_unknown": -{i}}}"#,
                    i as f64 * 0.1,
                    i
                ),
            )
        })
        .collect();
    let mut reference: Option<fmscope_ingest::RunLog> = None;
    for (k, (comp, chunked)) in [
        (Some(mcap::Compression::Lz4), true),
        (Some(mcap::Compression::Zstd), true),
        (None, true),
        (None, false),
    ]
    .into_iter()
    .enumerate()
    {
        let p = dir.path().join(format!("c{k}.mcap"));
        raw_mcap(&p, comp, chunked, &msgs);
        let log = fmscope_ingest::read(&p, None).unwrap();
        assert_eq!(log.len(), 500, "{comp:?} chunked={chunked}");
        assert_eq!(log.column("demand_pos").unwrap()[7], 0.7000000000000001); // 7 × 0.1 as written
        assert_eq!(log.column("x_unknown").unwrap()[499], -499.0);
        assert!(log.warnings.is_empty(), "{:?}", log.warnings);
        if let Some(r) = &reference {
            assert!(
                r.frame.equals_missing(&log.frame),
                "{comp:?} chunked={chunked}"
            );
        } else {
            reference = Some(log);
        }
    }
}

#[test]
fn inv_mcap_out_of_order_and_duplicate_log_times() {
    let dir = tmp();
    let p = dir.path().join("order.mcap");
    let m = |t: u64, v: f64| (t, format!(r#"{{"demand_pos":{v},"pos":{v},"vel":1e999}}"#));
    // File order 0, 2, 1, 2(dup), 3 ms: sorted by log_time, the repeat dropped.
    raw_mcap(
        &p,
        None,
        true,
        &[
            m(0, 0.0),
            m(2_000_000, 2.0),
            m(1_000_000, 1.0),
            m(2_000_000, 9.0),
            m(3_000_000, 3.0),
        ],
    );
    let log = fmscope_ingest::read(&p, None).unwrap();
    assert_eq!(log.t_s(), &[0.0, 0.001, 0.002, 0.003]);
    assert_eq!(log.column("pos").unwrap(), &[0.0, 1.0, 2.0, 3.0]);
    // 1e999 overflows f64: missing, never inf.
    assert_eq!(log.column_with_gaps("vel").unwrap(), vec![None; 4]);
    let w = warnings(&log);
    assert!(w.contains("dropped 1 messages whose log_time repeats an earlier message's (kept the first): 2000000 ns"), "{w}");
    assert!(w.contains("values overflow f64"), "{w}");
}

#[test]
fn regress_parquet_footer_claiming_more_values_than_rows_is_refused() {
    // Found by the parquet fuzz target: a footer whose column chunk claims
    // 20 values for 19 rows made polars-parquet 0.55.2 try to allocate 2^61
    // bytes (an abort, not a panic). The footer is now checked first. (The
    // fuzzer had also retyped RowGroup.file_offset as binary, which the
    // footer walk now refuses first; that byte is restored, 0x28 -> 0x26, so
    // the file still tests the value count.)
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/regress_polars_oom_value_count.parquet");
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("regress_polars_oom_value_count.parquet")
            && e.contains("row group 0 column chunk 0: value count (for 19 rows) 20 is impossible"),
        "{e}"
    );
}

#[test]
fn regress_parquet_page_header_with_negative_count_is_refused() {
    // Found by the parquet fuzz target: a data page header claiming -20
    // values made polars-parquet 0.55.2 abort on a 2^61-byte allocation.
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/regress_polars_oom_page_values.parquet");
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("row group 0 column chunk 6: page header at chunk offset 0: -20 values"),
        "{e}"
    );
}

#[test]
fn regress_parquet_footer_list_longer_than_the_footer_is_refused() {
    // Found by the parquet fuzz target (CI, stop 10): FileMetaData.schema
    // retyped as an i32. polars reads field 2 as a list whatever its type,
    // took the following bytes for a list header of ~2^32 elements and
    // reserved 214 GB for it (`read_list`'s `with_capacity`, an abort, not a
    // panic). The footer is now walked as polars reads it, first.
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/regress_polars_oom_footer_list.parquet");
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("regress_polars_oom_footer_list.parquet")
            && e.contains("the footer is malformed")
            && e.contains("FileMetaData field 2 has Thrift type 5"),
        "{e}"
    );
}

/// A CSV text of `rows` data rows (t, demand_pos, pos, dp) with what the
/// reader must handle anywhere in it: blank lines, CRLF, padded fields,
/// empty dp fields and `inf`. Returns the text, the file line of each row,
/// and each row's expected dp (None where empty). One line is longer than
/// the reader's 4 MiB block.
fn awkward_csv(rows: usize) -> (String, Vec<usize>, Vec<Option<f64>>) {
    let mut s = String::from("# axis: inner\nt,demand_pos,pos,dp\n");
    let mut line = 2;
    let (mut lines, mut dps) = (Vec::new(), Vec::new());
    for i in 0..rows {
        let t = i as f64 / 4000.0;
        let v = (i as f64 * 0.01).sin();
        let eol = if i % 7 == 3 { "\r\n" } else { "\n" };
        let dp = match i % 997 {
            5 => None,
            11 => Some(f64::INFINITY),
            _ => Some(v * 100.0 + 0.125),
        };
        let dp_text = match dp {
            None => String::new(),
            Some(x) if x.is_infinite() => "inf".into(),
            // One field padded past the 4 MiB read block: the block grows.
            Some(x) if i == rows / 3 => format!("{x}{}", " ".repeat(5 << 20)),
            Some(x) => format!(" {x} "),
        };
        line += 1;
        s.push_str(&format!("{t},{v},{},{dp_text}{eol}", v * 0.5));
        lines.push(line);
        dps.push(dp);
        if i % 1543 == 100 {
            s.push_str(if i % 2 == 0 { "\n" } else { "  \r\n" });
            line += 1;
        }
    }
    (s, lines, dps)
}

#[test]
fn inv_csv_in_pieces_reads_like_line_by_line() {
    // Over 1 MiB, so it is parsed in one piece per core: blank lines, gaps
    // and non-finite values land in every piece, and each row keeps its
    // file line in messages.
    let rows = 60_000;
    let (text, lines, dps) = awkward_csv(rows);
    assert!(text.len() > 2 << 20, "{} bytes", text.len());
    let dir = tmp();
    let p = dir.path().join("pieces.csv");
    std::fs::write(&p, &text).unwrap();
    let back = fmscope_ingest::read(&p, None).unwrap();
    assert_eq!(back.len(), rows);
    let got = back.column_with_gaps("dp").unwrap();
    for (i, (g, want)) in got.iter().zip(&dps).enumerate() {
        let want = want.filter(|x| x.is_finite());
        assert_eq!(*g, want, "row {i} (line {})", lines[i]);
    }
    let pos = back.column("pos").unwrap();
    for (i, &x) in pos.iter().enumerate() {
        assert_eq!(x, (i as f64 * 0.01).sin() * 0.5, "row {i}");
    }
    // The non-finite dp values are named by their file lines, in order.
    let inf_lines: Vec<String> = (0..rows)
        .filter(|&i| i % 997 == 11)
        .take(5)
        .map(|i| format!("line {} (inf)", lines[i]))
        .collect();
    let w = warnings(&back);
    assert!(w.contains(&inf_lines.join(", ")), "{inf_lines:?} in {w}");
    let n_inf = (0..rows).filter(|&i| i % 997 == 11).count();
    assert!(
        w.contains(&format!("{n_inf} non-finite values left missing")),
        "{w}"
    );
}

#[test]
fn inv_csv_in_pieces_names_the_first_bad_line() {
    let (text, lines, _) = awkward_csv(60_000);
    let mut rows: Vec<&str> = text.split_inclusive('\n').collect();
    let dir = tmp();
    let p = dir.path().join("bad.csv");
    // A bad number late in the file and a short line even later: the
    // number is named, with its line and column.
    let bad_row = 50_000;
    let short_row = 55_000;
    let at = |row: usize| lines[row] - 1; // index into `rows` (lines are 1-based)
    let bad = "1.5,2,x7,3\n".to_string();
    let short = "1.5,2\n".to_string();
    rows[at(bad_row)] = &bad;
    rows[at(short_row)] = &short;
    std::fs::write(&p, rows.concat()).unwrap();
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains(&format!("line {} column `pos`", lines[bad_row])) && e.contains("`x7`"),
        "{e}"
    );
    // The short line first: its field count is named.
    rows[at(bad_row)] = &short;
    rows[at(short_row)] = &bad;
    std::fs::write(&p, rows.concat()).unwrap();
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains(&format!(
            "line {}: expected 4 fields, found 2",
            lines[bad_row]
        )),
        "{e}"
    );
    // On one line the field count is judged before the numbers.
    let both = "1.5,x7,3\n".to_string();
    rows[at(bad_row)] = &both;
    std::fs::write(&p, rows.concat()).unwrap();
    let e = fmscope_ingest::read(&p, None).unwrap_err().to_string();
    assert!(
        e.contains(&format!(
            "line {}: expected 4 fields, found 3",
            lines[bad_row]
        )),
        "{e}"
    );
}

#[test]
fn inv_mcap_pipelined_walk_matches_inline_walk() {
    // A file read by two threads (one decompressing ahead) gives the same
    // records, warnings and end as one thread, on a file with a chunk
    // that fails its CRC and a cut tail; and a visitor that stops part-way
    // stops both alike.
    let dir = tmp();
    let full = dir.path().join("big.mcap");
    fmscope_ingest::write(&full, &[make_log("inner", 120_000)]).unwrap();
    let mut bytes = std::fs::read(&full).unwrap();
    // A byte inside the compressed records of the first chunk past the
    // middle: that chunk fails to decompress (or its CRC) and is dropped.
    let mut at = 8usize;
    loop {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == 0x06 && at > bytes.len() / 2 {
            bytes[at + 9 + len - 100] ^= 0x55;
            break;
        }
        at += 9 + len;
    }
    bytes.truncate(bytes.len() * 9 / 10);
    let p = dir.path().join("damaged.mcap");
    type Seen = Vec<(u64, Option<u64>, u8, Vec<u8>)>;
    let walk =
        |pipeline: bool, stop_after: usize| -> (Seen, Vec<fmscope_ingest::Warning>, String) {
            let mut seen = Vec::new();
            let mut warnings = Vec::new();
            let end = fmscope_ingest::mcap::walk_records_with(
                &p,
                std::io::Cursor::new(&bytes),
                &mut warnings,
                |_| true,
                |r| {
                    seen.push((r.offset, r.in_chunk, r.opcode, r.body.to_vec()));
                    Ok(seen.len() < stop_after)
                },
                Some(pipeline),
            );
            (seen, warnings, format!("{end:?}"))
        };
    for stop_after in [usize::MAX, 5000] {
        let (a, wa, ea) = walk(false, stop_after);
        let (b, wb, eb) = walk(true, stop_after);
        assert!(a.len() > 1000, "{} records", a.len());
        assert_eq!(a.len(), b.len(), "stop after {stop_after}");
        assert!(a == b, "records differ (stop after {stop_after})");
        assert_eq!(wa, wb);
        assert_eq!(ea, eb);
        if stop_after == usize::MAX {
            let w: Vec<String> = wa.iter().map(|w| w.to_string()).collect();
            assert!(w.iter().any(|w| w.contains("dropped this chunk")), "{w:?}");
            assert!(
                w.iter().any(|w| w.contains("truncated at byte offset")),
                "{w:?}"
            );
        } else {
            assert_eq!(ea, "Ok(Stopped)");
        }
    }
}

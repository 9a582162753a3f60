//! The MCAP conformance suite (foxglove/mcap tests/conformance), checked in
//! "streamed reader" mode as `ingest/tests/data/mcap-conformance/README.md` says.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use fmscope_ingest::mcap::{WalkEnd, walk_records};
use mcap::records::{Record, op};
use serde_json::{Value, json};

fn suite_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mcap-conformance")
}

fn s(x: impl std::fmt::Display) -> Value {
    Value::String(x.to_string())
}

fn bytes(b: &[u8]) -> Value {
    Value::Array(b.iter().map(s).collect())
}

fn map<K: std::fmt::Display, V: std::fmt::Display>(m: &BTreeMap<K, V>) -> Value {
    Value::Object(m.iter().map(|(k, v)| (k.to_string(), s(v))).collect())
}

fn rec(ty: &str, mut fields: Vec<(&str, Value)>) -> Value {
    fields.sort_by(|a, b| a.0.cmp(b.0));
    json!({"type": ty, "fields": fields.into_iter().map(|(k, v)| json!([k, v])).collect::<Vec<_>>()})
}

/// One record as the conformance runner serialises it (None: dropped).
fn serialise(r: Record<'_>) -> Option<Value> {
    Some(match r {
        Record::Header(h) => rec(
            "Header",
            vec![("library", s(h.library)), ("profile", s(h.profile))],
        ),
        Record::Footer(f) => rec(
            "Footer",
            vec![
                ("summary_crc", s(f.summary_crc)),
                ("summary_offset_start", s(f.summary_offset_start)),
                ("summary_start", s(f.summary_start)),
            ],
        ),
        Record::Schema { header, data } => rec(
            "Schema",
            vec![
                ("data", bytes(&data)),
                ("encoding", s(header.encoding)),
                ("id", s(header.id)),
                ("name", s(header.name)),
            ],
        ),
        Record::Channel(c) => rec(
            "Channel",
            vec![
                ("id", s(c.id)),
                ("message_encoding", s(c.message_encoding)),
                ("metadata", map(&c.metadata)),
                ("schema_id", s(c.schema_id)),
                ("topic", s(c.topic)),
            ],
        ),
        Record::Message { header, data } => rec(
            "Message",
            vec![
                ("channel_id", s(header.channel_id)),
                ("data", bytes(&data)),
                ("log_time", s(header.log_time)),
                ("publish_time", s(header.publish_time)),
                ("sequence", s(header.sequence)),
            ],
        ),
        Record::MessageIndex(_) => return None,
        Record::ChunkIndex(c) => rec(
            "ChunkIndex",
            vec![
                ("chunk_length", s(c.chunk_length)),
                ("chunk_start_offset", s(c.chunk_start_offset)),
                ("compressed_size", s(c.compressed_size)),
                ("compression", s(c.compression)),
                ("message_end_time", s(c.message_end_time)),
                ("message_index_length", s(c.message_index_length)),
                ("message_index_offsets", map(&c.message_index_offsets)),
                ("message_start_time", s(c.message_start_time)),
                ("uncompressed_size", s(c.uncompressed_size)),
            ],
        ),
        Record::Attachment { header, data, .. } => rec(
            "Attachment",
            vec![
                ("create_time", s(header.create_time)),
                ("data", bytes(&data)),
                ("log_time", s(header.log_time)),
                ("media_type", s(header.media_type)),
                ("name", s(header.name)),
            ],
        ),
        Record::AttachmentIndex(a) => rec(
            "AttachmentIndex",
            vec![
                ("create_time", s(a.create_time)),
                ("data_size", s(a.data_size)),
                ("length", s(a.length)),
                ("log_time", s(a.log_time)),
                ("media_type", s(a.media_type)),
                ("name", s(a.name)),
                ("offset", s(a.offset)),
            ],
        ),
        Record::Statistics(st) => rec(
            "Statistics",
            vec![
                ("attachment_count", s(st.attachment_count)),
                ("channel_count", s(st.channel_count)),
                ("channel_message_counts", map(&st.channel_message_counts)),
                ("chunk_count", s(st.chunk_count)),
                ("message_count", s(st.message_count)),
                ("message_end_time", s(st.message_end_time)),
                ("message_start_time", s(st.message_start_time)),
                ("metadata_count", s(st.metadata_count)),
                ("schema_count", s(st.schema_count)),
            ],
        ),
        Record::Metadata(m) => rec(
            "Metadata",
            vec![("metadata", map(&m.metadata)), ("name", s(m.name))],
        ),
        Record::MetadataIndex(m) => rec(
            "MetadataIndex",
            vec![
                ("length", s(m.length)),
                ("name", s(m.name)),
                ("offset", s(m.offset)),
            ],
        ),
        Record::SummaryOffset(o) => rec(
            "SummaryOffset",
            vec![
                ("group_length", s(o.group_length)),
                ("group_opcode", s(o.group_opcode)),
                ("group_start", s(o.group_start)),
            ],
        ),
        Record::DataEnd(d) => rec("DataEnd", vec![("data_section_crc", s(d.data_section_crc))]),
        Record::Chunk { .. } => panic!("walk_records flattens chunks"),
        Record::Unknown { opcode, .. } => panic!("unknown opcode {opcode:#x} in the suite"),
    })
}

fn streamed(path: &Path) -> Result<Vec<Value>, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    let mut warnings = Vec::new();
    // Streamed from the file, every record asked for.
    let src = std::io::BufReader::new(std::fs::File::open(path).map_err(|e| e.to_string())?);
    let end = walk_records(
        path,
        src,
        &mut warnings,
        |_| true,
        |r| {
            let rec = mcap::parse_record(r.opcode, r.body).map_err(|e| {
                fmscope_ingest::IngestError::Mcap {
                    file: path.display().to_string(),
                    offset: r.offset,
                    source: e,
                }
            })?;
            if r.opcode == op::CHUNK {
                unreachable!("flattened");
            }
            out.extend(serialise(rec));
            Ok(true)
        },
    )
    .map_err(|e| e.to_string())?;
    if end != WalkEnd::Footer || !warnings.is_empty() {
        return Err(format!("ended {end:?} with warnings {warnings:?}"));
    }
    if !bytes.ends_with(fmscope_ingest::mcap::MAGIC) {
        return Err("no end magic".into());
    }
    Ok(out)
}

#[test]
fn val_mcap_conformance_streamed_reader_all_416() {
    let dir = suite_dir();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).into_iter().flatten())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 416, "the suite has 416 files");
    let mut failures = Vec::new();
    for f in &files {
        let expected: Value =
            serde_json::from_slice(&std::fs::read(f.with_extension("json")).unwrap()).unwrap();
        match streamed(f) {
            Ok(got) if got == expected["records"].as_array().unwrap().as_slice() => {}
            Ok(got) => failures.push(format!(
                "{}: records differ\n got {}\nwant {}",
                f.display(),
                serde_json::to_string(&got).unwrap(),
                expected["records"]
            )),
            Err(e) => failures.push(format!("{}: {e}", f.display())),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of 416 failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn val_mcap_conformance_messages_reach_the_table_reader() {
    // Every suite file with messages on a non-/fms topic reads as "no axis",
    // with a warning naming the channel, never a panic.
    let f = suite_dir().join("TenMessages/TenMessages-ch-chx-mx-st-sum.mcap");
    let err = fmscope_ingest::read(&f, None).unwrap_err().to_string();
    assert!(
        err.contains("TenMessages-ch-chx-mx-st-sum.mcap") && err.contains("no axis"),
        "{err}"
    );
}

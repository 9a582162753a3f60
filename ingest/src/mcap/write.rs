//! Writing tables as MCAP: the JSON encoding of a row, the schema, the sink the file writer and the live logger share.

use super::*;

/// Which source channel a signal goes to when writing: the demand side
/// (`demand_*`, `command_*`) or everything measured and internal.
pub fn source_of(signal: &str) -> &'static str {
    if signal.starts_with("demand_") || signal.starts_with("command_") {
        "demand"
    } else {
        "measured"
    }
}

/// Appends `s` as a JSON string literal.
pub(crate) fn json_str(out: &mut Vec<u8>, s: &str) {
    out.push(b'"');
    for ch in s.chars() {
        match ch {
            '"' => out.extend_from_slice(b"\\\""),
            '\\' => out.extend_from_slice(b"\\\\"),
            c if (c as u32) < 0x20 => {
                out.extend_from_slice(format!("\\u{:04x}", c as u32).as_bytes())
            }
            c => {
                let mut b = [0u8; 4];
                out.extend_from_slice(c.encode_utf8(&mut b).as_bytes());
            }
        }
    }
    out.push(b'"');
}

/// The `jsonschema` of a channel: an object of numbers, units in descriptions.
pub(crate) fn schema_for(names: &[String]) -> Vec<u8> {
    let mut props = serde_json::Map::new();
    for n in names {
        let mut p = serde_json::Map::new();
        p.insert("type".into(), "number".into());
        if let Some(u) = unit_of(n) {
            p.insert("description".into(), format!("unit: {u}").into());
        }
        props.insert(n.clone(), p.into());
    }
    let s = serde_json::json!({"type": "object", "properties": props});
    serde_json::to_vec(&s).expect("a JSON value serialises")
}

/// Encodes one sample's values as a flat JSON object; `None` values are omitted.
pub(crate) fn encode_json(
    out: &mut Vec<u8>,
    names: &[String],
    values: impl Iterator<Item = Option<f64>>,
) -> bool {
    out.clear();
    out.push(b'{');
    let mut buf = ryu::Buffer::new();
    let mut any = false;
    for (n, v) in names.iter().zip(values) {
        let Some(v) = v else { continue };
        if any {
            out.push(b',');
        }
        json_str(out, n);
        out.push(b':');
        out.extend_from_slice(buf.format_finite(v).as_bytes());
        any = true;
    }
    out.push(b'}');
    any
}

/// A chunked, compressed MCAP writer for fmscope channels, used by
/// [`write`] and by the live logger. Chunks are closed at `chunk_bytes`
/// or when [`McapSink::flush`] is called.
pub struct McapSink<W: Write + Seek> {
    w: mcap::Writer<W>,
    file: String,
    json: Vec<u8>,
}

/// A channel opened on a [`McapSink`].
#[derive(Debug, Clone)]
pub struct SinkChannel {
    pub id: u16,
    pub names: Vec<String>,
}

impl<W: Write + Seek> McapSink<W> {
    pub fn new(file: &str, w: W, chunk_bytes: u64) -> Result<Self, IngestError> {
        let w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(chunk_bytes))
            .library("fmscope-ingest")
            .create(w)
            .map_err(|e| IngestError::Mcap {
                file: file.into(),
                offset: 0,
                source: e,
            })?;
        Ok(McapSink {
            w,
            file: file.into(),
            json: Vec::with_capacity(512),
        })
    }

    pub(super) fn err(&self, e: mcap::McapError) -> IngestError {
        IngestError::Mcap {
            file: self.file.clone(),
            offset: 0,
            source: e,
        }
    }

    /// Writes the `run` metadata record of one axis (`axis` key included).
    pub fn metadata(
        &mut self,
        axis: &str,
        meta: &BTreeMap<String, String>,
    ) -> Result<(), IngestError> {
        let mut m = meta.clone();
        m.insert("axis".into(), axis.into());
        self.w
            .write_metadata(&Metadata {
                name: "run".into(),
                metadata: m,
            })
            .map_err(|e| self.err(e))
    }

    /// Writes a `capture` metadata record (the live logger's loss report).
    pub fn capture_metadata(&mut self, m: BTreeMap<String, String>) -> Result<(), IngestError> {
        self.w
            .write_metadata(&Metadata {
                name: "capture".into(),
                metadata: m,
            })
            .map_err(|e| self.err(e))
    }

    /// Opens channel `/fms/<axis>/<source>` carrying `names` (no `t`).
    pub fn channel(
        &mut self,
        axis: &str,
        source: &str,
        names: Vec<String>,
    ) -> Result<SinkChannel, IngestError> {
        let schema = self
            .w
            .add_schema(
                &format!("fmscope.{source}"),
                "jsonschema",
                &schema_for(&names),
            )
            .map_err(|e| self.err(e))?;
        let id = self
            .w
            .add_channel(
                schema,
                &format!("/fms/{axis}/{source}"),
                "json",
                &BTreeMap::new(),
            )
            .map_err(|e| self.err(e))?;
        Ok(SinkChannel { id, names })
    }

    /// Writes one sample; returns false (and writes nothing) if all values are missing.
    pub fn sample(
        &mut self,
        ch: &SinkChannel,
        sequence: u32,
        log_time_ns: u64,
        values: impl Iterator<Item = Option<f64>>,
    ) -> Result<bool, IngestError> {
        let mut json = std::mem::take(&mut self.json);
        let any = encode_json(&mut json, &ch.names, values);
        let r = if any {
            self.w.write_to_known_channel(
                &MessageHeader {
                    channel_id: ch.id,
                    sequence,
                    log_time: log_time_ns,
                    publish_time: log_time_ns,
                },
                &json,
            )
        } else {
            Ok(())
        };
        self.json = json;
        r.map_err(|e| self.err(e))?;
        Ok(any)
    }

    /// Closes the current chunk and flushes it to the file, so that a reader
    /// finds everything written so far even if the writer dies next.
    pub fn flush(&mut self) -> Result<(), IngestError> {
        self.w.flush().map_err(|e| self.err(e))
    }

    /// Writes the summary and footer.
    pub fn finish(mut self) -> Result<W, IngestError> {
        self.w.finish().map_err(|e| self.err(e))?;
        Ok(self.w.into_inner())
    }
}

/// `t` in seconds → MCAP log_time in ns, refusing what cannot be stored.
pub(crate) fn to_ns(file: &str, t: &[f64]) -> Result<Vec<u64>, IngestError> {
    let mut out = Vec::with_capacity(t.len());
    for (row, &x) in t.iter().enumerate() {
        let ns = (x * 1e9).round();
        if !(0.0..1.8e19).contains(&ns) {
            return Err(IngestError::Unwritable {
                file: file.into(),
                detail: format!(
                    "column `t` row {row}: {x} s is outside 0..1.8e10 s (MCAP log_time is unsigned ns)"
                ),
            });
        }
        let ns = ns as u64;
        if out.last().is_some_and(|&p| p >= ns) {
            return Err(IngestError::Unwritable {
                file: file.into(),
                detail: format!(
                    "column `t` row {row}: {x} s is within 1 ns of the previous time (MCAP log_time resolution)"
                ),
            });
        }
        out.push(ns);
    }
    Ok(out)
}

/// Writes logs (one or several axes) as chunked zstd MCAP: per axis a `run`
/// metadata record, a `demand` channel (demand_*/command_*) and a `measured`
/// channel (all other signals, unknown ones included).
pub fn write(path: &Path, logs: &[RunLog]) -> Result<(), IngestError> {
    let file = origin(path);
    for (i, l) in logs.iter().enumerate() {
        if parse_topic(&format!("/fms/{}/x", l.axis)).is_none() {
            return Err(IngestError::Unwritable {
                file,
                detail: format!(
                    "axis name `{}` cannot be part of a topic /fms/<axis>/<source>",
                    l.axis
                ),
            });
        }
        if logs[..i].iter().any(|m| m.axis == l.axis) {
            return Err(IngestError::Unwritable {
                file,
                detail: format!("axis `{}` given twice", l.axis),
            });
        }
    }
    let f = std::fs::File::create(path).map_err(|e| IngestError::io(path, "create", e))?;
    let mut sink = McapSink::new(
        &file,
        std::io::BufWriter::with_capacity(1 << 20, f),
        512 << 10,
    )?;
    for log in logs {
        sink.metadata(&log.axis, &log.meta)?;
        let ns = to_ns(&file, log.t_s())?;
        let mut groups: Vec<(&str, Vec<String>)> = vec![("demand", vec![]), ("measured", vec![])];
        for s in log.signals().into_iter().skip(1) {
            let g = if source_of(&s) == "demand" { 0 } else { 1 };
            groups[g].1.push(s);
        }
        // Rows interleaved across channels, so a cut file keeps whole rows.
        let mut chans = Vec::new();
        for (source, names) in groups {
            if names.is_empty() {
                continue;
            }
            let cols: Vec<Vec<Option<f64>>> = names
                .iter()
                .map(|n| log.column_with_gaps(n).expect("column exists"))
                .collect();
            chans.push((sink.channel(&log.axis, source, names)?, cols));
        }
        for (row, &t) in ns.iter().enumerate() {
            for (ch, cols) in &chans {
                sink.sample(ch, row as u32, t, cols.iter().map(|c| c[row]))?;
            }
        }
    }
    let mut w = sink.finish()?;
    w.flush().map_err(|e| IngestError::io(path, "write", e))
}

//! From the channels' messages to one table per axis: parsing, sorting, aligning the channels on one time base.

use super::*;

mod table;

use table::assemble;

/// Splits `/fms/<axis>/<source>` into `(axis, source)`.
pub fn parse_topic(topic: &str) -> Option<(&str, &str)> {
    let rest = topic.strip_prefix("/fms/")?;
    let (axis, source) = rest.split_once('/')?;
    (!axis.is_empty() && !source.is_empty() && !source.contains('/')).then_some((axis, source))
}

/// One channel's messages as read.
pub(super) struct Chan {
    pub(super) topic: String,
    pub(super) axis: Option<String>,
    pub(super) encoding: String,
    pub(super) schema_id: u16,
    pub(super) keys: Vec<String>,
    pub(super) times: Vec<u64>,
    /// Per key, one value per message; NaN marks "absent in that message".
    pub(super) values: Vec<Vec<f64>>,
    pub(super) skipped: usize,
    pub(super) bad_messages: usize,
    pub(super) first_bad: Option<String>,
    pub(super) non_numeric: BTreeMap<String, usize>,
    pub(super) non_finite: usize,
    pub(super) t_key: usize,
}

impl Chan {
    pub(super) fn slot(&mut self, pos: usize, key: &[u8]) -> usize {
        if let Some(k) = self.keys.get(pos)
            && k.as_bytes() == key
        {
            return pos;
        }
        if let Some(i) = self.keys.iter().position(|k| k.as_bytes() == key) {
            return i;
        }
        self.keys.push(String::from_utf8_lossy(key).into_owned());
        let mut v = Vec::with_capacity(self.times.capacity());
        v.resize(self.times.len(), f64::NAN);
        self.values.push(v);
        self.keys.len() - 1
    }

    /// Decodes one JSON message body: a flat object of numbers. Returns an
    /// error text for a body that is not such an object.
    pub(super) fn push(&mut self, log_time: u64, data: &[u8]) -> Result<(), String> {
        self.times.push(log_time);
        let n = self.times.len();
        if fast_json(self, data).is_none() {
            // Undo any partial fast-path writes, then take the general path.
            for v in &mut self.values {
                v.truncate(n - 1);
                v.resize(n, f64::NAN);
            }
            let obj: serde_json::Map<String, serde_json::Value> = serde_json::from_slice(data)
                .map_err(|e| {
                    self.times.pop();
                    for v in &mut self.values {
                        v.truncate(n - 1);
                    }
                    format!("not a JSON object: {e}")
                })?;
            for (pos, (k, v)) in obj.iter().enumerate() {
                match v {
                    serde_json::Value::Number(x) => {
                        let x = x.as_f64().unwrap_or(f64::NAN);
                        let s = self.slot(pos, k.as_bytes());
                        self.store(s, x);
                    }
                    serde_json::Value::Null => {}
                    _ => *self.non_numeric.entry(k.clone()).or_default() += 1,
                }
            }
        }
        for v in &mut self.values {
            if v.len() < n {
                v.push(f64::NAN);
            }
        }
        Ok(())
    }

    pub(super) fn store(&mut self, slot: usize, x: f64) {
        let n = self.times.len();
        let v = &mut self.values[slot];
        if !x.is_finite() {
            self.non_finite += 1;
        }
        let x = if x.is_finite() { x } else { f64::NAN };
        if v.len() < n {
            v.push(x);
        } else {
            v[n - 1] = x;
        }
    }
}

/// The fast path for the common `{"key":number,...}` body (no escapes, no
/// nesting). Returns `None` to fall back to serde_json.
pub(super) fn fast_json(ch: &mut Chan, d: &[u8]) -> Option<()> {
    let mut p = 0;
    let ws = |p: &mut usize| {
        while *p < d.len() && d[*p].is_ascii_whitespace() {
            *p += 1;
        }
    };
    ws(&mut p);
    if d.get(p)? != &b'{' {
        return None;
    }
    p += 1;
    ws(&mut p);
    if d.get(p)? == &b'}' {
        p += 1;
        ws(&mut p);
        return (p == d.len()).then_some(());
    }
    let mut pos = 0;
    loop {
        if d.get(p)? != &b'"' {
            return None;
        }
        let ks = p + 1;
        let ke = ks + d[ks..].iter().position(|&b| b == b'"' || b == b'\\')?;
        if d[ke] == b'\\' {
            return None;
        }
        let key = &d[ks..ke];
        p = ke + 1;
        ws(&mut p);
        if d.get(p)? != &b':' {
            return None;
        }
        p += 1;
        ws(&mut p);
        let vs = p;
        while p < d.len() && matches!(d[p], b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E') {
            p += 1;
        }
        if vs == p {
            if d[p..].starts_with(b"null") {
                p += 4;
            } else {
                return None;
            }
        } else {
            // JSON numbers start with '-' or a digit.
            if !(d[vs] == b'-' || d[vs].is_ascii_digit()) {
                return None;
            }
            let x: f64 = crate::csv::number(&d[vs..p])?;
            let s = ch.slot(pos, key);
            ch.store(s, x);
        }
        pos += 1;
        ws(&mut p);
        match d.get(p)? {
            b',' => {
                p += 1;
                ws(&mut p);
            }
            b'}' => {
                p += 1;
                ws(&mut p);
                return (p == d.len()).then_some(());
            }
            _ => return None,
        }
    }
}

pub(super) struct Reading {
    pub(super) schemas: BTreeMap<u16, (String, String)>,
    pub(super) chans: BTreeMap<u16, Chan>,
    /// `run` metadata without an `axis` key (applies to every axis).
    pub(super) meta_all: BTreeMap<String, String>,
    pub(super) meta_axis: BTreeMap<String, BTreeMap<String, String>>,
    pub(super) orphan_messages: BTreeMap<u16, (usize, u64)>,
}

/// Reads every axis of an MCAP file, streaming from `src` (`only` restricts to one).
pub(super) fn read_axes<R: Read + Seek + Send>(
    path: &Path,
    src: R,
    only: Option<&str>,
) -> Result<(Vec<String>, Vec<RunLog>), IngestError> {
    let file = origin(path);
    let mut warnings = Vec::new();
    let mut st = Reading::new();
    let mut stop_warning: Option<Warning> = None;
    walk_records(path, src, &mut warnings, table_records, |r| {
        match st.record(r, only) {
            Ok(()) => Ok(true),
            Err(e) => {
                stop_warning = Some(malformed(&file, r, e));
                Ok(false)
            }
        }
    })?;
    warnings.extend(stop_warning);
    st.warn_unread(&file, &mut warnings);
    let mut axes: Vec<String> = st.chans.values().filter_map(|c| c.axis.clone()).collect();
    axes.sort();
    axes.dedup();
    let mut logs = Vec::new();
    for axis in &axes {
        if only.is_some_and(|o| o != axis) {
            continue;
        }
        logs.push(assemble(&file, axis, &mut st, &warnings)?);
    }
    Ok((axes, logs))
}

/// The warning that stops the walk at a record that does not parse.
fn malformed(file: &str, r: &RecordRef<'_>, e: String) -> Warning {
    Warning {
        file: file.into(),
        location: format!("{} record at byte offset {}", opname(r.opcode), r.offset),
        message: match r.in_chunk {
            Some(c) => format!("{e} (at offset {c} inside the chunk); stopped reading here"),
            None => format!("{e}; stopped reading here"),
        },
    }
}

impl Chan {
    fn new(topic: String, encoding: String, schema_id: u16) -> Chan {
        let axis = parse_topic(&topic).map(|(a, _)| a.to_string());
        Chan {
            topic,
            axis,
            encoding,
            schema_id,
            keys: Vec::new(),
            times: Vec::new(),
            values: Vec::new(),
            skipped: 0,
            bad_messages: 0,
            first_bad: None,
            non_numeric: BTreeMap::new(),
            non_finite: 0,
            t_key: 0,
        }
    }
}

impl Reading {
    fn new() -> Reading {
        Reading {
            schemas: BTreeMap::new(),
            chans: BTreeMap::new(),
            meta_all: BTreeMap::new(),
            meta_axis: BTreeMap::new(),
            orphan_messages: BTreeMap::new(),
        }
    }

    /// Takes one record of the walk; `Err` says why it is malformed (the
    /// walk stops there).
    fn record(&mut self, r: &RecordRef<'_>, only: Option<&str>) -> Result<(), String> {
        match r.opcode {
            op::SCHEMA => self.schema(r),
            op::CHANNEL => self.channel(r),
            op::MESSAGE => self.message(r, only),
            op::METADATA => self.metadata(r),
            _ => Ok(()),
        }
    }

    fn schema(&mut self, r: &RecordRef<'_>) -> Result<(), String> {
        match mcap::parse_record(r.opcode, r.body) {
            Ok(mcap::records::Record::Schema { header, .. }) => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
                Ok(())
            }
            Ok(_) => Ok(()),
            Err(e) => Err(e.to_string()),
        }
    }

    /// A channel's first definition counts; a repeat is ignored.
    fn channel(&mut self, r: &RecordRef<'_>) -> Result<(), String> {
        match mcap::parse_record(r.opcode, r.body) {
            Ok(mcap::records::Record::Channel(c)) => {
                if !self.chans.contains_key(&c.id) {
                    let ch = Chan::new(c.topic, c.message_encoding, c.schema_id);
                    self.chans.insert(c.id, ch);
                }
                Ok(())
            }
            Ok(_) => Ok(()),
            Err(e) => Err(e.to_string()),
        }
    }

    /// A message joins its channel's columns when the channel is JSON and
    /// of a wanted axis; one of an undefined channel is counted.
    fn message(&mut self, r: &RecordRef<'_>, only: Option<&str>) -> Result<(), String> {
        let mut c = Cur { b: r.body, p: 0 };
        let (Some(id), Some(_seq), Some(log_time), Some(_pub)) =
            (c.u16(), c.u32(), c.u64(), c.u64())
        else {
            return Err(format!(
                "message record of {} bytes is shorter than its 22-byte header",
                r.body.len()
            ));
        };
        let data = &r.body[22..];
        let Some(ch) = self.chans.get_mut(&id) else {
            let e = self.orphan_messages.entry(id).or_insert((0, r.offset));
            e.0 += 1;
            return Ok(());
        };
        let wanted = match (&ch.axis, only) {
            (Some(a), Some(o)) => a == o,
            (Some(_), None) => true,
            (None, _) => false,
        };
        if !wanted || ch.encoding != "json" {
            ch.skipped += 1;
            return Ok(());
        }
        if let Err(e) = ch.push(log_time, data) {
            ch.bad_messages += 1;
            if ch.first_bad.is_none() {
                ch.first_bad = Some(format!(
                    "message with log_time {log_time} ns in the record at byte offset {}{}: {e}",
                    r.offset,
                    r.in_chunk
                        .map(|c| format!(" (chunk offset {c})"))
                        .unwrap_or_default()
                ));
            }
        }
        Ok(())
    }

    /// `run` metadata (for one axis, or all), and the live logger's
    /// `capture` report.
    fn metadata(&mut self, r: &RecordRef<'_>) -> Result<(), String> {
        match mcap::parse_record(r.opcode, r.body) {
            Ok(mcap::records::Record::Metadata(m)) if m.name == "capture" => {
                // The live logger's loss report, as `capture_<key>` metadata.
                for (k, v) in m.metadata {
                    self.meta_all.insert(format!("capture_{k}"), v);
                }
                Ok(())
            }
            Ok(mcap::records::Record::Metadata(m)) if m.name == "run" => {
                match m.metadata.get("axis") {
                    Some(a) => self
                        .meta_axis
                        .entry(a.clone())
                        .or_default()
                        .extend(m.metadata),
                    None => self.meta_all.extend(m.metadata),
                }
                Ok(())
            }
            Ok(_) => Ok(()),
            Err(e) => Err(e.to_string()),
        }
    }

    /// Warnings for messages that were not read: those of undefined
    /// channels, and those of topics outside `/fms/<axis>/<source>`.
    fn warn_unread(&self, file: &str, warnings: &mut Vec<Warning>) {
        for (id, (n, off)) in &self.orphan_messages {
            warnings.push(Warning {
                file: file.into(),
                location: format!("channel id {id}"),
                message: format!(
                    "{n} messages (first in the record at byte offset {off}) refer to a channel that is never defined: dropped"
                ),
            });
        }
        for c in self.chans.values() {
            if c.axis.is_none() {
                warnings.push(Warning {
                    file: file.into(),
                    location: format!("channel {}", c.topic),
                    message: format!(
                        "topic is not /fms/<axis>/<source>: its {} messages were not read",
                        c.skipped
                    ),
                });
            }
        }
    }
}

/// The file, buffered for the record walk (1 MiB reads).
pub(super) fn open(path: &Path) -> Result<std::io::BufReader<std::fs::File>, IngestError> {
    let f = std::fs::File::open(path).map_err(|e| IngestError::io(path, "read", e))?;
    Ok(std::io::BufReader::with_capacity(1 << 20, f))
}

/// Reads one axis of an MCAP file; with `axis: None` the file must hold one
/// axis. The file is streamed chunk by chunk ([`walk_records`]): memory is
/// the output columns plus one chunk, not the file.
pub fn read(path: &Path, axis: Option<&str>) -> Result<RunLog, IngestError> {
    read_from(path, open(path)?, axis)
}

/// [`read`] on bytes in memory (`path` names them in messages).
pub fn read_bytes(path: &Path, bytes: &[u8], axis: Option<&str>) -> Result<RunLog, IngestError> {
    read_from(path, std::io::Cursor::new(bytes), axis)
}

/// [`read`] from any seekable source (`path` names it in messages).
pub fn read_from<R: Read + Seek + Send>(
    path: &Path,
    src: R,
    axis: Option<&str>,
) -> Result<RunLog, IngestError> {
    let file = origin(path);
    let (axes, mut logs) = read_axes(path, src, axis)?;
    match axis {
        Some(a) if logs.is_empty() => {
            if axes.is_empty() {
                // Distinguish "no such axis" from "no axis at all".
                return Err(IngestError::AxisNotFound {
                    file,
                    axis: a.into(),
                    found: "none".into(),
                });
            }
            Err(IngestError::AxisNotFound {
                file,
                axis: a.into(),
                found: axes.join(", "),
            })
        }
        Some(_) => Ok(logs.remove(0)),
        None if logs.len() == 1 => Ok(logs.remove(0)),
        None if logs.is_empty() => Err(IngestError::NoAxis { file }),
        None => Err(IngestError::AxisRequired {
            file,
            found: axes.join(", "),
        }),
    }
}

/// Reads every axis of an MCAP file, sorted by axis name.
pub fn read_all(path: &Path) -> Result<Vec<RunLog>, IngestError> {
    read_all_from(path, open(path)?)
}

/// [`read_all`] on bytes in memory.
pub fn read_all_bytes(path: &Path, bytes: &[u8]) -> Result<Vec<RunLog>, IngestError> {
    read_all_from(path, std::io::Cursor::new(bytes))
}

/// [`read_all`] from any seekable source.
pub fn read_all_from<R: Read + Seek + Send>(
    path: &Path,
    src: R,
) -> Result<Vec<RunLog>, IngestError> {
    let (_, logs) = read_axes(path, src, None)?;
    if logs.is_empty() {
        return Err(IngestError::NoAxis { file: origin(path) });
    }
    Ok(logs)
}

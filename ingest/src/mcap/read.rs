//! From the channels' messages to one table per axis: parsing, sorting, aligning the channels on one time base.

use super::*;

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
    let mut st = Reading {
        schemas: BTreeMap::new(),
        chans: BTreeMap::new(),
        meta_all: BTreeMap::new(),
        meta_axis: BTreeMap::new(),
        orphan_messages: BTreeMap::new(),
    };
    let mut stop_warning: Option<Warning> = None;
    let malformed = |r: &RecordRef<'_>, e: String| Warning {
        file: file.clone(),
        location: format!("{} record at byte offset {}", opname(r.opcode), r.offset),
        message: match r.in_chunk {
            Some(c) => format!("{e} (at offset {c} inside the chunk); stopped reading here"),
            None => format!("{e}; stopped reading here"),
        },
    };
    walk_records(path, src, &mut warnings, table_records, |r| {
        match r.opcode {
            op::SCHEMA => match mcap::parse_record(r.opcode, r.body) {
                Ok(mcap::records::Record::Schema { header, .. }) => {
                    st.schemas.insert(header.id, (header.name, header.encoding));
                }
                Ok(_) => {}
                Err(e) => {
                    stop_warning = Some(malformed(r, e.to_string()));
                    return Ok(false);
                }
            },
            op::CHANNEL => match mcap::parse_record(r.opcode, r.body) {
                Ok(mcap::records::Record::Channel(c)) => {
                    if st.chans.contains_key(&c.id) {
                        return Ok(true);
                    }
                    let axis = parse_topic(&c.topic).map(|(a, _)| a.to_string());
                    st.chans.insert(
                        c.id,
                        Chan {
                            topic: c.topic,
                            axis,
                            encoding: c.message_encoding,
                            schema_id: c.schema_id,
                            keys: Vec::new(),
                            times: Vec::new(),
                            values: Vec::new(),
                            skipped: 0,
                            bad_messages: 0,
                            first_bad: None,
                            non_numeric: BTreeMap::new(),
                            non_finite: 0,
                            t_key: 0,
                        },
                    );
                }
                Ok(_) => {}
                Err(e) => {
                    stop_warning = Some(malformed(r, e.to_string()));
                    return Ok(false);
                }
            },
            op::MESSAGE => {
                let mut c = Cur { b: r.body, p: 0 };
                let (Some(id), Some(_seq), Some(log_time), Some(_pub)) =
                    (c.u16(), c.u32(), c.u64(), c.u64())
                else {
                    stop_warning = Some(malformed(
                        r,
                        format!(
                            "message record of {} bytes is shorter than its 22-byte header",
                            r.body.len()
                        ),
                    ));
                    return Ok(false);
                };
                let data = &r.body[22..];
                let Some(ch) = st.chans.get_mut(&id) else {
                    let e = st.orphan_messages.entry(id).or_insert((0, r.offset));
                    e.0 += 1;
                    return Ok(true);
                };
                let wanted = match (&ch.axis, only) {
                    (Some(a), Some(o)) => a == o,
                    (Some(_), None) => true,
                    (None, _) => false,
                };
                if !wanted || ch.encoding != "json" {
                    ch.skipped += 1;
                    return Ok(true);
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
            }
            op::METADATA => match mcap::parse_record(r.opcode, r.body) {
                Ok(mcap::records::Record::Metadata(m)) if m.name == "capture" => {
                    // The live logger's loss report, as `capture_<key>` metadata.
                    for (k, v) in m.metadata {
                        st.meta_all.insert(format!("capture_{k}"), v);
                    }
                }
                Ok(mcap::records::Record::Metadata(m)) if m.name == "run" => {
                    match m.metadata.get("axis") {
                        Some(a) => st
                            .meta_axis
                            .entry(a.clone())
                            .or_default()
                            .extend(m.metadata),
                        None => st.meta_all.extend(m.metadata),
                    }
                }
                Ok(_) => {}
                Err(e) => {
                    stop_warning = Some(malformed(r, e.to_string()));
                    return Ok(false);
                }
            },
            _ => {}
        }
        Ok(true)
    })?;
    warnings.extend(stop_warning);
    for (id, (n, off)) in &st.orphan_messages {
        warnings.push(Warning {
            file: file.clone(),
            location: format!("channel id {id}"),
            message: format!(
                "{n} messages (first in the record at byte offset {off}) refer to a channel that is never defined: dropped"
            ),
        });
    }
    let mut axes: Vec<String> = st.chans.values().filter_map(|c| c.axis.clone()).collect();
    axes.sort();
    axes.dedup();
    for c in st.chans.values() {
        if c.axis.is_none() {
            warnings.push(Warning {
                file: file.clone(),
                location: format!("channel {}", c.topic),
                message: format!(
                    "topic is not /fms/<axis>/<source>: its {} messages were not read",
                    c.skipped
                ),
            });
        }
    }
    let mut logs = Vec::new();
    for axis in &axes {
        if only.is_some_and(|o| o != axis) {
            continue;
        }
        logs.push(assemble(&file, axis, &mut st, &warnings)?);
    }
    Ok((axes, logs))
}

pub(super) fn assemble(
    file: &str,
    axis: &str,
    st: &mut Reading,
    file_warnings: &[Warning],
) -> Result<RunLog, IngestError> {
    let mut warnings = file_warnings.to_vec();
    let warn = |w: &mut Vec<Warning>, loc: String, msg: String| {
        w.push(Warning {
            file: file.into(),
            location: loc,
            message: msg,
        })
    };
    let mut ids: Vec<u16> = st
        .chans
        .iter()
        .filter(|(_, c)| c.axis.as_deref() == Some(axis))
        .map(|(id, _)| *id)
        .collect();
    ids.sort_by(|a, b| st.chans[a].topic.cmp(&st.chans[b].topic).then(a.cmp(b)));
    let mut unknown_encoding: Option<IngestError> = None;
    let mut used = Vec::new();
    for id in ids {
        let ch = st.chans.get_mut(&id).expect("id from map");
        if ch.encoding != "json" {
            warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "message encoding `{}` is not `json`: dropped its {} messages",
                    ch.encoding, ch.skipped
                ),
            );
            unknown_encoding.get_or_insert(IngestError::UnknownEncoding {
                file: file.into(),
                channel: ch.topic.clone(),
                channel_id: id,
                encoding: ch.encoding.clone(),
            });
            continue;
        }
        match st.schemas.get(&ch.schema_id) {
            Some((_, enc)) if enc == "jsonschema" => {}
            Some((name, enc)) => warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "schema `{name}` has encoding `{enc}`, expected `jsonschema`; read the JSON messages anyway"
                ),
            ),
            None => warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                "no jsonschema schema; read the JSON messages anyway".into(),
            ),
        }
        if ch.bad_messages > 0 {
            warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "dropped {} messages that are not flat JSON objects; first: {}",
                    ch.bad_messages,
                    ch.first_bad.as_deref().unwrap_or("")
                ),
            );
        }
        for (k, n) in &ch.non_numeric {
            warn(
                &mut warnings,
                format!("channel {} key {k}", ch.topic),
                format!("value is not a number in {n} messages: left missing there"),
            );
        }
        if ch.non_finite > 0 {
            warn(
                &mut warnings,
                format!("channel {}", ch.topic),
                format!(
                    "{} values overflow f64 (not finite): left missing",
                    ch.non_finite
                ),
            );
        }
        if let Some(ti) = ch.keys.iter().position(|k| k == "t") {
            ch.t_key = ti;
            warn(
                &mut warnings,
                format!("channel {} key t", ch.topic),
                "a message key `t` is ignored: time comes from log_time".into(),
            );
            ch.keys.remove(ti);
            ch.values.remove(ti);
        }
        if ch.times.is_empty() {
            continue;
        }
        sort_dedup(ch, file, &mut warnings);
        used.push(id);
    }
    // Which channel supplies each signal: the first by topic.
    let mut owner: BTreeMap<String, u16> = BTreeMap::new();
    let mut first_seen: BTreeMap<String, usize> = BTreeMap::new();
    for &id in &used {
        let ch = &st.chans[&id];
        for k in &ch.keys {
            if let Some(first) = owner.get(k) {
                warn(
                    &mut warnings,
                    format!("channel {} key {k}", ch.topic),
                    format!(
                        "signal also on channel {}: kept that one, dropped this one",
                        st.chans[first].topic
                    ),
                );
            } else {
                owner.insert(k.clone(), id);
                first_seen.insert(k.clone(), first_seen.len());
            }
        }
    }
    // One channel, or channels all at the same times (as `write` and the
    // logger make them): the first one's times are the base (moved, not
    // copied), the others' are dropped at once. Otherwise the sorted union.
    let same_times = !used.is_empty()
        && used[1..]
            .iter()
            .all(|id| st.chans[id].times == st.chans[&used[0]].times);
    let shared = same_times.then(|| {
        for id in &used[1..] {
            st.chans.get_mut(id).expect("used").times = Vec::new();
        }
        let ch = &st.chans[&used[0]];
        (ch.times.len(), median_interval_ns(&ch.times))
    });
    // Sources before the times are taken over by the table.
    let sources = used
        .iter()
        .map(|id| {
            let ch = &st.chans[id];
            let (samples, median_interval_s) =
                shared.unwrap_or_else(|| (ch.times.len(), median_interval_ns(&ch.times)));
            Source {
                name: ch.topic.clone(),
                signals: ch
                    .keys
                    .iter()
                    .filter(|k| owner.get(*k) == Some(id))
                    .cloned()
                    .collect(),
                samples,
                median_interval_s,
            }
        })
        .collect();
    let base: Vec<u64> = if same_times {
        let ch = st.chans.get_mut(&used[0]).expect("used");
        std::mem::take(&mut ch.times)
    } else {
        let mut b: Vec<u64> = used
            .iter()
            .flat_map(|id| st.chans[id].times.iter().copied())
            .collect();
        b.sort_unstable();
        b.dedup();
        b
    };
    let mut names: Vec<&String> = owner.keys().collect();
    // Contract signals in the contract's order, then the others as first seen.
    names.sort_by_key(|n| (contract_rank(n), first_seen[n.as_str()]));
    let mut aligned: BTreeMap<u16, Vec<RawColumn>> = BTreeMap::new();
    for &id in &used {
        let ch = st.chans.get_mut(&id).expect("used");
        let mine: Vec<usize> = (0..ch.keys.len())
            .filter(|&k| owner.get(&ch.keys[k]) == Some(&id))
            .collect();
        let tc: &[u64] = if ch.times.is_empty() {
            &base
        } else {
            &ch.times
        };
        let cols = align(
            file,
            &ch.topic,
            &ch.keys,
            &mut ch.values,
            tc,
            &mine,
            &base,
            &mut warnings,
        );
        aligned.insert(id, cols);
        // Sources are made and the signals placed: the times can go.
        ch.times = Vec::new();
    }
    // The time column reuses the base's buffer (u64 ns → f64 s in place).
    let t_s: Vec<f64> = base.into_iter().map(|ns| ns as f64 / 1e9).collect();
    let mut columns = vec![RawColumn::full("t".into(), t_s)];
    for name in names {
        let id = owner[name];
        let cols = aligned.get_mut(&id).expect("aligned");
        let i = cols
            .iter()
            .position(|c| &c.name == name)
            .expect("aligned col");
        columns.push(cols.swap_remove(i));
    }
    drop(aligned);
    let mut meta = st.meta_all.clone();
    if let Some(m) = st.meta_axis.get(axis) {
        meta.extend(m.clone());
    }
    let result = RunLog::from_raw(
        file,
        axis.into(),
        meta,
        columns,
        RowLabel::Time,
        warnings,
        Some(sources),
    );
    match (result, unknown_encoding) {
        (Err(IngestError::MissingSignal { .. }), Some(e)) => Err(e),
        (r, _) => r,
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

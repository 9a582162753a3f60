//! One axis's table from its channels' messages: the channels' checks, which channel owns each signal, the time base, the aligned columns.

use super::*;

fn warn(warnings: &mut Vec<Warning>, file: &str, location: String, message: String) {
    warnings.push(Warning {
        file: file.into(),
        location,
        message,
    })
}

/// The table of `axis` from the channels read, with the file's warnings.
pub(super) fn assemble(
    file: &str,
    axis: &str,
    st: &mut Reading,
    file_warnings: &[Warning],
) -> Result<RunLog, IngestError> {
    let mut warnings = file_warnings.to_vec();
    let (used, unknown_encoding) = usable_channels(file, axis, st, &mut warnings);
    let owners = signal_owners(file, st, &used, &mut warnings);
    let (sources, base) = time_base(st, &used, &owners.owner);
    let columns = aligned_columns(file, st, &used, &owners, base, &mut warnings);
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

/// The axis's channels with messages to read, by topic, each checked and
/// sorted by time; and the error for the first channel that is not JSON
/// (it explains a required signal that is then missing).
fn usable_channels(
    file: &str,
    axis: &str,
    st: &mut Reading,
    warnings: &mut Vec<Warning>,
) -> (Vec<u16>, Option<IngestError>) {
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
                warnings,
                file,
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
        warn_schema(file, ch, &st.schemas, warnings);
        warn_messages(file, ch, warnings);
        drop_t_key(file, ch, warnings);
        if ch.times.is_empty() {
            continue;
        }
        sort_dedup(ch, file, warnings);
        used.push(id);
    }
    (used, unknown_encoding)
}

/// A channel whose schema is not `jsonschema` is read anyway, with a warning.
fn warn_schema(
    file: &str,
    ch: &Chan,
    schemas: &BTreeMap<u16, (String, String)>,
    warnings: &mut Vec<Warning>,
) {
    match schemas.get(&ch.schema_id) {
        Some((_, enc)) if enc == "jsonschema" => {}
        Some((name, enc)) => warn(
            warnings,
            file,
            format!("channel {}", ch.topic),
            format!(
                "schema `{name}` has encoding `{enc}`, expected `jsonschema`; read the JSON messages anyway"
            ),
        ),
        None => warn(
            warnings,
            file,
            format!("channel {}", ch.topic),
            "no jsonschema schema; read the JSON messages anyway".into(),
        ),
    }
}

/// What the channel's messages lost while they were read.
fn warn_messages(file: &str, ch: &Chan, warnings: &mut Vec<Warning>) {
    if ch.bad_messages > 0 {
        warn(
            warnings,
            file,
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
            warnings,
            file,
            format!("channel {} key {k}", ch.topic),
            format!("value is not a number in {n} messages: left missing there"),
        );
    }
    if ch.non_finite > 0 {
        warn(
            warnings,
            file,
            format!("channel {}", ch.topic),
            format!(
                "{} values overflow f64 (not finite): left missing",
                ch.non_finite
            ),
        );
    }
}

/// Time comes from `log_time`: a message key `t` is dropped, with a warning.
fn drop_t_key(file: &str, ch: &mut Chan, warnings: &mut Vec<Warning>) {
    if let Some(ti) = ch.keys.iter().position(|k| k == "t") {
        ch.t_key = ti;
        warn(
            warnings,
            file,
            format!("channel {} key t", ch.topic),
            "a message key `t` is ignored: time comes from log_time".into(),
        );
        ch.keys.remove(ti);
        ch.values.remove(ti);
    }
}

/// Which channel supplies each signal, and in which order the signals were
/// first seen.
struct Owners {
    owner: BTreeMap<String, u16>,
    first_seen: BTreeMap<String, usize>,
}

/// Each signal's channel: the first by topic; a later one's copy is dropped.
fn signal_owners(file: &str, st: &Reading, used: &[u16], warnings: &mut Vec<Warning>) -> Owners {
    let mut owner: BTreeMap<String, u16> = BTreeMap::new();
    let mut first_seen: BTreeMap<String, usize> = BTreeMap::new();
    for &id in used {
        let ch = &st.chans[&id];
        for k in &ch.keys {
            if let Some(first) = owner.get(k) {
                warn(
                    warnings,
                    file,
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
    Owners { owner, first_seen }
}

/// The channels as the table's sources, and the time base.
///
/// One channel, or channels all at the same times (as `write` and the
/// logger make them): the first one's times are the base (moved, not
/// copied), the others' are dropped at once. Otherwise the sorted union.
fn time_base(
    st: &mut Reading,
    used: &[u16],
    owner: &BTreeMap<String, u16>,
) -> (Vec<Source>, Vec<u64>) {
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
    (sources, base)
}

/// `t` and every signal on the time base `base`: contract signals in the
/// contract's order, then the others as first seen.
fn aligned_columns(
    file: &str,
    st: &mut Reading,
    used: &[u16],
    owners: &Owners,
    base: Vec<u64>,
    warnings: &mut Vec<Warning>,
) -> Vec<RawColumn> {
    let Owners { owner, first_seen } = owners;
    let mut names: Vec<&String> = owner.keys().collect();
    names.sort_by_key(|n| (contract_rank(n), first_seen[n.as_str()]));
    let mut aligned: BTreeMap<u16, Vec<RawColumn>> = BTreeMap::new();
    for &id in used {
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
            warnings,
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
    columns
}

//! One time base for an axis's channels: each channel's messages sorted and
//! de-duplicated, then aligned on the union of their times (see the module
//! doc of `mcap` for the rule: interpolated inside a channel's usual
//! interval, missing elsewhere).

use super::*;

/// Sorts a channel's messages by log_time (MCAP allows any file order) and
/// drops repeated log_times, keeping the first in file order.
pub(super) fn sort_dedup(ch: &mut Chan, file: &str, warnings: &mut Vec<Warning>) {
    let sorted = ch.times.windows(2).all(|w| w[0] < w[1]);
    if sorted {
        return;
    }
    let mut idx: Vec<usize> = (0..ch.times.len()).collect();
    idx.sort_by_key(|&i| ch.times[i]);
    let mut keep = Vec::with_capacity(idx.len());
    let mut dups = Vec::new();
    for i in idx {
        match keep.last() {
            Some(&j) if ch.times[j] == ch.times[i] => dups.push(ch.times[i]),
            _ => keep.push(i),
        }
    }
    if !dups.is_empty() {
        let shown: Vec<String> = dups.iter().take(5).map(|t| format!("{t} ns")).collect();
        warnings.push(Warning {
            file: file.into(),
            location: format!("channel {}", ch.topic),
            message: format!(
                "dropped {} messages whose log_time repeats an earlier message's (kept the first): {}{}",
                dups.len(),
                shown.join(", "),
                if dups.len() > 5 { " ..." } else { "" }
            ),
        });
    }
    ch.times = keep.iter().map(|&i| ch.times[i]).collect();
    for v in &mut ch.values {
        *v = keep.iter().map(|&i| v[i]).collect();
    }
}

/// The median interval of message times in ns, in seconds (as
/// `median_interval` of the times in seconds, without holding them).
pub(super) fn median_interval_ns(ns: &[u64]) -> Option<f64> {
    crate::runlog::median_of(ns.len().checked_sub(1)?, || {
        ns.windows(2).map(|w| w[1] as f64 / 1e9 - w[0] as f64 / 1e9)
    })
}

/// Puts a channel's signals `keys` (indices into `names`/`values`, its
/// messages at times `tc`) on the time base (see the module docs). Where
/// the channel's times are the base, its value buffers are moved, not copied.
#[allow(clippy::too_many_arguments)]
pub(super) fn align(
    file: &str,
    topic: &str,
    names: &[String],
    values: &mut [Vec<f64>],
    tc: &[u64],
    keys: &[usize],
    base: &[u64],
    warnings: &mut Vec<Warning>,
) -> Vec<RawColumn> {
    if tc == base {
        return moved_columns(names, values, keys);
    }
    let median = median_step(tc);
    let max_step = median.saturating_add(median / 2);
    let mut cols: Vec<RawColumn> = keys
        .iter()
        .map(|&k| RawColumn {
            name: names[k].clone(),
            values: Vec::with_capacity(base.len()),
            valid: Some(Vec::with_capacity(base.len())),
            finite: false,
        })
        .collect();
    let lost = interpolate(&mut cols, values, keys, tc, base, max_step);
    warn_lost(file, topic, &cols, tc, median, &lost, warnings);
    cols
}

/// The channel's value buffers as they are, its times being the base; a
/// NaN (absent in that message) becomes a missing value.
fn moved_columns(names: &[String], values: &mut [Vec<f64>], keys: &[usize]) -> Vec<RawColumn> {
    keys.iter()
        .map(|&k| {
            let mut v = std::mem::take(&mut values[k]);
            let valid = v
                .iter()
                .any(|x| x.is_nan())
                .then(|| v.iter().map(|x| !x.is_nan()).collect());
            if valid.is_some() {
                for x in &mut v {
                    if x.is_nan() {
                        *x = 0.0;
                    }
                }
            }
            RawColumn {
                name: names[k].clone(),
                values: v,
                valid,
                finite: false,
            }
        })
        .collect()
}

/// The median interval between the times `tc` (0 for fewer than two).
fn median_step(tc: &[u64]) -> u64 {
    let mut dts: Vec<u64> = tc.windows(2).map(|w| w[1] - w[0]).collect();
    if dts.is_empty() {
        0
    } else {
        let m = dts.len() / 2;
        *dts.select_nth_unstable(m).1
    }
}

/// The base rows a channel has no value for: before its first message,
/// after its last, and inside its gaps (each gap once).
struct Lost {
    before: usize,
    after: usize,
    in_gaps: usize,
    gaps: Vec<(u64, u64)>,
}

/// Pushes onto `cols` each signal's value at every base time: taken at a
/// message's time, interpolated between two messages at most `max_step`
/// apart, missing elsewhere.
fn interpolate(
    cols: &mut [RawColumn],
    values: &[Vec<f64>],
    keys: &[usize],
    tc: &[u64],
    base: &[u64],
    max_step: u64,
) -> Lost {
    let (mut before, mut after, mut in_gaps) = (0usize, 0usize, 0usize);
    let mut gaps: Vec<(u64, u64)> = Vec::new();
    let mut j = 0usize;
    for &b in base {
        while j + 1 < tc.len() && tc[j + 1] <= b {
            j += 1;
        }
        // tc[j] <= b < tc[j+1] (when both exist)
        let exact = tc[j] == b;
        let (lo, hi, w) = if exact {
            (j, j, 0.0)
        } else if b < tc[0] {
            before += 1;
            push_missing(cols);
            continue;
        } else if j + 1 >= tc.len() {
            after += 1;
            push_missing(cols);
            continue;
        } else if tc[j + 1] - tc[j] > max_step {
            in_gaps += 1;
            if gaps.last() != Some(&(tc[j], tc[j + 1])) {
                gaps.push((tc[j], tc[j + 1]));
            }
            push_missing(cols);
            continue;
        } else {
            (j, j + 1, (b - tc[j]) as f64 / (tc[j + 1] - tc[j]) as f64)
        };
        for (c, &k) in cols.iter_mut().zip(keys) {
            let (a, z) = (values[k][lo], values[k][hi]);
            let v = if exact { a } else { a + (z - a) * w };
            let ok = !v.is_nan();
            c.values.push(if ok { v } else { 0.0 });
            c.valid.as_mut().expect("some").push(ok);
        }
    }
    Lost {
        before,
        after,
        in_gaps,
        gaps,
    }
}

/// Says which rows of the channel's signals were left missing, and why.
fn warn_lost(
    file: &str,
    topic: &str,
    cols: &[RawColumn],
    tc: &[u64],
    median: u64,
    lost: &Lost,
    warnings: &mut Vec<Warning>,
) {
    let Lost {
        before,
        after,
        in_gaps,
        ref gaps,
    } = *lost;
    let sig: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
    let sig = sig.join(", ");
    if before + after > 0 {
        warnings.push(Warning {
            file: file.into(),
            location: format!("channel {topic}"),
            message: format!(
                "{before} rows before its first message (t={} s) and {after} after its last (t={} s) have no value for {sig}: left missing, not extrapolated",
                tc[0] as f64 / 1e9,
                tc[tc.len() - 1] as f64 / 1e9
            ),
        });
    }
    if in_gaps > 0 {
        let shown: Vec<String> = gaps
            .iter()
            .take(5)
            .map(|(a, b)| format!("{} s..{} s", *a as f64 / 1e9, *b as f64 / 1e9))
            .collect();
        warnings.push(Warning {
            file: file.into(),
            location: format!("channel {topic}"),
            message: format!(
                "{} gaps longer than 1.5× its median interval of {} s ({}{}): {in_gaps} rows have no value for {sig}: left missing, not interpolated",
                gaps.len(),
                median as f64 / 1e9,
                shown.join(", "),
                if gaps.len() > 5 { ", ..." } else { "" }
            ),
        });
    }
}

pub(super) fn push_missing(cols: &mut [RawColumn]) {
    for c in cols {
        c.values.push(0.0);
        c.valid.as_mut().expect("some").push(false);
    }
}

//! [`RunLog`]: one axis of one test run as a polars table, and the single
//! place where every reader's raw columns are validated and cleaned.

// Row loops index several parallel columns at once.
#![allow(clippy::needless_range_loop)]

use std::collections::BTreeMap;
use std::fmt::Write as _;

use polars::prelude::*;

use crate::error::{IngestError, Warning};

/// The signals of the log-format contract: `(name, unit, required)`.
pub const SIGNALS: &[(&str, &str, bool)] = &[
    ("t", "s", true),
    ("demand_pos", "deg", true),
    ("demand_vel", "deg/s", false),
    ("demand_acc", "deg/s²", false),
    ("command_pos", "deg", false),
    ("command_vel", "deg/s", false),
    ("command_acc", "deg/s²", false),
    ("pos", "deg", true),
    ("vel", "deg/s", false),
    ("dp", "bar", false),
    ("dp_demand", "bar", false),
    ("drive", "V", false),
    ("current", "mA", false),
    ("supply_pressure", "bar", false),
    ("oil_temp", "°C", false),
];

/// The signals every log must carry.
pub const REQUIRED: [&str; 3] = ["t", "demand_pos", "pos"];

/// The unit of a contract signal, `None` for a column outside the contract.
pub fn unit_of(name: &str) -> Option<&'static str> {
    SIGNALS.iter().find(|s| s.0 == name).map(|s| s.1)
}

/// Position of a signal in the contract's table (unknown columns sort after).
pub(crate) fn contract_rank(name: &str) -> usize {
    SIGNALS
        .iter()
        .position(|s| s.0 == name)
        .unwrap_or(SIGNALS.len())
}

/// One axis of one run: the table (column `t` first, all columns f64; an
/// optional signal may have missing values, never NaN), the run metadata
/// (always holding `axis`), and every warning the reader raised.
#[derive(Debug, Clone)]
pub struct RunLog {
    pub axis: String,
    pub frame: DataFrame,
    pub meta: BTreeMap<String, String>,
    pub warnings: Vec<Warning>,
    /// Where the signals came from before alignment: one entry per MCAP
    /// channel, or one `table` entry for CSV, Parquet and in-memory logs.
    pub sources: Vec<Source>,
}

/// One source of signals as it was in the file, before alignment.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    /// MCAP topic, or `table`.
    pub name: String,
    pub signals: Vec<String>,
    /// Messages (MCAP) or rows kept.
    pub samples: usize,
    /// Median time between samples; `None` with fewer than two samples.
    pub median_interval_s: Option<f64>,
}

impl Source {
    /// The nominal rate, 1 / median interval.
    pub fn rate_hz(&self) -> Option<f64> {
        self.median_interval_s.filter(|&d| d > 0.0).map(|d| 1.0 / d)
    }
}

/// Median of successive differences (`None` below two samples).
pub(crate) fn median_interval(t: &[f64]) -> Option<f64> {
    median_of(t.len().checked_sub(1)?, || {
        t.windows(2).map(|w| w[1] - w[0])
    })
}

/// The median (the element at sorted position n / 2 under `total_cmp`) of
/// the `n` values `values()` yields. Regular sampling gives few distinct
/// intervals: they are counted in a small table without holding the
/// values; past 32 distinct ones the values are collected and selected.
pub(crate) fn median_of<I: Iterator<Item = f64>>(n: usize, values: impl Fn() -> I) -> Option<f64> {
    if n == 0 {
        return None;
    }
    let m = n / 2;
    let mut table: Vec<(u64, usize)> = Vec::with_capacity(32);
    let mut few = true;
    // Where each value was last found in the table, by a hash of its bits
    // into 64 slots: a regular clock's intervals (a 4 kHz clock's rounding
    // gives 21 distinct ones over 10 minutes) then cost one probe each,
    // not a search of the table; this runs serially after a parallel read.
    const SLOTS: usize = 64;
    let slot = |bits: u64| (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 58) as usize;
    let mut slot_of = [usize::MAX; SLOTS];
    for x in values() {
        let bits = x.to_bits();
        let h = slot(bits);
        if let Some(e) = table.get_mut(slot_of[h]).filter(|e| e.0 == bits) {
            e.1 += 1;
            continue;
        }
        match table.iter().position(|e| e.0 == bits) {
            Some(i) => {
                table[i].1 += 1;
                slot_of[h] = i;
            }
            None if table.len() < 32 => {
                table.push((bits, 1));
                slot_of[h] = table.len() - 1;
            }
            None => {
                few = false;
                break;
            }
        }
    }
    if few {
        table.sort_by(|a, b| f64::from_bits(a.0).total_cmp(&f64::from_bits(b.0)));
        let mut seen = 0usize;
        for (bits, count) in table {
            seen += count;
            if seen > m {
                return Some(f64::from_bits(bits));
            }
        }
        return None;
    }
    let mut d: Vec<f64> = values().collect();
    Some(*d.select_nth_unstable_by(m, f64::total_cmp).1)
}

/// Seconds to 1 ns, trailing zeros trimmed (`0.00025`, not `0.0002500000000000002`).
pub(crate) fn fmt_s(x: f64) -> String {
    let s = format!("{x:.9}");
    let s = s.trim_end_matches('0');
    s.strip_suffix('.').unwrap_or(s).to_string()
}

/// Says where the kept time base jumps by more than 1.5× its median
/// interval: samples are missing there, and nothing fills them.
fn warn_time_gaps(file: &str, t: &[f64], median: Option<f64>, warnings: &mut Vec<Warning>) {
    let Some(m) = median else { return };
    let lim = 1.5 * m;
    let mut count = 0usize;
    let mut shown = Vec::new();
    for w in t.windows(2) {
        if w[1] - w[0] > lim {
            count += 1;
            if shown.len() < 5 {
                shown.push(format!("{} s..{} s", fmt_s(w[0]), fmt_s(w[1])));
            }
        }
    }
    if count > 0 {
        warnings.push(Warning {
            file: file.into(),
            location: "column t".into(),
            message: format!(
                "{count} gaps longer than 1.5× the median interval of {} s ({}{}): no samples there, none filled in",
                fmt_s(m),
                shown.join(", "),
                if count > shown.len() { ", ..." } else { "" }
            ),
        });
    }
}

/// The one source of a table: its columns after `t`, its rows, the median
/// interval of its `t`.
fn table_source(frame: &DataFrame, median_interval_s: Option<f64>) -> Vec<Source> {
    let names: Vec<String> = frame
        .get_column_names()
        .iter()
        .skip(1)
        .map(|s| s.to_string())
        .collect();
    vec![Source {
        name: "table".into(),
        signals: names,
        samples: frame.height(),
        median_interval_s,
    }]
}

/// The frame's complete `t` column.
fn t_of(frame: &DataFrame) -> &[f64] {
    frame
        .column("t")
        .ok()
        .and_then(|c| c.as_materialized_series().f64().ok())
        .and_then(|c| c.cont_slice().ok())
        .unwrap_or_default()
}

/// How rows are named in messages: CSV lines, Parquet rows, MCAP times.
#[derive(Debug, Clone)]
pub(crate) enum RowLabel {
    /// Row `i` is on line `lines[i]` of a text file.
    Lines(Vec<usize>),
    /// Row `i` is on line `i + first_line` of a text file.
    Line { first_line: usize },
    /// Row `i` is row `i` (0-based) of the file's table.
    Row,
    /// Rows are named by their time stamp.
    Time,
}

/// A column as a reader found it: values with a validity mask (`None` = all present).
#[derive(Debug, Clone)]
pub(crate) struct RawColumn {
    pub name: String,
    pub values: Vec<f64>,
    pub valid: Option<Vec<bool>>,
    /// Every value is known to be finite (the reader checked as it went);
    /// `false`: [`RunLog::from_raw`] checks.
    pub finite: bool,
}

impl RawColumn {
    pub fn full(name: String, values: Vec<f64>) -> Self {
        RawColumn {
            name,
            values,
            valid: None,
            finite: false,
        }
    }
    fn is_valid(&self, i: usize) -> bool {
        self.valid.as_ref().is_none_or(|v| v[i])
    }
}

/// Collects the rows dropped or blanked for one reason, to say exactly which.
#[derive(Default)]
struct Tally {
    count: usize,
    first: Vec<String>,
}

impl Tally {
    const SHOWN: usize = 5;
    fn add(&mut self, label: impl FnOnce() -> String) {
        self.count += 1;
        if self.first.len() < Self::SHOWN {
            self.first.push(label());
        }
    }
    fn describe(&self) -> String {
        let mut s = self.first.join(", ");
        if self.count > self.first.len() {
            let _ = write!(s, " and {} more", self.count - self.first.len());
        }
        s
    }
}

/// One raw column as a table column: the rows in `keep` (`kept` of them),
/// a non-finite value left missing (its rows tallied into `blanked`).
fn finish_column(
    c: RawColumn,
    keep: &[bool],
    kept: usize,
    name_row: &(dyn Fn(usize) -> String + Sync),
) -> (Column, Option<(String, Tally)>) {
    let n = c.values.len();
    // Fast path: every row kept, nothing missing, all finite: move the buffer.
    if kept == n && c.valid.is_none() && (c.finite || all_finite(&c.values)) {
        return (
            Float64Chunked::from_vec(c.name.as_str().into(), c.values).into_column(),
            None,
        );
    }
    let mut tally = Tally::default();
    let mut values = Vec::with_capacity(kept);
    let mut valid = Vec::with_capacity(kept);
    let mut any_missing = false;
    for i in 0..n {
        // An empty `keep`: every row is kept.
        if !keep.is_empty() && !keep[i] {
            continue;
        }
        let present = c.is_valid(i);
        let v = c.values[i];
        if present && !v.is_finite() {
            tally.add(|| format!("{} ({v})", name_row(i)));
        }
        let ok = present && v.is_finite();
        any_missing |= !ok;
        values.push(if ok { v } else { 0.0 });
        valid.push(ok);
    }
    let name = c.name;
    let series = if any_missing {
        let mut ca: Float64Chunked = values
            .iter()
            .zip(&valid)
            .map(|(v, ok)| ok.then_some(*v))
            .collect();
        ca.rename(name.as_str().into());
        ca
    } else {
        Float64Chunked::from_vec(name.as_str().into(), values)
    };
    let blanked = (tally.count > 0).then_some((name, tally));
    (series.into_column(), blanked)
}

/// Whether each value is greater than the one before (in blocks without
/// early exit, so that the compare vectorises).
fn strictly_increasing(v: &[f64]) -> bool {
    let (a, b) = (&v[..v.len().saturating_sub(1)], v.get(1..).unwrap_or(&[]));
    a.chunks(1024)
        .zip(b.chunks(1024))
        .all(|(x, y)| x.iter().zip(y).fold(true, |ok, (p, q)| ok & (p < q)))
}

/// Whether every value is finite (in blocks without early exit, so that
/// the compare vectorises).
fn all_finite(v: &[f64]) -> bool {
    v.chunks(1024)
        .all(|c| c.iter().fold(true, |ok, x| ok & x.is_finite()))
}

impl RunLog {
    /// Builds a log from complete columns, strictly: the required signals
    /// `t`, `demand_pos`, `pos` must be present, every value finite, `t`
    /// strictly increasing, all columns as long as `t`. `meta["axis"]` is set
    /// to `axis`.
    pub fn from_columns(
        axis: impl Into<String>,
        mut meta: BTreeMap<String, String>,
        columns: Vec<(String, Vec<f64>)>,
    ) -> Result<RunLog, IngestError> {
        let axis = axis.into();
        let file = "(in memory: RunLog::from_columns)".to_string();
        let found = columns
            .iter()
            .map(|c| c.0.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        for (i, (name, _)) in columns.iter().enumerate() {
            if columns[..i].iter().any(|c| &c.0 == name) {
                return Err(IngestError::DuplicateColumn {
                    file,
                    column: name.clone(),
                });
            }
        }
        for req in REQUIRED {
            if !columns.iter().any(|c| c.0 == req) {
                return Err(IngestError::MissingSignal {
                    file,
                    axis,
                    signal: req,
                    found,
                });
            }
        }
        let t = &columns.iter().find(|c| c.0 == "t").expect("checked").1;
        for (name, values) in &columns {
            if values.len() != t.len() {
                return Err(IngestError::LengthMismatch {
                    file,
                    column: name.clone(),
                    len: values.len(),
                    expected: t.len(),
                });
            }
            if let Some(row) = values.iter().position(|v| !v.is_finite()) {
                return Err(IngestError::NonFinite {
                    file,
                    column: name.clone(),
                    row,
                    value: values[row],
                });
            }
        }
        if let Some(row) = (1..t.len()).find(|&i| t[i] <= t[i - 1]) {
            return Err(IngestError::NonMonotonicTime {
                file,
                column: "t".into(),
                row,
                t_s: t[row],
                prev_s: t[row - 1],
            });
        }
        if t.is_empty() {
            return Err(IngestError::NoSamples {
                file,
                axis,
                why: "the columns are empty".into(),
            });
        }
        let height = t.len();
        meta.insert("axis".into(), axis.clone());
        let mut ordered = columns;
        let ti = ordered.iter().position(|c| c.0 == "t").expect("checked");
        let tcol = ordered.remove(ti);
        ordered.insert(0, tcol);
        let cols = ordered
            .into_iter()
            .map(|(n, v)| Float64Chunked::from_vec(n.as_str().into(), v).into_column())
            .collect();
        let frame = DataFrame::new(height, cols).map_err(|e| IngestError::Parse {
            file: "(in memory: RunLog::from_columns)".into(),
            location: "frame".into(),
            detail: e.to_string(),
        })?;
        Ok(RunLog {
            axis,
            sources: table_source(&frame, median_interval(t_of(&frame))),
            frame,
            meta,
            warnings: Vec::new(),
        })
    }

    /// A complete column as a slice: `None` if the column is absent or has
    /// missing values (see [`RunLog::column_with_gaps`]). The required
    /// signals are always complete.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        let col = self.frame.column(name).ok()?;
        col.as_materialized_series().f64().ok()?.cont_slice().ok()
    }

    /// Any f64 column, with `None` where a value is missing (a gap in a
    /// slower channel, a blanked NaN).
    pub fn column_with_gaps(&self, name: &str) -> Option<Vec<Option<f64>>> {
        let col = self.frame.column(name).ok()?;
        Some(col.as_materialized_series().f64().ok()?.iter().collect())
    }

    /// Column names in table order (`t` first).
    pub fn signals(&self) -> Vec<String> {
        self.frame
            .get_column_names()
            .into_iter()
            .map(|s| s.to_string())
            .collect()
    }

    /// Number of samples (rows).
    pub fn len(&self) -> usize {
        self.frame.height()
    }

    /// True when the log holds no sample (never true for a log a reader returned).
    pub fn is_empty(&self) -> bool {
        self.frame.height() == 0
    }

    /// The time column, seconds since the run started.
    pub fn t_s(&self) -> &[f64] {
        self.column("t")
            .expect("a RunLog always has a complete f64 `t` column")
    }

    /// Validates and cleans what a reader found, keeping the sound part:
    /// rows with a non-finite, repeated or backwards `t` are dropped; rows
    /// where a required signal is missing or non-finite are dropped; a
    /// non-finite optional value becomes missing. Each such action becomes a
    /// [`Warning`] that names the column and the first rows concerned.
    pub(crate) fn from_raw(
        file: &str,
        axis: String,
        mut meta: BTreeMap<String, String>,
        columns: Vec<RawColumn>,
        label: RowLabel,
        mut warnings: Vec<Warning>,
        sources: Option<Vec<Source>>,
    ) -> Result<RunLog, IngestError> {
        check_columns(file, &axis, &columns)?;
        let ti = columns.iter().position(|c| c.name == "t").expect("checked");
        // `t` apart (it labels rows by time while the others are consumed);
        // the others keep their order.
        let mut columns = columns;
        let t = columns.remove(ti);
        let n = t.values.len();
        let name_row = |i: usize| -> String {
            match &label {
                RowLabel::Lines(l) => format!("line {}", l[i]),
                RowLabel::Line { first_line } => format!("line {}", i + first_line),
                RowLabel::Row => format!("row {i}"),
                RowLabel::Time => format!("t={} s", t.values[i]),
            }
        };
        let req_idx: Vec<usize> = columns
            .iter()
            .enumerate()
            .filter(|(_, c)| REQUIRED.contains(&c.name.as_str()))
            .map(|(i, _)| i)
            .collect();
        let screen = Screen::rows(&t, &columns, &req_idx, &name_row);
        screen.warn(file, &columns, &req_idx, &mut warnings);
        let kept = screen.kept(n);
        if kept == 0 {
            return Err(IngestError::NoSamples {
                file: file.into(),
                axis,
                why: if n == 0 {
                    "the file holds no sample".into()
                } else {
                    format!("all {n} rows were dropped; see the warnings: {warnings:?}")
                },
            });
        }
        let keep = &screen.keep;
        let mut cols = finish_columns(file, columns, keep, kept, &name_row, &mut warnings);
        let (t_col, _) = finish_column(t, keep, kept, &|i| format!("row {i}"));
        cols.insert(0, t_col);
        let frame = DataFrame::new(kept, cols).map_err(|e| IngestError::Parse {
            file: file.into(),
            location: "frame".into(),
            detail: e.to_string(),
        })?;
        let median = median_interval(t_of(&frame));
        warn_time_gaps(file, t_of(&frame), median, &mut warnings);
        meta.insert("axis".into(), axis.clone());
        Ok(RunLog {
            axis,
            sources: sources.unwrap_or_else(|| table_source(&frame, median)),
            frame,
            meta,
            warnings,
        })
    }
}

fn warn_at(warnings: &mut Vec<Warning>, file: &str, location: String, message: String) {
    warnings.push(Warning {
        file: file.into(),
        location,
        message,
    })
}

/// Each column once, and every required signal among them.
fn check_columns(file: &str, axis: &str, columns: &[RawColumn]) -> Result<(), IngestError> {
    let found = columns
        .iter()
        .map(|c| c.name.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    for (i, c) in columns.iter().enumerate() {
        if columns[..i].iter().any(|d| d.name == c.name) {
            return Err(IngestError::DuplicateColumn {
                file: file.into(),
                column: c.name.clone(),
            });
        }
    }
    for req in REQUIRED {
        if !columns.iter().any(|c| c.name == req) {
            return Err(IngestError::MissingSignal {
                file: file.into(),
                axis: axis.into(),
                signal: req,
                found,
            });
        }
    }
    Ok(())
}

/// Which rows are kept, and why the others are dropped.
struct Screen {
    /// Every row is kept (the usual log): `keep` stays empty.
    clean: bool,
    /// Per row, whether it is kept.
    keep: Vec<bool>,
    /// Rows whose time is missing or not finite.
    t_bad: Tally,
    /// Rows whose time repeats or goes backwards.
    t_order: Tally,
    /// Per required signal, rows where it is missing or not finite.
    req_missing: Vec<Tally>,
}

impl Screen {
    /// Screens the rows by `t` and the required columns `req_idx`.
    fn rows(
        t: &RawColumn,
        columns: &[RawColumn],
        req_idx: &[usize],
        name_row: &impl Fn(usize) -> String,
    ) -> Screen {
        let n = t.values.len();
        let mut t_bad = Tally::default();
        let mut t_order = Tally::default();
        let mut req_missing: Vec<Tally> = req_idx.iter().map(|_| Tally::default()).collect();
        let mut last_t = f64::NEG_INFINITY;
        // The usual log: nothing missing, all finite, t increasing: every
        // row is kept (`keep` stays empty), checked in a few vector passes.
        let sound = |c: &RawColumn| c.valid.is_none() && (c.finite || all_finite(&c.values));
        let clean = sound(t)
            && req_idx.iter().all(|&ci| sound(&columns[ci]))
            && strictly_increasing(&t.values);
        let mut keep = if clean { Vec::new() } else { vec![false; n] };
        for i in (0..n).filter(|_| !clean) {
            let ti_v = t.values[i];
            if !t.is_valid(i) || !ti_v.is_finite() {
                t_bad.add(|| name_row(i));
                continue;
            }
            if ti_v <= last_t {
                t_order.add(|| format!("{} (t={} s after {} s)", name_row(i), ti_v, last_t));
                continue;
            }
            let mut ok = true;
            for (k, &ci) in req_idx.iter().enumerate() {
                let c = &columns[ci];
                if !c.is_valid(i) || !c.values[i].is_finite() {
                    req_missing[k].add(|| {
                        if c.is_valid(i) {
                            format!("{} ({})", name_row(i), c.values[i])
                        } else {
                            name_row(i)
                        }
                    });
                    ok = false;
                }
            }
            if ok {
                keep[i] = true;
                last_t = ti_v;
            }
        }
        Screen {
            clean,
            keep,
            t_bad,
            t_order,
            req_missing,
        }
    }

    /// How many of the `n` rows are kept.
    fn kept(&self, n: usize) -> usize {
        if self.clean {
            n
        } else {
            self.keep.iter().filter(|k| **k).count()
        }
    }

    /// A warning for each reason rows were dropped.
    fn warn(
        &self,
        file: &str,
        columns: &[RawColumn],
        req_idx: &[usize],
        warnings: &mut Vec<Warning>,
    ) {
        if self.t_bad.count > 0 {
            warn_at(
                warnings,
                file,
                "column t".into(),
                format!(
                    "dropped {} rows whose time is missing or not finite: {}",
                    self.t_bad.count,
                    self.t_bad.describe()
                ),
            );
        }
        if self.t_order.count > 0 {
            warn_at(
                warnings,
                file,
                "column t".into(),
                format!(
                    "dropped {} rows whose time repeats or goes backwards: {}",
                    self.t_order.count,
                    self.t_order.describe()
                ),
            );
        }
        for (k, &ci) in req_idx.iter().enumerate() {
            if self.req_missing[k].count > 0 {
                warn_at(
                    warnings,
                    file,
                    format!("column {}", columns[ci].name),
                    format!(
                        "dropped {} rows where this required signal is missing or not finite: {}",
                        self.req_missing[k].count,
                        self.req_missing[k].describe()
                    ),
                );
            }
        }
    }
}

/// The columns other than `t` as table columns, in the reader's order, the
/// columns spread over the cores (they are independent); a warning for
/// each column with non-finite values left missing. Each raw buffer is
/// dropped as soon as its table column is built.
fn finish_columns(
    file: &str,
    columns: Vec<RawColumn>,
    keep: &[bool],
    kept: usize,
    name_row: &(dyn Fn(usize) -> String + Sync),
    warnings: &mut Vec<Warning>,
) -> Vec<Column> {
    let mut cols = Vec::with_capacity(columns.len() + 1);
    let mut blank = Vec::new();
    for (col, tally) in crate::parallel::map(columns, |c| finish_column(c, keep, kept, name_row)) {
        cols.push(col);
        blank.extend(tally);
    }
    for (name, tally) in blank {
        warn_at(
            warnings,
            file,
            format!("column {name}"),
            format!(
                "{} non-finite values left missing: {}",
                tally.count,
                tally.describe()
            ),
        );
    }
    cols
}

#[cfg(test)]
mod tests {
    use super::median_of;

    /// The counting median is the selected one, bit for bit, with few and
    /// with many distinct values, odd and even counts, zeros of both signs.
    #[test]
    fn inv_median_of_is_the_selected_median() {
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for case in 0..200 {
            let n = 1 + (next() % 500) as usize;
            let distinct = [1, 2, 5, 31, 32, 33, 1000][case % 7];
            let pool: Vec<f64> = (0..distinct)
                .map(|k| match k % 5 {
                    0 => 0.0,
                    1 => -0.0,
                    _ => (next() % 1000) as f64 * 1e-4 - 0.05,
                })
                .collect();
            let v: Vec<f64> = (0..n)
                .map(|_| pool[(next() % distinct as u64) as usize])
                .collect();
            let mut sorted = v.clone();
            let want = *sorted.select_nth_unstable_by(n / 2, f64::total_cmp).1;
            let got = median_of(n, || v.iter().copied()).unwrap();
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "case {case}: n {n}, {distinct} distinct"
            );
        }
        assert_eq!(median_of(0, std::iter::empty), None);
    }
}

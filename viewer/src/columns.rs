//! Bulk sends: a time series goes out as columns (`send_columns`), in
//! slices of [`SLICE_ROWS`] rows, never row by row; its style (name,
//! colour, how it aggregates when zoomed out) is logged once, statically.

use rerun::components::{AggregationPolicy, InterpolationMode};
use rerun::{RecordingStream, Scalars, SeriesLines, TimeColumn};

use crate::TIMELINE;
use crate::error::{Result, ViewerError};

/// Rows per `send_columns` call: one rerun chunk each (64 Ki rows: 16 s of
/// a 4 kHz run, about 1 MB of values and times).
pub const SLICE_ROWS: usize = 65_536;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style<'a> {
    /// The legend's name.
    pub name: &'a str,
    /// sRGB colour.
    pub color: [u8; 3],
    /// Line width [UI points].
    pub width: f32,
    /// Step (hold the value until the next sample) instead of linear, and
    /// no aggregation when zoomed out: a lane of a few intervals, each
    /// drawn exactly however short.
    pub step: bool,
}

impl<'a> Style<'a> {
    /// A 1-point-wide linear series.
    pub fn line(name: &'a str, color: [u8; 3]) -> Self {
        Style {
            name,
            color,
            width: 1.0,
            step: false,
        }
    }
}

/// Logs the series style of `entity` (statically: it holds on every
/// timeline). Zoomed out, a series shows each pixel's min and max, so
/// that a spike of one sample stays visible.
pub fn style(rec: &RecordingStream, entity: &str, s: Style) -> Result<()> {
    let mut lines = SeriesLines::new()
        .with_names([s.name])
        .with_colors([s.color])
        .with_widths([s.width])
        .with_aggregation_policy(AggregationPolicy::MinMax);
    if s.step {
        lines = lines
            .with_interpolation_mode(InterpolationMode::StepAfter)
            .with_aggregation_policy(AggregationPolicy::Off);
    }
    rec.log_static(entity, &lines)?;
    Ok(())
}

/// Sends `values` sampled at `t_s` [s] to `entity` on the [`TIMELINE`],
/// in slices of [`SLICE_ROWS`].
pub fn send(rec: &RecordingStream, entity: &str, t_s: &[f64], values: &[f64]) -> Result<()> {
    if values.len() != t_s.len() {
        return Err(ViewerError::Length {
            entity: entity.into(),
            what: "the values",
            got: values.len(),
            expected: t_s.len(),
        });
    }
    for (t, v) in t_s.chunks(SLICE_ROWS).zip(values.chunks(SLICE_ROWS)) {
        rec.send_columns(
            entity,
            [TimeColumn::new_duration_secs(TIMELINE, t.iter().copied())],
            Scalars::new(v.iter().copied()).columns_of_unit_batches()?,
        )?;
    }
    Ok(())
}

/// The style of an entity holding several series sampled together (one
/// instance each, in the order given): names, colours, widths.
pub fn style_many(rec: &RecordingStream, entity: &str, styles: &[Style]) -> Result<()> {
    rec.log_static(
        entity,
        &SeriesLines::new()
            .with_names(styles.iter().map(|s| s.name))
            .with_colors(styles.iter().map(|s| s.color))
            .with_widths(styles.iter().map(|s| s.width))
            .with_aggregation_policy(AggregationPolicy::MinMax),
    )?;
    Ok(())
}

/// Sends several series sampled at the same `t_s` [s] to one entity, one
/// instance each (row `i` holds `series[0][i], series[1][i], ...`), in
/// slices of [`SLICE_ROWS`]: the row id, the time and the offsets are
/// shared, so k series cost far less than k entities.
pub fn send_many(
    rec: &RecordingStream,
    entity: &str,
    t_s: &[f64],
    series: &[&[f64]],
) -> Result<()> {
    if let [one] = series {
        return send(rec, entity, t_s, one);
    }
    let k = series.len();
    for s in series {
        if s.len() != t_s.len() {
            return Err(ViewerError::Length {
                entity: entity.into(),
                what: "a series",
                got: s.len(),
                expected: t_s.len(),
            });
        }
    }
    if k == 0 {
        return Ok(());
    }
    let mut buf = Vec::with_capacity(SLICE_ROWS.min(t_s.len()) * k);
    for (c, t) in t_s.chunks(SLICE_ROWS).enumerate() {
        let a = c * SLICE_ROWS;
        buf.clear();
        for i in a..a + t.len() {
            buf.extend(series.iter().map(|s| s[i]));
        }
        rec.send_columns(
            entity,
            [TimeColumn::new_duration_secs(TIMELINE, t.iter().copied())],
            Scalars::new(buf.iter().copied()).columns(std::iter::repeat_n(k, t.len()))?,
        )?;
    }
    Ok(())
}

/// [`style`] then [`send`].
pub fn series(
    rec: &RecordingStream,
    entity: &str,
    s: Style,
    t_s: &[f64],
    values: &[f64],
) -> Result<()> {
    style(rec, entity, s)?;
    send(rec, entity, t_s, values)
}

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

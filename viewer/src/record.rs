//! Writing a [`Scene`] to rerun: the layout, the documents, the time
//! series in columns, the failure lanes and the measures. The scene is
//! computed first (`scene.rs`, no rerun calls); this painter and the ones
//! it calls (`layout`, `docs`, `measures`, `bode`) read it, never the
//! other way round.

use fmscope_analysis::checking::validate::{OTHER, REGIMES, RegimeShare};
use rerun::{RecordingStream, TextDocument, TextLog, TimeColumn};

use crate::TIMELINE;
use crate::columns::{self, Style};
use crate::error::Result;
use crate::paths;
use crate::scene::*;

impl Scene<'_> {
    /// The layout: a tab per subsystem (demand; measurement and models
    /// overlaid; residuals; the failure lane; the fit per model), the
    /// measured signals, the seed's measures and the documents.
    pub fn blueprint(&self) -> rerun::blueprint::Blueprint {
        crate::layout::blueprint(self)
    }

    /// Writes the scene to `rec`: time series in columns, documents and
    /// the frequency response statically.
    pub fn record(&self, rec: &RecordingStream) -> Result<()> {
        self.record_static(rec)?;
        for r in &self.runs {
            self.record_series(rec, r, 0, r.data.t.len())?;
        }
        Ok(())
    }

    /// Everything that does not move with time: documents, styles, the
    /// measures and the frequency response, the failure lanes and events.
    pub fn record_static(&self, rec: &RecordingStream) -> Result<()> {
        rec.log_static(
            "documents/models",
            &TextDocument::from_markdown(crate::docs::models(&self.model_summaries)),
        )?;
        if let Some(f) = &self.documents.fit {
            rec.log_static("documents/fit", &TextDocument::from_markdown(f.clone()))?;
        }
        if let Some(d) = &self.documents.diagnosis {
            rec.log_static(
                "documents/diagnosis",
                &TextDocument::from_markdown(d.clone()),
            )?;
        }
        if !self.warnings.is_empty() {
            let md = format!(
                "# What this recording cannot show\n\n{}\n",
                self.warnings
                    .iter()
                    .map(|w| format!("- {w}"))
                    .collect::<Vec<_>>()
                    .join("\n")
            );
            rec.log_static("documents/warnings", &TextDocument::from_markdown(md))?;
        }
        for r in &self.runs {
            self.record_run_static(rec, r)?;
        }
        Ok(())
    }

    fn record_run_static(&self, rec: &RecordingStream, r: &RunScene) -> Result<()> {
        let k = &r.key;
        for name in r.data.signals.keys() {
            columns::style(rec, &paths::signal(k, name), signal_style(name))?;
        }
        if !r.missing_signals.is_empty() {
            let md = format!(
                "**{}** has no {}: the views that draw them are empty.",
                r.data.name,
                r.missing_signals
                    .iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            rec.log_static(
                format!("{}/signals/missing", paths::run_root(k)),
                &TextDocument::from_markdown(md),
            )?;
        }
        for ss in &r.subsystems {
            let sub = ss.sub.name();
            for o in &ss.outputs {
                let base = paths::output(k, sub, o.signal);
                if let Measured::Derived(_) = o.measured {
                    columns::style(
                        rec,
                        &format!("{base}/measured"),
                        Style {
                            width: 1.5,
                            ..Style::line("measured", MEASURED)
                        },
                    )?;
                }
                let names: Vec<String> = o.models.iter().map(|m| m.label.clone()).collect();
                let resid: Vec<String> = names.iter().map(|l| format!("{l} residual")).collect();
                fn styles<'n>(o: &OutputScene, names: &'n [String]) -> Vec<Style<'n>> {
                    o.models
                        .iter()
                        .zip(names)
                        .map(|(m, n)| Style::line(n, model_color(m.model_index)))
                        .collect()
                }
                columns::style_many(rec, &format!("{base}/model"), &styles(o, &names))?;
                columns::style_many(rec, &format!("{base}/residual"), &styles(o, &resid))?;
            }
            self.record_failures(rec, r, ss)?;
            rec.log_static(
                format!("{}/summary", paths::subsystem(k, sub)),
                &TextDocument::from_markdown(crate::docs::subsystem_summary(r.data, ss)),
            )?;
        }
        if let Some(rep) = &r.report {
            crate::measures::record(rec, self, r, rep)?;
        }
        Ok(())
    }

    /// The residual band, the failure lanes and a log line per interval.
    fn record_failures(
        &self,
        rec: &RecordingStream,
        r: &RunScene,
        ss: &SubsystemScene,
    ) -> Result<()> {
        let t = &r.data.t;
        let span = (t[0], t[t.len() - 1]);
        let sub = ss.sub.name();
        let mut lanes = Lanes {
            rec,
            root: paths::subsystem(&r.key, sub),
            span,
            next: 0,
            events: Vec::new(),
        };
        for o in &ss.outputs {
            let base = paths::output(&r.key, sub, o.signal);
            for m in &o.models {
                let Ok(v) = &m.validation else { continue };
                record_band(rec, &base, m, v.band_half_width, span)?;
                for regime in REGIMES.iter().chain([&OTHER]) {
                    let Some(share) = v.worst_regimes.iter().find(|s| s.regime == *regime) else {
                        continue;
                    };
                    if !share.intervals.is_empty() {
                        lanes.record(o.signal, m, share, v.band_half_width)?;
                    }
                }
            }
        }
        let mut events = lanes.events;
        if events.is_empty() {
            let why = if ss.outputs.is_empty() {
                "nothing simulated".to_string()
            } else {
                "no model leaves its residual band anywhere on this run".to_string()
            };
            events.push((span.0, why, false));
        }
        events.sort_by(|a, b| a.0.total_cmp(&b.0));
        record_events(
            rec,
            &format!("{}/events", paths::subsystem(&r.key, sub)),
            &events,
        )
    }

    /// The time series of run `r` over samples `from..to`: its signals,
    /// each model's simulation and residual. [`Self::record`] sends all of
    /// them; a replay sends them slice by slice at the recorded pace.
    pub fn record_series(
        &self,
        rec: &RecordingStream,
        r: &RunScene,
        from: usize,
        to: usize,
    ) -> Result<()> {
        let t = &r.data.t[from..to];
        for (name, col) in &r.data.signals {
            columns::send(rec, &paths::signal(&r.key, name), t, &col[from..to])?;
        }
        for ss in &r.subsystems {
            for o in &ss.outputs {
                let base = paths::output(&r.key, ss.sub.name(), o.signal);
                if let Measured::Derived(m) = &o.measured {
                    columns::send(rec, &format!("{base}/measured"), t, &m[from..to])?;
                }
                let pred: Vec<&[f64]> = o.models.iter().map(|m| &m.predicted[from..to]).collect();
                let resid: Vec<&[f64]> = o.models.iter().map(|m| &m.residual[from..to]).collect();
                columns::send_many(rec, &format!("{base}/model"), t, &pred)?;
                columns::send_many(rec, &format!("{base}/residual"), t, &resid)?;
            }
        }
        Ok(())
    }

    /// Time series entities [`Self::record`] writes, with their rows and
    /// instances per row (for tests and the benchmark).
    pub fn series_entities(&self) -> Vec<(String, usize, usize)> {
        let mut out = Vec::new();
        for r in &self.runs {
            let n = r.data.t.len();
            for name in r.data.signals.keys() {
                out.push((paths::signal(&r.key, name), n, 1));
            }
            for ss in &r.subsystems {
                for o in &ss.outputs {
                    let base = paths::output(&r.key, ss.sub.name(), o.signal);
                    if let Measured::Derived(_) = o.measured {
                        out.push((format!("{base}/measured"), n, 1));
                    }
                    out.push((format!("{base}/model"), n, o.models.len()));
                    out.push((format!("{base}/residual"), n, o.models.len()));
                }
            }
        }
        out
    }
}

/// A log line on the time axis: when, what, and whether it warns.
type Event = (f64, String, bool);

/// Model `m`'s residual band ±`h` over the whole run, under `base`.
fn record_band(
    rec: &RecordingStream,
    base: &str,
    m: &ModelTrace,
    h: f64,
    (t0, t1): (f64, f64),
) -> Result<()> {
    let c = dim(model_color(m.model_index));
    let band = format!("{base}/band/{}", m.label);
    rec.log_static(
        band.as_str(),
        &rerun::SeriesLines::new()
            .with_names([format!("{} +band", m.label), format!("{} −band", m.label)])
            .with_colors([c, c])
            .with_widths([0.75, 0.75]),
    )?;
    rec.send_columns(
        band.as_str(),
        [TimeColumn::new_duration_secs(TIMELINE, [t0, t1])],
        rerun::Scalars::new([h, -h, h, -h]).columns([2usize, 2])?,
    )?;
    Ok(())
}

/// The failure lanes of one subsystem on one run, stacked one above the
/// other, and the events their intervals make.
struct Lanes<'a> {
    rec: &'a RecordingStream,
    /// The subsystem's entity path.
    root: String,
    /// The run's first and last time [s].
    span: (f64, f64),
    /// The level of the next lane.
    next: usize,
    events: Vec<Event>,
}

impl Lanes<'_> {
    /// A lane for model `m`'s out-of-band intervals of `signal` in one
    /// regime: high inside each interval, with an event at its start.
    fn record(&mut self, signal: &str, m: &ModelTrace, share: &RegimeShare, h: f64) -> Result<()> {
        let (t0, t1) = self.span;
        let regime = share.regime;
        let level = self.next as f64;
        self.next += 1;
        let entity = format!("{}/failing/{}/{}/{}", self.root, m.label, signal, regime);
        columns::style(
            self.rec,
            &entity,
            Style {
                name: &format!("{} · {} · {}", m.label, signal, regime),
                color: model_color(m.model_index),
                width: 2.0,
                step: true,
            },
        )?;
        let mut ts = vec![t0];
        let mut vs = vec![level];
        for iv in &share.intervals {
            ts.extend([iv[0], iv[1]]);
            vs.extend([level + LANE_HIGH, level]);
            self.events.push((
                iv[0],
                format!(
                    "{}: {} out of band {:.4}–{:.4} s ({}; band ±{:.4})",
                    m.label, signal, iv[0], iv[1], regime, h
                ),
                true,
            ));
        }
        ts.push(t1);
        vs.push(level);
        columns::send(self.rec, &entity, &ts, &vs)
    }
}

/// The events as a text log, in slices of [`columns::SLICE_ROWS`].
fn record_events(rec: &RecordingStream, entity: &str, events: &[Event]) -> Result<()> {
    for chunk in events.chunks(columns::SLICE_ROWS) {
        rec.send_columns(
            entity,
            [TimeColumn::new_duration_secs(
                TIMELINE,
                chunk.iter().map(|e| e.0),
            )],
            TextLog::update_fields()
                .with_many_text(chunk.iter().map(|e| e.1.clone()))
                .with_many_level(chunk.iter().map(|e| {
                    if e.2 {
                        rerun::TextLogLevel::WARN
                    } else {
                        rerun::TextLogLevel::INFO
                    }
                }))
                .columns_of_unit_batches()?,
        )?;
    }
    Ok(())
}

fn dim(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| (v as u16 * 3 / 5) as u8)
}

fn signal_style(name: &str) -> Style<'_> {
    let color = match name {
        "demand_pos" | "demand_vel" | "demand_acc" => [160, 160, 160],
        "command_pos" | "command_vel" | "command_acc" => [190, 120, 230],
        "pos" | "vel" | "dp" | "drive" => MEASURED,
        "dp_demand" => [120, 200, 220],
        _ => [200, 180, 90],
    };
    Style {
        width: if color == MEASURED { 1.5 } else { 1.0 },
        ..Style::line(name, color)
    }
}

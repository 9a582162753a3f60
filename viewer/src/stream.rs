//! Streaming: a logged run replayed at its recorded pace (or faster) with
//! the models alongside, and a live capture shown as it arrives.

use std::time::{Duration, Instant};

use rerun::{RecordingStream, TextDocument};

use crate::columns;
use crate::error::Result;
use crate::paths;
use crate::scene::Scene;

/// Run time sent per step of a replay [s].
pub const REPLAY_SLICE_S: f64 = 0.05;

/// Sends `scene` as if it were happening: the static parts first, then each
/// run's time series in slices of [`REPLAY_SLICE_S`] of run time, each sent
/// once the wall clock has reached it at `speed` × the recorded pace
/// (`f64::INFINITY`: as fast as possible). `progress(run, t_s)` is called
/// after each slice. Returns the wall time taken.
pub fn replay(
    rec: &RecordingStream,
    scene: &Scene,
    speed: f64,
    mut progress: impl FnMut(&str, f64),
) -> Result<Duration> {
    let started = Instant::now();
    scene.record_static(rec)?;
    let mut offset_s = 0.0;
    for r in &scene.runs {
        let t = &r.data.t;
        let t0 = t[0];
        let mut from = 0;
        while from < t.len() {
            let end_t = t[from] + REPLAY_SLICE_S;
            let to = from + t[from..].partition_point(|x| *x < end_t).max(1);
            let due = offset_s + (t[to - 1] - t0);
            if speed.is_finite() && speed > 0.0 {
                let wall = Duration::from_secs_f64(due / speed);
                let now = started.elapsed();
                if wall > now {
                    std::thread::sleep(wall - now);
                }
            }
            scene.record_series(rec, r, from, to)?;
            progress(&r.data.name, t[to - 1]);
            from = to;
        }
        offset_s += t[t.len() - 1] - t0;
    }
    Ok(started.elapsed())
}

/// A live capture drawn as it arrives: each block of samples goes out as
/// columns, one entity per signal under `runs/<key>/signals/`.
#[derive(Debug)]
pub struct Live {
    key: String,
    signals: Vec<String>,
    samples: u64,
}

impl Live {
    /// Starts a live view of the axis `axis` with `signals` (in the order
    /// of each sample's values): their styles and a note that says what
    /// is shown.
    pub fn new(rec: &RecordingStream, axis: &str, signals: &[String]) -> Result<Live> {
        let key = paths::entity_key(&format!("live_{axis}"));
        for s in signals {
            columns::style(
                rec,
                &paths::signal(&key, s),
                columns::Style::line(s, live_color(s)),
            )?;
        }
        rec.log_static(
            format!("{}/note", paths::run_root(&key)),
            &TextDocument::from_markdown(format!(
                "Live capture of axis **{axis}**: {}, drawn as the logger writes them.",
                signals
                    .iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        )?;
        Ok(Live {
            key,
            signals: signals.to_vec(),
            samples: 0,
        })
    }

    /// The entity-path part of this capture.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Samples sent so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Sends a block: times [ns since the run started] and values
    /// row-major (one value per signal per sample). Non-finite values
    /// (a signal missing from a sample) are left out of that signal.
    pub fn push(&mut self, rec: &RecordingStream, t_ns: &[u64], values: &[f64]) -> Result<()> {
        let n = self.signals.len();
        if n == 0 || values.len() != t_ns.len() * n {
            return Err(crate::ViewerError::Length {
                entity: paths::run_root(&self.key),
                what: "the live values",
                got: values.len(),
                expected: t_ns.len() * n,
            });
        }
        for (j, s) in self.signals.iter().enumerate() {
            let (mut ts, mut vs) = (
                Vec::with_capacity(t_ns.len()),
                Vec::with_capacity(t_ns.len()),
            );
            for (k, &t) in t_ns.iter().enumerate() {
                let v = values[k * n + j];
                if v.is_finite() {
                    ts.push(t as f64 * 1e-9);
                    vs.push(v);
                }
            }
            if !ts.is_empty() {
                columns::send(rec, &paths::signal(&self.key, s), &ts, &vs)?;
            }
        }
        self.samples += t_ns.len() as u64;
        Ok(())
    }

    /// The blueprint of a live view: the signals grouped as in a run's
    /// signals tab.
    pub fn blueprint(axis: &str, signals: &[String]) -> rerun::blueprint::Blueprint {
        crate::layout::live_blueprint(&paths::entity_key(&format!("live_{axis}")), signals)
    }
}

fn live_color(s: &str) -> [u8; 3] {
    match s {
        "demand_pos" | "demand_vel" => [150, 150, 150],
        "command_pos" | "command_vel" => [190, 120, 230],
        "dp_demand" => [120, 200, 220],
        _ => crate::scene::MEASURED,
    }
}

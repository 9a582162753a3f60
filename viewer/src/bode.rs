//! The closed-loop frequency response as a Bode plot in a 2D view: gain
//! [dB] and phase [deg] against log frequency, one line per excitation
//! amplitude, with the seed's Fig. 24 band (|H| within 1 ± α below fb/2,
//! lag under 90° below fb), the 0.707 line, the bandwidth and the Eq. 2
//! limit of each amplitude.
//!
//! rerun's time-series view draws against a timeline only, so the plot is
//! drawn in plot coordinates: x = [`WIDTH`] over the decades spanned, y
//! downwards (the 2D view's convention) over the gain or phase range, with
//! its own grid and tick labels. Everything is static.

use fmscope_analysis::measures::frf::FrequencyResponse;
use fmscope_analysis::measures::report::RunReport;
use fmscope_analysis::metric::Metric;
use rerun::{Color, LineStrips2D, Points2D, RecordingStream};

use crate::error::Result;
use crate::measures::{eq2, responses};
use crate::paths;
use crate::scene::{RunScene, Scene, model_color};

/// Plot width and height in plot units.
pub(crate) const WIDTH: f32 = 1000.0;
pub(crate) const HEIGHT: f32 = 400.0;

const GRID: [u8; 3] = [80, 80, 80];
const SPEC: [u8; 3] = [90, 200, 120];
const MARK: [u8; 3] = [200, 200, 200];

/// Maps frequency and value to plot coordinates.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Axes {
    /// log10 of the first and last decade [Hz].
    pub lo: f64,
    pub hi: f64,
    /// Value range (bottom, top).
    pub y_lo: f64,
    pub y_hi: f64,
}

impl Axes {
    pub fn x(&self, f_hz: f64) -> f32 {
        (WIDTH as f64 * (f_hz.log10() - self.lo) / (self.hi - self.lo)) as f32
    }
    pub fn y(&self, v: f64) -> f32 {
        (HEIGHT as f64 * (self.y_hi - v) / (self.y_hi - self.y_lo)) as f32
    }
}

fn db(g: f64) -> f64 {
    20.0 * g.log10()
}

/// Grid lines at each decade and at 2 and 5 within it, horizontal lines
/// every `dy`, and their labels.
fn grid(rec: &RecordingStream, path: &str, a: &Axes, dy: f64, unit: &str) -> Result<()> {
    let mut strips: Vec<Vec<[f32; 2]>> = Vec::new();
    let mut labels_at: Vec<[f32; 2]> = Vec::new();
    let mut labels: Vec<String> = Vec::new();
    let mut d = a.lo.floor() as i32;
    while (d as f64) <= a.hi {
        for m in [1.0, 2.0, 5.0] {
            let f = m * 10f64.powi(d);
            let lf = f.log10();
            if lf < a.lo - 1e-9 || lf > a.hi + 1e-9 {
                continue;
            }
            let x = a.x(f);
            strips.push(vec![[x, 0.0], [x, HEIGHT]]);
            if m == 1.0 {
                labels_at.push([x, HEIGHT + 14.0]);
                labels.push(if f >= 1.0 {
                    format!("{f:.0} Hz")
                } else {
                    format!("{f} Hz")
                });
            }
        }
        d += 1;
    }
    let mut v = (a.y_lo / dy).ceil() * dy;
    while v <= a.y_hi + 1e-9 {
        let y = a.y(v);
        strips.push(vec![[0.0, y], [WIDTH, y]]);
        labels_at.push([-48.0, y]);
        labels.push(format!("{v:.0} {unit}"));
        v += dy;
    }
    rec.log_static(
        format!("{path}/grid"),
        &LineStrips2D::new(strips)
            .with_colors([Color::from_rgb(GRID[0], GRID[1], GRID[2])])
            .with_radii([0.4]),
    )?;
    rec.log_static(
        format!("{path}/ticks"),
        &Points2D::new(labels_at)
            .with_labels(labels)
            .with_radii([0.1])
            .with_colors([Color::from_rgb(MARK[0], MARK[1], MARK[2])])
            .with_show_labels(true),
    )?;
    Ok(())
}

/// A label at `at` (plot units): a point too small to see, its text shown.
fn label(
    rec: &RecordingStream,
    path: String,
    at: [f32; 2],
    text: String,
    c: [u8; 3],
) -> Result<()> {
    rec.log_static(
        path,
        &Points2D::new([at])
            .with_radii([0.1])
            .with_colors([Color::from_rgb(c[0], c[1], c[2])])
            .with_labels([text])
            .with_show_labels(true),
    )?;
    Ok(())
}

/// A vertical line at `f_hz`, its label at height `label_y` beside it.
fn vline(
    rec: &RecordingStream,
    path: String,
    a: &Axes,
    f_hz: f64,
    (text, label_y): (String, f32),
    c: [u8; 3],
) -> Result<()> {
    let x = a.x(f_hz);
    rec.log_static(
        path.as_str(),
        &LineStrips2D::new([vec![[x, 0.0], [x, HEIGHT]]])
            .with_colors([Color::from_rgb(c[0], c[1], c[2])])
            .with_radii([1.0]),
    )?;
    label(rec, format!("{path}/label"), [x + 60.0, label_y], text, c)
}

/// A horizontal line at value `v` over the frequencies `f` \[Hz\],
/// labelled just above its left end when `text` is given.
fn hline(
    rec: &RecordingStream,
    path: String,
    a: &Axes,
    f: (f64, f64),
    v: f64,
    text: Option<String>,
    c: [u8; 3],
) -> Result<()> {
    rec.log_static(
        path.as_str(),
        &LineStrips2D::new([vec![[a.x(f.0), a.y(v)], [a.x(f.1), a.y(v)]]])
            .with_colors([Color::from_rgb(c[0], c[1], c[2])])
            .with_radii([1.2]),
    )?;
    match text {
        Some(t) => label(
            rec,
            format!("{path}/label"),
            [a.x(f.0) + 110.0, a.y(v) - 28.0],
            t,
            c,
        ),
        None => Ok(()),
    }
}

/// The trusted points of one response: (frequency [Hz], gain, phase [deg])
/// where both gain and phase are known and the log axes can place them.
fn trusted(fr: &FrequencyResponse) -> Vec<(f64, f64, f64)> {
    fr.points
        .iter()
        .filter_map(|p| match (p.gain.get(), p.phase_deg.get()) {
            (Some(g), Some(ph)) if g > 0.0 && p.freq_hz > 0.0 => Some((p.freq_hz, g, ph)),
            _ => None,
        })
        .collect()
}

/// The plot's two panels and what the spec lines are drawn from.
struct Plot {
    gain: Axes,
    phase: Axes,
    /// The closed-loop spec's α, from the report or else the options.
    alpha: Option<f64>,
    /// The lowest trusted frequency [Hz].
    fmin: f64,
    /// Entity paths of the gain and phase panels.
    gain_path: String,
    phase_path: String,
}

impl Plot {
    /// Axes wide enough for every trusted point, the 0.5 gain, the spec's
    /// upper band and a 90° lag, on whole decades.
    fn new(scene: &Scene, rep: &RunReport, all: &[(f64, f64, f64)], root: &str) -> Plot {
        let fmin = all.iter().map(|p| p.0).fold(f64::MAX, f64::min);
        let fmax = all.iter().map(|p| p.0).fold(f64::MIN, f64::max);
        let alpha = match &rep.closed_loop_spec {
            Metric::Value(c) => Some(c.alpha),
            Metric::Unavailable(_) => scene
                .options
                .report
                .spec
                .map(|s| s.max_orientation_error - s.error_margin),
        };
        let gmin = all.iter().map(|p| db(p.1)).fold(db(0.5), f64::min);
        let gmax = all
            .iter()
            .map(|p| db(p.1))
            .fold(alpha.map_or(1.0, |a| db(1.0 + a)), f64::max);
        let pmin = all.iter().map(|p| p.2).fold(-90.0, f64::min);
        let pmax = all.iter().map(|p| p.2).fold(0.0, f64::max);
        let lo = fmin.log10().floor();
        let hi = fmax.log10().ceil().max(lo + 1.0);
        Plot {
            gain: Axes {
                lo,
                hi,
                y_lo: ((gmin - 1.0) / 5.0).floor() * 5.0,
                y_hi: ((gmax + 1.0) / 5.0).ceil() * 5.0,
            },
            phase: Axes {
                lo,
                hi,
                y_lo: (pmin / 45.0).floor() * 45.0,
                y_hi: (pmax / 45.0).ceil() * 45.0,
            },
            alpha,
            fmin,
            gain_path: format!("{root}/gain"),
            phase_path: format!("{root}/phase"),
        }
    }

    /// Both panels' grids and the 0.707 line across the gain panel.
    fn record_frame(&self, rec: &RecordingStream) -> Result<()> {
        let ga = &self.gain;
        grid(
            rec,
            &self.gain_path,
            ga,
            if ga.y_hi - ga.y_lo > 40.0 { 10.0 } else { 5.0 },
            "dB",
        )?;
        grid(rec, &self.phase_path, &self.phase, 45.0, "°")?;
        hline(
            rec,
            format!("{}/minus_3db", self.gain_path),
            ga,
            (10f64.powf(ga.lo), 10f64.powf(ga.hi)),
            db(std::f64::consts::FRAC_1_SQRT_2),
            Some("0.707 (−3 dB)".into()),
            MARK,
        )
    }
}

/// One excitation amplitude's lines on a plot: its colour, name and key.
struct Amplitude<'a> {
    fr: &'a FrequencyResponse,
    i: usize,
    c: [u8; 3],
    name: String,
    key: String,
}

impl Amplitude<'_> {
    /// Its gain and phase lines, with their points when few enough to see.
    fn record_response(
        &self,
        rec: &RecordingStream,
        p: &Plot,
        pts: &[(f64, f64, f64)],
    ) -> Result<()> {
        let (ga, pa, key) = (&p.gain, &p.phase, &self.key);
        let color = Color::from_rgb(self.c[0], self.c[1], self.c[2]);
        let g: Vec<[f32; 2]> = pts.iter().map(|p| [ga.x(p.0), ga.y(db(p.1))]).collect();
        let ph: Vec<[f32; 2]> = pts.iter().map(|p| [pa.x(p.0), pa.y(p.2)]).collect();
        for (path, strip) in [
            (format!("{}/{key}", p.gain_path), g),
            (format!("{}/{key}", p.phase_path), ph),
        ] {
            rec.log_static(
                path.clone(),
                &LineStrips2D::new([strip.clone()])
                    .with_colors([color])
                    .with_radii([1.5])
                    .with_labels([format!("{} ({})", self.name, self.fr.estimator)])
                    .with_show_labels(true),
            )?;
            if strip.len() <= 200 {
                rec.log_static(
                    format!("{path}/points"),
                    &Points2D::new(strip).with_colors([color]).with_radii([3.0]),
                )?;
            }
        }
        Ok(())
    }

    /// Its bandwidth line and the Fig. 24 band it sets.
    fn record_bandwidth(&self, rec: &RecordingStream, p: &Plot, fb: f64) -> Result<()> {
        let (name, key, gain) = (&self.name, &self.key, &p.gain_path);
        vline(
            rec,
            format!("{gain}/{key}/bandwidth"),
            &p.gain,
            fb,
            (
                format!("fb {fb:.1} Hz ({name})"),
                12.0 + 18.0 * self.i as f32,
            ),
            self.c,
        )?;
        // Fig. 24: the gain band below fb/2 and the phase limit below fb.
        if let Some(a) = p.alpha {
            let f0 = p.fmin.min(0.5 * fb);
            for (tag, v) in [("upper", 1.0 + a), ("lower", 1.0 - a)] {
                hline(
                    rec,
                    format!("{gain}/{key}/spec_{tag}"),
                    &p.gain,
                    (f0, 0.5 * fb),
                    db(v),
                    (tag == "upper")
                        .then(|| format!("Fig. 24: 1 ± α, α = {a:.3}, below fb/2 ({name})")),
                    SPEC,
                )?;
            }
        }
        hline(
            rec,
            format!("{}/{key}/spec", p.phase_path),
            &p.phase,
            (p.fmin.min(fb), fb),
            -90.0,
            Some(format!("Fig. 24: lag < 90° below fb ({name})")),
            SPEC,
        )
    }

    /// Its Eq. 2 limit, dimmed, when it falls near the plotted decades.
    fn record_eq2(
        &self,
        rec: &RecordingStream,
        p: &Plot,
        scene: &Scene,
        rep: &RunReport,
    ) -> Result<()> {
        if let Metric::Value((f, _)) = eq2(scene, rep, self.fr.amplitude_deg)
            && f.log10() <= p.gain.hi + 0.5
        {
            vline(
                rec,
                format!("{}/{}/eq2", p.gain_path, self.key),
                &p.gain,
                f,
                (
                    format!("Eq. 2 limit {f:.1} Hz ({})", self.name),
                    HEIGHT - 12.0 - 18.0 * self.i as f32,
                ),
                dim(self.c),
            )?;
        }
        Ok(())
    }
}

/// Writes the Bode plot of run `r` under `runs/<run>/frf`; nothing when
/// the run has no frequency response (the measures document says why).
pub(crate) fn record(
    rec: &RecordingStream,
    scene: &Scene,
    r: &RunScene,
    rep: &RunReport,
) -> Result<()> {
    let rs = responses(rep);
    let all: Vec<(f64, f64, f64)> = rs.iter().flat_map(|fr| trusted(fr)).collect();
    let root = format!("{}/frf", paths::run_root(&r.key));
    if all.len() < 2 {
        return Ok(());
    }
    let plot = Plot::new(scene, rep, &all, &root);
    plot.record_frame(rec)?;
    for (i, fr) in rs.iter().enumerate() {
        let pts = trusted(fr);
        if pts.is_empty() {
            continue;
        }
        let amp = Amplitude {
            fr,
            i,
            c: model_color(i),
            name: format!("{:.2}°", fr.amplitude_deg),
            key: format!("amp_{i}"),
        };
        amp.record_response(rec, &plot, &pts)?;
        if let Some(fb) = fr.bandwidth_hz.get() {
            amp.record_bandwidth(rec, &plot, fb)?;
        }
        amp.record_eq2(rec, &plot, scene, rep)?;
    }
    Ok(())
}

fn dim(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| (v as u16 * 2 / 3) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn val_analytic_axes_map_decades_and_values_linearly() {
        let a = Axes {
            lo: -1.0,
            hi: 2.0,
            y_lo: -20.0,
            y_hi: 5.0,
        };
        assert_eq!(a.x(0.1), 0.0);
        assert!((a.x(100.0) - WIDTH).abs() < 1e-3);
        assert!((a.x(1.0) - WIDTH / 3.0).abs() < 1e-3);
        assert_eq!(a.y(5.0), 0.0);
        assert!((a.y(-20.0) - HEIGHT).abs() < 1e-3);
    }
}

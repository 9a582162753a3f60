//! One run's valve stiction in one unit, the fraction of the spool's span,
//! with its uncertainty: the level of the `valve_stiction` effect at which
//! the valve subsystem of a reference model (the table's model, or the
//! documented default), driven by the run's measured `drive` and rate,
//! best reproduces its measured Δp.
//!
//! Why the valve subsystem and not the position: the seed's dither (Fig. 29)
//! breaks the spool loose at every dither reversal, so small stiction hardly
//! shows in the position (the stuck-time signature of
//! [`crate::measures::stiction`] reads 0 % with dither on), while the spool's response
//! to the drive, dither included, still carries it: the flow, and so Δp,
//! lags the drive by the stick band at every reversal of the spool command.
//! The subsystem replays exactly that from the logged drive, so the
//! estimate is dither-aware by construction.
//!
//! How (see [`estimate_stiction`]):
//! 1. Usable? The run needs `drive`, `dp` and `pos`, [`EstimateOptions::min_duration_s`]
//!    of data and [`EstimateOptions::min_reversals`] reversals of the spool command
//!    (the drive over its limit with the dither averaged out,
//!    [`crate::checking::validate::spool_command`]): a run that does not reverse the
//!    valve cannot show a stick band. Otherwise it is reported with the
//!    reason and left out.
//! 2. [`EstimateOptions::windows`] windows of at most [`EstimateOptions::window_s`]
//!    spread evenly over the run; at each breakaway level of a grid (0, then
//!    geometric in steps of 1.2 from [`EstimateOptions::min_level`] to
//!    [`EstimateOptions::max_level`], then in steps of 3.7 % around the two
//!    lowest minima) the valve subsystem's cost on each
//!    window (multiple shooting, as the fit: [`crate::checking::fit::subsystem_cost`]),
//!    the sliding level held at [`EstimateOptions::coulomb_ratio`] of the
//!    breakaway level.
//! 3. The estimate minimises the summed cost (parabolic in log-level between
//!    grid points); each window's own minimum is an independent estimate
//!    from a quarter of the data, and their spread gives the interval:
//!    `estimate ± t(0.975, K−1)·sd/√K`, widened to hold every window's
//!    estimate, never narrower than
//!    [`EstimateOptions::floor_abs`] or [`EstimateOptions::floor_rel`] of the estimate.
//! 4. A run whose interval is wider than [`EstimateOptions::max_width`] cannot
//!    tell, and says so (its windows disagree); so does a run through which
//!    the spool stays stuck at every level above some value (the cost is
//!    flat there: the stiction is at least that, how much more it cannot say).
//!
//! WARNING: the estimate is the *reference model's* level: a model whose
//! flow gain, bulk modulus or leakage is off absorbs part of the stiction
//! (or invents some). The trend of a table is meaningful with one model
//! throughout; fit the model on the table's early runs
//! (`fmscope fit`) and keep it.
//! WARNING: the interval is the spread over windows of one run, not a
//! model error: it states how well the run pins the level down.

use fmscope_plant::Model;
use serde::Serialize;

use crate::checking::fit::{RunData, Subsystem, subsystem_cost};
use crate::error::{AnalysisError, Result};
use crate::measures::report::{ReportOptions, RunSignals, analyse_run};

/// Model paths of the breakaway (static) and sliding (Coulomb) levels.
pub const STATIC_PATH: &str = "effects.valve_stiction.static_frac";
/// See [`STATIC_PATH`].
pub const COULOMB_PATH: &str = "effects.valve_stiction.coulomb_frac";

/// Ratio of the coarse grid of levels (0.0005 to 0.08 in 29 steps).
const GRID_RATIO: f64 = 1.2;
/// Refined levels each side of a coarse minimum, in steps of
/// `GRID_RATIO^(1/(REFINE_STEPS+1))` (3.7 %).
const REFINE_STEPS: i32 = 4;

/// Where a run's number came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateSource {
    /// The `valve_stiction` level fitted on the valve subsystem (drive → Δp).
    Fit,
    /// Only the model-free stuck-time signature of the position (no drive or
    /// Δp): reported, not in spool units, so not used in the trend.
    Signature,
    /// Nothing could be measured.
    None,
}

/// One run's stiction estimate, as the trend lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunEstimate {
    /// The run's name (its file).
    pub run: String,
    /// Its `started_at` metadata (RFC 3339), empty if absent.
    pub started_at: String,
    /// Its `test` metadata.
    pub test: String,
    /// Breakaway level of the spool's stiction [fraction of the spool span].
    pub estimate: Option<f64>,
    /// Lower end of the interval [fraction of the spool span].
    pub lo: Option<f64>,
    /// Upper end of the interval [fraction of the spool span].
    pub hi: Option<f64>,
    pub source: EstimateSource,
    /// Whether the trend uses the run.
    pub used: bool,
    /// Why not, or what to know about the number.
    pub reason: Option<String>,
    /// Reversals of the spool command counted.
    pub reversals: usize,
    /// The estimate of each window [fraction of the spool span].
    pub window_estimates: Vec<f64>,
    /// The dither found on the drive [V] (amplitude at the reference model's
    /// dither frequency), if the run has a drive.
    pub dither_amp_v: Option<f64>,
    /// The model-free stuck-time signature [%] where the run has a
    /// low-amplitude dwell ([`crate::measures::stiction::STICTION_INDEX_DEFINITION`]).
    pub stuck_time_pct: Option<f64>,
}

impl RunEstimate {
    /// A run left out, with the reason.
    pub fn unusable(run: &RunData, started_at: &str, reason: String) -> Self {
        Self {
            run: run.name.clone(),
            started_at: started_at.to_string(),
            test: run.test.clone(),
            estimate: None,
            lo: None,
            hi: None,
            source: EstimateSource::None,
            used: false,
            reason: Some(reason),
            reversals: 0,
            window_estimates: Vec::new(),
            dither_amp_v: None,
            stuck_time_pct: None,
        }
    }
}

/// Settings of [`estimate_stiction`]; every default is justified on the
/// simulated year of `tests/tests/it/trend.rs`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EstimateOptions {
    /// Windows per run (default 4): independent estimates for the interval.
    pub windows: usize,
    /// Longest window [s] (default 1): 4 × 1 s of a 20 s run bound the cost
    /// (46 levels × 4 s of valve subsystem per run, whatever its length).
    pub window_s: f64,
    /// Shortest usable run [s] (default 1).
    pub min_duration_s: f64,
    /// Fewest spool-command reversals (default 4, one per window).
    pub min_reversals: usize,
    /// A reversal counts when the spool command comes back by this fraction
    /// of its range (default 0.05, the diagnosis' `command_reversal`) ...
    pub reversal_frac: f64,
    /// ... and by at least this much of the spool span (default 0.002: above
    /// the noise the loop puts on the drive).
    pub reversal_min: f64,
    /// Sliding level / breakaway level (default 0.5, the catalogue's
    /// 0.007/0.014).
    pub coulomb_ratio: f64,
    /// Smallest nonzero level of the grid (default 5e-4 of the span).
    pub min_level: f64,
    /// Largest level of the grid (default 0.08 of the span: a valve that
    /// sticky limit-cycles the default axis even with dither).
    pub max_level: f64,
    /// Narrowest half-interval, absolute (default 5e-4, the grid's floor).
    pub floor_abs: f64,
    /// Narrowest half-interval, relative to the estimate (default 0.1: this
    /// estimate scans the standard 50 ms cost, a needle in the level, whose
    /// least lands only near the table's breakaway: docs/measurements.md).
    pub floor_rel: f64,
    /// An interval wider than this cannot tell (default 0.01 of the span).
    pub max_width: f64,
    /// Threads of [`estimate_runs`] (default 0: one per core).
    pub threads: usize,
}

impl Default for EstimateOptions {
    fn default() -> Self {
        Self {
            windows: 4,
            window_s: 1.0,
            min_duration_s: 1.0,
            min_reversals: 4,
            reversal_frac: 0.05,
            reversal_min: 0.002,
            coulomb_ratio: 0.5,
            min_level: 5e-4,
            max_level: 0.08,
            floor_abs: 5e-4,
            floor_rel: 0.1,
            max_width: 0.01,
            threads: 0,
        }
    }
}

impl EstimateOptions {
    fn check(&self) -> Result<()> {
        let bad = |name: &'static str, value: f64, expected: &'static str| {
            Err(AnalysisError::InvalidOption {
                name,
                value,
                expected,
            })
        };
        if self.windows < 2 {
            return bad("windows", self.windows as f64, "at least 2");
        }
        if self.window_s.is_nan() || self.window_s <= 0.0 {
            return bad("window_s", self.window_s, "> 0");
        }
        if !(self.coulomb_ratio >= 0.0 && self.coulomb_ratio <= 1.0) {
            return bad("coulomb_ratio", self.coulomb_ratio, "in [0, 1]");
        }
        if !(self.min_level > 0.0 && self.max_level > self.min_level && self.max_level <= 0.5) {
            return bad(
                "max_level",
                self.max_level,
                "above min_level > 0, at most 0.5",
            );
        }
        Ok(())
    }
}

/// The reference model with `valve_stiction` on (added in the catalogue's
/// Karnopp form if the model lacks it): the model whose stiction level
/// [`estimate_stiction`] scans.
pub fn reference_model(model: &Model) -> Result<Model> {
    let mut m = model.clone();
    if m.effect("valve_stiction").is_none() {
        m.add_effect("valve_stiction")?;
    }
    m.fit.free.clear();
    Ok(m)
}

/// Student's t at 0.975 for `dof` degrees of freedom (1–30; normal beyond).
fn t975(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    if dof == 0 {
        f64::INFINITY
    } else {
        T.get(dof - 1).copied().unwrap_or(1.96)
    }
}

/// The minimum of a cost curve sampled at increasing `levels` (the first may
/// be 0): the best grid point, refined by a parabola through it and its
/// neighbours in log-level when all three are above 0.
fn curve_min(levels: &[f64], cost: &[f64]) -> f64 {
    let (i, _) =
        cost.iter().enumerate().fold(
            (0, f64::INFINITY),
            |(bi, bc), (i, &c)| {
                if c < bc { (i, c) } else { (bi, bc) }
            },
        );
    if i == 0 || i + 1 >= levels.len() || levels[i - 1] <= 0.0 {
        return levels[i];
    }
    let (x0, x1, x2) = (levels[i - 1].ln(), levels[i].ln(), levels[i + 1].ln());
    let (y0, y1, y2) = (cost[i - 1], cost[i], cost[i + 1]);
    if !(y0.is_finite() && y2.is_finite()) {
        return levels[i];
    }
    // Vertex of the parabola through the three points.
    let d = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0);
    if d.abs() < 1e-300 {
        return levels[i];
    }
    let v = x1 - 0.5 * ((x1 - x0).powi(2) * (y1 - y2) - (x1 - x2).powi(2) * (y1 - y0)) / d;
    v.clamp(x0, x2).exp()
}

/// A window `[i0, i1)` of a run, every signal cut alike.
fn window(run: &RunData, i0: usize, i1: usize, k: usize) -> RunData {
    RunData {
        name: format!("{} [window {k}]", run.name),
        test: run.test.clone(),
        t: run.t[i0..i1].to_vec(),
        signals: run
            .signals
            .iter()
            .map(|(n, v)| (n.clone(), v[i0..i1].to_vec()))
            .collect(),
    }
}

/// Amplitude [V] of the drive's component at `freq_hz` (one DFT bin over
/// the whole number of periods the run holds).
fn tone_amplitude(x: &[f64], fs_hz: f64, freq_hz: f64) -> f64 {
    if !(freq_hz > 0.0 && fs_hz > 2.0 * freq_hz) {
        return 0.0;
    }
    let period = fs_hz / freq_hz;
    let n = ((x.len() as f64 / period).floor() * period).round() as usize;
    if n < 2 {
        return 0.0;
    }
    let w = 2.0 * std::f64::consts::PI * freq_hz / fs_hz;
    let (mut re, mut im) = (0.0, 0.0);
    for (i, v) in x[..n].iter().enumerate() {
        re += v * (w * i as f64).cos();
        im -= v * (w * i as f64).sin();
    }
    2.0 * (re * re + im * im).sqrt() / n as f64
}

/// The model-free stuck-time signature [%] of a run with a low-amplitude
/// dwell, if it has one.
fn stuck_time_pct(run: &RunData) -> Option<f64> {
    let signals = RunSignals {
        t: Some(&run.t),
        demand_pos: run.get("demand_pos"),
        pos: run.get("pos"),
        vel: run.get("vel"),
        dp: run.get("dp"),
        dp_demand: run.get("dp_demand"),
        drive: run.get("drive"),
    };
    let r = analyse_run(&signals, &ReportOptions::default());
    r.stiction
        .value()
        .and_then(|s| s.stiction_index_pct.value().copied())
}

/// The stiction estimate of one run on the reference model `reference`
/// ([`reference_model`]); `started_at` is the run's metadata. Never fails
/// on bad data: an unusable run comes back with `used = false` and the
/// reason. Errors only on invalid options.
pub fn estimate_stiction(
    run: &RunData,
    started_at: &str,
    reference: &Model,
    opts: &EstimateOptions,
) -> Result<RunEstimate> {
    opts.check()?;
    let reference = reference_model(reference)?;
    let mut out = RunEstimate::unusable(run, started_at, String::new());
    if let Some(name) = run.missing(&["drive", "dp", "pos"]) {
        signature_only(run, name, &mut out);
        return Ok(out);
    }
    match fit_on_windows(run, &reference, opts, &mut out) {
        Ok(()) => {
            out.used = true;
            out.reason = None;
        }
        Err(why) => out.reason = Some(why),
    }
    Ok(out)
}

/// What the position alone says of a run without the channel `name` the
/// estimate needs, where it can: the model-free stuck-time signature.
fn signature_only(run: &RunData, name: &str, out: &mut RunEstimate) {
    let stuck = if run.get("pos").is_some() && run.get("demand_pos").is_some() {
        stuck_time_pct(run)
    } else {
        None
    };
    out.stuck_time_pct = stuck;
    out.reason = Some(match stuck {
        Some(p) => {
            out.source = EstimateSource::Signature;
            format!(
                "no `{name}` signal: the spool-span estimate needs `drive`, `dp` and `pos`; the model-free stuck-time signature reads {p:.1} % (not in spool units, and blind to stiction under dither), left out"
            )
        }
        None => {
            format!("no `{name}` signal: the estimate needs `drive`, `dp` and `pos`, left out")
        }
    });
}

/// The level fitted on windows of the run, with its interval, into `out`;
/// `Err` with the reason when the run cannot tell it (what was found on the
/// way stays in `out`).
fn fit_on_windows(
    run: &RunData,
    reference: &Model,
    opts: &EstimateOptions,
    out: &mut RunEstimate,
) -> std::result::Result<(), String> {
    let n = run.t.len();
    let duration = if n >= 2 { run.t[n - 1] - run.t[0] } else { 0.0 };
    if n < 16 || duration < opts.min_duration_s {
        return Err(format!(
            "too short: {duration:.2} s, {n} samples (needs {} s)",
            opts.min_duration_s
        ));
    }
    let fs = (n - 1) as f64 / duration;
    let drive = run.get("drive").unwrap_or_default();
    if let Some(i) = drive.iter().position(|v| !v.is_finite()) {
        return Err(format!("`drive` is not finite at row {i}, left out"));
    }
    out.dither_amp_v = Some(tone_amplitude(
        drive,
        fs,
        reference.controller.dither_freq_hz,
    ));
    let (reversals, h) = spool_reversals(run, drive, fs, reference, opts);
    out.reversals = reversals;
    if reversals < opts.min_reversals {
        return Err(format!(
            "the test does not move the valve through reversals: {reversals} reversals of the spool command by more than {h:.4} of its span (needs {})",
            opts.min_reversals
        ));
    }
    let windows = spread_windows(run, duration, fs, opts);
    let scan = LevelCosts::scan(reference, &windows, opts)?;
    let tot = scan.total();
    let est = curve_min(&scan.levels, &tot);
    stuck_throughout(&scan.levels, &tot)?;
    let per = scan.window_estimates();
    let (lo, hi) = interval(est, &per, opts);
    out.estimate = Some(est);
    out.lo = Some(lo);
    out.hi = Some(hi);
    out.window_estimates = per;
    out.source = EstimateSource::Fit;
    if hi - lo > opts.max_width {
        return Err(format!(
            "the run cannot tell: its windows disagree ({lo:.4}–{hi:.4} of the span, wider than {})",
            opts.max_width
        ));
    }
    Ok(())
}

/// The reversals of the spool command (the drive less its dither, through
/// the drive limit) by more than the hysteresis `h`, and `h`.
fn spool_reversals(
    run: &RunData,
    drive: &[f64],
    fs: f64,
    reference: &Model,
    opts: &EstimateOptions,
) -> (usize, f64) {
    let c = &reference.controller;
    let u = crate::checking::validate::spool_command(drive, c.drive_limit_v, fs, c.dither_freq_hz);
    let (lo, hi) = u
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
    let h = (opts.reversal_frac * (hi - lo)).max(opts.reversal_min);
    let reversals = crate::checking::validate::turning_times_s(&run.t, &u, h).len();
    (reversals, h)
}

/// `opts.windows` windows of the run, spread evenly over it.
fn spread_windows(run: &RunData, duration: f64, fs: f64, opts: &EstimateOptions) -> Vec<RunData> {
    let n = run.t.len();
    let k = opts.windows;
    let w = opts.window_s.min(duration / k as f64);
    let wn = ((w * fs).round() as usize).clamp(16, n);
    (0..k)
        .map(|j| {
            let i0 = if k > 1 { j * (n - wn) / (k - 1) } else { 0 };
            window(run, i0, i0 + wn, j)
        })
        .collect()
}

/// The valve subsystem's cost on each window at the stiction `level` (the
/// Coulomb level in its ratio); infinite where it does not simulate.
fn window_costs(
    reference: &Model,
    windows: &[RunData],
    level: f64,
    opts: &EstimateOptions,
) -> Vec<f64> {
    let m = reference.with_params(&[
        (STATIC_PATH, level),
        (COULOMB_PATH, opts.coulomb_ratio * level),
    ]);
    windows
        .iter()
        .map(|win| {
            m.as_ref()
                .ok()
                .and_then(|m| subsystem_cost(m, Subsystem::Valve, std::slice::from_ref(win)).ok())
                .filter(|c| c.is_finite())
                .unwrap_or(f64::INFINITY)
        })
        .collect()
}

/// The windows' costs over the stiction levels scanned, in increasing
/// level.
struct LevelCosts {
    levels: Vec<f64>,
    /// Per level, each window's cost.
    costs: Vec<Vec<f64>>,
}

impl LevelCosts {
    /// The costs on a coarse grid (0, then steps of × [`GRID_RATIO`]),
    /// refined around its two lowest local minima; `Err` when the valve
    /// simulates at no level.
    fn scan(
        reference: &Model,
        windows: &[RunData],
        opts: &EstimateOptions,
    ) -> std::result::Result<Self, String> {
        let mut levels = vec![0.0];
        let mut l = opts.min_level;
        while l < opts.max_level {
            levels.push(l);
            l *= GRID_RATIO;
        }
        levels.push(opts.max_level);
        let costs = levels
            .iter()
            .map(|&l| window_costs(reference, windows, l, opts))
            .collect();
        let mut scan = LevelCosts { levels, costs };
        if scan.total().iter().all(|c| !c.is_finite()) {
            return Err(
                "the valve subsystem does not simulate on this run at any stiction level (non-finite output)"
                    .into(),
            );
        }
        scan.refine(reference, windows, opts);
        Ok(scan.sorted())
    }

    /// The summed cost of the windows at each level.
    fn total(&self) -> Vec<f64> {
        self.costs.iter().map(|c| c.iter().sum()).collect()
    }

    /// Levels added around the two lowest local minima of the summed cost:
    /// the cost of a stick-slip level can be a needle a few per cent wide
    /// (`search::stick_slip_start`), which a coarse step can straddle.
    fn refine(&mut self, reference: &Model, windows: &[RunData], opts: &EstimateOptions) {
        let tot = self.total();
        let coarse = self.levels.clone();
        let mut minima: Vec<usize> = (0..coarse.len())
            .filter(|&i| {
                (i == 0 || tot[i] <= tot[i - 1]) && (i + 1 == coarse.len() || tot[i] <= tot[i + 1])
            })
            .collect();
        minima.sort_by(|&a, &b| tot[a].total_cmp(&tot[b]));
        for &i in minima.iter().take(2) {
            let centre = coarse[i].max(opts.min_level);
            for j in -REFINE_STEPS..=REFINE_STEPS {
                let l = centre * GRID_RATIO.powf(j as f64 / (REFINE_STEPS + 1) as f64);
                if j != 0 && l > 0.0 && l <= opts.max_level {
                    self.levels.push(l);
                    self.costs.push(window_costs(reference, windows, l, opts));
                }
            }
        }
    }

    /// The same, in increasing level.
    fn sorted(self) -> Self {
        let mut order: Vec<usize> = (0..self.levels.len()).collect();
        order.sort_by(|&a, &b| self.levels[a].total_cmp(&self.levels[b]));
        LevelCosts {
            levels: order.iter().map(|&i| self.levels[i]).collect(),
            costs: order.iter().map(|&i| self.costs[i].clone()).collect(),
        }
    }

    /// Each window's own estimate: the minimum of its cost curve.
    fn window_estimates(&self) -> Vec<f64> {
        let k = self.costs.first().map_or(0, Vec::len);
        (0..k)
            .map(|j| {
                let c: Vec<f64> = self.costs.iter().map(|c| c[j]).collect();
                curve_min(&self.levels, &c)
            })
            .collect()
    }
}

/// `Err` with the reason when the spool stays stuck throughout: every level
/// from some point on gives the same cost (the model's spool never breaks
/// loose either), and the run says only that the stiction is at least that.
fn stuck_throughout(levels: &[f64], tot: &[f64]) -> std::result::Result<(), String> {
    let cmin = tot.iter().copied().fold(f64::INFINITY, f64::min);
    let flat: Vec<f64> = levels
        .iter()
        .zip(tot)
        .filter(|(_, c)| (**c - cmin).abs() <= 1e-9 * cmin.abs().max(1e-300))
        .map(|(l, _)| *l)
        .collect();
    if flat.len() >= 2 && flat[flat.len() - 1] > GRID_RATIO * flat[0] {
        return Err(format!(
            "the run cannot tell: the spool stays stuck through it at any stiction from {:.4} to {:.4} of the span (at least {:.4}; the drive never reverses by more than that)",
            flat[0],
            flat[flat.len() - 1],
            flat[0]
        ));
    }
    Ok(())
}

/// The interval of the estimate `est`: Student's over the windows' own
/// estimates `per`, at least the floors of `opts`, holding every one of
/// them.
fn interval(est: f64, per: &[f64], opts: &EstimateOptions) -> (f64, f64) {
    let k = per.len();
    let mean = per.iter().sum::<f64>() / k as f64;
    let sd = (per.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1) as f64).sqrt();
    let half = (t975(k - 1) * sd / (k as f64).sqrt())
        .max(opts.floor_abs)
        .max(opts.floor_rel * est);
    let (wmin, wmax) = per
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(*v), b.max(*v)));
    ((est - half).min(wmin).max(0.0), (est + half).max(wmax))
}

/// [`estimate_stiction`] of many runs (`(run, started_at)`), on every core,
/// in the order given.
pub fn estimate_runs(
    runs: &[(RunData, String)],
    reference: &Model,
    opts: &EstimateOptions,
) -> Result<Vec<RunEstimate>> {
    opts.check()?;
    let threads = match opts.threads {
        0 => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        n => n,
    }
    .min(runs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut slots: Vec<Option<Result<RunEstimate>>> = vec![None; runs.len()];
    let results = std::sync::Mutex::new(&mut slots);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= runs.len() {
                        break;
                    }
                    let (run, at) = &runs[i];
                    let r = estimate_stiction(run, at, reference, opts);
                    results.lock().expect("no panic while holding")[i] = Some(r);
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|r| r.expect("every run estimated"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A parabola in log-level sampled on a grid: the refined minimum is its
    /// vertex to 1e-9 (exact for a parabola).
    #[test]
    fn curve_min_finds_the_vertex_of_a_log_parabola() {
        let levels: Vec<f64> = (0..10).map(|k| 0.001 * 1.5f64.powi(k)).collect();
        let v = 0.0123f64.ln();
        let cost: Vec<f64> = levels.iter().map(|l| (l.ln() - v).powi(2) + 1.0).collect();
        let m = curve_min(&levels, &cost);
        assert!((m - 0.0123).abs() < 1e-9, "{m}");
        // A minimum at 0 stays at 0.
        let mut l0 = vec![0.0];
        l0.extend(&levels);
        let c0: Vec<f64> = l0.iter().map(|l| 1.0 + l).collect();
        assert_eq!(curve_min(&l0, &c0), 0.0);
    }

    /// A pure tone of 0.2 V at 350 Hz, 4 kHz: its amplitude to 1e-9.
    #[test]
    fn tone_amplitude_reads_a_dither() {
        let x: Vec<f64> = (0..8000)
            .map(|i| 1.0 + 0.2 * (2.0 * std::f64::consts::PI * 350.0 * i as f64 / 4000.0).sin())
            .collect();
        assert!((tone_amplitude(&x, 4000.0, 350.0) - 0.2).abs() < 1e-9);
    }
}

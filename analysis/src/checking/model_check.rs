//! Validate a model on logs, subsystem by subsystem: each subsystem is
//! driven by its own measured inputs ([`crate::checking::fit::predict`]) and its
//! free-run output compared with the measurement ([`crate::checking::validate`]).
//! Runs the model was fitted on are marked, so a report says which runs are
//! held out.

use serde::Serialize;

use fmscope_plant::Model;

use crate::checking::fit::{Prediction, RunData, SUBSYSTEMS, Subsystem, predict, zero_phase_rate};
use crate::checking::validate::{
    RegimeSet, RegimeSignals, SubsystemValidation, ValidateOptions, spool_command, validate,
};
use crate::error::Result;
use crate::metric::Metric;

/// One subsystem on one run, or why it was skipped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunCheck {
    /// The run (its file name).
    pub run: String,
    /// Whether the model was fitted on this run (then it is not held out).
    pub fitted_on: bool,
    /// The output compared (`dp`, `rate`, `drive`, `dp_demand`, `pos`).
    pub signal: &'static str,
    pub validation: SubsystemValidation,
}

/// A regime's residual energy pooled over runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PooledRegime {
    pub regime: &'static str,
    /// Residual energy in the regime / total residual energy, each run's
    /// residual normalised by its output's spread so runs weigh alike.
    pub energy_share: f64,
    /// Share of the samples in the regime.
    pub time_share: f64,
    /// The energy share the regime would hold if each run's residual were
    /// spread evenly over that run's time: `Σ_r (E_r/E)·T_{r,g}`, each
    /// run's share of the time weighted by its share of the residual energy
    /// (equal to `time_share` when every run holds its samples' share). A
    /// run with a large residual then does not lend its own layout of
    /// regimes to the pool.
    pub expected_share: f64,
    /// `energy_share − expected_share`: how much more of the residual sits
    /// in the regime than its duration in each run explains (the ranking
    /// key: a residual spread evenly in each run scores 0 everywhere).
    pub excess_share: f64,
    /// Where the residual left its band in this regime: run and interval.
    pub intervals: Vec<PooledInterval>,
}

/// An interval of one run [s].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PooledInterval {
    pub run: String,
    pub t_start_s: f64,
    pub t_end_s: f64,
}

/// One run's part of a pooled regime ranking: its name, its residual
/// energy in the pool's units (normalised by its output's spread), its
/// sample count and its own regimes.
struct PooledRun<'a> {
    run: &'a str,
    energy: f64,
    samples: usize,
    regimes: &'a [crate::checking::validate::RegimeShare],
}

/// The regimes of several runs pooled ([`PooledRegime`]): energy shares in
/// the pool's units, sample shares, and the expected share each regime's
/// time in each run explains, `Σ_r (E_r/E)·T_{r,g}`; ranked by the excess
/// over it, largest first (stable: ties keep the first run's order).
fn pool_regimes(runs: &[PooledRun]) -> Vec<PooledRegime> {
    // (regime, energy, samples, energy-weighted time share, intervals)
    let mut acc: Vec<(&'static str, f64, f64, f64, Vec<PooledInterval>)> = Vec::new();
    let total: f64 = runs.iter().map(|r| r.energy).sum();
    let n_all: usize = runs.iter().map(|r| r.samples).sum();
    for run in runs {
        for r in run.regimes {
            let ivs = r.intervals.iter().map(|iv| PooledInterval {
                run: run.run.to_string(),
                t_start_s: iv[0],
                t_end_s: iv[1],
            });
            let (e, samples, expected) = (
                r.energy_share * run.energy,
                r.time_share * run.samples as f64,
                r.time_share * run.energy,
            );
            match acc.iter_mut().find(|(name, ..)| *name == r.regime) {
                Some(slot) => {
                    slot.1 += e;
                    slot.2 += samples;
                    slot.3 += expected;
                    slot.4.extend(ivs);
                }
                None => acc.push((r.regime, e, samples, expected, ivs.collect())),
            }
        }
    }
    let mut worst: Vec<PooledRegime> = acc
        .into_iter()
        .map(|(regime, e, samples, expected, intervals)| {
            let (energy_share, expected_share) = if total > 0.0 {
                (e / total, expected / total)
            } else {
                (0.0, 0.0)
            };
            PooledRegime {
                regime,
                energy_share,
                time_share: if n_all > 0 {
                    samples / n_all as f64
                } else {
                    0.0
                },
                expected_share,
                excess_share: energy_share - expected_share,
                intervals,
            }
        })
        .collect();
    worst.sort_by(|a, b| b.excess_share.total_cmp(&a.excess_share));
    worst
}

/// One subsystem over every run that could drive it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubsystemCheck {
    /// `compensator`, `valve`, `load` or `loop`.
    pub name: &'static str,
    /// Pooled NRMSE fit over the held-out runs (all runs if none is held out) [%].
    pub fit_pct: Metric<f64>,
    /// The output `rms` and `max_abs` are of (`drive` [V], `dp` [bar],
    /// `rate` [deg/s], `pos` [deg] for the four subsystems); `runs[]` has
    /// every output's own.
    pub signal: &'static str,
    /// Pooled RMS of the residual of `signal`, in its unit.
    pub rms: f64,
    /// Largest |residual| of `signal`.
    pub max_abs: f64,
    /// Regimes by how much more residual energy they hold than their share of
    /// the time (`excess_share`), largest first.
    pub worst_regimes: Vec<PooledRegime>,
    /// Per run and output.
    pub runs: Vec<RunCheck>,
    /// Runs skipped, with the reason (a missing signal names it).
    pub skipped: Vec<(String, String)>,
    /// Whether `fit_pct` pools held-out runs only.
    pub held_out: bool,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelCheck {
    /// Runs the model says it was fitted on (`fit.fitted_on` of the model file).
    pub fitted_on: Vec<String>,
    /// Runs checked here.
    pub checked: Vec<String>,
    pub subsystems: Vec<SubsystemCheck>,
}

/// The axis's speed [deg/s] that the load's `low_speed` and `high_speed`
/// regimes are fractions of ([`RegimeSignals::vel_limit_deg_s`]): the
/// model's velocity limit (its command limiter's, when enabled), or the
/// largest |rate| that `runs` reach (the zero-phase derivative of `pos`)
/// when that is lower: a limiter left at its default on a slow axis (EMPS
/// peaks at 8 deg/s against the default 500) or switched off says nothing
/// of the axis's speeds, and the runs together are then its envelope.
/// 0 when no run has `pos` (each run's own peak is then used).
pub fn axis_speed_deg_s(model: &Model, runs: &[RunData]) -> f64 {
    let peak = runs
        .iter()
        .filter_map(|run| {
            let pos = run.get("pos")?;
            let n = run.t.len();
            let span = run.t.last()? - run.t.first()?;
            if n < 2 || span.is_nan() || span <= 0.0 {
                return None;
            }
            let fs = (n - 1) as f64 / span;
            Some(zero_phase_rate(pos, fs).iter().fold(0.0f64, |m, v| {
                if v.is_finite() { m.max(v.abs()) } else { m }
            }))
        })
        .fold(0.0f64, f64::max);
    let limit = model.limiter.vel_limit_deg_s;
    if model.limiter.enabled && limit.is_finite() && limit > 0.0 {
        limit.min(peak)
    } else {
        peak
    }
}

/// One subsystem on one run: each output the subsystem predicts
/// ([`predict`]: the simulation from the run's measured inputs) with its
/// validation, or why that output could not be validated. The regimes are
/// labelled from the run's measured rate (the zero-phase derivative of `pos`),
/// `dp`, `drive` and `demand_pos`, with the model's supply pressure and
/// drive limit, and the load's speeds as fractions of
/// [`axis_speed_deg_s`] of this run alone. This is the per-run part of
/// [`check_model`], for callers that need the simulated traces themselves
/// (plots, a viewer); [`check_run_at_speed`] labels the speeds of several
/// runs alike, as [`check_model`] does.
///
/// Errors: those of [`predict`] (a missing signal names it; a run the
/// subsystem cannot be driven by says why).
pub fn check_run(
    model: &Model,
    sub: Subsystem,
    run: &RunData,
    opts: &ValidateOptions,
) -> Result<Vec<(Prediction, Result<SubsystemValidation>)>> {
    let speed = axis_speed_deg_s(model, std::slice::from_ref(run));
    check_run_at_speed(model, sub, run, speed, opts)
}

/// [`check_run`] with the load's speeds as fractions of `axis_speed_deg_s`
/// (of the whole set of runs: [`axis_speed_deg_s`]; 0 = this run's peak).
pub fn check_run_at_speed(
    model: &Model,
    sub: Subsystem,
    run: &RunData,
    axis_speed_deg_s: f64,
    opts: &ValidateOptions,
) -> Result<Vec<(Prediction, Result<SubsystemValidation>)>> {
    let preds = predict(model, sub, run)?;
    let fs = (run.t.len() - 1) as f64 / (run.t[run.t.len() - 1] - run.t[0]);
    let rate = run.get("pos").map(|p| zero_phase_rate(p, fs));
    let command = run.get("drive").map(|d| {
        spool_command(
            d,
            model.controller.drive_limit_v,
            fs,
            model.controller.dither_freq_hz,
        )
    });
    let regimes = RegimeSignals {
        vel_deg_s: rate.as_deref(),
        dp_bar: run.get("dp"),
        drive_v: run.get("drive"),
        demand_pos_deg: run.get("demand_pos"),
        spool_command: command.as_deref(),
        // Each subsystem's failures in its own terms.
        set: match sub {
            Subsystem::Valve => RegimeSet::Valve,
            Subsystem::Load => RegimeSet::Load,
            _ => RegimeSet::General,
        },
        supply_pressure_bar: model.actuator.supply_pressure_bar,
        drive_limit_v: model.controller.drive_limit_v,
        vel_limit_deg_s: axis_speed_deg_s,
    };
    Ok(preds
        .into_iter()
        .map(|p| {
            let v = validate(
                &crate::checking::validate::ValidationInput {
                    name: sub.name(),
                    t: &run.t,
                    measured: &p.measured,
                    predicted: &p.predicted,
                    input: &p.input,
                    regimes,
                },
                opts,
            );
            (p, v)
        })
        .collect())
}

/// Each run's validation of `sub` (one per output), paired with its
/// prediction, and the runs or outputs that could not be checked, with why.
type RunChecks = (Vec<(RunCheck, Prediction)>, Vec<(String, String)>);

fn run_checks(
    model: &Model,
    sub: Subsystem,
    runs: &[RunData],
    speed: f64,
    opts: &ValidateOptions,
) -> RunChecks {
    let fitted = &model.fit.fitted_on;
    let mut checks = Vec::new();
    let mut skipped = Vec::new();
    for run in runs {
        let checked = match check_run_at_speed(model, sub, run, speed, opts) {
            Ok(c) => c,
            Err(e) => {
                skipped.push((run.name.clone(), e.to_string()));
                continue;
            }
        };
        for (p, v) in checked {
            match v {
                Ok(validation) => checks.push((
                    RunCheck {
                        run: run.name.clone(),
                        fitted_on: fitted.contains(&run.name),
                        signal: p.signal,
                        validation,
                    },
                    p,
                )),
                Err(e) => skipped.push((run.name.clone(), format!("{}: {e}", p.signal))),
            }
        }
    }
    (checks, skipped)
}

/// Check `model` on `runs` for the given subsystems (all four when empty),
/// the load's speeds labelled alike in every run ([`axis_speed_deg_s`] of
/// all of them).
pub fn check_model(
    model: &Model,
    runs: &[RunData],
    subsystems: &[Subsystem],
    opts: &ValidateOptions,
) -> Result<ModelCheck> {
    let subs: Vec<Subsystem> = if subsystems.is_empty() {
        SUBSYSTEMS.to_vec()
    } else {
        subsystems.to_vec()
    };
    let fitted = &model.fit.fitted_on;
    // One speed scale for every run: a slow sine is slow on this axis.
    let speed = axis_speed_deg_s(model, runs);
    let mut out = Vec::new();
    for sub in subs {
        let (checks, skipped) = run_checks(model, sub, runs, speed, opts);
        let held: Vec<_> = checks.iter().filter(|(c, _)| !c.fitted_on).collect();
        let held_out = !held.is_empty();
        let pool: Vec<_> = if held_out {
            held
        } else {
            checks.iter().collect()
        };
        // Pooled NRMSE: each output normalised by its own spread, so dp and
        // pos of the loop weigh alike.
        let (mut num, mut den, mut sq, mut n, mut max_abs) = (0.0, 0.0, 0.0, 0usize, 0.0_f64);
        let mut pooled_runs: Vec<PooledRun> = Vec::new();
        let primary = match sub {
            Subsystem::Compensator => "drive",
            Subsystem::Valve => "dp",
            Subsystem::Load => "rate",
            Subsystem::Loop => "pos",
        };
        for (c, p) in &pool {
            let m = p.measured.iter().sum::<f64>() / p.measured.len() as f64;
            let spread: f64 = p.measured.iter().map(|y| (y - m).powi(2)).sum();
            let err: f64 = p
                .measured
                .iter()
                .zip(&p.predicted)
                .map(|(y, yh)| (y - yh).powi(2))
                .sum();
            if spread > 0.0 {
                num += err / spread;
                den += 1.0;
            }
            if p.signal == primary {
                sq += err;
                n += p.measured.len();
                max_abs = max_abs.max(c.validation.max_abs);
            }
            // Energy pooled in each run's own normalised units, so that a
            // run with a large signal does not speak for all.
            pooled_runs.push(PooledRun {
                run: &c.run,
                energy: if spread > 0.0 { err / spread } else { 0.0 },
                samples: p.measured.len(),
                regimes: &c.validation.worst_regimes,
            });
        }
        let fit_pct = if den > 0.0 {
            Metric::Value(100.0 * (1.0 - (num / den).sqrt()))
        } else if !pool.is_empty() {
            Metric::unavailable(
                "the measured output is constant on every checked run: fit % is undefined",
            )
        } else {
            Metric::unavailable(format!(
                "no run could be checked for the {} subsystem ({})",
                sub.name(),
                skipped
                    .iter()
                    .map(|(r, w)| format!("{r}: {w}"))
                    .collect::<Vec<_>>()
                    .join("; ")
            ))
        };
        let worst = pool_regimes(&pooled_runs);
        out.push(SubsystemCheck {
            name: sub.name(),
            signal: primary,
            fit_pct,
            rms: if n > 0 { (sq / n as f64).sqrt() } else { 0.0 },
            max_abs,
            worst_regimes: worst,
            runs: checks.into_iter().map(|(c, _)| c).collect(),
            skipped,
            held_out,
        });
    }
    Ok(ModelCheck {
        fitted_on: fitted.clone(),
        checked: runs.iter().map(|r| r.name.clone()).collect(),
        subsystems: out,
    })
}

impl std::fmt::Display for ModelCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "Model fitted on: {}",
            if self.fitted_on.is_empty() {
                "(not recorded)".to_string()
            } else {
                self.fitted_on.join(", ")
            }
        )?;
        for s in &self.subsystems {
            let fit = match &s.fit_pct {
                Metric::Value(v) => format!("{v:.2} %"),
                Metric::Unavailable(why) => format!("unavailable ({why})"),
            };
            if s.runs.is_empty() {
                writeln!(f, "\n{} subsystem: {fit}", s.name)?;
                for (run, why) in &s.skipped {
                    writeln!(f, "    skipped {run}: {why}")?;
                }
                continue;
            }
            let mut pooled: Vec<&str> = s
                .runs
                .iter()
                .filter(|r| !r.fitted_on || !s.held_out)
                .map(|r| r.run.as_str())
                .collect();
            pooled.dedup();
            writeln!(
                f,
                "\n{} subsystem: fit {fit} on {} {} run(s), {} rms {:.4}, max |e| {:.4}",
                s.name,
                pooled.len(),
                if s.held_out {
                    "held-out"
                } else {
                    "(none held out)"
                },
                s.signal,
                s.rms,
                s.max_abs
            )?;
            for r in s.worst_regimes.iter().take(3) {
                let first: Vec<String> = r
                    .intervals
                    .iter()
                    .take(3)
                    .map(|iv| format!("{} {:.3}–{:.3} s", iv.run, iv.t_start_s, iv.t_end_s))
                    .collect();
                writeln!(
                    f,
                    "  {:<22} {:5.1} % of the residual energy, {:5.1} % expected from its time in each run ({:5.1} % of all samples){}",
                    r.regime,
                    100.0 * r.energy_share,
                    100.0 * r.expected_share,
                    100.0 * r.time_share,
                    if first.is_empty() {
                        String::new()
                    } else {
                        format!("; out of band: {}", first.join(", "))
                    }
                )?;
            }
            for r in &s.runs {
                let fit = match &r.validation.fit_pct {
                    Metric::Value(v) => format!("{v:6.2} %"),
                    Metric::Unavailable(_) => "   n/a".into(),
                };
                let white = match &r.validation.whiteness {
                    Metric::Value(w) => {
                        if w.pass {
                            "white"
                        } else {
                            "NOT white"
                        }
                    }
                    Metric::Unavailable(_) => "-",
                };
                writeln!(
                    f,
                    "    {:<40} {:>9} {fit} {white}{}",
                    r.run,
                    r.signal,
                    if r.fitted_on { " (fitted on)" } else { "" }
                )?;
            }
            for (run, why) in &s.skipped {
                writeln!(f, "    skipped {run}: {why}")?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{PooledRun, RunData, axis_speed_deg_s, pool_regimes};
    use crate::checking::validate::RegimeShare;
    use fmscope_plant::Model;

    fn share(regime: &'static str, energy_share: f64, time_share: f64) -> RegimeShare {
        RegimeShare {
            regime,
            energy_share,
            time_share,
            intervals: vec![[0.0, 1.0]],
        }
    }

    /// A run whose residual is nine times another's: a regime that holds
    /// its time's share of each run's residual has no excess, though it
    /// covers 80 % of the big run and 20 % of the small one (against the
    /// pooled samples, half, it would read +0.24); a regime with twice
    /// its time's share in the big run shows the excess. One run alone:
    /// the expected share is its time share.
    /// The axis's speed: the limiter's velocity limit when the runs reach
    /// it, the runs' largest rate when they stay below it (a default limit
    /// on a slow axis) or when the limiter is off; one run's slowness does
    /// not lower it while another run is fast.
    #[test]
    fn the_axis_speed_is_the_limit_or_the_runs_envelope() {
        let sine = |name: &str, peak_deg_s: f64| {
            let fs = 1000.0;
            let t: Vec<f64> = (0..2000).map(|i| i as f64 / fs).collect();
            let w = 2.0 * std::f64::consts::PI;
            let pos = t.iter().map(|t| peak_deg_s / w * (w * t).sin()).collect();
            RunData {
                name: name.into(),
                test: String::new(),
                t,
                signals: [("pos".to_string(), pos)].into_iter().collect(),
            }
        };
        let mut m = Model::default_with("pressure_rate", &[]).expect("the default model");
        m.limiter.vel_limit_deg_s = 500.0;
        let slow = [sine("slow", 8.0)];
        let both = [sine("slow", 8.0), sine("fast", 650.0)];
        let v = axis_speed_deg_s(&m, &slow);
        // The zero-phase rate of a 1 Hz sine: its peak within 1.25 %
        // (measured +0.7 %, at the run's ends).
        assert!((v - 8.0).abs() < 0.1, "{v}");
        assert_eq!(axis_speed_deg_s(&m, &both), 500.0);
        m.limiter.enabled = false;
        let v = axis_speed_deg_s(&m, &both);
        assert!((v - 650.0).abs() < 650.0 * 0.0125, "{v}");
        assert_eq!(axis_speed_deg_s(&m, &[]), 0.0);
    }

    #[test]
    fn the_excess_is_read_against_each_runs_own_time() {
        let big = [share("null_region", 0.8, 0.8), share("other", 0.2, 0.2)];
        let small = [share("null_region", 0.2, 0.2), share("other", 0.8, 0.8)];
        let runs = [
            PooledRun {
                run: "big",
                energy: 0.9,
                samples: 1000,
                regimes: &big,
            },
            PooledRun {
                run: "small",
                energy: 0.1,
                samples: 1000,
                regimes: &small,
            },
        ];
        let p = pool_regimes(&runs);
        let null = p.iter().find(|r| r.regime == "null_region").unwrap();
        assert!((null.time_share - 0.5).abs() < 1e-12, "{null:?}");
        assert!((null.expected_share - 0.74).abs() < 1e-12, "{null:?}");
        assert!((null.energy_share - 0.74).abs() < 1e-12, "{null:?}");
        assert!(null.excess_share.abs() < 1e-12, "{null:?}");
        assert_eq!(null.intervals.len(), 2);
        assert_eq!(null.intervals[1].run, "small");

        let big = [share("null_region", 0.6, 0.3), share("other", 0.4, 0.7)];
        let one = [PooledRun {
            run: "big",
            energy: 2.0,
            samples: 400,
            regimes: &big,
        }];
        let p = pool_regimes(&one);
        assert_eq!(p[0].regime, "null_region");
        assert!((p[0].expected_share - 0.3).abs() < 1e-12);
        assert!((p[0].excess_share - 0.3).abs() < 1e-12);
        assert!((p[1].excess_share + 0.3).abs() < 1e-12);
        // No residual: every share 0, nothing divided by zero.
        let zero = [PooledRun {
            run: "z",
            energy: 0.0,
            samples: 10,
            regimes: &big,
        }];
        assert!(
            pool_regimes(&zero)
                .iter()
                .all(|r| r.energy_share == 0.0 && r.expected_share == 0.0 && r.excess_share == 0.0)
        );
    }
}

//! The compensator's gains: linear in the logged signals, so fitted by
//! exact least squares (SVD), structure by structure.

use fmscope_plant::{Model, Structure};
use nalgebra::{DMatrix, DVector};

use super::data::{Fitted, ParamEstimate, RunData, Shooting, Subsystem, cost, replayable};
use super::predict::{position_error, residual_restarted, schedule};
use crate::error::{AnalysisError, Result};

/// Least squares `x·θ ≈ y` by SVD, with the 1σ standard error of each
/// coefficient from `σ²·diag((XᵀX)⁻¹)`, `σ² = SSR/(N − p)`.
pub(crate) fn solve_ls(x: &[Vec<f64>], y: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    if x.is_empty() {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "no unsaturated samples to fit the gains on".into(),
        });
    }
    let m = DMatrix::from_fn(x.len(), x[0].len(), |i, j| x[i][j]);
    let b = DVector::from_column_slice(y);
    let sol = m
        .clone()
        .svd(true, true)
        .solve(&b, 1e-12)
        .map_err(|e| AnalysisError::Fit {
            subsystem: "compensator",
            reason: format!("least squares failed: {e}"),
        })?;
    let resid = &m * &sol - &b;
    let dof = (x.len() as f64 - x[0].len() as f64).max(1.0);
    let sigma2 = resid.norm_squared() / dof;
    let se = (m.transpose() * &m)
        .try_inverse()
        .map(|inv| {
            (0..x[0].len())
                .map(|k| (sigma2 * inv[(k, k)]).max(0.0).sqrt())
                .collect()
        })
        .unwrap_or_else(|| vec![f64::MAX; x[0].len()]);
    Ok((sol.iter().copied().collect(), se))
}

/// The compensator is linear in its gains: exact least squares per
/// structure on the samples where the drive is not saturated.
pub(crate) fn fit_compensator(model: &Model, runs: &[&RunData]) -> Result<Fitted> {
    let free: Vec<_> = model
        .fit
        .free
        .iter()
        .filter(|f| Subsystem::Compensator.owns(&f.path))
        .cloned()
        .collect();
    let r0 = residual_restarted(model, Subsystem::Compensator, runs, Shooting::STANDARD)?;
    let c0 = cost(&r0);
    if free.is_empty() {
        return Ok((model.clone(), Vec::new(), c0, c0, 0, true, Vec::new()));
    }
    let c = &model.controller;
    if c.notch.is_some() {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "exact least squares cannot invert the notch filter on the drive: fix the gains, or fit with the notch off".into(),
        });
    }
    let structure = model.controller.structure;
    // The dither `a·sin(ωt + φ) = A·sin ωt + B·cos ωt` is linear in (A, B):
    // with its amplitude or phase free, two more regressors of the drive.
    let dither_free = free
        .iter()
        .any(|f| f.path == "controller.dither_amp_v" || f.path == "controller.dither_phase_rad");
    if dither_free
        && matches!(
            structure,
            Structure::Displacement {
                gain_scheduling: true,
                ..
            }
        )
    {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "the dither cannot be fitted by least squares through the displacement structure's gain scheduling: fix controller.dither_amp_v, or fit with gain_scheduling off".into(),
        });
    }
    let w_dither = 2.0 * std::f64::consts::PI * c.dither_freq_hz;
    if dither_free && (w_dither.is_nan() || w_dither <= 0.0) {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "controller.dither_amp_v is free but controller.dither_freq_hz is 0: set the dither's frequency".into(),
        });
    }
    // The displacement_pressure integrator is clamped at ±drive_limit: its
    // law is fitted differenced (independent of the integrator's state),
    // twice, the second time without the samples where it is clamped.
    let mut kpp_pass1: Option<f64> = None;
    let mut pass = 0;
    let (a, sa, b, sb) = loop {
        pass += 1;
        let (xa, ya, xb, yb) = regressors(model, runs, dither_free, kpp_pass1)?;
        let (a, sa) = outer_law(model, &free, &xa, &ya)?;
        let (b, sb) = if structure.has_pressure_loop() {
            solve_ls(&xb, &yb)?
        } else {
            (Vec::new(), Vec::new())
        };
        // displacement_pressure: a second pass without the samples where
        // the integrator sits at its clamp (seen with the first pass's kpp).
        match structure {
            Structure::DisplacementPressure { .. } if pass == 1 => kpp_pass1 = Some(b[0]),
            _ => break (a, sa, b, sb),
        }
    };
    let gains = gains_of(structure, (&a, &sa), (&b, &sb), dither_free);
    apply_gains(model, &free, gains, runs, c0)
}

/// Least-squares rows of the outer law and of the pressure law: `(xa, ya,
/// xb, yb)`.
type Rows = (Vec<Vec<f64>>, Vec<f64>, Vec<Vec<f64>>, Vec<f64>);

/// The outer law's regressors of one sample (position error `e`, command
/// velocity `cv`, measured velocity `vel`), by structure.
fn outer_row(s: Structure, e: f64, cv: f64, vel: f64) -> Vec<f64> {
    match s {
        Structure::Displacement { .. } | Structure::DisplacementPressure { .. } => {
            vec![e, cv - vel]
        }
        Structure::PressureRate { .. } => vec![e, vel],
        Structure::PressureRateFf { .. } => vec![e, cv, vel],
    }
}

/// One pass's least-squares rows: of the pressure demand (or of the drive
/// for `displacement`) from the position error and velocities (`xa`,
/// `ya`; closed-loop runs only), and of the drive given the pressure error
/// (`xb`, `yb`), the drive without its known dither (a free dither adds
/// two regressors). `kpp_pass1`: the first pass's pressure gain, to leave
/// out the samples where the `displacement_pressure` integrator is clamped.
fn regressors(
    model: &Model,
    runs: &[&RunData],
    dither_free: bool,
    kpp_pass1: Option<f64>,
) -> Result<Rows> {
    let c = &model.controller;
    let lim = c.drive_limit_v;
    let ps = model.actuator.supply_pressure_bar;
    let structure = c.structure;
    let w_dither = 2.0 * std::f64::consts::PI * c.dither_freq_hz;
    let sc = |t: f64| -> [f64; 2] { [(w_dither * t).sin(), (w_dither * t).cos()] };
    let (mut xa, mut ya, mut xb, mut yb) = Rows::default();
    for run in runs.iter() {
        let e = position_error(run)?;
        let (cv, vel, dp) = (run.need("command_vel")?, run.need("vel")?, run.need("dp")?);
        let drive = run.need("drive")?;
        let pd = if structure.has_pressure_loop() {
            run.need("dp_demand")?
        } else {
            drive
        };
        let dt = 1.0 / run.fs_hz()?;
        let outer_closed = replayable(run);
        let (mut prev_law, mut prev_err, mut prev_free) = (0.0, 0.0, false);
        for i in 0..drive.len() {
            let free_drive = drive[i].abs() < 0.98 * lim;
            // Known dither comes off the drive; a free one is fitted.
            let dither = if c.dither_amp_v == 0.0 || dither_free {
                0.0
            } else {
                c.dither_amp_v * (w_dither * run.t[i] + c.dither_phase_rad).sin()
            };
            let law = drive[i] - dither;
            let [s_i, c_i] = sc(run.t[i]);
            let with_dither = |mut x: Vec<f64>, d: [f64; 2]| {
                if dither_free {
                    x.extend(d);
                }
                x
            };
            let mut push_a = |x: Vec<f64>, y: f64| {
                if outer_closed {
                    xa.push(x);
                    ya.push(y);
                }
            };
            match structure {
                Structure::Displacement {
                    gain_scheduling, ..
                } => {
                    if free_drive {
                        let y = if gain_scheduling {
                            law * schedule(law, dp[i], ps).sqrt()
                        } else {
                            law
                        };
                        let x = outer_row(structure, e[i], cv[i], vel[i]);
                        push_a(with_dither(x, [s_i, c_i]), y);
                    }
                }
                Structure::DisplacementPressure { .. } => {
                    push_a(outer_row(structure, e[i], cv[i], vel[i]), pd[i]);
                    // Differenced: Δdrive = kpp·Δerr + ki·err·dt holds
                    // whatever the integrator's state, except while it
                    // is clamped (pass 2 leaves those samples out).
                    let err = pd[i] - dp[i];
                    let integ_free = |d: f64, er: f64| match kpp_pass1 {
                        Some(kpp) => (d - kpp * er).abs() < 0.99 * lim,
                        None => true,
                    };
                    if i > 0
                        && free_drive
                        && prev_free
                        && integ_free(law, err)
                        && integ_free(prev_law, prev_err)
                    {
                        let [s0, c0] = sc(run.t[i - 1]);
                        xb.push(with_dither(
                            vec![err - prev_err, err * dt],
                            [s_i - s0, c_i - c0],
                        ));
                        yb.push(law - prev_law);
                    }
                    prev_law = law;
                    prev_err = err;
                }
                Structure::PressureRate { .. } | Structure::PressureRateFf { .. } => {
                    push_a(outer_row(structure, e[i], cv[i], vel[i]), pd[i]);
                    if free_drive {
                        xb.push(with_dither(vec![pd[i] - dp[i]], [s_i, c_i]));
                        yb.push(law);
                    }
                }
            }
            prev_free = free_drive;
        }
    }
    Ok((xa, ya, xb, yb))
}

/// The structure's gains (path, value, standard error) from the two laws'
/// coefficients `a` (outer) and `b` (pressure), each with its standard
/// errors, and the dither's amplitude and phase when it was fitted.
fn gains_of(
    structure: Structure,
    (a, sa): (&[f64], &[f64]),
    (b, sb): (&[f64], &[f64]),
    dither_free: bool,
) -> Vec<(&'static str, f64, f64)> {
    // Gains and their standard errors (a ratio's by the delta method,
    // neglecting the covariance of its two coefficients).
    let ratio_se = |num: f64, s_num: f64, den: f64, s_den: f64| {
        ((s_num / den).powi(2) + (num * s_den / (den * den)).powi(2)).sqrt()
    };
    // The dither's (A, B) are the last two coefficients of the drive's
    // equation (of the only one for `displacement`).
    let (ab, sab) = if !dither_free {
        (None, None)
    } else if structure.has_pressure_loop() {
        (
            Some([b[b.len() - 2], b[b.len() - 1]]),
            Some([sb[sb.len() - 2], sb[sb.len() - 1]]),
        )
    } else {
        (
            Some([a[a.len() - 2], a[a.len() - 1]]),
            Some([sa[sa.len() - 2], sa[sa.len() - 1]]),
        )
    };
    let mut gains: Vec<(&'static str, f64, f64)> = match structure {
        Structure::Displacement { .. } => vec![
            ("controller.structure.kp_v_per_deg", a[0], sa[0]),
            ("controller.structure.kd_v_per_deg_s", a[1], sa[1]),
        ],
        Structure::DisplacementPressure { .. } => vec![
            ("controller.structure.kp_bar_per_deg", a[0], sa[0]),
            ("controller.structure.kd_bar_per_deg_s", a[1], sa[1]),
            ("controller.structure.kpp_v_per_bar", b[0], sb[0]),
            ("controller.structure.ki_v_per_bar_s", b[1], sb[1]),
        ],
        Structure::PressureRate { .. } => {
            let kr = -a[1];
            vec![
                (
                    "controller.structure.kp_per_s",
                    a[0] / kr,
                    ratio_se(a[0], sa[0], kr, sa[1]),
                ),
                ("controller.structure.kr_bar_per_deg_s", kr, sa[1]),
                ("controller.structure.kpp_v_per_bar", b[0], sb[0]),
            ]
        }
        Structure::PressureRateFf { .. } => {
            let kr = -a[2];
            vec![
                (
                    "controller.structure.kp_per_s",
                    a[0] / kr,
                    ratio_se(a[0], sa[0], kr, sa[2]),
                ),
                ("controller.structure.kr_bar_per_deg_s", kr, sa[2]),
                ("controller.structure.kpp_v_per_bar", b[0], sb[0]),
                (
                    "controller.structure.kff",
                    a[1] / kr,
                    ratio_se(a[1], sa[1], kr, sa[2]),
                ),
            ]
        }
    };
    if let (Some([da, db]), Some([sda, sdb])) = (ab, sab) {
        let amp = da.hypot(db);
        let se_amp = if amp > 0.0 {
            ((da * sda).powi(2) + (db * sdb).powi(2)).sqrt() / amp
        } else {
            sda.max(sdb)
        };
        let phase = db.atan2(da);
        let se_phase = if amp > 0.0 {
            ((db * sda).powi(2) + (da * sdb).powi(2)).sqrt() / (amp * amp)
        } else {
            std::f64::consts::PI
        };
        gains.push(("controller.dither_amp_v", amp, se_amp));
        gains.push(("controller.dither_phase_rad", phase, se_phase));
    }
    gains
}

/// The model with the `gains` marked free set (clamped into their bounds,
/// with a warning), and the fit's result; a gain the inputs do not excite
/// is an error.
fn apply_gains(
    model: &Model,
    free: &[fmscope_plant::FreeParam],
    gains: Vec<(&'static str, f64, f64)>,
    runs: &[&RunData],
    c0: f64,
) -> Result<Fitted> {
    // Only the gains marked free change; the others keep the model's value.
    let chosen: Vec<(&str, f64, f64)> = gains
        .into_iter()
        .filter(|(p, _, _)| free.iter().any(|f| f.path == *p))
        .collect();
    let mut warnings = Vec::new();
    let mut clamped = Vec::new();
    for (path, v, _) in &chosen {
        let f = free
            .iter()
            .find(|f| f.path == *path)
            .expect("chosen from free");
        if !v.is_finite() {
            return Err(AnalysisError::Fit {
                subsystem: "compensator",
                reason: format!(
                    "{path}: the least-squares gain is not finite (the inputs do not excite it)"
                ),
            });
        }
        if *v < f.min || *v > f.max {
            warnings.push(format!(
                "{path}: least squares gives {v}, outside its bounds [{}, {}]; clamped",
                f.min, f.max
            ));
        }
        clamped.push((*path, v.clamp(f.min, f.max)));
    }
    let fitted = model.with_params(&clamped)?;
    let r1 = residual_restarted(&fitted, Subsystem::Compensator, runs, Shooting::STANDARD)?;
    let params = clamped
        .iter()
        .zip(&chosen)
        .map(|((path, v), (_, _, se))| {
            let f = free.iter().find(|f| f.path == *path).expect("free");
            Ok(ParamEstimate::new(
                path,
                model.param(path)?,
                *v,
                *se,
                f.min,
                f.max,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((fitted, params, c0, cost(&r1), 1, true, warnings))
}

/// The outer law's coefficients and standard errors, fitted on `xa`, `ya`;
/// with no closed-loop sample (inner-loop tests alone) the model's own,
/// unless an outer gain is marked free (then an error).
fn outer_law(
    model: &Model,
    free: &[fmscope_plant::FreeParam],
    xa: &[Vec<f64>],
    ya: &[f64],
) -> Result<(Vec<f64>, Vec<f64>)> {
    // Inner-loop runs alone leave the outer law without samples: then only
    // the pressure law is fitted (and an outer gain marked free is an error).
    let outer_free = free.iter().any(|f| {
        matches!(
            f.path.as_str(),
            "controller.structure.kp_v_per_deg"
                | "controller.structure.kd_v_per_deg_s"
                | "controller.structure.kp_bar_per_deg"
                | "controller.structure.kd_bar_per_deg_s"
                | "controller.structure.kp_per_s"
                | "controller.structure.kr_bar_per_deg_s"
                | "controller.structure.kff"
        )
    });
    if xa.is_empty() && !outer_free {
        let keep = |p: &str| model.param(p).unwrap_or(0.0);
        Ok(match model.controller.structure {
            Structure::Displacement { .. } => (
                vec![
                    keep("controller.structure.kp_v_per_deg"),
                    keep("controller.structure.kd_v_per_deg_s"),
                ],
                vec![0.0; 2],
            ),
            Structure::DisplacementPressure { .. } => (
                vec![
                    keep("controller.structure.kp_bar_per_deg"),
                    keep("controller.structure.kd_bar_per_deg_s"),
                ],
                vec![0.0; 2],
            ),
            Structure::PressureRate {
                kp_per_s,
                kr_bar_per_deg_s,
                ..
            } => (
                vec![kp_per_s * kr_bar_per_deg_s, -kr_bar_per_deg_s],
                vec![0.0; 2],
            ),
            Structure::PressureRateFf {
                kp_per_s,
                kr_bar_per_deg_s,
                kff,
                ..
            } => (
                vec![
                    kp_per_s * kr_bar_per_deg_s,
                    kff * kr_bar_per_deg_s,
                    -kr_bar_per_deg_s,
                ],
                vec![0.0; 3],
            ),
        })
    } else if xa.is_empty() {
        Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "the outer-loop gains cannot be fitted on inner-loop tests alone (outer loops open): add a closed-loop run".into(),
        })
    } else {
        solve_ls(xa, ya)
    }
}

//! The catalogue's effects as a fit takes them: switching one on with its
//! free parameters and their bounds ([`add_effect_for_fit`]), the values
//! at which it all but vanishes (a second start), and the forms it is
//! fitted in ([`effect_forms`]), with the refusals of a name not in the
//! catalogue or already on.

use fmscope_plant::Model;

use crate::error::{AnalysisError, Result};

/// The refusal of an effect name that is not in the catalogue, listing it.
pub fn unknown_effect(name: &str) -> AnalysisError {
    AnalysisError::Fit {
        subsystem: "model",
        reason: format!(
            "unknown effect `{name}`: the catalogue has {}",
            fmscope_plant::EFFECT_NAMES.join(", ")
        ),
    }
}

/// The refusal of an effect already in `model`, listing those it lacks.
pub fn effect_already_present(model: &Model, effect: &str) -> AnalysisError {
    let lacking: Vec<&str> = fmscope_plant::EFFECT_NAMES
        .iter()
        .copied()
        .filter(|e| model.effect(e).is_none())
        .collect();
    AnalysisError::Fit {
        subsystem: "model",
        reason: format!(
            "`{effect}` is already in the model; effects it lacks: {}",
            if lacking.is_empty() {
                "none".to_string()
            } else {
                lacking.join(", ")
            }
        ),
    }
}

/// Switch `effect` on in `model` with its catalogue defaults and mark its
/// identifiable parameters free with physical bounds (plus those it couples
/// to: the flow gain for the orifice law, the viscous friction for the load
/// friction), so that a fit finds them. Refuses an effect that is not in the
/// catalogue, or already on, naming the valid ones.
pub fn add_effect_for_fit(model: &Model, effect: &str) -> Result<Model> {
    use fmscope_plant::FreeParam;
    if model.effect(effect).is_some() {
        return Err(effect_already_present(model, effect));
    }
    let mut m = model.clone();
    m.add_effect(effect)?;
    let fp = |path: &str, min: f64, max: f64| FreeParam {
        path: path.into(),
        min,
        max,
    };
    let around = |m: &Model, path: &str, lo: f64, hi: f64| -> Result<FreeParam> {
        let v = m.param(path)?;
        Ok(fp(path, v * lo, v * hi))
    };
    let new: Vec<FreeParam> = match effect {
        "orifice_nonlinearity" => vec![around(&m, "valve.rated_flow_lpm", 0.3, 3.0)?],
        "valve_stiction" => vec![
            // Static above 0 so that the Coulomb level (≤ static) always has
            // room on both sides for the finite differences.
            fp("effects.valve_stiction.static_frac", 1e-5, 0.06),
            fp("effects.valve_stiction.coulomb_frac", 0.0, 0.06),
        ],
        "internal_leakage" => vec![fp("effects.internal_leakage.ctp_m3_per_s_pa", 0.0, 1e-10)],
        "valve_null_bias" => vec![fp("effects.valve_null_bias.bias_frac", -0.05, 0.05)],
        "transport_delay" => vec![fp("effects.transport_delay.delay_s", 1e-5, 5e-3)],
        "pressure_sensor_lag" => vec![fp(
            "effects.pressure_sensor_lag.time_constant_s",
            1e-5,
            5e-3,
        )],
        "load_friction" => vec![
            fp("effects.load_friction.coulomb_n_m", 0.0, 300.0),
            fp("effects.load_friction.static_n_m", 0.01, 400.0),
            around(&m, "load.viscous_n_m_s_per_rad", 0.0, 3.0)?,
        ],
        "structural_resonance" => vec![
            fp("effects.structural_resonance.freq_hz", 20.0, 600.0),
            fp("effects.structural_resonance.damping_ratio", 0.005, 0.5),
            fp(
                "effects.structural_resonance.table_inertia_frac",
                0.05,
                0.95,
            ),
        ],
        "friction_asymmetry" => {
            // Its Coulomb part acts like the load offset while sliding: free
            // only when the offset is not.
            let viscous = m.load.viscous_n_m_s_per_rad
                + match m.effect("load_friction") {
                    Some(fmscope_plant::Effect::LoadFriction {
                        viscous_n_m_s_per_rad,
                        ..
                    }) => *viscous_n_m_s_per_rad,
                    _ => 0.0,
                };
            let span = if viscous > 0.0 { 2.0 * viscous } else { 100.0 };
            let mut v = vec![fp(
                "effects.friction_asymmetry.viscous_diff_n_m_s_per_rad",
                -span,
                span,
            )];
            if !m.fit.free.iter().any(|f| f.path == "load.offset_n_m") {
                let coulomb = match m.effect("load_friction") {
                    Some(fmscope_plant::Effect::LoadFriction { coulomb_n_m, .. }) => *coulomb_n_m,
                    _ => 0.0,
                };
                let c = if coulomb > 0.0 { 2.0 * coulomb } else { 50.0 };
                v.push(fp("effects.friction_asymmetry.coulomb_diff_n_m", -c, c));
            }
            v
        }
        other => return Err(unknown_effect(other)),
    };
    // A catalogue default outside the box its fit gets (a friction
    // asymmetry's default difference on a table of little viscous friction)
    // starts at the box's nearest point: a fit cannot start outside it.
    let mut inside = Vec::new();
    for f in new {
        let v = m.param(&f.path)?;
        if !(f.min..=f.max).contains(&v) {
            inside.push((f.path.clone(), v.clamp(f.min, f.max)));
        }
        if !m.fit.free.iter().any(|g| g.path == f.path) {
            m.fit.free.push(f);
        }
    }
    let inside: Vec<(&str, f64)> = inside.iter().map(|(p, v)| (p.as_str(), *v)).collect();
    let m = m.with_params(&inside)?;
    m.validate()?;
    Ok(m)
}

/// Parameter values at which an effect of the catalogue is all but absent
/// (the model without it, nearly): a second start for its fit. Stick-slip
/// friction started at its catalogue level can lock a body that the data
/// show moving, where the cost is flat and a local fit cannot leave; from
/// the faint start it grows only as far as the data ask. Empty for the
/// orifice law (a switch of law with no vanishing value). See
/// [`effect_starts`](super::search::effect_starts).
pub fn effect_faint_values(effect: &str) -> &'static [(&'static str, f64)] {
    match effect {
        "valve_stiction" => &[
            ("effects.valve_stiction.static_frac", 1e-4),
            ("effects.valve_stiction.coulomb_frac", 5e-5),
        ],
        "load_friction" => &[
            ("effects.load_friction.coulomb_n_m", 0.2),
            ("effects.load_friction.static_n_m", 0.3),
        ],
        "internal_leakage" => &[("effects.internal_leakage.ctp_m3_per_s_pa", 1e-14)],
        "valve_null_bias" => &[("effects.valve_null_bias.bias_frac", 0.0)],
        "transport_delay" => &[("effects.transport_delay.delay_s", 2e-5)],
        "pressure_sensor_lag" => &[("effects.pressure_sensor_lag.time_constant_s", 2e-5)],
        "structural_resonance" => &[("effects.structural_resonance.freq_hz", 550.0)],
        "friction_asymmetry" => &[
            ("effects.friction_asymmetry.coulomb_diff_n_m", 0.0),
            ("effects.friction_asymmetry.viscous_diff_n_m_s_per_rad", 0.0),
        ],
        _ => &[],
    }
}

/// One form an effect is fitted in: `--set`-style overrides of the
/// effect's law, and the parameters that form adds to the fit (path, lower
/// and upper bound) beyond those [`add_effect_for_fit`] frees.
#[derive(Debug, Clone, Copy)]
pub struct EffectForm {
    /// The form's name as [`fmscope_plant::Effect::form_name`] gives it
    /// (`None`: an effect of one form).
    pub name: Option<&'static str>,
    /// Overrides applied to the effect just added.
    pub set: &'static [(&'static str, &'static str)],
    /// Parameters freed in this form only.
    pub free: &'static [(&'static str, f64, f64)],
    /// A valve stiction's form fitted on the stick-slip restarts as well
    /// as on the standard ones ([`fit_added_effect`](super::added::fit_added_effect)): the forms whose slips
    /// hang on the simulated spool (Karnopp's friction, He's map anchored
    /// on the valve's output), where the standard measure is a needle. The
    /// maps anchored on the command (Kano's, Choudhury's) slip where the
    /// logged drive says, whatever the spool did, and are fitted on the
    /// standard restarts only (half the cost).
    pub stick_slip_restarts: bool,
}

impl EffectForm {
    /// The effect as [`add_effect_for_fit`] switched it on.
    pub const AS_ADDED: EffectForm = EffectForm {
        name: None,
        set: &[],
        free: &[],
        stick_slip_restarts: true,
    };

    /// The effect's catalogue form, by its name.
    const fn default_named(name: &'static str) -> EffectForm {
        EffectForm {
            name: Some(name),
            set: &[],
            free: &[],
            stick_slip_restarts: true,
        }
    }
}

/// The forms an effect of the catalogue is fitted in when it is added (the
/// first is the catalogue's default), since a real axis's effect need not
/// have the catalogue's form:
/// - stiction as Karnopp spool friction, as the two-parameter stick-band
///   map on the spool command (a deadband-and-jump stiction with
///   dither on read as a delay when only the Karnopp form was tried), and
///   as Kano's and Choudhury's deadband-and-jump maps anchored on the
///   command (with only the first two, a stiction of those forms
///   was found but its refit stopped at 12–21× the noise floor, the bulk
///   modulus up to 8.7 % off, and a Choudhury valve frozen by the dither's
///   turns could not be explained at all);
/// - leakage laminar and as the power law of flow exponent n in
///   [0.5, 1], started at its midpoint 0.75 (a laminar-plus-
///   turbulent leak, steeper near null than at 50 bar, read as a stiction
///   deadband when only the laminar form was tried).
pub fn effect_forms(effect: &str) -> &'static [EffectForm] {
    const KARNOPP: EffectForm = EffectForm::default_named("karnopp");
    const LAMINAR: EffectForm = EffectForm::default_named("laminar");
    match effect {
        "valve_stiction" => &[
            KARNOPP,
            EffectForm {
                name: Some("two_parameter"),
                set: &[("effects.valve_stiction.form", "two_parameter")],
                free: &[],
                stick_slip_restarts: true,
            },
            EffectForm {
                name: Some("kano"),
                set: &[("effects.valve_stiction.form", "kano")],
                free: &[],
                stick_slip_restarts: false,
            },
            EffectForm {
                name: Some("choudhury"),
                set: &[("effects.valve_stiction.form", "choudhury")],
                free: &[],
                stick_slip_restarts: false,
            },
        ],
        "internal_leakage" => &[
            LAMINAR,
            EffectForm {
                name: Some("power_law"),
                set: &[("effects.internal_leakage.flow_exponent", "0.75")],
                free: &[("effects.internal_leakage.flow_exponent", 0.5, 1.0)],
                stick_slip_restarts: true,
            },
        ],
        _ => &[EffectForm::AS_ADDED],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every effect's free parameters start inside their own boxes, on the
    /// default table and on tables whose viscous friction (the scale of the
    /// friction asymmetry's box) and rated flow (the orifice law's) are
    /// off: the viscous friction from a twentieth (a baseline fit that
    /// gave 1.9 N·m·s/rad, where the asymmetry's default −20 lay outside
    /// its ±3.8) to three times the default. A start outside would be
    /// skipped.
    #[test]
    fn every_effect_starts_inside_the_bounds_its_fit_gets() {
        for viscous in [0.05, 0.3, 1.0, 3.0] {
            for flow in [0.7, 1.0, 1.4] {
                let mut base = Model::default_with("pressure_rate", &[]).unwrap();
                base.load.viscous_n_m_s_per_rad *= viscous;
                base.valve.rated_flow_lpm *= flow;
                for effect in fmscope_plant::EFFECT_NAMES {
                    let m = add_effect_for_fit(&base, effect).unwrap();
                    for f in &m.fit.free {
                        let v = m.param(&f.path).unwrap();
                        assert!(
                            f.min <= v && v <= f.max,
                            "{effect} (viscous ×{viscous}, flow ×{flow}): {} starts at {v}, outside [{}, {}]",
                            f.path,
                            f.min,
                            f.max
                        );
                    }
                }
            }
        }
    }
}

//! Random tables for the diagnosis's acceptance: draws of the independent
//! generator (`fmscope-indep`) whose datasheet is off as a real table's is,
//! with none, one or (a tenth of the draws) two hidden effects in the
//! generator's own forms, the dither on or off. The engineer's model
//! starts from the *nominal* datasheet (the generator's nominal axis, not
//! the drawn one), frees what a test engineer does not trust
//! (`Model::datasheet_free`: flow gain, leakage, bulk modulus, inertia,
//! viscous friction, the controller's gains, the dither) and fits it on the
//! fitting runs, compensator, valve, load; the diagnosis then has to name
//! what the draw hid.
//!
//! The seed ([`DRAWS_SEED`]) and every range in [`draw`] were written down
//! before the first draw was run; a draw the diagnosis gets wrong is a
//! fault of the method, not of the draw.
//!
//! `friction_asymmetry` is not drawn: the generator has no asymmetric
//! friction.

use fmscope_analysis::checking::fit::{RunData, Subsystem};
use fmscope_indep::{Axis, Effect, FlowLaw};
use fmscope_plant::{DIAGNOSIS_FIT_SET, DIAGNOSIS_HELD_SET, Model};

use crate::indep::{IndepCase, indep_logs, indep_model};

/// The seed every draw derives from.
pub const DRAWS_SEED: u64 = 0x00F3_5C0E_2026_1225;

/// One drawn table.
#[derive(Debug, Clone)]
pub struct Draw {
    pub index: usize,
    /// The table as the generator runs it, its effects, its noise seed.
    pub case: IndepCase,
    /// The catalogue effects the diagnosis should name, in the draw's order
    /// (empty: nothing hidden, the verdict should be `adequate`).
    pub expected: Vec<&'static str>,
    /// Whether the dither is on.
    pub dither: bool,
    /// The datasheet factors drawn (path in fmscope's model, truth over
    /// nominal).
    pub factors: Vec<(&'static str, f64)>,
}

/// SplitMix64 (Steele, Lea & Flood 2014): a small generator whose stream
/// is fixed by its seed on every machine.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Log-uniform in [lo, hi]: a factor as likely ×k as ×1/k.
    fn factor(&mut self, lo: f64, hi: f64) -> f64 {
        (self.uniform(lo.ln(), hi.ln())).exp()
    }
}

/// The catalogue effects a draw may hide (the generator's forms of each).
const DRAWABLE: [&str; 8] = [
    "valve_stiction",
    "load_friction",
    "internal_leakage",
    "valve_null_bias",
    "transport_delay",
    "structural_resonance",
    "pressure_sensor_lag",
    "orifice_nonlinearity",
];

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Draw `i` of the acceptance set.
///
/// The ranges, fixed before the first run:
/// - dither on or off, even odds;
/// - the controller's three gains, the rated flow, the leakage coefficient,
///   the bulk modulus and the inertia each ×0.7–1.4, the viscous friction
///   ×0.5–3 (log-uniform) from the generator's nominal axis;
/// - nothing hidden (3 in 10), one effect (6 in 10), two of different kinds
///   (1 in 10), each kind equally likely among [`DRAWABLE`], in a form and
///   magnitude drawn from: stiction as Choudhury's map (S 0.012–0.033),
///   Kano's (S 0.012–0.045), J/S 0.3–0.5 for both, or LuGre on the spool
///   (Fs 0.010–0.022, Fc/Fs 0.5–0.7); load friction tanh or LuGre (Tc
///   12–50 N·m, Ts/Tc 1.2–1.5, Stribeck speed 1.5–6 °/s, its own viscous
///   part 3–9 N·m·s/rad); a mixed leak of 3e-12–1.2e-11 m³/(s·Pa) at
///   50 bar; a port offset of 0.006–0.02 of the stroke either way; a
///   Padé delay of 0.25–0.6 ms; two inertias (table share 0.5–0.75,
///   90–200 Hz, ζ 0.02–0.15); a 2nd-order Δp transducer of 0.3–0.5 ms
///   delay at ζ 0.7; the orifice law (transition 1.5–6 bar) hidden from
///   an engineer who models a linear valve.
pub fn draw(i: usize) -> Draw {
    let mut rng = Rng(DRAWS_SEED ^ (i as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    let mut axis = Axis::nominal();
    let dither = rng.unit() < 0.5;
    if !dither {
        axis.dither_amp_v = 0.0;
    }
    let mut factors = Vec::new();
    let mut f = |path: &'static str, v: &mut f64, lo: f64, hi: f64, rng: &mut Rng| {
        let k = rng.factor(lo, hi);
        *v *= k;
        factors.push((path, k));
    };
    f(
        "controller.structure.kp_per_s",
        &mut axis.kp_per_s,
        0.7,
        1.4,
        &mut rng,
    );
    f(
        "controller.structure.kr_bar_per_deg_s",
        &mut axis.kr_bar_per_deg_s,
        0.7,
        1.4,
        &mut rng,
    );
    f(
        "controller.structure.kpp_v_per_bar",
        &mut axis.kpp_v_per_bar,
        0.7,
        1.4,
        &mut rng,
    );
    f(
        "valve.rated_flow_lpm",
        &mut axis.rated_flow_m3_s,
        0.7,
        1.4,
        &mut rng,
    );
    f(
        "valve.kc_m3_per_s_pa",
        &mut axis.kc_m3_per_s_pa,
        0.7,
        1.4,
        &mut rng,
    );
    f(
        "actuator.bulk_modulus_pa",
        &mut axis.bulk_modulus_pa,
        0.7,
        1.4,
        &mut rng,
    );
    f(
        "load.inertia_kg_m2",
        &mut axis.inertia_kg_m2,
        0.7,
        1.4,
        &mut rng,
    );
    f(
        "load.viscous_n_m_s_per_rad",
        &mut axis.viscous_n_m_s_per_rad,
        0.5,
        3.0,
        &mut rng,
    );
    let u = rng.unit();
    let count = if u < 0.3 {
        0
    } else if u < 0.9 {
        1
    } else {
        2
    };
    let mut expected: Vec<&'static str> = Vec::new();
    while expected.len() < count {
        let k = DRAWABLE[(rng.unit() * DRAWABLE.len() as f64) as usize % DRAWABLE.len()];
        if !expected.contains(&k) {
            expected.push(k);
        }
    }
    let mut effects = Vec::new();
    let mut forms = Vec::new();
    for &k in &expected {
        let (form, effect) = effect_of(k, &mut axis, &mut rng);
        forms.push(form);
        if let Some(e) = effect {
            effects.push(e);
        }
    }
    let seed = 5000 + i as u64;
    let label = format!(
        "draw {i}: {}, dither {}",
        if expected.is_empty() {
            "nothing hidden".to_string()
        } else {
            forms.join(" + ")
        },
        if dither { "on" } else { "off" }
    );
    Draw {
        index: i,
        case: IndepCase {
            expected: expected.first().copied(),
            form: forms.first().copied().unwrap_or("nothing"),
            label,
            axis,
            effects,
            seed,
        },
        expected,
        dither,
        factors,
    }
}

/// The generator's form of catalogue effect `kind` at a drawn magnitude
/// (the orifice law changes the axis itself and returns no effect).
fn effect_of(kind: &str, axis: &mut Axis, rng: &mut Rng) -> (&'static str, Option<Effect>) {
    match kind {
        "valve_stiction" => match (rng.unit() * 3.0) as usize {
            0 => {
                let s = rng.uniform(0.012, 0.033);
                let j = s * rng.uniform(0.3, 0.5);
                (
                    "choudhury_stiction",
                    Some(Effect::ChoudhuryStiction {
                        s_frac: s,
                        j_frac: j,
                    }),
                )
            }
            1 => {
                let s = rng.uniform(0.012, 0.045);
                let j = s * rng.uniform(0.3, 0.5);
                (
                    "kano_stiction",
                    Some(Effect::KanoStiction {
                        s_frac: s,
                        j_frac: j,
                    }),
                )
            }
            _ => {
                let fs = rng.uniform(0.010, 0.022);
                let wv = 2.0 * std::f64::consts::PI * axis.spool_freq_hz;
                (
                    "lugre_spool_stiction",
                    Some(Effect::LuGreSpoolStiction {
                        static_frac: fs,
                        coulomb_frac: fs * rng.uniform(0.5, 0.7),
                        stribeck_stroke_per_s: 0.05,
                        sigma0_per_stroke: 300.0,
                        sigma1_s_per_stroke: 301f64.sqrt() / wv,
                    }),
                )
            }
        },
        "load_friction" => {
            let tc = rng.uniform(12.0, 50.0);
            let ts = tc * rng.uniform(1.2, 1.5);
            let ws = rng.uniform(1.5, 6.0) * DEG;
            let bv = rng.uniform(3.0, 9.0);
            if rng.unit() < 0.5 {
                (
                    "tanh_friction",
                    Some(Effect::TanhFriction {
                        coulomb_n_m: tc,
                        static_n_m: ts,
                        stribeck_rad_s: ws,
                        tanh_rad_s: 0.05 * DEG,
                        viscous_n_m_s_per_rad: bv,
                    }),
                )
            } else {
                let s0 = 5e4;
                (
                    "lugre_friction",
                    Some(Effect::LuGreFriction {
                        coulomb_n_m: tc,
                        static_n_m: ts,
                        stribeck_rad_s: ws,
                        sigma0_n_m_per_rad: s0,
                        sigma1_n_m_s_per_rad: (s0 * axis.inertia_kg_m2).sqrt(),
                        viscous_n_m_s_per_rad: bv,
                    }),
                )
            }
        }
        "internal_leakage" => {
            let e = rng.factor(3e-12, 1.2e-11);
            let p_ref: f64 = 50e5;
            (
                "mixed_leakage",
                Some(Effect::MixedLeakage {
                    laminar_m3_per_s_pa: 0.5 * e,
                    turbulent_m3_per_s_sqrt_pa: 0.5 * e * p_ref.sqrt(),
                    transition_pa: 1e5,
                }),
            )
        }
        "valve_null_bias" => {
            let b = rng.uniform(0.006, 0.02);
            let b = if rng.unit() < 0.5 { b } else { -b };
            ("port_offset", Some(Effect::PortOffset { offset_frac: b }))
        }
        "transport_delay" => (
            "pade_delay",
            Some(Effect::PadeDelay {
                delay_s: rng.uniform(0.25e-3, 0.6e-3),
            }),
        ),
        "structural_resonance" => {
            let r = rng.uniform(0.5, 0.75);
            let f_hz = rng.uniform(90.0, 200.0);
            let zeta = rng.uniform(0.02, 0.15);
            let jt = r * axis.inertia_kg_m2;
            let k = jt * (2.0 * std::f64::consts::PI * f_hz).powi(2);
            (
                "two_inertia",
                Some(Effect::TwoInertia {
                    table_inertia_frac: r,
                    spring_n_m_per_rad: k,
                    damper_n_m_s_per_rad: 2.0 * zeta * (k * jt).sqrt(),
                    table_viscous_frac: 0.3,
                }),
            )
        }
        "pressure_sensor_lag" => {
            let delay = rng.uniform(0.3e-3, 0.5e-3);
            let zeta = 0.7;
            let wn = 2.0 * zeta / delay;
            (
                "sensor_lag_2nd_order",
                Some(Effect::SensorLag2 {
                    natural_freq_hz: wn / (2.0 * std::f64::consts::PI),
                    damping_ratio: zeta,
                }),
            )
        }
        "orifice_nonlinearity" => {
            axis.flow_law = FlowLaw::Orifice {
                transition_drop_pa: rng.uniform(1.5e5, 6e5),
            };
            ("orifice_transition", None)
        }
        other => unreachable!("{other} is not drawable"),
    }
}

/// The engineer's model of draw `d`: the generator's *nominal* axis (the
/// datasheet), with the dither as the table runs it, a linear valve when
/// the draw hides the orifice law, [`Model::datasheet_free`] free and fitted
/// on `fit_runs` (compensator, valve, load). `Err` names the subsystem
/// whose baseline fit failed.
pub fn draw_baseline(d: &Draw, fit_runs: &[RunData]) -> Result<Model, String> {
    let mut nominal = Axis::nominal();
    if !d.dither {
        nominal.dither_amp_v = 0.0;
    }
    let mut m = indep_model(&nominal, d.case.seed);
    if d.expected.contains(&"orifice_nonlinearity") {
        m.effects.retain(|e| e.name() != "orifice_nonlinearity");
    }
    m.fit.free = m.datasheet_free();
    if !d.dither {
        m.fit
            .free
            .retain(|f| !f.path.starts_with("controller.dither_"));
    }
    for sub in [Subsystem::Compensator, Subsystem::Valve, Subsystem::Load] {
        m = crate::fit(&m, sub, fit_runs)
            .map_err(|e| {
                format!(
                    "{}: baseline fit of the {} subsystem: {e}",
                    d.case.label,
                    sub.name()
                )
            })?
            .0;
    }
    m.fit.fitted_on = fit_runs.iter().map(|r| r.name.clone()).collect();
    Ok(m)
}

/// Draw `d`'s logs, the fitting and the held-out sets the diagnosis suite
/// uses, and its baseline ([`draw_baseline`]).
pub fn draw_case(d: &Draw) -> Result<(Model, Vec<RunData>, Vec<RunData>), String> {
    let fit_runs = indep_logs(&d.case, &DIAGNOSIS_FIT_SET);
    let held = indep_logs(&d.case, &DIAGNOSIS_HELD_SET);
    let m = draw_baseline(d, &fit_runs)?;
    Ok((m, fit_runs, held))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The draws are fixed by the seed: the same on every call, different
    /// between indices, within the stated ranges, and they reach every
    /// drawable kind, both dither settings and all three effect counts
    /// within the first 60.
    #[test]
    fn draws_are_fixed_by_the_seed_and_keep_to_their_ranges() {
        let a = draw(3);
        let b = draw(3);
        assert_eq!(a.case.axis, b.case.axis);
        assert_eq!(a.case.effects, b.case.effects);
        assert_ne!(draw(4).case.axis, a.case.axis);
        let (mut kinds, mut counts, mut dithers) = (Vec::new(), [0usize; 3], [0usize; 2]);
        for i in 0..60 {
            let d = draw(i);
            d.case.axis.validate().expect("a valid axis");
            for e in &d.case.effects {
                e.validate().expect("a valid effect");
            }
            for (path, k) in &d.factors {
                let (lo, hi) = if *path == "load.viscous_n_m_s_per_rad" {
                    (0.5, 3.0)
                } else {
                    (0.7, 1.4)
                };
                assert!((lo..=hi).contains(k), "draw {i}: {path} ×{k}");
            }
            counts[d.expected.len()] += 1;
            dithers[d.dither as usize] += 1;
            kinds.extend(d.expected.iter().copied());
        }
        for k in DRAWABLE {
            assert!(kinds.contains(&k), "{k} never drawn in 60");
        }
        assert!(
            counts.iter().all(|&c| c > 0) && dithers.iter().all(|&c| c > 0),
            "{counts:?} {dithers:?}"
        );
    }
}

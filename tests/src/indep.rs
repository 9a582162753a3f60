//! Glue between the independent generator (`fmscope-indep`, which knows
//! nothing of fmscope) and fmscope's analysis: its runs as
//! [`RunData`], the fmscope [`Model`] that describes its nominal axis, and
//! the cases of the hidden-effect suite made with it ([`indep_cases`],
//! [`indep_effect_case`]), the counterpart of [`crate::hidden_cases`] and
//! [`crate::hidden_effect_case`] on data fmscope did not write.

use fmscope_analysis::checking::fit::{RunData, Subsystem};
use fmscope_indep::{Axis, Effect, FlowLaw, Run, RunOptions, simulate};
use fmscope_plant::{DIAGNOSIS_FIT_SET, DIAGNOSIS_HELD_SET, FreeParam, Model};

/// A generator run as the fit sees a log: the log signals by name (the
/// internals stay out: a table does not log them).
pub fn indep_run_data(name: &str, run: &Run) -> RunData {
    RunData {
        name: name.into(),
        test: run.test.clone(),
        t: run.t.clone(),
        signals: run.signals.clone(),
    }
}

/// The fmscope model that describes the generator's axis `a` with nothing
/// hidden: the same numbers at fmscope's parameter paths, in fmscope's
/// units, `pressure_rate` with the orifice law on (its laminar drop at the
/// generator's transition drop, which gives both the same slope at zero
/// drop) or off for a linear valve. Sensor noise as the marginal σ (fmscope's
/// noise is white; the generator's coloured).
pub fn indep_model(a: &Axis, seed: u64) -> Model {
    let (effects, laminar): (&[&str], Option<f64>) = match a.flow_law {
        FlowLaw::Orifice { transition_drop_pa } => {
            (&["orifice_nonlinearity"], Some(transition_drop_pa / 1e5))
        }
        FlowLaw::Linear => (&[], None),
    };
    let m = Model::default_with("pressure_rate", effects).expect("valid default");
    let mut p: Vec<(&str, f64)> = vec![
        ("controller.rate_hz", a.sample_rate_hz),
        ("controller.drive_limit_v", a.drive_limit_v),
        ("controller.rate_filter_hz", a.rate_filter_hz),
        ("controller.dither_freq_hz", a.dither_freq_hz),
        ("controller.dither_amp_v", a.dither_amp_v),
        ("controller.structure.kp_per_s", a.kp_per_s),
        ("controller.structure.kr_bar_per_deg_s", a.kr_bar_per_deg_s),
        ("controller.structure.kpp_v_per_bar", a.kpp_v_per_bar),
        ("limiter.pos_limit_deg", a.pos_limit_deg),
        ("limiter.vel_limit_deg_s", a.vel_limit_deg_s),
        ("limiter.acc_limit_deg_s2", a.acc_limit_deg_s2),
        ("valve.natural_freq_hz", a.spool_freq_hz),
        ("valve.damping_ratio", a.spool_damping),
        ("valve.rated_flow_lpm", a.rated_flow_m3_s * 60_000.0),
        ("valve.rated_drop_bar", a.rated_drop_pa / 1e5),
        ("valve.kc_m3_per_s_pa", a.kc_m3_per_s_pa),
        ("actuator.dm_m3_per_rad", a.dm_m3_per_rad),
        ("actuator.volume_m3", a.volume_m3),
        ("actuator.bulk_modulus_pa", a.bulk_modulus_pa),
        ("actuator.supply_pressure_bar", a.supply_pa / 1e5),
        ("load.inertia_kg_m2", a.inertia_kg_m2),
        ("load.viscous_n_m_s_per_rad", a.viscous_n_m_s_per_rad),
        ("sensors.pos_resolution_deg", a.sensors.pos_quantum_deg),
        ("sensors.pos_noise_deg", a.sensors.pos_noise_deg),
        ("sensors.dp_noise_bar", a.sensors.dp_noise_pa / 1e5),
    ];
    if let Some(l) = laminar {
        p.push(("effects.orifice_nonlinearity.laminar_drop_bar", l));
    }
    let mut m = m
        .with_params(&p)
        .expect("the generator's axis is a valid fmscope model");
    m.sensors.seed = seed;
    m.run.table = "fmscope-indep".into();
    m
}

/// One case of the suite on the generator.
#[derive(Debug, Clone)]
pub struct IndepCase {
    /// The catalogue effect a diagnosis should name (`None`: the control).
    pub expected: Option<&'static str>,
    /// The generator's form of it (`kano_stiction`, `tanh_friction`, ...;
    /// `orifice_transition` for the orifice law, `nothing` for the control).
    pub form: &'static str,
    /// The magnitude in words, with the seed.
    pub label: String,
    pub axis: Axis,
    pub effects: Vec<Effect>,
    /// Noise seed of the case (each run's stream derives from it and the test).
    pub seed: u64,
}

impl IndepCase {
    /// Row label of a confusion matrix: the expected effect and its form.
    pub fn row(&self) -> String {
        match self.expected {
            Some(e) => format!("{e} ({})", self.form),
            None => "nothing hidden".into(),
        }
    }
}

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The suite's cases: each of the eight effects at two magnitudes, in the
/// generator's forms (stiction as Choudhury's and as Kano's map, friction
/// as tanh and as LuGre: four cases each), plus two controls with nothing
/// hidden, then stiction as LuGre spool friction (two cases, a form the
/// catalogue does not have); every case with its own seed. Magnitudes are chosen to be
/// clearly visible in the subsystem where the effect acts
/// (`val_indep_each_effect_shows_in_its_subsystem`) and none is a value
/// fmscope's catalogue uses by default.
pub fn indep_cases() -> Vec<IndepCase> {
    let nominal = Axis::nominal();
    let mut cases = Vec::new();
    let mut seed = 100;
    let mut push = |expected: Option<&'static str>,
                    form: &'static str,
                    label: String,
                    axis: Axis,
                    effects: Vec<Effect>| {
        seed += 1;
        cases.push(IndepCase {
            expected,
            form,
            label: format!("{label}, seed {seed}"),
            axis,
            effects,
            seed,
        });
    };
    // The orifice law is the hidden effect itself: the engineer's model is
    // a linear valve; two transition drops (the nominal axis has 3 bar).
    for drop_bar in [1.5, 6.0] {
        let mut a = nominal.clone();
        a.flow_law = FlowLaw::Orifice {
            transition_drop_pa: drop_bar * 1e5,
        };
        push(
            Some("orifice_nonlinearity"),
            "orifice_transition",
            format!("smooth root, transition {drop_bar} bar"),
            a,
            vec![],
        );
    }
    // Dither: 0.15 V of 10 V, so the spool command swings ±0.015 (0.03
    // peak to peak). Below that swing the dither shakes the valve loose
    // every half period and the stiction shows only in Δp; past it, the
    // valve sticks between dither reversals. Choudhury's map, which
    // re-anchors at every reversal of its input, sticks for good beyond
    // S ≈ 0.035 here (the axis stops following the demand), so its larger
    // magnitude is the last before that; Kano's keeps moving in jumps.
    for (s, j) in [(0.025, 0.01), (0.033, 0.013)] {
        push(
            Some("valve_stiction"),
            "choudhury_stiction",
            format!("S = {s}, J = {j}"),
            nominal.clone(),
            vec![Effect::ChoudhuryStiction {
                s_frac: s,
                j_frac: j,
            }],
        );
    }
    for (s, j) in [(0.025, 0.01), (0.045, 0.018)] {
        push(
            Some("valve_stiction"),
            "kano_stiction",
            format!("S = {s}, J = {j}"),
            nominal.clone(),
            vec![Effect::KanoStiction {
                s_frac: s,
                j_frac: j,
            }],
        );
    }
    // Friction a few per cent of the actuator's stall torque Dm·Ps = 2200 N·m.
    for (tc, ts) in [(15.0, 22.0), (45.0, 60.0)] {
        push(
            Some("load_friction"),
            "tanh_friction",
            format!("Tc = {tc} N·m, Ts = {ts} N·m"),
            nominal.clone(),
            vec![Effect::TanhFriction {
                coulomb_n_m: tc,
                static_n_m: ts,
                stribeck_rad_s: 3.0 * DEG,
                tanh_rad_s: 0.05 * DEG,
                viscous_n_m_s_per_rad: 6.0,
            }],
        );
    }
    for (tc, ts) in [(15.0, 22.0), (45.0, 60.0)] {
        // Bristles: 5e4 N·m/rad (pre-sliding 0.02–0.07°), damping
        // ratio 0.5 against the inertia.
        let s0 = 5e4;
        push(
            Some("load_friction"),
            "lugre_friction",
            format!("Tc = {tc} N·m, Ts = {ts} N·m"),
            nominal.clone(),
            vec![Effect::LuGreFriction {
                coulomb_n_m: tc,
                static_n_m: ts,
                stribeck_rad_s: 3.0 * DEG,
                sigma0_n_m_per_rad: s0,
                sigma1_n_m_s_per_rad: (s0 * nominal.inertia_kg_m2).sqrt(),
                viscous_n_m_s_per_rad: 6.0,
            }],
        );
    }
    // Leakage: laminar and turbulent halves of an equivalent conductance E
    // at 50 bar.
    for e in [3e-12, 1.2e-11] {
        let p_ref: f64 = 50e5;
        push(
            Some("internal_leakage"),
            "mixed_leakage",
            format!("{e:e} m³/(s·Pa) at 50 bar"),
            nominal.clone(),
            vec![Effect::MixedLeakage {
                laminar_m3_per_s_pa: 0.5 * e,
                turbulent_m3_per_s_sqrt_pa: 0.5 * e * p_ref.sqrt(),
                transition_pa: 1e5,
            }],
        );
    }
    for b in [0.006, -0.015] {
        push(
            Some("valve_null_bias"),
            "port_offset",
            format!("ports offset {b}"),
            nominal.clone(),
            vec![Effect::PortOffset { offset_frac: b }],
        );
    }
    // Beyond 0.6 ms (either form) the pressure loop rings: Δp oscillates by
    // tens of bar.
    for tau in [0.3e-3, 0.6e-3] {
        push(
            Some("transport_delay"),
            "pade_delay",
            format!("Padé(2,2) {} ms", tau * 1e3),
            nominal.clone(),
            vec![Effect::PadeDelay { delay_s: tau }],
        );
    }
    // Two inertias: (table share, table-side frequency, damping ratio,
    // share of B on the table side).
    for (r, f_hz, zeta, bt) in [(0.7, 95.0, 0.15, 0.3), (0.5, 160.0, 0.02, 0.3)] {
        let jt = r * nominal.inertia_kg_m2;
        let k = jt * (2.0 * std::f64::consts::PI * f_hz).powi(2);
        push(
            Some("structural_resonance"),
            "two_inertia",
            format!("{f_hz} Hz, ζ = {zeta}, table share {r}"),
            nominal.clone(),
            vec![Effect::TwoInertia {
                table_inertia_frac: r,
                spring_n_m_per_rad: k,
                damper_n_m_s_per_rad: 2.0 * zeta * (k * jt).sqrt(),
                table_viscous_frac: bt,
            }],
        );
    }
    // Second-order transducers with low-frequency delays 2ζ/ωn of 0.3 and
    // 0.45 ms at ζ = 0.7.
    for delay in [0.3e-3, 0.45e-3] {
        let zeta = 0.7;
        let wn = 2.0 * zeta / delay;
        push(
            Some("pressure_sensor_lag"),
            "sensor_lag_2nd_order",
            format!(
                "{:.0} Hz, ζ = {zeta} ({} ms)",
                wn / (2.0 * std::f64::consts::PI),
                delay * 1e3
            ),
            nominal.clone(),
            vec![Effect::SensorLag2 {
                natural_freq_hz: wn / (2.0 * std::f64::consts::PI),
                damping_ratio: zeta,
            }],
        );
    }
    for _ in 0..2 {
        push(
            None,
            "nothing",
            "nothing hidden".into(),
            nominal.clone(),
            vec![],
        );
    }
    // A third stiction, in no form of the catalogue (added after the
    // catalogue took Kano's and Choudhury's maps, so that one form stays
    // for acceptance only; last, so every earlier case keeps its seed):
    // LuGre friction on the spool, a force with bristles and a Stribeck
    // fall, not a map of the command. Breakaway Fs about half the maps' S
    // (a spring must swing from +Fs to −Fs to turn a stuck spool: a dead
    // band of 2·Fs); Fc 60 % of Fs; the fall over vs = 0.05 stroke/s, a
    // two-hundredth of the dither's spool speed (about 9 stroke/s); σ0 =
    // 300 per stroke (a breakaway travel Fs/σ0 under 1e-4 stroke), σ1 =
    // √(1 + σ0)/ωv (the bristle mode at a damping ratio of about 0.5).
    let wv = 2.0 * std::f64::consts::PI * nominal.spool_freq_hz;
    for fs in [0.013, 0.022] {
        push(
            Some("valve_stiction"),
            "lugre_spool_stiction",
            format!("Fs = {fs}, Fc = {:.4}", 0.6 * fs),
            nominal.clone(),
            vec![Effect::LuGreSpoolStiction {
                static_frac: fs,
                coulomb_frac: 0.6 * fs,
                stribeck_stroke_per_s: 0.05,
                sigma0_per_stroke: 300.0,
                sigma1_s_per_stroke: 301f64.sqrt() / wv,
            }],
        );
    }
    cases
}

/// The generator's runs of `tests` (test, length) for `case`, named by
/// their test as [`crate::hidden_effect_case`] names them.
pub fn indep_logs(case: &IndepCase, tests: &[(&str, f64)]) -> Vec<RunData> {
    tests
        .iter()
        .map(|(t, d)| {
            let run = simulate(
                &case.axis,
                &case.effects,
                t,
                &RunOptions {
                    duration_s: *d,
                    seed: case.seed,
                    ..Default::default()
                },
            )
            .unwrap_or_else(|e| panic!("{}: {t}: {e}", case.label));
            indep_run_data(t, &run)
        })
        .collect()
}

/// The generator's nominal axis of `case` as an fmscope model with
/// everything the case hides left out: the model the engineer starts from.
pub fn indep_structure(case: &IndepCase) -> Model {
    let m = indep_model(&case.axis, case.seed);
    match case.expected {
        Some("orifice_nonlinearity") => {
            let mut m = m;
            m.effects.retain(|e| e.name() != "orifice_nonlinearity");
            m
        }
        _ => m,
    }
}

/// The generator's own model of `case` in fmscope's terms, when the
/// catalogue has the hidden effect's form: the nominal axis
/// ([`indep_structure`]) with the effect at the generator's numbers. Only
/// the stictions have one (`kano`, `choudhury`: the same maps, written
/// apart); `None` for the other cases. Its held-out error is the floor an
/// added effect should reach (within 1.5×).
pub fn indep_own_model(case: &IndepCase) -> Option<Model> {
    let (form, s, j) = case.effects.iter().find_map(|e| match *e {
        Effect::KanoStiction { s_frac, j_frac } => Some(("kano", s_frac, j_frac)),
        Effect::ChoudhuryStiction { s_frac, j_frac } => Some(("choudhury", s_frac, j_frac)),
        _ => None,
    })?;
    let mut m = indep_structure(case);
    m.add_effect("valve_stiction").expect("in the catalogue");
    let set = [
        ("effects.valve_stiction.form", form.to_string()),
        ("effects.valve_stiction.static_frac", s.to_string()),
        ("effects.valve_stiction.coulomb_frac", j.to_string()),
    ]
    .map(|(k, v)| (k.to_string(), v));
    let mut own = Model::from_toml_with(&m.to_toml(), &set, &[]).expect("a valid model");
    own.fit = m.fit.clone();
    Some(own)
}

/// A diagnosis case on the generator, built exactly like
/// [`crate::hidden_effect_case`]: the generator's logs of
/// [`DIAGNOSIS_FIT_SET`] and [`DIAGNOSIS_HELD_SET`], and the engineer's
/// model: the generator's axis without the hidden effect, its flow gain,
/// bulk modulus, inertia and viscous friction 15–25 % off and fitted back
/// on the fit runs (valve, then load). Returns (baseline, fit runs, held-out
/// runs).
pub fn indep_effect_case(case: &IndepCase) -> (Model, Vec<RunData>, Vec<RunData>) {
    indep_effect_case_without(case, &[])
}

/// [`indep_effect_case`], made once per case (by seed) in this process and
/// cloned: several tests of the suite start from the same case (the
/// regime tests and the diagnosis tests), and its logs and baseline fit do
/// not depend on who asks first. Keyed by the seed alone, which is unique
/// among [`indep_cases`]: a case built otherwise with a seed of theirs
/// would get theirs.
pub fn indep_effect_case_shared(case: &IndepCase) -> (Model, Vec<RunData>, Vec<RunData>) {
    type Made = std::sync::Arc<std::sync::OnceLock<(Model, Vec<RunData>, Vec<RunData>)>>;
    static MADE: std::sync::LazyLock<std::sync::Mutex<std::collections::HashMap<u64, Made>>> =
        std::sync::LazyLock::new(Default::default);
    let cell = MADE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .entry(case.seed)
        .or_default()
        .clone();
    cell.get_or_init(|| indep_effect_case(case)).clone()
}

/// [`indep_effect_case`] with the fitting runs of the tests `leave_out`
/// left out (what an engineer does with a run the diagnosis names).
pub fn indep_effect_case_without(
    case: &IndepCase,
    leave_out: &[&str],
) -> (Model, Vec<RunData>, Vec<RunData>) {
    let mut fit_runs = indep_logs(case, &DIAGNOSIS_FIT_SET);
    fit_runs.retain(|r| !leave_out.contains(&r.name.as_str()));
    let held = indep_logs(case, &DIAGNOSIS_HELD_SET);
    let m = indep_baseline(case, &fit_runs);
    (m, fit_runs, held)
}

/// The engineer's baseline of `case` fitted on `fit_runs`: the
/// generator's axis without the hidden effect, its flow gain, bulk
/// modulus, inertia and viscous friction 15–25 % off and fitted back
/// (valve, then load).
pub fn indep_baseline(case: &IndepCase, fit_runs: &[RunData]) -> Model {
    indep_baseline_from(&indep_structure(case), fit_runs)
}

/// [`indep_baseline`] from the engineer's model `truth` (the generator's
/// axis as the engineer believes it: with an effect the table lacks, say).
pub fn indep_baseline_from(truth: &Model, fit_runs: &[RunData]) -> Model {
    let p = |path: &str| truth.param(path).expect("path");
    let mut m = truth
        .with_params(&[
            ("valve.rated_flow_lpm", 0.8 * p("valve.rated_flow_lpm")),
            (
                "actuator.bulk_modulus_pa",
                1.2 * p("actuator.bulk_modulus_pa"),
            ),
            ("load.inertia_kg_m2", 1.15 * p("load.inertia_kg_m2")),
            (
                "load.viscous_n_m_s_per_rad",
                0.75 * p("load.viscous_n_m_s_per_rad"),
            ),
        ])
        .expect("valid");
    let free = |path: &str, min: f64, max: f64| FreeParam {
        path: path.into(),
        min,
        max,
    };
    m.fit.free = vec![
        free("valve.rated_flow_lpm", 10.0, 100.0),
        free("actuator.bulk_modulus_pa", 0.3e9, 3e9),
        free("load.inertia_kg_m2", 0.2, 5.0),
        free("load.viscous_n_m_s_per_rad", 0.0, 300.0),
    ];
    for sub in [Subsystem::Valve, Subsystem::Load] {
        m = crate::fit(&m, sub, fit_runs).expect("baseline fit").0;
    }
    m.fit.fitted_on = fit_runs.iter().map(|r| r.name.clone()).collect();
    m
}

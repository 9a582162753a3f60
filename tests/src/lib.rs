//! Helpers shared by the cross-crate tests: run a test procedure on a model
//! and measure what the seed's figures show.

pub mod confusion;
pub mod draws;
pub mod emps;
pub mod indep;
pub mod trend;

use fmscope_analysis::measures::step::{StepOptions, step_metrics};
use fmscope_plant::{Model, Procedure, RunOptions, Simulation, Trace};

/// Run `test` for `duration_s` on `model`.
pub fn run(model: &Model, test: &str, duration_s: f64) -> Trace {
    let p = Procedure::parse(test).expect("test grammar");
    Simulation::new(
        model,
        &p,
        RunOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .expect("valid run")
    .run()
    .expect("simulation stays finite")
}

/// The default model of a structure with the given effects on.
pub fn model(structure: &str, effects: &[&str]) -> Model {
    Model::default_with(structure, effects).expect("valid default")
}

/// A column of a trace.
pub fn col<'a>(tr: &'a Trace, name: &str) -> &'a [f64] {
    tr.column(name).unwrap_or_else(|| panic!("signal {name}"))
}

/// Step metrics (seed 2.2.2) of the step at `t_step_s` in a `step` run:
/// (rise time [s], overshoot [%], settling time [s]). A response that has not
/// settled by the end of the run counts as settling at the end (a lower
/// bound, which only understates how badly it settles).
pub fn step_info(tr: &Trace, t_step_s: f64) -> (f64, f64, f64) {
    let t = col(tr, "t");
    let i0 = t.partition_point(|&x| x < t_step_s);
    let pos = col(tr, "pos");
    let d = col(tr, "demand_pos");
    let m = step_metrics(
        &t[i0..],
        &pos[i0..],
        pos[i0.saturating_sub(1)],
        d[i0.saturating_sub(1)],
        d[d.len() - 1],
        &StepOptions::default(),
    )
    .expect("step metrics");
    (
        *m.rise_time_s.value().expect("rise time"),
        *m.overshoot_pct.value().expect("overshoot"),
        m.settling_time_s
            .value()
            .copied()
            .unwrap_or(t[t.len() - 1] - t_step_s),
    )
}

/// Pearson correlation of two equally long series.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// RMS of `a − b` from sample `from` on.
pub fn rms_diff(a: &[f64], b: &[f64], from: usize) -> f64 {
    let n = (a.len() - from) as f64;
    (a[from..]
        .iter()
        .zip(&b[from..])
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

/// A simulated run as the fit sees a log: every signal by name.
pub fn run_data(name: &str, tr: &Trace) -> fmscope_analysis::checking::fit::RunData {
    let mut signals = std::collections::BTreeMap::new();
    for (s, c) in tr.signals().iter().zip(tr.columns()) {
        if s.name != "t" {
            signals.insert(s.name.to_string(), c.clone());
        }
    }
    let test = tr
        .metadata()
        .iter()
        .find(|(k, _)| k == "test")
        .map(|(_, v)| v.clone())
        .unwrap_or_default();
    fmscope_analysis::checking::fit::RunData {
        name: name.into(),
        test,
        t: col(tr, "t").to_vec(),
        signals,
    }
}

/// The seed's standard test set on `model`, as fit runs.
pub fn standard_runs(model: &Model) -> Vec<fmscope_analysis::checking::fit::RunData> {
    fmscope_plant::STANDARD_TEST_SET
        .iter()
        .filter(|(t, _)| model.controller.structure.has_pressure_loop() || !t.starts_with("inner"))
        .map(|(t, d)| run_data(t, &run(model, t, *d)))
        .collect()
}

/// Fit `sub` of `model` on `runs` with the default options, quietly.
pub fn fit(
    model: &Model,
    sub: fmscope_analysis::checking::fit::Subsystem,
    runs: &[fmscope_analysis::checking::fit::RunData],
) -> fmscope_analysis::Result<(Model, fmscope_analysis::checking::fit::FitResult)> {
    fmscope_analysis::checking::fit::fit_subsystem(
        model,
        sub,
        runs,
        &Default::default(),
        &mut |_| {},
    )
}

/// The valve-regime case (`val_validation_locates_a_missing_valve_stiction`
/// and `regime_probe`): two 3 s sines (1 Hz 5°, 2 Hz 3°) of the table with
/// `effects`, and a model with the orifice law only, its flow gain and
/// inertia fitted on them (valve, then load).
pub fn valve_regime_case(
    effects: &[&str],
) -> (Model, Vec<fmscope_analysis::checking::fit::RunData>) {
    use fmscope_analysis::checking::fit::Subsystem;
    let truth = model("pressure_rate", effects);
    let runs: Vec<_> = [("sine 1 5", 3.0), ("sine 2 3", 3.0)]
        .iter()
        .map(|(t, d)| run_data(t, &run(&truth, t, *d)))
        .collect();
    let mut m = model("pressure_rate", &["orifice_nonlinearity"]);
    m.fit.free = [
        ("valve.rated_flow_lpm", 10.0, 100.0),
        ("load.inertia_kg_m2", 0.2, 5.0),
    ]
    .iter()
    .map(|&(path, min, max)| fmscope_plant::FreeParam {
        path: path.into(),
        min,
        max,
    })
    .collect();
    for sub in [Subsystem::Valve, Subsystem::Load] {
        m = fit(&m, sub, &runs).expect("the valve-regime case fits").0;
    }
    (m, runs)
}

/// The valve probes' cases (`regime_probe`, `flow_error_probe`), each
/// given to `report` with its label, model and runs: without `only`, the
/// valve-regime case sticky and clean ([`valve_regime_case`], the runs it
/// was fitted on); then the independent generator's valve cases and
/// controls whose form is in `only` (all without it), the engineer's
/// baseline on its held-out runs.
pub fn for_each_valve_probe_case(
    only: &[String],
    mut report: impl FnMut(&str, &Model, &[fmscope_analysis::checking::fit::RunData]),
) {
    if only.is_empty() {
        for effects in [
            &["orifice_nonlinearity", "valve_stiction"][..],
            &["orifice_nonlinearity"][..],
        ] {
            let (m, runs) = valve_regime_case(effects);
            report(&format!("{effects:?}"), &m, &runs);
        }
    }
    for c in indep::indep_cases() {
        let valve = matches!(
            c.expected,
            None | Some("valve_stiction" | "valve_null_bias" | "internal_leakage")
        );
        if !valve || !(only.is_empty() || only.iter().any(|o| o == c.form)) {
            continue;
        }
        let (m, _, held) = indep::indep_effect_case(&c);
        report(&format!("{} {}", c.form, c.label), &m, &held);
    }
}

/// A diagnosis case: logs from `truth` (fit runs, held-out runs) and the
/// engineer's model: `truth` without `hidden` (an effect name, or none), its
/// flow gain, bulk modulus, inertia and viscous friction 15-25 % off and
/// fitted back on the fit runs (valve, then load), so that the baseline has
/// compensated for the missing effect as far as its parameters can.
pub fn hidden_effect_case(
    truth: &Model,
    hidden: Option<&str>,
) -> (
    Model,
    Vec<fmscope_analysis::checking::fit::RunData>,
    Vec<fmscope_analysis::checking::fit::RunData>,
) {
    hidden_effects_case(truth, hidden.as_slice())
}

/// One line per round of an iterated diagnosis: its verdict and its top
/// candidate's error before and after (`round` counts from 1).
pub fn round_line(round: usize, d: &fmscope_analysis::checking::diagnose::Diagnosis) -> String {
    match d.ranking.first() {
        Some(top) => format!(
            "round {round}: {:?}, top {} {:.4} -> {:.4} ({:+.1} %)",
            d.verdict, top.effect, top.error_before, top.error_after, top.reduction_pct
        ),
        None => format!("round {round}: {:?}, no candidate ranked", d.verdict),
    }
}

/// The two-effect case (`val_two_hidden_effects_are_found_by_iterating`
/// and its probes): a table with valve stiction (0.007/0.0035) and load
/// friction (20/25 N·m), seed 41.
pub fn two_hidden_effects_truth() -> Model {
    let mut truth = model(
        "pressure_rate",
        &["orifice_nonlinearity", "valve_stiction", "load_friction"],
    )
    .with_params(&[
        ("effects.valve_stiction.static_frac", 0.007),
        ("effects.valve_stiction.coulomb_frac", 0.0035),
        ("effects.load_friction.coulomb_n_m", 20.0),
        ("effects.load_friction.static_n_m", 25.0),
    ])
    .expect("valid two-effect table");
    truth.sensors.seed = 41;
    truth
}

/// [`hidden_effect_case`] with several effects hidden at once.
pub fn hidden_effects_case(
    truth: &Model,
    hidden: &[&str],
) -> (
    Model,
    Vec<fmscope_analysis::checking::fit::RunData>,
    Vec<fmscope_analysis::checking::fit::RunData>,
) {
    hidden_effects_case_with(truth, hidden, &run)
}

/// [`hidden_effects_case`] with the table's logs made by `generate`
/// (`generate(truth, test, duration_s)`): another simulator of the same
/// model, such as the axis with its load stepped by MuJoCo
/// (`fmscope-mujoco`).
pub fn hidden_effects_case_with(
    truth: &Model,
    hidden: &[&str],
    generate: &dyn Fn(&Model, &str, f64) -> Trace,
) -> (
    Model,
    Vec<fmscope_analysis::checking::fit::RunData>,
    Vec<fmscope_analysis::checking::fit::RunData>,
) {
    use fmscope_analysis::checking::fit::Subsystem;
    use fmscope_plant::FreeParam;
    let logs = |tests: &[(&str, f64)]| -> Vec<fmscope_analysis::checking::fit::RunData> {
        tests
            .iter()
            .map(|(t, d)| run_data(t, &generate(truth, t, *d)))
            .collect()
    };
    let (fit_runs, held) = (
        logs(&fmscope_plant::DIAGNOSIS_FIT_SET),
        logs(&fmscope_plant::DIAGNOSIS_HELD_SET),
    );
    let mut m = truth.clone();
    m.effects.retain(|e| !hidden.contains(&e.name()));
    let p = |path: &str| truth.param(path).expect("path");
    let mut m = m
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
        m = fit(&m, sub, &fit_runs).expect("baseline fit").0;
    }
    m.fit.fitted_on = fit_runs.iter().map(|r| r.name.clone()).collect();
    (m, fit_runs, held)
}

/// One case of the hidden-effect suite: the simulated table (`truth`) with
/// `hidden` on at some magnitude and noise seed, or with nothing hidden.
#[derive(Debug, Clone)]
pub struct HiddenCase {
    /// The hidden effect, `None` for the control.
    pub hidden: Option<&'static str>,
    /// What was changed, in words (`static_frac ×0.5, seed 2`).
    pub label: String,
    pub truth: Model,
}

/// The magnitudes the suite hides each effect at: (parameter, value) sets.
/// None of them is the catalogue default, so no fit starts at the truth.
fn magnitudes(effect: &str) -> Vec<Vec<(&'static str, f64)>> {
    match effect {
        // A law, not a level: its laminar transition differs instead.
        "orifice_nonlinearity" => vec![
            vec![("effects.orifice_nonlinearity.laminar_drop_bar", 1.0)],
            vec![("effects.orifice_nonlinearity.laminar_drop_bar", 5.0)],
        ],
        "valve_stiction" => vec![
            vec![
                ("effects.valve_stiction.static_frac", 0.007),
                ("effects.valve_stiction.coulomb_frac", 0.0035),
            ],
            vec![
                ("effects.valve_stiction.static_frac", 0.025),
                ("effects.valve_stiction.coulomb_frac", 0.015),
            ],
        ],
        "load_friction" => vec![
            vec![
                ("effects.load_friction.coulomb_n_m", 10.0),
                ("effects.load_friction.static_n_m", 15.0),
            ],
            vec![
                ("effects.load_friction.coulomb_n_m", 40.0),
                ("effects.load_friction.static_n_m", 50.0),
            ],
        ],
        "internal_leakage" => vec![
            vec![("effects.internal_leakage.ctp_m3_per_s_pa", 2.5e-12)],
            vec![("effects.internal_leakage.ctp_m3_per_s_pa", 1e-11)],
        ],
        "valve_null_bias" => vec![
            vec![("effects.valve_null_bias.bias_frac", 0.005)],
            vec![("effects.valve_null_bias.bias_frac", -0.02)],
        ],
        "transport_delay" => vec![
            vec![("effects.transport_delay.delay_s", 0.25e-3)],
            vec![("effects.transport_delay.delay_s", 1e-3)],
        ],
        "structural_resonance" => vec![
            vec![
                ("effects.structural_resonance.freq_hz", 80.0),
                ("effects.structural_resonance.damping_ratio", 0.1),
            ],
            vec![
                ("effects.structural_resonance.freq_hz", 200.0),
                ("effects.structural_resonance.damping_ratio", 0.03),
            ],
        ],
        "pressure_sensor_lag" => vec![
            vec![("effects.pressure_sensor_lag.time_constant_s", 0.25e-3)],
            vec![("effects.pressure_sensor_lag.time_constant_s", 1e-3)],
        ],
        "friction_asymmetry" => vec![
            vec![
                ("effects.friction_asymmetry.coulomb_diff_n_m", 4.0),
                (
                    "effects.friction_asymmetry.viscous_diff_n_m_s_per_rad",
                    -30.0,
                ),
            ],
            vec![
                ("effects.friction_asymmetry.coulomb_diff_n_m", -10.0),
                (
                    "effects.friction_asymmetry.viscous_diff_n_m_s_per_rad",
                    45.0,
                ),
            ],
        ],
        _ => Vec::new(),
    }
}

/// The suite's cases for `hidden` (or the control for `None`): the default
/// `pressure_rate` table with the orifice law (which is then the hidden
/// effect itself, or part of the model), the effect at two magnitudes, each
/// with its own noise seed; the control at two seeds.
pub fn hidden_cases(hidden: Option<&'static str>) -> Vec<HiddenCase> {
    let base = |seed: u64| {
        let mut m = model("pressure_rate", &["orifice_nonlinearity"]);
        m.sensors.seed = seed;
        m
    };
    match hidden {
        None => [11, 12]
            .into_iter()
            .map(|seed| HiddenCase {
                hidden: None,
                label: format!("nothing hidden, seed {seed}"),
                truth: base(seed),
            })
            .collect(),
        Some(effect) => magnitudes(effect)
            .into_iter()
            .enumerate()
            .map(|(i, set)| {
                let seed = 21 + i as u64;
                let mut truth = base(seed);
                if effect != "orifice_nonlinearity" {
                    truth.add_effect(effect).expect("catalogue effect");
                }
                let truth = truth.with_params(&set).expect("valid magnitude");
                let label = set
                    .iter()
                    .map(|(p, v)| format!("{} = {v}", p.rsplit('.').next().unwrap_or(p)))
                    .collect::<Vec<_>>()
                    .join(", ");
                HiddenCase {
                    hidden: Some(effect),
                    label: format!("{label}, seed {seed}"),
                    truth,
                }
            })
            .collect(),
    }
}

/// Diagnose one case: the table's logs, the engineer's baseline fitted
/// on them ([`hidden_effect_case`]), then every candidate.
pub fn diagnose_case(c: &HiddenCase) -> fmscope_analysis::checking::diagnose::Diagnosis {
    let (m, fit_runs, held) = hidden_effect_case(&c.truth, c.hidden);
    diagnose_all(&m, &fit_runs, &held)
}

/// [`diagnose_case`] on logs made by `generate` (see
/// [`hidden_effects_case_with`]).
pub fn diagnose_case_with(
    c: &HiddenCase,
    generate: &dyn Fn(&Model, &str, f64) -> Trace,
) -> fmscope_analysis::checking::diagnose::Diagnosis {
    let (m, fit_runs, held) = hidden_effects_case_with(&c.truth, c.hidden.as_slice(), generate);
    diagnose_all(&m, &fit_runs, &held)
}

/// Every candidate of the catalogue that `model` lacks, with the default
/// options, quietly.
pub fn diagnose_all(
    model: &Model,
    fit_runs: &[fmscope_analysis::checking::fit::RunData],
    held: &[fmscope_analysis::checking::fit::RunData],
) -> fmscope_analysis::checking::diagnose::Diagnosis {
    fmscope_analysis::checking::diagnose::diagnose(
        model,
        fit_runs,
        held,
        &[],
        &Default::default(),
        &|_| {},
    )
    .expect("diagnosis runs")
}

/// Prints a diagnosis's first three candidates under `label`: effect,
/// held-out error before and after, the cut and the form it was fitted in.
pub fn eprint_top3(label: &str, d: &fmscope_analysis::checking::diagnose::Diagnosis) {
    for r in d.ranking.iter().take(3) {
        eprintln!(
            "{label}: {:<22} {:.4} -> {:.4} ({:+.1} %){}",
            r.effect,
            r.error_before,
            r.error_after,
            r.reduction_pct,
            r.form.map(|f| format!(", {f} form")).unwrap_or_default()
        );
    }
}

/// A valve probe's view of one run: the spool command (the drive over its
/// limit, the dither averaged out), the times it turns by more than 5 % of
/// its range, its largest |value| and the Δp residual (predicted −
/// measured), for `flow_error_probe` and `opening_probe`.
pub struct ValveProbeRun {
    pub cmd: Vec<f64>,
    pub turns: Vec<f64>,
    pub peak: f64,
    pub e: Vec<f64>,
}

/// [`ValveProbeRun`] of `r` with the valve prediction `p` under `m`.
pub fn valve_probe_run(
    m: &Model,
    r: &fmscope_analysis::checking::fit::RunData,
    drive: &[f64],
    p: &fmscope_analysis::checking::fit::Prediction,
) -> ValveProbeRun {
    use fmscope_analysis::checking::validate::{spool_command, turning_times_s};
    let n = r.t.len();
    let fs = (n - 1) as f64 / (r.t[n - 1] - r.t[0]);
    let cmd = spool_command(
        drive,
        m.controller.drive_limit_v,
        fs,
        m.controller.dither_freq_hz,
    );
    let (lo, hi) = cmd
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
    let turns = turning_times_s(&r.t, &cmd, 0.05 * (hi - lo));
    let peak = cmd.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let e = p
        .predicted
        .iter()
        .zip(&p.measured)
        .map(|(a, b)| a - b)
        .collect();
    ValveProbeRun {
        cmd,
        turns,
        peak,
        e,
    }
}

/// What a diagnosis concluded, as one word for a confusion matrix: the
/// effect the verdict names ([`Diagnosis::found`](fmscope_analysis::checking::diagnose::Diagnosis::found)),
/// `unexplained` when it is `missing_effect` with none counting (a
/// subsystem fails and no effect of the catalogue fixes it), else the
/// verdict (`unsupported_effect`: an effect the model has is wrong).
pub fn outcome(d: &fmscope_analysis::checking::diagnose::Diagnosis) -> &'static str {
    use fmscope_analysis::checking::diagnose::Verdict;
    if let Some(r) = d.found() {
        return r.effect;
    }
    match d.verdict {
        Verdict::MissingEffect => "unexplained",
        v => v.name(),
    }
}

/// Every case of `hidden`: it ranks first, counts, and halves the error.
pub fn hidden_ranks_first(hidden: &'static str) {
    for c in hidden_cases(Some(hidden)) {
        let d = diagnose_case(&c);
        for r in &d.ranking {
            eprintln!(
                "{hidden} [{}]: {:<22} {:.4} -> {:.4} ({:+.1} %){}",
                c.label,
                r.effect,
                r.error_before,
                r.error_after,
                r.reduction_pct,
                if r.significant { "" } else { " n.s." }
            );
        }
        assert_eq!(
            d.verdict,
            fmscope_analysis::checking::diagnose::Verdict::MissingEffect,
            "{}: {}",
            c.label,
            d.reason
        );
        let top = &d.ranking[0];
        assert_eq!(top.effect, hidden, "{}: {}", c.label, d.reason);
        // The acceptance bar: the held-out error of the subsystem where it acts
        // falls by at least half.
        assert!(top.reduction_pct >= 50.0, "{}: {top:?}", c.label);
        assert!(top.error_after < 0.5 * top.error_before);
        // A laminar leak is not read as curved: in either form the
        // exponent stays near 1 (the power law contains the laminar leak).
        if let Some(n) = top
            .params
            .iter()
            .find(|p| p.path == "effects.internal_leakage.flow_exponent")
        {
            assert!(n.value > 0.95, "{}: {n:?}", c.label);
        }
        // Its fitted parameters are finite and inside their bounds.
        for p in &top.params {
            assert!(
                p.value.is_finite() && p.value >= p.min && p.value <= p.max,
                "{p:?}"
            );
        }
    }
}

/// A diagnosis of a table whose effect has another form than the
/// catalogue's: the catalogue's form must still rank first.
pub fn mismatch_ranks(truth: &fmscope_plant::Model, hidden: &'static str, expect: &str) {
    let (m, fit_runs, held) = hidden_effect_case(truth, Some(hidden));
    let d = diagnose_all(&m, &fit_runs, &held);
    for r in d.ranking.iter().take(3) {
        eprintln!(
            "{expect}: {:<22} {:.4} -> {:.4} ({:+.1} %)",
            r.effect, r.error_before, r.error_after, r.reduction_pct
        );
    }
    assert_eq!(
        d.verdict,
        fmscope_analysis::checking::diagnose::Verdict::MissingEffect,
        "{}",
        d.reason
    );
    assert_eq!(d.ranking[0].effect, hidden, "{expect}: {}", d.reason);
    // The catalogue's form need not fit another form as well as its own:
    // the bar is the diagnosis (first, and counting), not halving the error
    // (the cuts: docs/measurements.md).
    assert!(d.ranking[0].significant, "{expect}: {:?}", d.ranking[0]);
}

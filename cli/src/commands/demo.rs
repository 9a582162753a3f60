//! `fmscope demo`: the whole story on the embedded defaults: the seed's
//! standard test set on the default simulated axis, written as logs and read
//! back, with the seed's measures; the four controller structures side by
//! side; valve stiction with and without dither; the model fitted subsystem
//! by subsystem and validated on held-out runs; then a table whose valve has
//! grown sticky: where the model fails, the diagnosis, the effect added and
//! the error falling; and a year of runs while the valve clogs, with the
//! stiction trend, its alert and its forecast.

use std::path::{Path, PathBuf};

use anyhow::Context;
use fmscope_analysis::checking::diagnose::{DiagnoseOptions, Ranked, Verdict, diagnose};
use fmscope_analysis::checking::fit::{FitOptions, FitResult, RunData, Subsystem, fit_subsystem};
use fmscope_analysis::checking::model_check::{ModelCheck, check_model};
use fmscope_analysis::checking::validate::ValidateOptions;
use fmscope_analysis::measures::frf::eq2_max_bandwidth_hz;
use fmscope_analysis::measures::report::{ReportOptions, RunReport, analyse_run};
use fmscope_analysis::metric::Metric;
use fmscope_plant::{
    DIAGNOSIS_FIT_SET, DIAGNOSIS_HELD_SET, FreeParam, Model, Procedure, RunOptions,
    STANDARD_TEST_SET, STRUCTURE_NAMES, Simulation,
};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Keep the logs of the standard test set in this folder (MCAP);
    /// default: a temporary folder, removed afterwards.
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// Where to write the recording of the story's end (the sticky valve:
    /// the model before and after the diagnosis on the held-out runs);
    /// open it with `rerun FILE.rrd`.
    #[arg(long, value_name = "OUT.rrd", default_value = "demo.rrd")]
    pub rrd: PathBuf,
}

/// Simulate one test, write it as an MCAP log, read it back, analyse it:
/// the same path a table's log takes.
fn run_and_analyse(
    model: &Model,
    test: &str,
    duration_s: f64,
    dir: &Path,
) -> anyhow::Result<RunReport> {
    let p = Procedure::parse(test)?;
    let opts = RunOptions {
        duration_s: Some(duration_s),
        ..Default::default()
    };
    let trace = Simulation::new(model, &p, opts)?.run()?;
    let name: String = test
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let path = dir.join(format!("{name}.mcap"));
    fmscope_ingest::write(&path, &[fmscope_glue::runlog_of(trace)?])?;
    let log = fmscope_ingest::read(&path, None)
        .with_context(|| format!("reading back {}", path.display()))?;
    let signals = super::signals_of(&log);
    Ok(analyse_run(&signals, &ReportOptions::default()))
}

fn num<T: Copy>(m: &Metric<T>, f: impl Fn(T) -> String) -> String {
    match m {
        Metric::Value(v) => f(*v),
        Metric::Unavailable(_) => "n/a".into(),
    }
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let tmp;
    let dir = match &a.keep {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            d.clone()
        }
        None => {
            tmp = std::env::temp_dir().join(format!("fmscope-demo-{}", std::process::id()));
            std::fs::create_dir_all(&tmp)?;
            tmp
        }
    };
    let result = story(&dir, &a.rrd);
    if a.keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        println!("\nlogs kept in {}", dir.display());
    }
    result
}

fn story(dir: &Path, rrd: &Path) -> anyhow::Result<()> {
    let model = Model::default_axis();
    standard_test_set(&model, dir)?;
    structures(dir)?;
    sticky_valve(dir)?;
    fit_story(dir, rrd)?;
    trend_story(dir)
}

/// The seed's standard test set on `model`, one line of measures per test.
fn standard_test_set(model: &Model, dir: &Path) -> anyhow::Result<()> {
    let effects: Vec<&str> = model.effects.iter().map(|e| e.name()).collect();
    println!("fmscope demo: the seed's standard test set on the default simulated axis");
    println!(
        "  structure {}, effects: {}, controller {} Hz; each run written as MCAP, read back, analysed\n",
        model.controller.structure.name(),
        effects.join(", "),
        model.controller.rate_hz
    );

    let mut amax = None;
    println!("  {:<24} result", "test");
    for (test, duration_s) in STANDARD_TEST_SET {
        if test.starts_with("inner-stiction") && !model.controller.structure.has_pressure_loop() {
            continue;
        }
        let r = run_and_analyse(model, test, duration_s, dir)?;
        if test == "peak-rate" {
            amax = r.peak_acc_deg_s2.value().copied();
        }
        println!("  {test:<24} {}", test_line(test, &r, amax));
    }
    Ok(())
}

/// The measures a test is run for, from its report; `amax` is the peak
/// acceleration of the peak-rate test run before it.
fn test_line(test: &str, r: &RunReport, amax: Option<f64>) -> String {
    if test == "peak-rate" {
        format!(
            "peak rate {} deg/s, peak acceleration {} deg/s² (seed 2.2.1, rate at 450 Hz)",
            num(&r.peak_rate_deg_s, |v| format!("{v:.0}")),
            num(&r.peak_acc_deg_s2, |v| format!("{v:.0}"))
        )
    } else if test.starts_with("step") {
        step_line(r)
    } else if test.starts_with("chirp") {
        chirp_line(r, amax)
    } else if test.starts_with("inner-stiction") {
        match &r.stiction {
            Metric::Value(s) => s
                .inner_loop
                .first()
                .map_or("no inner-loop dwell".into(), |d| {
                    format!(
                        "Δp coherence with the pressure demand at 2 Hz: {}",
                        num(&d.coherence, |v| format!("{v:.3}"))
                    )
                }),
            Metric::Unavailable(why) => why.clone(),
        }
    } else if test == "sine 1 0.25" {
        match &r.stiction {
            Metric::Value(s) => format!(
                "stiction index {} % (clean valve: no sticking)",
                num(&s.stiction_index_pct, |v| format!("{v:.1}"))
            ),
            Metric::Unavailable(why) => why.clone(),
        }
    } else {
        r.dwells.first().map_or("no dwell".into(), |d| {
            format!(
                "gain {:.3}, phase {:.1}°, delay (Eq. 1) {:.2} ms",
                d.point.gain,
                d.point.phase_deg,
                d.point.delay_s * 1e3
            )
        })
    }
}

/// The first step's rise, overshoot, settling and steady-state error.
fn step_line(r: &RunReport) -> String {
    match &r.steps {
        Metric::Value(steps) if !steps.is_empty() => {
            let s = &steps[0].metrics;
            let pass = matches!(steps[0].overshoot_pass, Metric::Value(true))
                && matches!(steps[0].steady_state_error_pass, Metric::Value(true));
            format!(
                "rise {} ms, overshoot {} %, settling {} ms, ss error {} deg  [{}]",
                num(&s.rise_time_s, |v| format!("{:.1}", v * 1e3)),
                num(&s.overshoot_pct, |v| format!("{v:.2}")),
                num(&s.settling_time_s, |v| format!("{:.1}", v * 1e3)),
                num(&s.steady_state_error_deg, |v| format!("{v:+.4}")),
                if pass { "pass" } else { "FAIL" }
            )
        }
        Metric::Unavailable(why) => format!("no step metrics: {why}"),
        _ => "no step found".into(),
    }
}

/// The bandwidth, the resonance and the Eq. 2 limit at 1°.
fn chirp_line(r: &RunReport, amax: Option<f64>) -> String {
    match &r.frequency_response {
        Metric::Value(fr) => format!(
            "bandwidth {} Hz (0.707), resonance peak {} at {} Hz; Eq. 2 limit at 1°: {} Hz",
            num(&fr.bandwidth_hz, |v| format!("{v:.1}")),
            num(&fr.resonance_peak, |v| format!("{v:.3}")),
            num(&fr.resonance_freq_hz, |v| format!("{v:.1}")),
            amax.map_or("n/a".into(), |a| {
                eq2_max_bandwidth_hz(a, 1.0).map_or("n/a".into(), |f| format!("{f:.1}"))
            })
        ),
        Metric::Unavailable(why) => format!("no frequency response: {why}"),
    }
}

/// The four controller structures on the same step.
fn structures(dir: &Path) -> anyhow::Result<()> {
    println!("\nThe four controller structures on a 1° step (seed 4.3, Fig. 35 and 38)");
    for s in STRUCTURE_NAMES {
        let m = Model::default_with(s, &["orifice_nonlinearity"])?;
        let r = run_and_analyse(&m, "step 1", 1.5, dir)?;
        if let Metric::Value(steps) = &r.steps
            && let Some(st) = steps.first()
        {
            println!(
                "  {:<22} rise {:>6} ms, overshoot {:>6} %, settling {:>6} ms",
                s,
                num(&st.metrics.rise_time_s, |v| format!("{:.1}", v * 1e3)),
                num(&st.metrics.overshoot_pct, |v| format!("{v:.2}")),
                num(&st.metrics.settling_time_s, |v| format!("{:.1}", v * 1e3)),
            );
        }
    }
    Ok(())
}

/// A sticky valve with and without dither, and its inner-loop signature.
fn sticky_valve(dir: &Path) -> anyhow::Result<()> {
    println!(
        "\nA sticky servo valve (seed 2.1.1, Fig. 5–6 and 29): displacement_pressure, 1 Hz 0.25° sine"
    );
    let mut m = Model::default_with(
        "displacement_pressure",
        &["orifice_nonlinearity", "valve_stiction"],
    )?;
    for (label, dither_v) in [("no dither", 0.0), ("dither 350 Hz, 0.2 V", 0.2)] {
        m.controller.dither_amp_v = dither_v;
        let r = run_and_analyse(&m, "sine 1 0.25", 5.0, dir)?;
        let line = match &r.stiction {
            Metric::Value(s) => {
                let d = s.dwells.first();
                format!(
                    "stiction index {} %, breakaway at |demanded rate| {} deg/s",
                    num(&s.stiction_index_pct, |v| format!("{v:.1}")),
                    d.map_or("n/a".into(), |d| num(
                        &d.breakaway_demand_rate_deg_s,
                        |v| format!("{v:.2}")
                    ))
                )
            }
            Metric::Unavailable(why) => why.clone(),
        };
        println!("  {label:<22} {line}");
    }
    m.controller.dither_amp_v = 0.0;
    for test in ["inner-stiction 2 0.1", "inner-stiction 2 0.3"] {
        let r = run_and_analyse(&m, test, 8.0, dir)?;
        let coherence = match &r.stiction {
            Metric::Value(s) => s
                .inner_loop
                .first()
                .map_or("n/a".into(), |d| num(&d.coherence, |v| format!("{v:.3}"))),
            Metric::Unavailable(_) => "n/a".into(),
        };
        println!(
            "  {test:<22} Δp coherence with the pressure demand at 2 Hz: {coherence} (seed Fig. 3–4)"
        );
    }
    Ok(())
}

/// The table's routine runs over most of a year while its valve clogs, as
/// `fmscope trend` reads them: each run's stiction estimate, the trend, the
/// alert and the forecast, against the level the table was given.
fn trend_story(dir: &Path) -> anyhow::Result<()> {
    use fmscope_analysis::stiction_estimate::{EstimateOptions, estimate_runs};
    use fmscope_analysis::trend::{TrendOptions, days_after, trend};
    const RUNS: usize = 24;
    const EVERY_DAYS: f64 = 14.0;
    const ONSET_DAY: f64 = 100.0;
    const END_LEVEL: f64 = 0.03;
    let last_day = EVERY_DAYS * (RUNS - 1) as f64;
    let level = |day: f64| END_LEVEL * ((day - ONSET_DAY) / (last_day - ONSET_DAY)).max(0.0);
    let first = "2026-01-05T09:00:00Z";
    let tests = ["sine 1 0.25", "sine 0.5 2", "sine 1 5"];
    println!(
        "\nA year of routine runs while the valve clogs (fmscope trend): {RUNS} runs {EVERY_DAYS} days apart, \
         the breakaway growing from day {ONSET_DAY} to {END_LEVEL} of the spool span, dither on"
    );
    let reference = Model::default_axis();
    let mut inputs = Vec::with_capacity(RUNS);
    for k in 0..RUNS {
        let day = EVERY_DAYS * k as f64;
        let mut m = reference.clone();
        m.add_effect("valve_stiction")?;
        let mut m = m.with_params(&[
            ("effects.valve_stiction.static_frac", level(day)),
            ("effects.valve_stiction.coulomb_frac", 0.5 * level(day)),
        ])?;
        m.sensors.seed = 700 + k as u64;
        m.run.table = "fms-demo".into();
        m.run.started_at = days_after(first, day).context("run date")?;
        let test = tests[k % tests.len()];
        let p = Procedure::parse(test)?;
        let opts = RunOptions {
            duration_s: Some(2.0),
            ..Default::default()
        };
        let trace = Simulation::new(&m, &p, opts)?.run()?;
        let path = dir.join(format!("trend-{k:02}.mcap"));
        fmscope_ingest::write(&path, &[fmscope_glue::runlog_of(trace)?])?;
        let log = fmscope_ingest::read(&path, None)?;
        let started_at = log.meta.get("started_at").cloned().unwrap_or_default();
        inputs.push((super::run_data_of(&log, test), started_at));
    }
    let est = estimate_runs(&inputs, &reference, &EstimateOptions::default())?;
    let tr = trend("fms-demo", "inner", &est, &TrendOptions::default())?;
    let text = super::trend::render(&tr);
    // The summary under the per-run table (`fmscope trend` prints both).
    let summary = text
        .split_once("\nestimate")
        .map_or(text.as_str(), |(_, s)| s);
    for line in format!("estimate{summary}").lines() {
        println!("  {line}");
    }
    for r in tr.runs.iter().filter(|r| !r.used) {
        println!(
            "  left out: {} ({}): {}",
            r.test,
            r.started_at,
            r.reason.as_deref().unwrap_or("no reason given")
        );
    }
    let crossing = ONSET_DAY + tr.threshold / END_LEVEL * (last_day - ONSET_DAY);
    println!(
        "  the table was given: {:.4} at the last run; it crossed the threshold {} on {}",
        level(last_day),
        tr.threshold,
        days_after(first, crossing).unwrap_or_default()
    );
    Ok(())
}

/// Logs of `table` running `tests`, written as MCAP and read back as fit runs.
fn table_logs(
    table: &Model,
    tests: &[(&str, f64)],
    dir: &Path,
    tag: &str,
) -> anyhow::Result<Vec<RunData>> {
    tests
        .iter()
        .map(|(test, duration_s)| {
            let p = Procedure::parse(test)?;
            let opts = RunOptions {
                duration_s: Some(*duration_s),
                ..Default::default()
            };
            let trace = Simulation::new(table, &p, opts)?.run()?;
            let path = dir.join(format!("{tag}-{}.mcap", test.replace(' ', "_")));
            fmscope_ingest::write(&path, &[fmscope_glue::runlog_of(trace)?])?;
            let log = fmscope_ingest::read(&path, None)?;
            Ok(super::run_data_of(&log, test))
        })
        .collect()
}

fn fit_line(c: &ModelCheck) -> String {
    c.subsystems
        .iter()
        .map(|s| format!("{} {}", s.name, num(&s.fit_pct, |v| format!("{v:.1} %"))))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The subsystems fitted and checked, in their order.
const THREE: [Subsystem; 3] = [Subsystem::Compensator, Subsystem::Valve, Subsystem::Load];

/// Seed §3: fit the model subsystem by subsystem to the table's logs,
/// validate it on runs it has not seen, then watch it fail where a valve
/// that has grown sticky acts.
fn fit_story(dir: &Path, rrd: &Path) -> anyhow::Result<()> {
    println!("\nFit and validate the model subsystem by subsystem (seed §3, Fig. 16–23)");
    let table = Model::default_axis();
    let (model, fits) = fit_and_validate(&table, dir)?;

    println!(
        "\nMonths later the valve has grown sticky; the same model against the table's new logs:"
    );
    let sticky_table = sticky(&table)?;
    let sticky_fit = table_logs(&sticky_table, &DIAGNOSIS_FIT_SET, dir, "sticky-fit")?;
    let sticky_held = table_logs(&sticky_table, &DIAGNOSIS_HELD_SET, dir, "sticky-held")?;
    let clean = table_logs(&table, &DIAGNOSIS_HELD_SET, dir, "clean")?;
    compare_before_and_now(&model, &clean, &sticky_held)?;
    diagnose_and_fix(
        model,
        &sticky_table,
        (&sticky_fit, &sticky_held),
        &fits,
        rrd,
    )
}

/// The datasheet model fitted subsystem by subsystem to the table's logs,
/// checked on held-out runs before and after; the fitted model and the
/// fits.
fn fit_and_validate(table: &Model, dir: &Path) -> anyhow::Result<(Model, Vec<FitResult>)> {
    let fit_runs = table_logs(
        table,
        &[
            ("step 1", 1.5),
            ("step 10", 1.5),
            ("chirp 0.5 60 1 15", 15.0),
            ("inner-stiction 2 0.3", 8.0),
        ],
        dir,
        "fit",
    )?;
    let held = table_logs(
        table,
        &[
            ("multisine 1 40 2 4", 4.0),
            ("step 20", 1.5),
            ("step 30", 1.5),
        ],
        dir,
        "held",
    )?;
    let mut model = datasheet_model(table)?;
    let before = check_model(&model, &held, &[], &ValidateOptions::default())?;
    println!(
        "  the datasheet model on held-out runs: {}",
        fit_line(&before)
    );
    let mut fits = Vec::new();
    for sub in THREE {
        let (m, r) = fit_subsystem(&model, sub, &fit_runs, &FitOptions::default(), &mut |_| {})?;
        for p in &r.params {
            println!(
                "  {:<12} {:<34} {:>11.4e} -> {:>11.4e} (table: {:.4e}) in {:.2} s",
                sub.name(),
                p.path,
                p.start,
                p.value,
                table.param(&p.path)?,
                r.seconds
            );
        }
        fits.push(r);
        model = m;
    }
    model.fit.fitted_on = fit_runs.iter().map(|r| r.name.clone()).collect();
    let after = check_model(&model, &held, &[], &ValidateOptions::default())?;
    println!(
        "  the fitted model on held-out runs:    {}",
        fit_line(&after)
    );
    Ok((model, fits))
}

/// The engineer's model of `table`, with the parameters the fit may move.
fn datasheet_model(table: &Model) -> anyhow::Result<Model> {
    let free = |path: &str, min: f64, max: f64| FreeParam {
        path: path.into(),
        min,
        max,
    };
    // The engineer's model: datasheet values, 10-25 % off the table's.
    let mut model = table.with_params(&[
        ("valve.rated_flow_lpm", 30.0),
        ("actuator.bulk_modulus_pa", 0.9e9),
        ("load.inertia_kg_m2", 1.25),
        ("controller.structure.kp_per_s", 320.0),
    ])?;
    model.fit.free = vec![
        free("valve.rated_flow_lpm", 10.0, 100.0),
        free("actuator.bulk_modulus_pa", 0.3e9, 3e9),
        free("load.inertia_kg_m2", 0.2, 5.0),
        free("controller.structure.kp_per_s", 10.0, 2000.0),
    ];
    Ok(model)
}

/// `table` months later, its valve grown sticky.
fn sticky(table: &Model) -> anyhow::Result<Model> {
    let mut sticky_table = table.clone();
    sticky_table.add_effect("valve_stiction")?;
    // Not the catalogue's levels, so the diagnosis does not start at the truth.
    Ok(sticky_table.with_params(&[
        ("effects.valve_stiction.static_frac", 0.02),
        ("effects.valve_stiction.coulomb_frac", 0.012),
    ])?)
}

/// The fitted model on the clean table's runs and on the sticky table's:
/// the subsystem that fails now and where the valve's residual sits.
fn compare_before_and_now(
    model: &Model,
    clean: &[RunData],
    sticky_held: &[RunData],
) -> anyhow::Result<()> {
    let mut worst_now = ("-", 0.0);
    for (label, runs) in [("before", clean), ("now", sticky_held)] {
        let c = check_model(model, runs, &THREE, &ValidateOptions::default())?;
        // The subsystem that lost most fit, and where its residual sits.
        if label == "now" {
            for s in &c.subsystems {
                let f = s.fit_pct.value().copied().unwrap_or(100.0);
                if worst_now.0 == "-" || f < worst_now.1 {
                    worst_now = (s.name, f);
                }
            }
        }
        let valve = &c.subsystems[1];
        let w = valve.worst_regimes.first();
        println!(
            "  {label:<7} {}; the valve's residual is worst at {} ({:+.1} %-points of its energy beyond what its time in each run explains)",
            fit_line(&c),
            w.map_or("-", |w| w.regime),
            w.map_or(0.0, |w| 100.0 * w.excess_share)
        );
    }
    println!(
        "  -> the {} subsystem fails now (fit {:.0} %); the others still match",
        worst_now.0, worst_now.1
    );
    Ok(())
}

/// The diagnosis on the sticky table's logs (fit, held out) and, when it
/// finds a missing effect, the model with it against the model without;
/// then the recording.
fn diagnose_and_fix(
    model: Model,
    sticky_table: &Model,
    (sticky_fit, sticky_held): (&[RunData], &[RunData]),
    fits: &[FitResult],
    rrd: &Path,
) -> anyhow::Result<()> {
    println!(
        "\nWhich physical effect is missing? Each effect of the catalogue the model lacks is added,\nrefitted with its subsystem on {:.1} s of the table's new logs and scored on {:.1} s held out:",
        DIAGNOSIS_FIT_SET.iter().map(|(_, d)| d).sum::<f64>(),
        DIAGNOSIS_HELD_SET.iter().map(|(_, d)| d).sum::<f64>()
    );
    let started = std::time::Instant::now();
    let d = diagnose(
        &model,
        sticky_fit,
        sticky_held,
        &[],
        &DiagnoseOptions::default(),
        &|_| {},
    )?;
    super::diagnose::print_diagnosis(&d);
    println!("  ({:.1} s)", started.elapsed().as_secs_f64());
    let Some((best, fixed)) = d
        .ranking
        .first()
        .filter(|r| d.verdict == Verdict::MissingEffect && r.significant)
        .and_then(|r| r.model.as_deref().map(|m| (r, m.clone())))
    else {
        println!("  -> no effect to add");
        let models = [fmscope_viewer::ModelInput::new("fitted", model)];
        return record(rrd, sticky_held, &models, fits, &d, None);
    };
    print_fix(&model, &fixed, best, sticky_table, sticky_held)?;
    // The added effect's refit is the diagnosis's own (its parameters are in
    // the diagnosis document).
    let first = fmscope_analysis::checking::diagnose::effect_subsystem(best.effect)?;
    let models = [
        fmscope_viewer::ModelInput::new("fitted", model),
        fmscope_viewer::ModelInput::new(format!("with_{}", best.effect), fixed),
    ];
    record(rrd, sticky_held, &models, fits, &d, Some(first))
}

/// The model without and with the best effect on the held-out logs, its
/// parameters against the table's, and how far the error falls.
fn print_fix(
    model: &Model,
    fixed: &Model,
    best: &Ranked,
    sticky_table: &Model,
    sticky_held: &[RunData],
) -> anyhow::Result<()> {
    let before = check_model(model, sticky_held, &THREE, &ValidateOptions::default())?;
    let after = check_model(fixed, sticky_held, &THREE, &ValidateOptions::default())?;
    println!(
        "\nAdd {} and refit (fmscope fit --add {}); on the held-out logs:\n  without: {}\n  with:    {}",
        best.effect,
        best.effect,
        fit_line(&before),
        fit_line(&after)
    );
    let path = |p: &str| sticky_table.param(p).ok();
    for p in &best.params {
        println!(
            "  {:<46} {:>11.4e} (the table: {})",
            p.path,
            p.value,
            path(&p.path).map_or("-".into(), |v| format!("{v:.4e}"))
        );
    }
    println!(
        "  -> the {} error falls from {:.4} to {:.4} ({:.0} % less)",
        best.subsystem, best.error_before, best.error_after, best.reduction_pct
    );
    Ok(())
}

/// The end of the story as a rerun recording: the held-out runs of the
/// sticky table, the model before and after side by side, the fit and
/// the diagnosis.
fn record(
    rrd: &Path,
    runs: &[RunData],
    models: &[fmscope_viewer::ModelInput],
    fits: &[FitResult],
    d: &fmscope_analysis::checking::diagnose::Diagnosis,
    first: Option<Subsystem>,
) -> anyhow::Result<()> {
    let opts = fmscope_viewer::SceneOptions {
        first_tab: first.map(fmscope_viewer::Tab::Subsystem),
        ..Default::default()
    };
    let scene = fmscope_viewer::Scene::compute(runs, models, &opts).with_documents(
        fmscope_viewer::Documents {
            fit: Some(fmscope_viewer::docs::fit_table(fits)),
            diagnosis: Some(fmscope_viewer::docs::diagnosis(d)),
        },
    );
    let sink = fmscope_viewer::Sink::Save(rrd.to_path_buf());
    println!(
        "\nThe recording: the held-out runs of the sticky table, the model before and after side by side"
    );
    println!("  {}", super::record_scene(&sink, &scene)?);
    Ok(())
}

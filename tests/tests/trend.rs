//! Valve stiction over a year of routine runs: the per-run
//! estimate against the simulated table's true stiction, the trend's alert
//! and forecast, a flat year, shuffled uploads and runs without `drive`.
//!
//! The year (`fmscope_tests::trend::simulate_year`): 26 runs a fortnight
//! apart, 4 s each, a rotation of seven test types, dither on in four runs
//! of five, load, bulk modulus and noise varied run to run; the valve's
//! breakaway level none until day 45, then growing linearly to 0.05 of the
//! spool span at day 364, where the default axis limit-cycles. The estimates
//! use the nominal table as reference model.

use std::sync::OnceLock;

use fmscope_analysis::stiction_estimate::{EstimateOptions, RunEstimate, estimate_runs};
use fmscope_analysis::trend::{Trend, TrendOptions, parse_time, trend};
use fmscope_tests::trend::{YearRun, growing, simulate_year, spearman, year_reference};

/// The alert threshold of these tests [fraction of the spool span]: crossed
/// in the second half of the year (day 236), so that a forecast made at
/// half-time has something to forecast.
const THRESHOLD: f64 = 0.03;

fn opts() -> TrendOptions {
    TrendOptions {
        threshold: THRESHOLD,
        ..Default::default()
    }
}

fn inputs(year: &[YearRun]) -> Vec<(fmscope_analysis::checking::fit::RunData, String)> {
    year.iter()
        .map(|r| (r.data.clone(), r.started_at.clone()))
        .collect()
}

fn estimate(year: &[YearRun]) -> Vec<RunEstimate> {
    estimate_runs(
        &inputs(year),
        &year_reference(),
        &EstimateOptions::default(),
    )
    .expect("valid options")
}

/// The growing year and its estimates, computed once for the module.
fn growing_year() -> &'static (Vec<YearRun>, Vec<RunEstimate>) {
    static Y: OnceLock<(Vec<YearRun>, Vec<RunEstimate>)> = OnceLock::new();
    Y.get_or_init(|| {
        let t = std::time::Instant::now();
        let year = simulate_year(26, 14.0, 4.0, 1, &growing(45.0, 0.05));
        let est = estimate(&year);
        eprintln!(
            "growing year: 26 runs simulated and estimated in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        print_table(&year, &est);
        (year, est)
    })
}

fn print_table(year: &[YearRun], est: &[RunEstimate]) {
    for (r, e) in year.iter().zip(est) {
        eprintln!(
            "day {:5.1} {:<26} dither {:.2} V  true {:.4}  est {:>8} [{:>7}, {:>7}] {:?} used {} {}",
            r.day,
            r.data.test,
            r.dither_v,
            r.true_stiction,
            e.estimate.map_or("-".into(), |v| format!("{v:.4}")),
            e.lo.map_or("-".into(), |v| format!("{v:.4}")),
            e.hi.map_or("-".into(), |v| format!("{v:.4}")),
            e.source,
            e.used,
            e.reason.as_deref().unwrap_or("")
        );
    }
}

fn year_trend(est: &[RunEstimate]) -> Trend {
    trend("fms-2", "inner", est, &opts()).expect("valid options")
}

/// The estimate rank-correlates with the true stiction (the acceptance
/// Spearman ≥ 0.9) over the used runs, and the routine variation (test
/// type, dither, load, bulk modulus, noise) moves it by no more than its
/// stated uncertainty: the true level lies in the interval of at least
/// 80 % of the used runs (the interval is ±t·sd/√4 of four windows, a 95 %
/// interval for the windows' spread only; the remaining misses are the
/// reference model's bulk modulus, up to 8 % off).
#[test]
fn val_trend_estimate_rank_correlates_with_true_stiction() {
    let (year, est) = growing_year();
    let used: Vec<(f64, &RunEstimate)> = year
        .iter()
        .zip(est)
        .filter(|(_, e)| e.used)
        .map(|(r, e)| (r.true_stiction, e))
        .collect();
    assert!(used.len() >= 18, "only {} of 26 runs used", used.len());
    let truth: Vec<f64> = used.iter().map(|u| u.0).collect();
    let v: Vec<f64> = used.iter().map(|u| u.1.estimate.unwrap()).collect();
    let rho = spearman(&truth, &v);
    let covered = used
        .iter()
        .filter(|(s, e)| e.lo.unwrap() <= *s && *s <= e.hi.unwrap())
        .count();
    eprintln!(
        "Spearman {rho:.3} over {} used runs; truth inside the interval in {covered}",
        used.len()
    );
    assert!(rho >= 0.9, "Spearman {rho}");
    assert!(
        covered as f64 >= 0.8 * used.len() as f64,
        "{covered} of {}",
        used.len()
    );
    // Every run left out says why.
    for e in est.iter().filter(|e| !e.used) {
        assert!(e.reason.as_ref().is_some_and(|r| !r.is_empty()), "{e:?}");
    }
}

/// The alert fires on the first run whose true stiction is over the
/// threshold, ± 1 run (the acceptance tolerance), and it is the threshold's.
#[test]
fn val_trend_alert_fires_on_the_first_run_over_the_threshold() {
    let (year, est) = growing_year();
    let tr = year_trend(est);
    let alert = tr.alert.as_ref().expect("an alert");
    assert_eq!(alert.kind, "threshold", "{alert:?}");
    let at = |name: &str| tr.runs.iter().position(|r| r.run == name).unwrap();
    let first_over = year
        .iter()
        .find(|r| r.true_stiction > THRESHOLD)
        .map(|r| at(&r.data.name))
        .unwrap();
    let fired = at(&alert.run);
    eprintln!(
        "alert on run {fired} ({}), first over the threshold: {first_over}",
        alert.started_at
    );
    assert!(fired.abs_diff(first_over) <= 1, "{fired} vs {first_over}");
}

/// The forecast made at half-time (the runs up to day 182) lands within its
/// own interval: the day the true stiction crosses the threshold (day
/// 45 + 0.03/0.05·319 = 236.4) lies between its lo and hi dates.
#[test]
fn val_trend_forecast_at_halftime_lands_within_its_interval() {
    let (year, est) = growing_year();
    let half: Vec<RunEstimate> = year
        .iter()
        .zip(est)
        .filter(|(r, _)| r.day <= 182.0)
        .map(|(_, e)| e.clone())
        .collect();
    let tr = year_trend(&half);
    let f = tr.forecast.as_ref().expect("a forecast at half-time");
    let t0 = parse_time("2026-01-05T09:00:00Z").unwrap();
    let day = |s: &str| (parse_time(s).unwrap() - t0).num_seconds() as f64 / 86_400.0;
    let truth = 45.0 + THRESHOLD / 0.05 * (364.0 - 45.0);
    let (lo, mid) = (day(&f.lo_date), day(&f.crossing_date));
    let hi = f.hi_date.as_deref().map_or(f64::INFINITY, day);
    eprintln!(
        "half-time forecast: day {mid:.1} ({lo:.1}–{hi:.1}); true crossing day {truth:.1}; fit {:?}",
        tr.fit
    );
    assert!(lo <= truth && truth <= hi, "{lo} {truth} {hi}");
    // And it is a forecast, not a shrug: the interval is narrower than the
    // half year that is left (docs/measurements.md).
    assert!(hi - lo < 182.0, "{lo}–{hi}");
}

/// The same year uploaded in another order gives the same trend (runs are
/// ordered by `started_at`; each estimate depends on its run alone, so the
/// estimates are shuffled rather than recomputed).
#[test]
fn inv_trend_shuffled_uploads_give_the_same_trend() {
    let (_, est) = growing_year();
    let mut shuffled = est.clone();
    let n = shuffled.len();
    for i in 0..n {
        let j = (i * 7 + 3) % n;
        shuffled.swap(i, j);
    }
    assert_ne!(&shuffled, est);
    assert_eq!(year_trend(&shuffled), year_trend(est));
}

/// Three runs without `drive` are reported with the reason and left out:
/// the trend is the one of the other runs (same fit, change points, alert).
#[test]
fn val_trend_runs_without_drive_are_reported_and_left_out() {
    let (year, est) = growing_year();
    let drop = [5usize, 12, 19];
    let mut cut: Vec<YearRun> = drop.iter().map(|&i| year[i].clone()).collect();
    for r in &mut cut {
        r.data.signals.remove("drive");
    }
    let re = estimate(&cut);
    let mut with_missing = est.clone();
    for (k, &i) in drop.iter().enumerate() {
        let e = &re[k];
        assert!(!e.used, "{e:?}");
        let why = e.reason.as_deref().unwrap();
        assert!(why.contains("no `drive` signal"), "{why}");
        with_missing[i] = e.clone();
    }
    let without: Vec<RunEstimate> = est
        .iter()
        .enumerate()
        .filter(|(i, _)| !drop.contains(i))
        .map(|(_, e)| e.clone())
        .collect();
    let (a, b) = (year_trend(&with_missing), year_trend(&without));
    assert_eq!(a.fit, b.fit);
    assert_eq!(a.change_points, b.change_points);
    assert_eq!(a.alert, b.alert);
    assert_eq!(a.forecast, b.forecast);
    let reported = a
        .runs
        .iter()
        .filter(|r| {
            r.reason
                .as_deref()
                .is_some_and(|w| w.contains("no `drive`"))
        })
        .count();
    assert_eq!(reported, 3);
}

/// A flat year (the valve at 0.01 all year, no growth): no alert, no change
/// point, a slope whose interval holds 0. The false-alarm rate over 20
/// seeds is measured by `cargo run --release -p fmscope-tests --example
/// trend_false_alarms` (docs/measurements.md).
#[test]
fn val_trend_flat_year_raises_no_alert() {
    let year = simulate_year(26, 14.0, 4.0, 2, &|_| 0.01);
    let est = estimate(&year);
    print_table(&year, &est);
    let tr = year_trend(&est);
    eprintln!(
        "flat year: fit {:?}, change points {:?}",
        tr.fit, tr.change_points
    );
    assert!(tr.alert.is_none(), "{:?}", tr.alert);
    assert!(tr.change_points.is_empty(), "{:?}", tr.change_points);
    let fit = tr.fit.as_ref().unwrap();
    assert!(
        fit.slope_lo_per_day <= 0.0 && 0.0 <= fit.slope_hi_per_day,
        "{fit:?}"
    );
}

/// On data fmscope did not write: the independent generator
/// (`fmscope-indep`, its own integrator and controller, the seed's dither
/// on, coloured and quantised noise) with Kano et al.'s stiction map
/// growing from none (S = 0 to 0.04 of the spool span, J = S/3); the
/// reference model holds the generator's nominal numbers (`indep_model`).
/// On a multisine (fast reversals of the spool command) the estimate (the
/// Karnopp breakaway level) rank-correlates with Kano's S (Spearman ≥ 0.9,
/// the acceptance bar). The same levels on a 1 Hz 5° sine dwell are printed,
/// not asserted: under dither a slow reversal lets the dither carry the
/// spool through its stick band, and the estimate reads low (a known
/// limit, README). The ratio to (S + J)/2, the breakaway level of the same
/// map for monotone inputs (He et al.), is printed: the two forms differ.
#[test]
fn val_indep_kano_stiction_estimate_rank_correlates() {
    use fmscope_indep::{Axis, Effect, RunOptions, simulate};
    let axis = Axis::nominal();
    let reference = fmscope_tests::indep::indep_model(&axis, 1);
    let levels = [0.0, 0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.04];
    let runs_of = |test: &str, levels: &[f64]| -> Vec<RunEstimate> {
        let inputs: Vec<(fmscope_analysis::checking::fit::RunData, String)> = levels
            .iter()
            .enumerate()
            .map(|(k, &s)| {
                let effects = if s > 0.0 {
                    vec![Effect::KanoStiction {
                        s_frac: s,
                        j_frac: s / 3.0,
                    }]
                } else {
                    vec![]
                };
                let run = simulate(
                    &axis,
                    &effects,
                    test,
                    &RunOptions {
                        duration_s: 4.0,
                        seed: 40 + k as u64,
                        ..Default::default()
                    },
                )
                .expect("the generator runs");
                (
                    fmscope_tests::indep::indep_run_data(&format!("indep{k}"), &run),
                    format!("2026-{:02}-01T09:00:00Z", k + 1),
                )
            })
            .collect();
        let est = estimate_runs(&inputs, &reference, &EstimateOptions::default()).unwrap();
        for (s, e) in levels.iter().zip(&est) {
            eprintln!(
                "{test}: Kano S {s:.3}: estimate {} [{}, {}] used {} {}; / ((S+J)/2) = {:.2}",
                e.estimate.map_or("-".into(), |v| format!("{v:.4}")),
                e.lo.map_or("-".into(), |v| format!("{v:.4}")),
                e.hi.map_or("-".into(), |v| format!("{v:.4}")),
                e.used,
                e.reason.as_deref().unwrap_or(""),
                e.estimate.unwrap_or(f64::NAN) / (s * 2.0 / 3.0)
            );
        }
        est
    };
    let est = runs_of("multisine 1 60 1.5 4", &levels);
    runs_of("sine 1 5", &[0.0, 0.01, 0.02, 0.04]);
    let (mut s_used, mut v_used) = (Vec::new(), Vec::new());
    for (s, e) in levels.iter().zip(&est) {
        if e.used {
            s_used.push(*s);
            v_used.push(e.estimate.unwrap());
        }
    }
    assert!(s_used.len() >= 6, "{} of 8 used", s_used.len());
    let rho = spearman(&s_used, &v_used);
    eprintln!(
        "indep Kano, multisine: Spearman {rho:.3} over {} runs",
        s_used.len()
    );
    assert!(rho >= 0.9, "Spearman {rho}");
}

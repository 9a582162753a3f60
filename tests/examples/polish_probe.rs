//! Probe: the valve stiction's refit in round 2 of the two-effect case,
//! (the model holding the table's load friction), with every fit's
//! warnings and the fitted levels against the table's.
use fmscope_analysis::checking::added::fit_added_effect;
use fmscope_analysis::checking::diagnose::DiagnoseOptions;
use fmscope_analysis::checking::fit::{Subsystem, add_effect_for_fit, subsystem_cost};
use fmscope_tests::*;

fn main() {
    let truth = two_hidden_effects_truth();
    let (m, fit_runs, held) = hidden_effects_case(&truth, &["valve_stiction", "load_friction"]);
    let mut t = truth.clone();
    t.fit = m.fit.clone();
    println!(
        "truth: standard valve cost {:.4e} on the fitting runs, {:.4e} held out",
        subsystem_cost(&t, Subsystem::Valve, &fit_runs).unwrap(),
        subsystem_cost(&t, Subsystem::Valve, &held).unwrap()
    );
    let with = add_effect_for_fit(&m, "valve_stiction").unwrap();
    let opts = DiagnoseOptions::default().fit;
    let s = std::time::Instant::now();
    let (fitted, r) = fit_added_effect(
        &with,
        "valve_stiction",
        Subsystem::Valve,
        &fit_runs,
        &opts,
        &mut |_| {},
    )
    .unwrap();
    println!("fitted in {:.1} s", s.elapsed().as_secs_f64());
    for w in &r.warnings {
        println!("  warning: {w}");
    }
    for p in &r.params {
        println!(
            "  {:<44} {:.5e} (truth {:.5e})",
            p.path,
            p.value,
            truth.param(&p.path).unwrap()
        );
    }
    println!(
        "fitted: standard valve cost {:.4e} on the fitting runs, {:.4e} held out",
        subsystem_cost(&fitted, Subsystem::Valve, &fit_runs).unwrap(),
        subsystem_cost(&fitted, Subsystem::Valve, &held).unwrap()
    );
    if std::env::var_os("WIDE").is_some() {
        let s = std::time::Instant::now();
        let (c, l) = wide_scan(&fitted, &fit_runs);
        println!(
            "wide scan: least {c:.4e} at breakaway {l:.5e} ({:.1} s)",
            s.elapsed().as_secs_f64()
        );
        let m2 = fitted
            .with_params(&[("effects.valve_stiction.static_frac", l)])
            .unwrap();
        let (m3, c3) =
            fmscope_analysis::checking::search::polish_stiction_levels(&m2, &fit_runs).unwrap();
        println!(
            "then polished: {c3:.4e} at {:.5e}/{:.5e}; held out {:.4e}",
            m3.param("effects.valve_stiction.static_frac").unwrap(),
            m3.param("effects.valve_stiction.coulomb_frac").unwrap(),
            subsystem_cost(&m3, Subsystem::Valve, &held).unwrap()
        );
    }
}

/// A wide scan of the breakaway level alone, ±20 % in 0.1 % steps around
/// `m`'s with the sliding level held, on the standard cost of `runs`:
/// the least cost and where.
#[allow(dead_code)]
pub fn wide_scan(
    m: &fmscope_plant::Model,
    runs: &[fmscope_analysis::checking::fit::RunData],
) -> (f64, f64) {
    let p = "effects.valve_stiction.static_frac";
    let l0 = m.param(p).unwrap();
    let mut best = (f64::INFINITY, l0);
    for k in -200..=200 {
        let l = l0 * (1.0 + 0.001 * f64::from(k));
        if let Ok(mm) = m.with_params(&[(p, l)])
            && let Ok(c) = subsystem_cost(&mm, Subsystem::Valve, runs)
            && c < best.0
        {
            best = (c, l);
        }
    }
    best
}

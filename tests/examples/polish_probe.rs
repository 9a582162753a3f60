//! Probe: the valve stiction's refit in round 2 of the two-effect case,
//! (the model holding the table's load friction), with every fit's
//! warnings and the fitted levels against the table's.
use fmscope_analysis::diagnose::DiagnoseOptions;
use fmscope_analysis::fit::{Subsystem, add_effect_for_fit, fit_added_effect, subsystem_cost};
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
}

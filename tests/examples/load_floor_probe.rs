//! Probe: the load subsystem's held-out error of the true model (load
//! friction and valve stiction in, at the table's values) in the
//! two-effect case, and what a structural resonance adds to it.
use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose};
use fmscope_tests::*;

fn main() {
    let truth = two_hidden_effects_truth();
    let (m, fit_runs, held) = hidden_effects_case(&truth, &["valve_stiction", "load_friction"]);
    let mut t = truth.clone();
    t.fit = m.fit.clone();
    let d = diagnose(
        &t,
        &fit_runs,
        &held,
        &["structural_resonance"],
        &DiagnoseOptions::default(),
        &|_| {},
    )
    .unwrap();
    for r in &d.ranking {
        println!(
            "truth + {}: load error {:.4} -> {:.4} ({:+.1} %)",
            r.effect, r.error_before, r.error_after, r.reduction_pct
        );
    }
    println!("{:?}: {}", d.verdict, d.reason);
}

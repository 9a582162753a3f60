//! Probe: the held-out errors of the true model in the two-effect case
//! (valve stiction and load friction in, at the table's values), of the
//! same model with its breakaway levels 1 % off, and of the iteration's
//! round-2 model: how far from the table's own floor the valve stops.
use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose};
use fmscope_tests::*;

fn main() {
    let truth = two_hidden_effects_truth();
    let (m, fit_runs, held) = hidden_effects_case(&truth, &["valve_stiction", "load_friction"]);
    let opts = DiagnoseOptions::default();
    let floor = |label: &str, t: &fmscope_plant::Model| {
        let mut t = t.clone();
        t.fit = m.fit.clone();
        // Two candidates the true model lacks, one per subsystem: their
        // `error_before` is the model's own held-out error.
        let d = diagnose(
            &t,
            &fit_runs,
            &held,
            &["valve_null_bias", "structural_resonance"],
            &opts,
            &|_| {},
        )
        .unwrap();
        for r in &d.ranking {
            println!(
                "{label}: {} error {:.4} (+ {}: {:.4})",
                r.subsystem, r.error_before, r.effect, r.error_after
            );
        }
    };
    floor("truth", &truth);
    for scale in [0.99, 1.01] {
        let s = truth.param("effects.valve_stiction.static_frac").unwrap();
        let c = truth.param("effects.valve_stiction.coulomb_frac").unwrap();
        let t = truth
            .with_params(&[
                ("effects.valve_stiction.static_frac", s * scale),
                ("effects.valve_stiction.coulomb_frac", c * scale),
            ])
            .unwrap();
        floor(&format!("truth, breakaway x{scale}"), &t);
    }
}

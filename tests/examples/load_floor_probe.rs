//! Probe: the load subsystem's held-out error of the true model (load
//! friction and valve stiction in, at the table's values) in the
//! two-effect case, and what a structural resonance adds to it.
use fmscope_analysis::diagnose::{DiagnoseOptions, diagnose};
use fmscope_tests::*;

fn main() {
    let mut truth = model(
        "pressure_rate",
        &["orifice_nonlinearity", "valve_stiction", "load_friction"],
    );
    truth = truth
        .with_params(&[
            ("effects.valve_stiction.static_frac", 0.007),
            ("effects.valve_stiction.coulomb_frac", 0.0035),
            ("effects.load_friction.coulomb_n_m", 20.0),
            ("effects.load_friction.static_n_m", 25.0),
        ])
        .unwrap();
    truth.sensors.seed = 41;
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

//! Probe: the width of the standard measure's needle around the table's
//! stiction levels in the two-effect case: the valve's cost on the fitting
//! runs with the breakaway level and the sliding/breakaway ratio off by
//! small amounts, everything else at the truth.
use fmscope_analysis::checking::fit::{Subsystem, subsystem_cost};
use fmscope_tests::*;

fn main() {
    let truth = two_hidden_effects_truth();
    let (_, fit_runs, _) = hidden_effects_case(&truth, &["valve_stiction", "load_friction"]);
    let s0 = truth.param("effects.valve_stiction.static_frac").unwrap();
    let c0 = truth.param("effects.valve_stiction.coulomb_frac").unwrap();
    let cost = |ds: f64, dr: f64| {
        let m = truth
            .with_params(&[
                ("effects.valve_stiction.static_frac", s0 * (1.0 + ds)),
                (
                    "effects.valve_stiction.coulomb_frac",
                    c0 * (1.0 + ds) * (1.0 + dr),
                ),
            ])
            .unwrap();
        subsystem_cost(&m, Subsystem::Valve, &fit_runs).unwrap()
    };
    let t = std::time::Instant::now();
    let base = cost(0.0, 0.0);
    println!(
        "truth cost {base:.4e} ({:.3} s per evaluation)",
        t.elapsed().as_secs_f64()
    );
    for d in [
        -0.01, -0.005, -0.002, -0.001, -0.0005, 0.0005, 0.001, 0.002, 0.005, 0.01,
    ] {
        println!(
            "offset {:+.2} %: level {:.3}x, ratio {:.3}x",
            100.0 * d,
            cost(d, 0.0) / base,
            cost(0.0, d) / base
        );
    }
}

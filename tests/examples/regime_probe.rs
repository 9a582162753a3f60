//! Probe: where a missing valve effect's Δp residual lives in the valve's
//! regimes, pooled over the runs as `validate` reports it, for several
//! regime settings: on the logs of
//! `val_validation_locates_a_missing_valve_stiction` (a sticky valve, and
//! the clean table as control, a model without stiction fitted on the
//! same runs), and on the independent generator's valve cases (the
//! engineer's baseline on its held-out runs).
//!
//! `cargo run -p fmscope-tests --example regime_probe [FORM...]`
use fmscope_analysis::checking::fit::{RunData, Subsystem};
use fmscope_analysis::checking::model_check::check_model;
use fmscope_analysis::checking::validate::ValidateOptions;
use fmscope_plant::Model;
use fmscope_tests::for_each_valve_probe_case;

fn report(label: &str, m: &Model, runs: &[RunData]) {
    let mut m = m.clone();
    m.fit.fitted_on.clear();
    for (null, window) in [(0.05, 0.02), (0.1, 0.02), (0.05, 0.005), (0.1, 0.005)] {
        let o = ValidateOptions {
            null_region_frac: null,
            reversal_window_s: window,
            ..ValidateOptions::default()
        };
        let c = check_model(&m, runs, &[Subsystem::Valve], &o).unwrap();
        let s = &c.subsystems[0];
        let top: Vec<String> = s
            .worst_regimes
            .iter()
            .map(|w| {
                format!(
                    "{} {:+.3} ({:.2} of the time)",
                    w.regime, w.excess_share, w.time_share
                )
            })
            .collect();
        println!(
            "{label}: null {null}, window {window}: fit {:.1} %: {}",
            s.fit_pct.value().copied().unwrap_or(f64::NAN),
            top.join(", ")
        );
    }
}

fn main() {
    let only: Vec<String> = std::env::args().skip(1).collect();
    for_each_valve_probe_case(&only, report);
}

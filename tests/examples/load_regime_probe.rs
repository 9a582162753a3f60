//! Probe: where a missing load effect's rate residual lives in the load's
//! regimes (velocity reversals, low speed, high speed, `other`), as
//! `validate` reports it pooled over the held-out runs: the independent
//! generator's load-friction and resonance cases and its controls, the
//! engineer's baseline (fitted without the effect) on the held-out runs.
//! Per regime: its excess share (energy share minus the share its time in
//! each run explains), that expected share and its share of the samples.
//!
//! `cargo run --release -p fmscope-tests --example load_regime_probe`
use fmscope_analysis::checking::fit::Subsystem;
use fmscope_analysis::checking::model_check::check_model;
use fmscope_analysis::checking::validate::ValidateOptions;
use fmscope_tests::indep::{indep_cases, indep_effect_case};

fn main() {
    for c in indep_cases() {
        if !matches!(
            c.expected,
            None | Some("load_friction" | "structural_resonance")
        ) {
            continue;
        }
        let (m, _, held) = indep_effect_case(&c);
        let check = match check_model(&m, &held, &[Subsystem::Load], &ValidateOptions::default()) {
            Ok(check) => check,
            Err(e) => {
                println!("{} {}: not checked: {e}", c.form, c.label);
                continue;
            }
        };
        let s = &check.subsystems[0];
        let regimes: Vec<String> = s
            .worst_regimes
            .iter()
            .map(|w| {
                format!(
                    "{} {:+.3} (expected {:.2}, time {:.2})",
                    w.regime, w.excess_share, w.expected_share, w.time_share
                )
            })
            .collect();
        println!(
            "{} {}: load fit {:.1} %: {}",
            c.form,
            c.label,
            s.fit_pct.value().copied().unwrap_or(f64::NAN),
            regimes.join(", ")
        );
    }
}

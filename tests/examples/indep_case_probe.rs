//! Probe: one case of the independent generator (by seed) against its
//! truth. Per test of the diagnosis's sets: how often the generator's spool
//! moves and the longest stretch its spool command (after any stiction
//! map) stays frozen; the engineer's baseline against the generator's
//! nominal parameters; each run's valve Δp residual RMS for the baseline
//! and for the nominal model (the generator's axis without its hidden
//! effect); then the diagnosis, from a baseline fitted without the tests
//! named after the seed, with its first three candidates' fitted
//! parameters and warnings.
//!
//! `cargo run --release -p fmscope-tests --example indep_case_probe -- SEED [TEST...]`
//! (`-- 104 "step 10"`: the Choudhury S = 0.033 case without its step 10).
use fmscope_analysis::checking::diagnose::held_out_error;
use fmscope_analysis::checking::fit::{Subsystem, predict};
use fmscope_plant::{DIAGNOSIS_FIT_SET, DIAGNOSIS_HELD_SET};
use fmscope_tests::indep::{
    indep_cases, indep_effect_case_without, indep_own_model, indep_structure,
};
use fmscope_tests::{diagnose_all, outcome};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(seed) = args.first().and_then(|s| s.parse::<u64>().ok()) else {
        eprintln!("usage: indep_case_probe SEED [TEST...]");
        std::process::exit(2);
    };
    let Some(c) = indep_cases().into_iter().find(|c| c.seed == seed) else {
        eprintln!("no case has seed {seed}");
        std::process::exit(2);
    };
    let leave_out: Vec<&str> = args[1..].iter().map(String::as_str).collect();
    println!("{} {}", c.row(), c.label);
    for (t, d) in DIAGNOSIS_FIT_SET.iter().chain(DIAGNOSIS_HELD_SET.iter()) {
        let opts = fmscope_indep::RunOptions {
            duration_s: *d,
            seed: c.seed,
            ..Default::default()
        };
        let run = fmscope_indep::simulate(&c.axis, &c.effects, t, &opts).expect("generator run");
        let spool = &run.internals["spool"];
        let cmd = &run.internals["spool_cmd"];
        let moves = spool.windows(2).filter(|w| w[1] != w[0]).count();
        let (mut longest, mut held) = (0usize, 0usize);
        for w in cmd.windows(2) {
            held = if w[1] == w[0] { held + 1 } else { 0 };
            longest = longest.max(held);
        }
        let peak = cmd.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        println!(
            "  {t:<22} spool moves on {:.2} of the samples; spool command frozen for up to {:.3} s; |spool command| up to {peak:.3}",
            moves as f64 / spool.len() as f64,
            longest as f64 / c.axis.sample_rate_hz
        );
    }
    let nominal = indep_structure(&c);
    let (m, fit_runs, held) = indep_effect_case_without(&c, &leave_out);
    for p in [
        "valve.rated_flow_lpm",
        "actuator.bulk_modulus_pa",
        "load.inertia_kg_m2",
        "load.viscous_n_m_s_per_rad",
    ] {
        println!(
            "  baseline {p} = {:.4e} (generator {:.4e})",
            m.param(p).expect("path"),
            nominal.param(p).expect("path")
        );
    }
    for r in fit_runs.iter().chain(&held) {
        let rms = |model| match predict(model, Subsystem::Valve, r) {
            Ok(p) => {
                let p = &p[0];
                let sq: f64 = p
                    .predicted
                    .iter()
                    .zip(&p.measured)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum();
                format!("{:9.3} bar", (sq / p.measured.len() as f64).sqrt())
            }
            Err(e) => format!("not simulated: {e}"),
        };
        let role = if fit_runs.iter().any(|f| f.name == r.name) {
            "fit"
        } else {
            "held"
        };
        println!(
            "  {role:<4} {:<22} valve Δp residual RMS: baseline {}, nominal {}",
            r.name,
            rms(&m),
            rms(&nominal)
        );
    }
    if let Some(own) = indep_own_model(&c) {
        let e = held_out_error(&own, Subsystem::Valve, &held).expect("scored");
        println!(
            "  the generator's own model (its stiction in fmscope's form): held-out valve error {e:.4}"
        );
    }
    let d = diagnose_all(&m, &fit_runs, &held);
    println!("  -> {}: {}", outcome(&d), d.reason);
    for r in d.ranking.iter().take(3) {
        println!(
            "     {} {:+.1} % ({:.4} -> {:.4}){}",
            r.effect,
            -r.reduction_pct,
            r.error_before,
            r.error_after,
            r.form.map(|f| format!(", {f} form")).unwrap_or_default()
        );
        for p in &r.params {
            let truth = nominal
                .param(&p.path)
                .map_or("-".to_string(), |v| format!("{v:.4e}"));
            println!(
                "       {:<46} {:.4e} (generator's nominal {truth})",
                p.path, p.value
            );
        }
        for w in &r.evidence.warnings {
            println!("       warning: {w}");
        }
    }
}

use fmscope_analysis::diagnose::*;
use fmscope_tests::*;
fn main() {
    let effects: Vec<String> = std::env::args().skip(1).collect();
    for e in &effects {
        let t0 = std::time::Instant::now();
        let truth = if e == "orifice_nonlinearity" {
            model("pressure_rate", &[e])
        } else if e == "none" {
            model("pressure_rate", &["orifice_nonlinearity"])
        } else {
            model("pressure_rate", &["orifice_nonlinearity", e])
        };
        let (m, fit, held) = hidden_effect_case(&truth, (e != "none").then_some(e.as_str()));
        let t1 = t0.elapsed().as_secs_f64();
        let d = diagnose(&m, &fit, &held, &[], &DiagnoseOptions::default(), &|_| {}).unwrap();
        println!(
            "hidden {e}: {:?} (case {t1:.1} s, diagnosis {:.1} s) — {}",
            d.verdict,
            t0.elapsed().as_secs_f64() - t1,
            d.reason
        );
        for r in d.ranking.iter() {
            println!(
                "   {:22} {:6} err {:.4} -> {:.4} ({:+6.1} %) sig {} bic {:.0}->{:.0} neff {:.0} regime {} {:.0}% loop {:?}",
                r.effect,
                r.subsystem,
                r.error_before,
                r.error_after,
                r.reduction_pct,
                r.significant,
                r.evidence.bic_before,
                r.evidence.bic_after,
                r.evidence.effective_samples,
                r.evidence.regime,
                r.evidence.regime_removed_pct,
                r.evidence
                    .per_subsystem
                    .get(1)
                    .map(|s| (s.error_before, s.error_after))
            );
        }
        for p in &d.ranking[0].params {
            println!(
                "      {} = {:.4e} ± {:.1e} (start {:.4e}, truth {:?})",
                p.path,
                p.value,
                p.std_error,
                p.start,
                truth.param(&p.path).ok()
            );
        }
        for s in &d.skipped {
            println!("   skipped {}: {}", s.effect, s.reason);
        }
    }
}

//! Probe: the cost of the valve subsystem around a hidden stiction, and the
//! diagnosis with only `valve_stiction` as candidate.
use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose};
use fmscope_analysis::checking::fit::{Subsystem, subsystem_cost};
use fmscope_tests::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let form = args.get(1).cloned().unwrap_or("karnopp".into());
    let (fs, fd) = (0.02, 0.012);
    let truth = model("pressure_rate", &["orifice_nonlinearity", "valve_stiction"]);
    let truth = fmscope_plant::Model::from_toml_with(
        &truth.to_toml(),
        &[
            ("effects.valve_stiction.form".into(), form.clone()),
            ("effects.valve_stiction.static_frac".into(), fs.to_string()),
            ("effects.valve_stiction.coulomb_frac".into(), fd.to_string()),
        ],
        &[],
    )
    .unwrap();
    let (m, fit_runs, held) = hidden_effect_case(&truth, Some("valve_stiction"));
    for k in [-25, -15, -10, -6, -3, -1, 0, 1, 3, 6, 10, 15, 25] {
        let l = fs * (1.0 + 0.01 * k as f64);
        let mm = truth
            .with_params(&[("effects.valve_stiction.static_frac", l)])
            .unwrap();
        let c = subsystem_cost(&mm, Subsystem::Valve, &fit_runs).unwrap();
        let c2 = fmscope_analysis::checking::fit::subsystem_cost_restarted(
            &mm,
            Subsystem::Valve,
            &fit_runs,
            fmscope_analysis::checking::fit::Shooting::STICK_SLIP,
        )
        .unwrap();
        let c3 = fmscope_analysis::checking::fit::subsystem_cost_restarted(
            &mm,
            Subsystem::Valve,
            &fit_runs,
            fmscope_analysis::checking::fit::Shooting {
                horizon_s: 0.01,
                spool: fmscope_analysis::checking::fit::SpoolRestart::AtRestarts,
            },
        )
        .unwrap();
        println!("static {l:.5}: cost {c:.4e}  2.5 ms, spool {c2:.4e}  10 ms, spool {c3:.4e}");
    }
    if std::env::var("PROBE_SCAN_ONLY").is_ok() {
        return;
    }
    let t0 = std::time::Instant::now();
    let d = diagnose(
        &m,
        &fit_runs,
        &held,
        &["valve_stiction"],
        &DiagnoseOptions::default(),
        &|_| {},
    )
    .unwrap();
    let r = &d.ranking[0];
    println!(
        "{:?} {} -> {} ({:.1} %) form {:?} in {:.1} s",
        d.verdict,
        r.error_before,
        r.error_after,
        r.reduction_pct,
        r.form,
        t0.elapsed().as_secs_f64()
    );
    for p in &r.params {
        println!(
            "  {:<44} {:.5e} (truth {:.5e})",
            p.path,
            p.value,
            truth.param(&p.path).unwrap()
        );
    }
    for w in &r.evidence.warnings {
        println!("  warning: {w}");
    }
    println!(
        "  regime {} ({:.1} % removed)",
        r.evidence.regime, r.evidence.regime_removed_pct
    );
}

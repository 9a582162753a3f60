//! Probe: the two-effect iteration of `val_two_hidden_effects_are_found_by_iterating`,
//! printing each round's model (the load's parameters and the added
//! effects') so that a spurious third round can be traced to what moved.
use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose_iterate};
use fmscope_tests::*;

fn main() {
    let truth = two_hidden_effects_truth();
    let (m, fit_runs, held) = hidden_effects_case(&truth, &["valve_stiction", "load_friction"]);
    let paths = [
        "load.inertia_kg_m2",
        "load.viscous_n_m_s_per_rad",
        "effects.load_friction.coulomb_n_m",
        "effects.load_friction.static_n_m",
        "effects.load_friction.stribeck_vel_deg_s",
        "effects.structural_resonance.freq_hz",
        "effects.structural_resonance.damping_ratio",
        "effects.structural_resonance.table_inertia_frac",
    ];
    let show = |label: &str, mm: &fmscope_plant::Model| {
        println!("{label}");
        for p in paths {
            if let Ok(v) = mm.param(p) {
                let t = truth.param(p).map_or("-".into(), |t| format!("{t:.4e}"));
                println!("  {p:<48} {v:.4e}  (truth {t})");
            }
        }
    };
    show("start", &m);
    let it = diagnose_iterate(
        &m,
        &fit_runs,
        &held,
        3,
        &DiagnoseOptions::default(),
        &|_| {},
    )
    .expect("iterated diagnosis");
    for (i, d) in it.iterations.iter().enumerate() {
        println!("{}", round_line(i + 1, d));
        let Some(top) = d.ranking.first() else {
            continue;
        };
        if let Some(mm) = &top.model {
            show(&format!("  model with {}", top.effect), mm);
        }
    }
}

//! Issue 5: the model fitted subsystem by subsystem to logs of the
//! simulated axis comes back to the parameters that made the logs.

use fmscope_analysis::fit::{FitOptions, SUBSYSTEMS, Subsystem, fit_subsystem, predict};
use fmscope_plant::FreeParam;
use fmscope_tests::*;

fn free(path: &str, min: f64, max: f64) -> FreeParam {
    FreeParam {
        path: path.into(),
        min,
        max,
    }
}

#[test]
fn val_fit_recovers_the_parameters_of_the_simulated_axis() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let runs = standard_runs(&truth);
    // The start: every free parameter off by 20-40 %.
    let mut start = truth
        .with_params(&[
            ("valve.rated_flow_lpm", 30.0),
            ("actuator.bulk_modulus_pa", 0.8e9),
            ("valve.kc_m3_per_s_pa", 4e-12),
            ("load.inertia_kg_m2", 1.4),
            ("load.viscous_n_m_s_per_rad", 20.0),
            ("controller.structure.kp_per_s", 300.0),
            ("controller.structure.kr_bar_per_deg_s", 0.4),
            ("controller.structure.kpp_v_per_bar", 0.02),
        ])
        .unwrap();
    start.fit.free = vec![
        free("valve.rated_flow_lpm", 10.0, 100.0),
        free("actuator.bulk_modulus_pa", 0.3e9, 3e9),
        free("valve.kc_m3_per_s_pa", 0.0, 2e-11),
        free("load.inertia_kg_m2", 0.2, 5.0),
        free("load.viscous_n_m_s_per_rad", 0.0, 200.0),
        free("controller.structure.kp_per_s", 10.0, 2000.0),
        free("controller.structure.kr_bar_per_deg_s", 0.01, 10.0),
        free("controller.structure.kpp_v_per_bar", 0.001, 0.2),
    ];
    let mut m = start.clone();
    for sub in [Subsystem::Compensator, Subsystem::Valve, Subsystem::Load] {
        let (fitted, res) =
            fit_subsystem(&m, sub, &runs, &FitOptions::default(), &mut |_| {}).unwrap();
        eprintln!(
            "{}: cost {:.3e} -> {:.3e} in {} iterations, {:.2} s; {:?}",
            sub.name(),
            res.cost_start,
            res.cost_end,
            res.iterations,
            res.seconds,
            res.warnings
        );
        for p in &res.params {
            let t = truth.param(&p.path).unwrap();
            eprintln!(
                "  {:40} start {:.4e} fitted {:.4e} ± {:.1e} truth {:.4e} ({:+.3} %)",
                p.path,
                p.start,
                p.value,
                p.std_error,
                t,
                100.0 * (p.value - t) / t
            );
        }
        m = fitted;
    }
    for (path, tol) in [
        ("controller.structure.kp_per_s", 1e-6),
        ("controller.structure.kr_bar_per_deg_s", 1e-6),
        ("controller.structure.kpp_v_per_bar", 1e-6),
        ("valve.rated_flow_lpm", 0.02),
        ("actuator.bulk_modulus_pa", 0.05),
        ("load.inertia_kg_m2", 0.02),
        ("load.viscous_n_m_s_per_rad", 0.1),
    ] {
        let (got, want) = (m.param(path).unwrap(), truth.param(path).unwrap());
        assert!(((got - want) / want).abs() < tol, "{path}: {got} vs {want}");
    }
    let _ = (SUBSYSTEMS, predict as fn(_, _, _) -> _);
}

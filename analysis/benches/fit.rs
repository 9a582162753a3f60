//! Fitting the whole model to the seed's standard test set (50 s of 4 kHz
//! data from the simulated axis), subsystem by subsystem, with the time of
//! each. Target: under 60 s in all on 2 cores.
//!
//! `cargo bench -p fmscope-analysis --bench fit`

use std::collections::BTreeMap;
use std::time::Instant;

use fmscope_analysis::checking::fit::{FitOptions, RunData, Subsystem, fit_subsystem};
use fmscope_plant::{FreeParam, Model, Procedure, RunOptions, STANDARD_TEST_SET, Simulation};

fn main() {
    let truth = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
    let runs: Vec<RunData> = STANDARD_TEST_SET
        .iter()
        .map(|(test, d)| {
            let tr = Simulation::new(
                &truth,
                &Procedure::parse(test).unwrap(),
                RunOptions {
                    duration_s: Some(*d),
                    ..Default::default()
                },
            )
            .unwrap()
            .run()
            .unwrap();
            let mut signals = BTreeMap::new();
            for (s, c) in tr.signals().iter().zip(tr.columns()) {
                signals.insert(s.name.to_string(), c.clone());
            }
            RunData {
                name: test.to_string(),
                test: test.to_string(),
                t: tr.column("t").unwrap().to_vec(),
                signals,
            }
        })
        .collect();
    let samples: usize = runs.iter().map(|r| r.t.len()).sum();
    let free = |path: &str, min: f64, max: f64| FreeParam {
        path: path.into(),
        min,
        max,
    };
    let mut model = truth
        .with_params(&[
            ("controller.structure.kp_per_s", 300.0),
            ("controller.structure.kr_bar_per_deg_s", 0.4),
            ("controller.structure.kpp_v_per_bar", 0.02),
            ("valve.rated_flow_lpm", 30.0),
            ("actuator.bulk_modulus_pa", 0.8e9),
            ("valve.kc_m3_per_s_pa", 4e-12),
            ("load.inertia_kg_m2", 1.4),
            ("load.viscous_n_m_s_per_rad", 20.0),
        ])
        .unwrap();
    model.fit.free = vec![
        free("controller.structure.kp_per_s", 10.0, 2000.0),
        free("controller.structure.kr_bar_per_deg_s", 0.01, 10.0),
        free("controller.structure.kpp_v_per_bar", 0.001, 0.2),
        free("valve.rated_flow_lpm", 10.0, 100.0),
        free("actuator.bulk_modulus_pa", 0.3e9, 3e9),
        free("valve.kc_m3_per_s_pa", 0.0, 2e-11),
        free("load.inertia_kg_m2", 0.2, 5.0),
        free("load.viscous_n_m_s_per_rad", 0.0, 200.0),
    ];
    println!(
        "standard test set: {} runs, {} samples ({:.1} s at 4 kHz), 8 free parameters",
        runs.len(),
        samples,
        samples as f64 / 4000.0
    );
    println!("| subsystem | free | iterations | cost before | cost after | wall [s] |");
    println!("|---|---|---|---|---|---|");
    let all = Instant::now();
    for sub in [
        Subsystem::Compensator,
        Subsystem::Valve,
        Subsystem::Load,
        Subsystem::Loop,
    ] {
        let (m, r) =
            fit_subsystem(&model, sub, &runs, &FitOptions::default(), &mut |_| {}).unwrap();
        println!(
            "| {} | {} | {} | {:.3e} | {:.3e} | {:.2} |",
            sub.name(),
            r.params.len(),
            r.iterations,
            r.cost_start,
            r.cost_end,
            r.seconds
        );
        model = m;
    }
    let total = all.elapsed().as_secs_f64();
    println!(
        "whole model: {total:.1} s (target < 60 s: {})",
        if total < 60.0 { "met" } else { "NOT met" }
    );
    for f in &model.fit.free {
        let (got, want) = (model.param(&f.path).unwrap(), truth.param(&f.path).unwrap());
        println!(
            "  {:40} {:+.3} % from the truth",
            f.path,
            100.0 * (got - want) / want
        );
    }
}

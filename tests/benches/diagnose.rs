//! Benchmark: a diagnosis over the whole catalogue on a 40 s test set
//! (22 s fitted on, 18 s held out) of the simulated table with a hidden
//! sticky valve, on one thread and on two; target: under 60 s
//! on 2 cores. Prints a table; the ranking must be the same on both.
//!
//! `cargo bench -p fmscope-tests --bench diagnose`

use std::time::Instant;

use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose};
use fmscope_analysis::checking::fit::{RunData, Subsystem};
use fmscope_plant::FreeParam;
use fmscope_tests::{fit, model, run, run_data};

const FIT_SET: [(&str, f64); 6] = [
    ("step 10", 1.5),
    ("chirp 1 80 1 10", 10.0),
    ("sine 1 5", 3.0),
    ("sine 2 3", 2.0),
    ("sine 0.5 10", 4.0),
    ("step 30", 1.5),
];
const HELD_SET: [(&str, f64); 5] = [
    ("multisine 1 60 1.5 8", 8.0),
    ("sine 1 3", 3.0),
    ("step 20", 1.5),
    ("sine 3 2", 4.0),
    ("step 5", 1.5),
];

fn main() {
    let truth = model("pressure_rate", &["orifice_nonlinearity", "valve_stiction"])
        .with_params(&[
            ("effects.valve_stiction.static_frac", 0.01),
            ("effects.valve_stiction.coulomb_frac", 0.006),
        ])
        .expect("valid");
    let logs = |set: &[(&str, f64)]| -> Vec<RunData> {
        set.iter()
            .map(|(t, d)| run_data(t, &run(&truth, t, *d)))
            .collect()
    };
    let (fit_runs, held) = (logs(&FIT_SET), logs(&HELD_SET));
    let span = |r: &[RunData]| -> f64 { r.iter().map(|r| r.t[r.t.len() - 1] - r.t[0]).sum() };
    // The engineer's model: no stiction, flow gain and inertia fitted.
    let mut m = truth.clone();
    m.effects.retain(|e| e.name() != "valve_stiction");
    m.fit.free = vec![
        FreeParam {
            path: "valve.rated_flow_lpm".into(),
            min: 10.0,
            max: 100.0,
        },
        FreeParam {
            path: "actuator.bulk_modulus_pa".into(),
            min: 0.3e9,
            max: 3e9,
        },
        FreeParam {
            path: "load.inertia_kg_m2".into(),
            min: 0.2,
            max: 5.0,
        },
    ];
    for sub in [Subsystem::Valve, Subsystem::Load] {
        m = fit(&m, sub, &fit_runs).expect("baseline").0;
    }
    println!(
        "diagnosis of a hidden sticky valve, {:.1} s fitted + {:.1} s held out, 7 candidates",
        span(&fit_runs),
        span(&held)
    );
    println!("| threads | wall time [s] | verdict | first | reduction [%] | target |");
    println!("|---|---|---|---|---|---|");
    let workers: Vec<usize> = if std::env::var("ONLY2").is_ok() {
        vec![2]
    } else {
        vec![1, 2]
    };
    for threads in workers {
        let opts = DiagnoseOptions {
            threads,
            ..DiagnoseOptions::default()
        };
        let t0 = Instant::now();
        let d = diagnose(&m, &fit_runs, &held, &[], &opts, &|_| {}).expect("diagnosis");
        let s = t0.elapsed().as_secs_f64();
        println!(
            "| {threads} | {s:.1} | {:?} | {} | {:.1} | {} |",
            d.verdict,
            d.ranking[0].effect,
            d.ranking[0].reduction_pct,
            if s < 60.0 { "< 60 s: met" } else { "MISSED" }
        );
        if threads == 2 {
            for r in &d.ranking {
                eprintln!(
                    "  {:<22} {:+.1} % (err {:.9} -> {:.9})",
                    r.effect, r.reduction_pct, r.error_before, r.error_after
                );
            }
            for sk in &d.skipped {
                eprintln!("  skipped {}: {}", sk.effect, sk.reason);
            }
        }
    }
}

//! The hidden-effect suite's load-side rows on logs whose mechanics MuJoCo
//! stepped: the simulated table is the plant's controller, valve, actuator
//! pressure and sensors with the load (inertia, friction, resonance,
//! asymmetry) in MuJoCo 3.17.0; fmscope's fit and diagnosis, which model
//! the load with the plant's own equations, work from its logs as from any
//! table's. Same cases, magnitudes and seeds as `fmscope-tests`'s
//! `confusion` example. Prints one line per case and the matrix as Markdown.
//!
//! `cargo run --release -p fmscope-mujoco --example confusion_mujoco [EFFECT|none ...]`

use fmscope_plant::{EFFECT_NAMES, Model, Procedure, RunOptions, Trace};
use fmscope_tests::{diagnose_case_with, hidden_cases, outcome};

/// The load-side effects of the catalogue (those the load's mechanics carry).
const LOAD_SIDE: [&str; 3] = [
    "load_friction",
    "structural_resonance",
    "friction_asymmetry",
];

fn mujoco_run(m: &Model, test: &str, duration_s: f64) -> Trace {
    fmscope_mujoco::engine::simulate(
        m,
        &Procedure::parse(test).expect("test grammar"),
        RunOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .expect("the MuJoCo-stepped run stays finite")
}

fn main() {
    let started = std::time::Instant::now();
    let only: Vec<String> = std::env::args().skip(1).collect();
    let rows: Vec<Option<&'static str>> = LOAD_SIDE
        .iter()
        .copied()
        .map(Some)
        .chain([None])
        .filter(|r| only.is_empty() || only.iter().any(|o| o == r.unwrap_or("none")))
        .collect();
    let mut cols: Vec<&'static str> = EFFECT_NAMES.to_vec();
    cols.extend(["unexplained", "adequate", "undecided"]);
    let mut matrix = vec![vec![0usize; cols.len()]; rows.len()];
    let mut worst = f64::INFINITY;
    for (i, hidden) in rows.iter().enumerate() {
        for c in hidden_cases(*hidden) {
            let t0 = std::time::Instant::now();
            let d = diagnose_case_with(&c, &mujoco_run);
            let o = outcome(&d);
            let j = cols.iter().position(|x| *x == o).expect("known outcome");
            matrix[i][j] += 1;
            let top = &d.ranking[0];
            if hidden.is_some() && Some(o) == *hidden {
                worst = worst.min(top.reduction_pct);
            }
            println!(
                "{:<22} {:<46} -> {:<22} top {} {:.1} % (err {:.4} -> {:.4}), second {} {:.1} %  [{:.1} s]",
                hidden.unwrap_or("none"),
                c.label,
                o,
                top.effect,
                top.reduction_pct,
                top.error_before,
                top.error_after,
                d.ranking.get(1).map_or("-", |r| r.effect),
                d.ranking.get(1).map_or(0.0, |r| r.reduction_pct),
                t0.elapsed().as_secs_f64()
            );
        }
    }
    let short = |s: &str| -> String {
        s.split('_')
            .map(|w| w.chars().take(4).collect::<String>())
            .collect::<Vec<_>>()
            .join("_")
    };
    println!(
        "\n| hidden (MuJoCo load) \\ diagnosed | {} |",
        cols.iter()
            .map(|c| short(c))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|{}", "---|".repeat(cols.len()));
    for (i, hidden) in rows.iter().enumerate() {
        println!(
            "| {} | {} |",
            hidden.unwrap_or("nothing"),
            matrix[i]
                .iter()
                .map(|n| if *n == 0 {
                    ".".to_string()
                } else {
                    n.to_string()
                })
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
    println!(
        "\nsmallest held-out error reduction of a correctly ranked hidden effect: {worst:.1} %; {:.0} s in all",
        started.elapsed().as_secs_f64()
    );
}

//! The hidden-effect suite's load-side rows on logs whose mechanics MuJoCo
//! stepped: the simulated table is the plant's controller, valve, actuator
//! pressure and sensors with the load (inertia, friction, resonance,
//! asymmetry) in MuJoCo 3.17.0; fmscope's fit and diagnosis, which model
//! the load with the plant's own equations, work from its logs as from any
//! table's. Same cases, magnitudes and seeds as `fmscope-tests`'s
//! `confusion` example. Prints one line per case and the matrix as Markdown.
//!
//! `cargo run --release -p fmscope-mujoco --example confusion_mujoco [EFFECT|none ...]`

use fmscope_plant::{Model, Procedure, RunOptions, Trace};
use fmscope_tests::confusion::{print_matrix, rows_from_args};
use fmscope_tests::diagnose_case_with;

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
    let all: Vec<Option<&'static str>> =
        LOAD_SIDE.iter().copied().map(Some).chain([None]).collect();
    print_matrix(
        &rows_from_args(&all),
        "hidden (MuJoCo load) \\ diagnosed",
        &|c| diagnose_case_with(c, &mujoco_run),
    );
}

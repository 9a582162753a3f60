//! The hidden-effect suite's confusion matrix: every catalogue effect hidden
//! in the simulated table at two magnitudes (and two noise seeds), plus the
//! control with nothing hidden; each diagnosed from the engineer's baseline
//! fit. Prints one line per case and the matrix as Markdown.
//!
//! `cargo run --release -p fmscope-tests --example confusion [EFFECT|none ...]`

use fmscope_plant::EFFECT_NAMES;
use fmscope_tests::confusion::{print_matrix, rows_from_args};
use fmscope_tests::diagnose_case;

fn main() {
    let all: Vec<Option<&'static str>> = EFFECT_NAMES
        .iter()
        .copied()
        .map(Some)
        .chain([None])
        .collect();
    print_matrix(&rows_from_args(&all), "hidden \\ diagnosed", &diagnose_case);
}

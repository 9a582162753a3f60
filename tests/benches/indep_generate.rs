//! Benchmark: generating the logs of the whole independent suite
//! (`indep_cases()`: 24 cases × the 20 s diagnosis set at 4 kHz) with the
//! independent generator, against fmscope's own plant running the same
//! tests on the generator's nominal axis (`indep_model`), in the same run.
//! Prints a table.
//!
//! `cargo bench -p fmscope-tests --bench indep_generate`

use std::time::Instant;

use fmscope_plant::{DIAGNOSIS_FIT_SET, DIAGNOSIS_HELD_SET};
use fmscope_tests::indep::{indep_cases, indep_logs, indep_model};
use fmscope_tests::{run, run_data};

fn main() {
    let cases = indep_cases();
    let tests: Vec<(&str, f64)> = DIAGNOSIS_FIT_SET
        .iter()
        .chain(DIAGNOSIS_HELD_SET.iter())
        .copied()
        .collect();
    let simulated_s: f64 = cases.len() as f64 * tests.iter().map(|(_, d)| d).sum::<f64>();
    // Best of three: the machine is shared.
    let best = |f: &dyn Fn() -> usize| {
        (0..3)
            .map(|_| {
                let t0 = Instant::now();
                let n = f();
                assert!(n > 0);
                t0.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let ours = best(&|| cases.iter().map(|c| indep_logs(c, &tests).len()).sum());
    let peer = best(&|| {
        cases
            .iter()
            .map(|c| {
                let m = indep_model(&c.axis, c.seed);
                tests
                    .iter()
                    .map(|(t, d)| run_data(t, &run(&m, t, *d)).t.len())
                    .sum::<usize>()
            })
            .sum()
    });
    println!(
        "| generator | {} cases, {simulated_s:.0} s simulated | × real time |",
        cases.len()
    );
    println!("|---|---|---|");
    println!(
        "| fmscope-indep (Dormand–Prince, events) | {ours:.2} s | {:.0} |",
        simulated_s / ours
    );
    println!(
        "| fmscope-plant (RK4), nominal axis | {peer:.2} s | {:.0} |",
        simulated_s / peer
    );
    println!("\nratio indep / plant: {:.2}", ours / peer);
}

//! Benchmark: the stiction trend over 52 weekly runs of 20 s
//! each at 4 kHz (a year of the simulated table, its valve clogging from
//! none to 0.05 of the spool span), target under 30 s on 2 cores; the same
//! on one thread beside it, in the same run. Simulating the runs is not
//! timed. Prints a table.
//!
//! `cargo bench -p fmscope-tests --bench trend`

use std::time::Instant;

use fmscope_analysis::stiction_estimate::{EstimateOptions, estimate_runs};
use fmscope_analysis::trend::{TrendOptions, trend};
use fmscope_tests::trend::{growing, simulate_year, year_reference};

fn main() {
    let t0 = Instant::now();
    let year = simulate_year(52, 7.0, 20.0, 1, &growing(45.0, 0.05));
    let simulate_s = t0.elapsed().as_secs_f64();
    let inputs: Vec<_> = year
        .iter()
        .map(|r| (r.data.clone(), r.started_at.clone()))
        .collect();
    let samples: usize = inputs.iter().map(|(r, _)| r.t.len()).sum();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let reference = year_reference();
    let mut rows = Vec::new();
    for threads in [0usize, 1] {
        let opts = EstimateOptions {
            threads,
            ..Default::default()
        };
        let t = Instant::now();
        let est = estimate_runs(&inputs, &reference, &opts).expect("valid options");
        let est_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let tr = trend("fms-2", "inner", &est, &TrendOptions::default()).expect("valid");
        let trend_s = t.elapsed().as_secs_f64();
        let used = tr.runs.iter().filter(|r| r.used).count();
        rows.push((
            if threads == 0 { cores } else { 1 },
            est_s,
            trend_s,
            used,
            tr.alert.map(|a| a.started_at),
        ));
    }
    println!(
        "52 weekly runs of 20 s at 4 kHz ({samples} samples; simulated in {simulate_s:.1} s, not timed)\n"
    );
    println!("| threads | estimates | trend fit | total | target | used runs | alert |");
    println!("|---|---|---|---|---|---|---|");
    for (th, e, f, used, alert) in &rows {
        println!(
            "| {th} | {e:.2} s | {:.1} ms | {:.2} s | < 30 s | {used} of 52 | {} |",
            f * 1e3,
            e + f,
            alert.as_deref().unwrap_or("none")
        );
    }
    println!(
        "\nspeed-up of {} threads over 1: {:.2}",
        rows[0].0,
        (rows[1].1 + rows[1].2) / (rows[0].1 + rows[0].2)
    );
}

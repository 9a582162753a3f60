//! The trend's false-alarm rate: 20 flat years (26 runs a
//! fortnight apart, 4 s each, the routine variation of
//! `fmscope_tests::trend::simulate_year`), each at a constant stiction
//! drawn from 0–0.012 of the spool span (below the default threshold of
//! 0.02), its own seed; a false alarm is any alert (threshold or rate jump);
//! change points are counted too. Prints one line per seed and the rates.
//!
//! `cargo run --release -p fmscope-tests --example trend_false_alarms [SEEDS]`

use fmscope_analysis::stiction_estimate::{EstimateOptions, estimate_runs};
use fmscope_analysis::trend::{TrendOptions, trend};
use fmscope_tests::trend::{simulate_year, unit, year_reference};

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .map_or(20, |s| s.parse().expect("a number of seeds"));
    let t0 = std::time::Instant::now();
    let (mut alarms, mut with_change) = (0, 0);
    for seed in 100..100 + seeds {
        let level = 0.012 * unit(seed, 0, 99);
        let year = simulate_year(26, 14.0, 4.0, seed, &|_| level);
        let inputs: Vec<_> = year
            .iter()
            .map(|r| (r.data.clone(), r.started_at.clone()))
            .collect();
        let est = estimate_runs(&inputs, &year_reference(), &EstimateOptions::default())
            .expect("valid options");
        let tr = trend("fms-2", "inner", &est, &TrendOptions::default()).expect("valid");
        let used = tr.runs.iter().filter(|r| r.used).count();
        let fit = tr.fit.as_ref();
        println!(
            "seed {seed}: level {level:.4}, {used} used, slope {:+.2e}/day, {} change points, alert {}",
            fit.map_or(0.0, |f| f.slope_per_day),
            tr.change_points.len(),
            tr.alert
                .as_ref()
                .map_or("none".to_string(), |a| format!("{} ({})", a.kind, a.reason))
        );
        alarms += usize::from(tr.alert.is_some());
        with_change += usize::from(!tr.change_points.is_empty());
    }
    println!(
        "\nfalse alarms: {alarms} of {seeds} flat years ({:.0} %); years with a change point: {with_change} ({:.0} %); {:.0} s",
        100.0 * alarms as f64 / seeds as f64,
        100.0 * with_change as f64 / seeds as f64,
        t0.elapsed().as_secs_f64()
    );
}

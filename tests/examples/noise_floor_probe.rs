//! The noise floor the diagnosis reads from each measurement
//! (`checking::score::noise_variance`, from second differences) against
//! the independent generator's own sensor noise, on the held-out runs of
//! the first draws; beside it, a period-to-period estimate on the two
//! periodic runs (1 s period, the first period dropped), the textbook
//! estimate for periodic excitation. Prints each as a ratio to the true σ.
//!
//! `cargo run --release -p fmscope-tests --example noise_floor_probe [DRAWS]`

use fmscope_analysis::checking::score::noise_variance;
use fmscope_tests::draws::draw;
use fmscope_tests::indep::indep_logs;

/// Variance across periods of `p` samples, averaged over the period's
/// samples, the first period left out; `None` with fewer than three.
fn period_variance(y: &[f64], p: usize) -> Option<f64> {
    let periods = y.len() / p;
    if periods < 3 {
        return None;
    }
    let q = (periods - 1) as f64;
    let sum: f64 = (0..p)
        .map(|k| {
            let xs: Vec<f64> = (1..periods).map(|i| y[i * p + k]).collect();
            let m = xs.iter().sum::<f64>() / q;
            xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (q - 1.0)
        })
        .sum();
    Some(sum / p as f64)
}

fn main() {
    let draws: usize = std::env::args()
        .nth(1)
        .map_or(6, |a| a.parse().expect("DRAWS: a count"));
    println!(
        "| draw | dither [V] | run | signal | true σ | second difference / true | period-to-period / true |"
    );
    println!("|---|---|---|---|---|---|---|");
    for i in 0..draws {
        let d = draw(i);
        let held = indep_logs(&d.case, &fmscope_plant::DIAGNOSIS_HELD_SET);
        let s = &d.case.axis.sensors;
        for r in &held {
            let p = (1.0 / (r.t[1] - r.t[0])).round() as usize;
            for (sig, sigma) in [("dp", s.dp_noise_pa / 1e5), ("pos", s.pos_noise_deg)] {
                let y = &r.signals[sig];
                let periodic = match r.name.as_str() {
                    "step 20" => None,
                    _ => period_variance(y, p),
                };
                println!(
                    "| {i} | {} | {} | {sig} | {sigma:.2e} | {:.2} | {} |",
                    d.case.axis.dither_amp_v,
                    r.name,
                    noise_variance(y).sqrt() / sigma,
                    periodic.map_or("-".into(), |v| format!("{:.2}", v.sqrt() / sigma)),
                );
            }
        }
    }
}

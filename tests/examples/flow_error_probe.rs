//! Probe: where a missing valve effect's residual lives, on the Δp
//! residual and on its per-sample increment (the flow error the Δp
//! integrates; the samples at a 50 ms restart are left out, where the
//! prediction jumps back to the measurement). A simpler partition than
//! `validate`'s: each sample is in one regime, a command reversal (within
//! ±20 ms of a turn of the spool command by more than 5 % of its range)
//! before the null region (|command| below 5 % of its largest), the rest
//! `other`. Per regime: its share of each run's residual energy beyond its
//! share of the run's time, averaged over the runs (time share in
//! brackets), over the runs the model can predict (the others are named
//! with why). Same cases as `regime_probe`.
//!
//! `cargo run --release -p fmscope-tests --example flow_error_probe [FORM...]`
use fmscope_analysis::checking::fit::{RunData, SUBSYSTEM_RESTART_S, Subsystem, predict};
use fmscope_plant::Model;
use fmscope_tests::for_each_valve_probe_case;

const REGIMES: [&str; 3] = ["command_reversal", "null_region", "other"];

fn report(label: &str, m: &Model, runs: &[RunData]) {
    // [Δp, increment][regime]: energy shares summed over the runs.
    let mut energy = [[0.0f64; 3]; 2];
    let mut time = [0.0f64; 3];
    let mut used = 0usize;
    for r in runs {
        let p = match (predict(m, Subsystem::Valve, r), r.get("drive")) {
            (Ok(p), Some(_)) => p,
            (Err(e), _) => {
                println!("{label}: run {} left out: {e}", r.name);
                continue;
            }
            (Ok(_), None) => {
                println!("{label}: run {} left out: no `drive` signal", r.name);
                continue;
            }
        };
        let drive = r.get("drive").expect("checked above");
        let p = &p[0];
        let n = r.t.len();
        let fs = (n - 1) as f64 / (r.t[n - 1] - r.t[0]);
        let every = ((SUBSYSTEM_RESTART_S * fs).round() as usize).max(1);
        let fmscope_tests::ValveProbeRun {
            cmd,
            turns,
            peak,
            e,
        } = fmscope_tests::valve_probe_run(m, r, drive, p);
        let mut run_energy = [[0.0f64; 3]; 2];
        let mut count = [0usize; 3];
        for k in 1..n {
            let g = if turns.iter().any(|&c| (r.t[k] - c).abs() <= 0.02) {
                0
            } else if cmd[k].abs() < 0.05 * peak {
                1
            } else {
                2
            };
            count[g] += 1;
            let step = if k % every == 0 { 0.0 } else { e[k] - e[k - 1] };
            run_energy[0][g] += e[k] * e[k];
            run_energy[1][g] += step * step;
        }
        for (kind, re) in run_energy.iter().enumerate() {
            let total: f64 = re.iter().sum();
            for g in 0..3 {
                energy[kind][g] += if total > 0.0 { re[g] / total } else { 0.0 };
            }
        }
        for g in 0..3 {
            time[g] += count[g] as f64 / (n - 1) as f64;
        }
        used += 1;
    }
    if used == 0 {
        println!("{label}: no run could be predicted");
        return;
    }
    let runs = used as f64;
    for (kind, name) in ["Δp", "increment"].iter().enumerate() {
        let shares: Vec<String> = (0..3)
            .map(|g| {
                format!(
                    "{} {:+.3} ({:.2})",
                    REGIMES[g],
                    (energy[kind][g] - time[g]) / runs,
                    time[g] / runs
                )
            })
            .collect();
        println!("{label} [{name}]: {}", shares.join(", "));
    }
}

fn main() {
    let only: Vec<String> = std::env::args().skip(1).collect();
    for_each_valve_probe_case(&only, report);
}

//! Probe: where a missing valve effect's Δp residual lives, binned by the
//! spool command's opening (|command| over its largest) and by the time to
//! the nearest turn of the command (by more than 5 % of its range). Per
//! bin: its share of each run's residual energy beyond its share of the
//! run's time, averaged over the runs. Same cases as `regime_probe`.
//!
//! `cargo run --release -p fmscope-tests --example opening_probe [FORM...]`
use fmscope_analysis::checking::fit::{RunData, Subsystem, predict};
use fmscope_plant::Model;
use fmscope_tests::for_each_valve_probe_case;

const OPEN: [f64; 6] = [0.0, 0.05, 0.15, 0.3, 0.5, 1.01];
const OPEN_ABS: [f64; 6] = [0.0, 0.01, 0.02, 0.035, 0.05, 1.01];
const TURN_MS: [f64; 5] = [0.0, 20.0, 50.0, 100.0, 1e9];

fn report(label: &str, m: &Model, runs: &[RunData]) {
    let abs = std::env::var("ABS").is_ok_and(|v| v == "1");
    let open: &[f64] = if abs { &OPEN_ABS } else { &OPEN };
    let no = open.len() - 1;
    let nt = TURN_MS.len() - 1;
    let mut excess = vec![vec![0.0f64; nt]; no];
    let mut time = vec![vec![0.0f64; nt]; no];
    let mut used = 0usize;
    for r in runs {
        let (Ok(p), Some(drive)) = (predict(m, Subsystem::Valve, r), r.get("drive")) else {
            continue;
        };
        let p = &p[0];
        let n = r.t.len();
        let fmscope_tests::ValveProbeRun {
            cmd,
            turns,
            peak,
            e,
        } = fmscope_tests::valve_probe_run(m, r, drive, p);
        // FLOW=1: the Δp residual as the valve's flow error it implies,
        // Kc(u, PL)·e + (Vt/4β)·ė (ė a central difference over ±L samples);
        // FLOW=2: the static part alone.
        let flow: u32 = std::env::var("FLOW")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        let e: Vec<f64> = if flow == 0 {
            e
        } else {
            let bar = 1e5;
            let ps = m.actuator.supply_pressure_bar * bar;
            let kv = m.valve.rated_flow_lpm / 60_000.0 / (m.valve.rated_drop_bar * bar).sqrt();
            let cap = m.actuator.volume_m3 / (4.0 * m.actuator.bulk_modulus_pa);
            let dp = &p.measured;
            let l = 5usize;
            (0..n)
                .map(|k| {
                    let u = cmd[k];
                    let drop = (ps - u.signum() * dp[k] * bar).max(0.01 * ps);
                    let kc = m.valve.kc_m3_per_s_pa + kv * u.abs() / (2.0 * drop.sqrt());
                    let (a, b) = (k.saturating_sub(l), (k + l).min(n - 1));
                    // The prediction jumps back to the measurement at each
                    // restart: no derivative across one.
                    let every = ((fmscope_analysis::checking::fit::SUBSYSTEM_RESTART_S
                        / (r.t[1] - r.t[0]))
                        .round() as usize)
                        .max(1);
                    let de = if b > a && a / every == b / every {
                        (e[b] - e[a]) * bar / (r.t[b] - r.t[a])
                    } else {
                        0.0
                    };
                    kc * e[k] * bar + if flow == 1 { cap * de } else { 0.0 }
                })
                .collect()
        };
        let total: f64 = e.iter().map(|x| x * x).sum();
        if total <= 0.0 {
            continue;
        }
        for k in 0..n {
            // ABS=1: the opening as a fraction of full drive, not of the
            // run's largest command.
            let o = if abs {
                cmd[k].abs()
            } else {
                cmd[k].abs() / peak
            };
            let bo = open
                .windows(2)
                .position(|w| o >= w[0] && o < w[1])
                .unwrap_or(no - 1);
            let d_ms = turns
                .iter()
                .map(|&c| (r.t[k] - c).abs() * 1e3)
                .fold(f64::MAX, f64::min);
            let bt = TURN_MS
                .windows(2)
                .position(|w| d_ms >= w[0] && d_ms < w[1])
                .unwrap_or(nt - 1);
            excess[bo][bt] += e[k] * e[k] / total;
            time[bo][bt] += 1.0 / n as f64;
        }
        used += 1;
    }
    if used == 0 {
        println!("{label}: no run");
        return;
    }
    let u = used as f64;
    println!("{label} ({used} runs): excess (time) by opening × ms to the nearest turn");
    print!("  {:>11}", "open\\turn");
    for w in TURN_MS.windows(2) {
        print!(" {:>17}", format!("{}-{} ms", w[0], w[1].min(999.0)));
    }
    println!(" {:>17}", "all");
    for (i, w) in open.windows(2).enumerate() {
        print!("  {:>11}", format!("{:.3}-{:.3}", w[0], w[1].min(1.0)));
        let (mut se, mut st) = (0.0, 0.0);
        for j in 0..nt {
            let (ex, t) = (excess[i][j] / u, time[i][j] / u);
            se += ex;
            st += t;
            print!(" {:>17}", format!("{:+.3} ({:.2})", ex - t, t));
        }
        println!(" {:>17}", format!("{:+.3} ({:.2})", se - st, st));
    }
    print!("  {:>11}", "all");
    for j in 0..nt {
        let ex: f64 = (0..no).map(|i| excess[i][j]).sum::<f64>() / u;
        let t: f64 = (0..no).map(|i| time[i][j]).sum::<f64>() / u;
        print!(" {:>17}", format!("{:+.3} ({:.2})", ex - t, t));
    }
    println!();
}

fn main() {
    let only: Vec<String> = std::env::args().skip(1).collect();
    for_each_valve_probe_case(&only, report);
}

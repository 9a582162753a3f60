//! The valve subsystem of two models on one run, one after the other
//! against side by side (`simulate_valve_pair_while`, whose results are
//! each the run alone bit for bit): the diagnosis's Jacobian columns and
//! scan points are simulated in pairs. Prints a table; one thread.
//!
//! `cargo bench -p fmscope-plant --bench valve_pair`

use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Instant;

use fmscope_plant::Model;
use fmscope_plant::subsystem::{
    SpoolRestart, ValveRun, simulate_valve_pair_while, simulate_valve_while,
};

/// Best of `reps` wall times [s] of `f`.
fn best_s(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::MAX, f64::min)
}

fn main() {
    // 10 s at 4 kHz: a 1.3 Hz and a 17 Hz sine on the drive, the rate and
    // Δp a valve of this size gives, Δp restarted every 50 ms.
    let fs = 4000.0;
    let n = 40_000;
    let t: Vec<f64> = (0..n).map(|k| k as f64 / fs).collect();
    let drive: Vec<f64> = t
        .iter()
        .map(|t| 2.0 * (2.0 * PI * 1.3 * t).sin() + 0.3 * (2.0 * PI * 17.0 * t).sin())
        .collect();
    let rate: Vec<f64> = t
        .iter()
        .map(|t| 20.0 * (2.0 * PI * 1.3 * t).cos())
        .collect();
    let dp: Vec<f64> = t
        .iter()
        .map(|t| 15.0 * (2.0 * PI * 1.3 * t).sin())
        .collect();
    let base = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
    let sticky = Model::default_with("pressure_rate", &["orifice_nonlinearity", "valve_stiction"])
        .unwrap()
        .with_params(&[
            ("effects.valve_stiction.static_frac", 0.01),
            ("effects.valve_stiction.coulomb_frac", 0.006),
        ])
        .unwrap();
    let nudged = |m: &Model| {
        m.with_params(&[("actuator.bulk_modulus_pa", 1.25e9)])
            .unwrap()
    };
    println!(
        "valve subsystem, {:.0} s at {fs:.0} Hz, two models, best of 15, one thread",
        n as f64 / fs
    );
    println!("| models | one after the other [ms] | side by side [ms] | ratio |");
    println!("|---|---|---|---|");
    let with = |effects: &[&str], params: &[(&str, f64)]| {
        let mut all = vec!["orifice_nonlinearity"];
        all.extend_from_slice(effects);
        Model::default_with("pressure_rate", &all)
            .unwrap()
            .with_params(params)
            .unwrap()
    };
    let lag = with(&["pressure_sensor_lag"], &[]);
    let delay = with(&["transport_delay"], &[]);
    let leak = with(
        &["internal_leakage"],
        &[("effects.internal_leakage.flow_exponent", 0.5)],
    );
    for (name, every, spool_restart, m) in [
        ("no stiction", 200, SpoolRestart::Off, &base),
        ("sensor lag", 200, SpoolRestart::Off, &lag),
        ("transport delay", 200, SpoolRestart::Off, &delay),
        ("power-law leak", 200, SpoolRestart::Off, &leak),
        ("karnopp stiction", 200, SpoolRestart::Off, &sticky),
        (
            "karnopp, stick-slip restarts",
            10,
            SpoolRestart::AtRestarts,
            &sticky,
        ),
    ] {
        let run = ValveRun {
            t_s: &t,
            drive_v: &drive,
            rate_deg_s: &rate,
            initial_dp_bar: dp[0],
            dp_restart: Some((&dp, every)),
            spool_restart,
        };
        let other = nudged(m);
        let serial = best_s(15, || {
            for m in [m, &other] {
                black_box(simulate_valve_while(m, &run, &mut |_, _| true).unwrap());
            }
        });
        let pair = best_s(15, || {
            let [a, b] =
                simulate_valve_pair_while([m, &other], &run, [&mut |_, _| true, &mut |_, _| true]);
            black_box((a.unwrap(), b.unwrap()));
        });
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} |",
            serial * 1e3,
            pair * 1e3,
            pair / serial
        );
    }
}

//! The gimbal's closed loop with the three frames stepped by MuJoCo (three
//! fmscope axes on their threads, one `mj_step` per physics step) against
//! the plant's own: the same three axes as one-axis plants with their own
//! integrator, run one after the other, in the same run. × real time,
//! median of 5.
//!
//! `cargo bench -p fmscope-mujoco --bench gimbal_realtime` (or, as the
//! figures in docs/measurements.md were taken, `cargo test -p
//! fmscope-mujoco --release --bench gimbal_realtime`)

use std::time::Instant;

use fmscope_mujoco::gimbal_loop::{AxisDemand, GimbalFile, simulate, simulate_uncoupled};
use fmscope_mujoco::hwil::{BodyRates, fig24};
use fmscope_plant::Procedure;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/data");
    let spec =
        GimbalFile::from_toml(&std::fs::read_to_string(format!("{dir}/gimbal.toml")).unwrap())
            .unwrap();
    let models = spec
        .axis_models(std::path::Path::new(dir), |p| {
            std::fs::read_to_string(p).map_err(|e| e.to_string())
        })
        .unwrap();
    let g = spec.gimbal();
    let hwil_path = format!("{dir}/hwil/boost_turn_terminal.csv");
    let hwil = BodyRates::from_csv(&std::fs::read_to_string(&hwil_path).unwrap(), &hwil_path)
        .unwrap()
        .gimbal_demands(1e-3, "boost_turn_terminal.csv")
        .unwrap();
    let sine = || AxisDemand::test(Procedure::parse("sine 2 5").unwrap());
    let cases: [(&str, [AxisDemand; 3], f64); 3] = [
        (
            "sine 2 5 on all three axes, 10 s",
            [sine(), sine(), sine()],
            10.0,
        ),
        ("hwil boost_turn_terminal.csv, 4 s", hwil, 4.0),
        ("fig24 (2°), 4 s", fig24(&models, 2.0).0, 4.0),
    ];
    println!(
        "| run | plant's own, three one-axis runs (× real time) | MuJoCo gimbal, three axes (× real time) | MuJoCo / plant |"
    );
    println!("|---|---|---|---|");
    for (label, demands, duration_s) in cases {
        let mut own = Vec::new();
        let mut mj = Vec::new();
        for _ in 0..5 {
            let t0 = Instant::now();
            std::hint::black_box(simulate_uncoupled(&models, &demands, Some(duration_s)).unwrap());
            own.push(t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            std::hint::black_box(simulate(&g, &models, &demands, Some(duration_s)).unwrap());
            mj.push(t0.elapsed().as_secs_f64());
        }
        let (a, b) = (median(own), median(mj));
        println!(
            "| {label} | {:.0} | {:.0} | {:.2} |",
            duration_s / a,
            duration_s / b,
            a / b
        );
    }
}

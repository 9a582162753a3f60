//! Simulated seconds per wall second of the default axis, with the same
//! model written in Python/NumPy (`benches/axis_numpy.py`) measured in the
//! same run. Target: ≥ 1000× real time on one core.
//!
//! `cargo bench -p fmscope-plant --bench realtime`

use std::hint::black_box;
use std::process::Command;
use std::time::Instant;

use criterion::Criterion;
use fmscope_plant::{Model, Procedure, RunOptions, Simulation};

fn run(model: &Model, duration_s: f64) -> fmscope_plant::Trace {
    let test = Procedure::parse("step 1").unwrap();
    let opts = RunOptions {
        duration_s: Some(duration_s),
        ..Default::default()
    };
    Simulation::new(model, &test, opts).unwrap().run().unwrap()
}

/// Best of `reps` wall times [s] of a `duration_s` run.
fn best_wall_s(model: &Model, duration_s: f64, reps: usize) -> f64 {
    (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            black_box(run(model, duration_s));
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::MAX, f64::min)
}

fn main() {
    let model = Model::default_axis();
    let mut c = Criterion::default().configure_from_args().sample_size(20);
    c.bench_function("default_axis_step_1s", |b| {
        b.iter(|| black_box(run(&model, 1.0)))
    });
    c.final_summary();

    // The table: Rust and Python on the same model, noise-free so that the
    // two traces can be compared sample by sample.
    let mut quiet = model.clone();
    quiet.sensors.pos_noise_deg = 0.0;
    quiet.sensors.pos_resolution_deg = 0.0;
    quiet.sensors.dp_noise_bar = 0.0;
    let rust_s = 1.0;
    let rust_wall = best_wall_s(&quiet, rust_s, 20);
    let long_s = 10.0;
    let long_wall = best_wall_s(&quiet, long_s, 5);
    let py_s = 2.0;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/axis_numpy.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(py_s.to_string())
        .output()
        .expect("python3 (run scripts/setup for numpy)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let field = |name: &str| -> f64 {
        let i = text.find(&format!("\"{name}\": ")).expect(name) + name.len() + 4;
        text[i..]
            .split([',', '}'])
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    };
    let (py_sim, py_wall) = (field("sim_s"), field("wall_s"));
    let py_pos: Vec<f64> = {
        let i = text.find("\"pos_deg\": [").unwrap() + 12;
        let j = text[i..].find(']').unwrap() + i;
        text[i..j]
            .split(',')
            .map(|v| v.trim().parse().unwrap())
            .collect()
    };
    let rust = run(&quiet, py_s);
    let agree = rust
        .column("pos")
        .unwrap()
        .iter()
        .step_by(40)
        .zip(&py_pos)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let (rust_x, py_x) = (rust_s / rust_wall, py_sim / py_wall);
    println!();
    println!("| implementation | simulated [s] | wall [s] | × real time |");
    println!("|---|---|---|---|");
    println!(
        "| fmscope-plant (Rust, 1 core), best of 20 | {rust_s:.1} | {rust_wall:.4} | {rust_x:.0} |"
    );
    println!(
        "| fmscope-plant (Rust, 1 core), one long run, best of 5 | {long_s:.1} | {long_wall:.4} | {:.0} |",
        long_s / long_wall
    );
    println!("| axis_numpy.py (Python/NumPy) | {py_sim:.1} | {py_wall:.3} | {py_x:.2} |");
    println!(
        "ratio Rust/Python: {:.0}×; traces agree to {agree:.2e} deg (max |Δpos|, every 10 ms); target ≥ 1000× real time: {}",
        rust_x / py_x,
        if rust_x >= 1000.0 { "met" } else { "NOT met" }
    );
}

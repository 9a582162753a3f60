//! How much the physics step matters: the default 125 µs and 62.5 µs against
//! a 15.6 µs reference, on smooth models and on stick-slip models, noise off.
//!
//! `cargo run --release -p fmscope-plant --example stepsize`

use fmscope_plant::{Model, Procedure, RunOptions, Simulation, Trace};

fn run(m: &Model, test: &str) -> Trace {
    let p = Procedure::parse(test).expect("test");
    let opts = RunOptions {
        duration_s: Some(1.0),
        ..Default::default()
    };
    Simulation::new(m, &p, opts)
        .expect("run")
        .run()
        .expect("finite")
}

fn max_diff(a: &Trace, b: &Trace, signal: &str) -> f64 {
    let (x, y) = (
        a.column(signal).expect("signal"),
        b.column(signal).expect("signal"),
    );
    x.iter()
        .zip(y)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

fn main() {
    println!("| effects | test | 62.5 µs: pos [deg] / dp [bar] | 125 µs: pos [deg] / dp [bar] |");
    println!("|---|---|---|---|");
    for effects in [
        vec!["orifice_nonlinearity"],
        vec![
            "orifice_nonlinearity",
            "structural_resonance",
            "valve_stiction",
            "load_friction",
        ],
    ] {
        for test in ["step 10", "chirp 1 60 1 2", "peak-rate"] {
            let mut reference = Model::default_with("pressure_rate", &effects).expect("model");
            reference.sensors.pos_noise_deg = 0.0;
            reference.sensors.dp_noise_bar = 0.0;
            reference.sensors.pos_resolution_deg = 0.0;
            let mut half = reference.clone();
            half.simulation.max_step_s = 62.5e-6;
            let mut default = reference.clone();
            default.simulation.max_step_s = 125e-6;
            reference.simulation.max_step_s = 15.625e-6;
            let (r, h, d) = (run(&reference, test), run(&half, test), run(&default, test));
            println!(
                "| {} | {test} | {:.1e} / {:.1e} | {:.1e} / {:.1e} |",
                effects.join(", "),
                max_diff(&h, &r, "pos"),
                max_diff(&h, &r, "dp"),
                max_diff(&d, &r, "pos"),
                max_diff(&d, &r, "dp")
            );
        }
    }
}

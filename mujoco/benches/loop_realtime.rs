//! The closed loop with MuJoCo stepping the load against the plant's own
//! integrator, in the same run: × real time for a 10 s `sine 2 5` at the
//! default 4 kHz (two physics steps per period), median of 5, one core.
//!
//! `cargo bench -p fmscope-mujoco --bench loop_realtime`

use std::time::Instant;

use fmscope_plant::{Model, Procedure, RunOptions, Simulation};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let duration_s = 10.0;
    let test = Procedure::parse("sine 2 5").unwrap();
    let opts = || RunOptions {
        duration_s: Some(duration_s),
        ..Default::default()
    };
    println!(
        "| load | plant's own (× real time) | MuJoCo-stepped (× real time) | MuJoCo / plant |"
    );
    println!("|---|---|---|---|");
    for (label, effects) in [
        ("rigid", &["orifice_nonlinearity"][..]),
        (
            "rigid + load_friction",
            &["orifice_nonlinearity", "load_friction"],
        ),
        (
            "two-inertia (structural_resonance)",
            &["orifice_nonlinearity", "structural_resonance"],
        ),
        (
            "two-inertia + load_friction + friction_asymmetry",
            &[
                "orifice_nonlinearity",
                "structural_resonance",
                "load_friction",
                "friction_asymmetry",
            ],
        ),
    ] {
        let m = Model::default_with("pressure_rate", effects).unwrap();
        let mut own = Vec::new();
        let mut mj = Vec::new();
        for _ in 0..5 {
            let t0 = Instant::now();
            let tr = Simulation::new(&m, &test, opts()).unwrap().run().unwrap();
            own.push(t0.elapsed().as_secs_f64());
            std::hint::black_box(tr);
            let t0 = Instant::now();
            let tr = fmscope_mujoco::engine::simulate(&m, &test, opts()).unwrap();
            mj.push(t0.elapsed().as_secs_f64());
            std::hint::black_box(tr);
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

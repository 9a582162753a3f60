//! MuJoCo as the independent generator of the hidden-effect suite: one
//! case in CI (the whole load-side matrix is `examples/confusion_mujoco`).

use fmscope_plant::{Model, Procedure, RunOptions, Trace};
use fmscope_tests::{diagnose_case_with, hidden_cases, outcome};

fn mujoco_run(m: &Model, test: &str, duration_s: f64) -> Trace {
    fmscope_mujoco::engine::simulate(
        m,
        &Procedure::parse(test).unwrap(),
        RunOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .unwrap()
}

/// Load friction (Tc = 10, Ts = 15 N·m, seed 21) hidden in a table whose
/// load MuJoCo steps: frictionloss at Ts and the Stribeck drop as an aid,
/// not the plant's Karnopp law. fmscope's baseline (no friction, its flow
/// gain, bulk modulus, inertia and viscous friction fitted from 15–25 %
/// off) is diagnosed as missing `load_friction`, which cuts the load's
/// held-out error by more than half (measured 82.8 %; on the plant's own
/// logs the suite's smallest cut is 65.9 %).
#[test]
fn val_mujoco_generator_hidden_load_friction_is_diagnosed() {
    let case = &hidden_cases(Some("load_friction"))[0];
    let d = diagnose_case_with(case, &mujoco_run);
    eprintln!(
        "MuJoCo-generated {}: {} first, {:.1} %",
        case.label, d.ranking[0].effect, d.ranking[0].reduction_pct
    );
    assert_eq!(outcome(&d), "load_friction");
    assert!(d.ranking[0].reduction_pct > 50.0);
}

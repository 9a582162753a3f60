//! MuJoCo as the independent generator of the hidden-effect suite, lean
//! enough for CI: two cases, each diagnosed over the few candidates that
//! decide it (every candidate fit is slow on the shared cores; the whole
//! load-side matrix over the whole catalogue is `examples/confusion_mujoco`,
//! far slower, documented in the README; its times: docs/measurements.md).

use fmscope_analysis::checking::diagnose::{Diagnosis, diagnose};
use fmscope_plant::{Model, Procedure, RunOptions, Trace};
use fmscope_tests::{HiddenCase, hidden_cases, hidden_effects_case_with, outcome};

fn mujoco_run(substeps: usize) -> impl Fn(&Model, &str, f64) -> Trace {
    move |m, test, duration_s| {
        fmscope_mujoco::engine::simulate_with_substeps(
            m,
            &Procedure::parse(test).unwrap(),
            RunOptions {
                duration_s: Some(duration_s),
                ..Default::default()
            },
            substeps,
        )
        .unwrap()
    }
}

/// The suite's case `c` on MuJoCo's logs (baseline fitted as in the
/// suite), diagnosed over `only`.
fn diagnose_only(c: &HiddenCase, only: &[&str], substeps: usize) -> Diagnosis {
    let (m, fit_runs, held) =
        hidden_effects_case_with(&c.truth, c.hidden.as_slice(), &mujoco_run(substeps));
    let d = diagnose(&m, &fit_runs, &held, only, &Default::default(), &|_| {}).unwrap();
    for r in &d.ranking {
        eprintln!(
            "MuJoCo-generated {} ({substeps} substeps): {} {:.1} %",
            c.label, r.effect, r.reduction_pct
        );
    }
    d
}

/// Nothing hidden, on MuJoCo's logs: no timing effect may count. Before
/// the angles were read at the rates' instant (engine.rs, the half-step
/// lead), `pressure_sensor_lag` cut this case's held-out load error past
/// the bar and was diagnosed (the full matrix's false alarm); with the
/// lead booked it must stay below the diagnosis' 20 % bar, and so must
/// the other pure time shift of the catalogue, `transport_delay`.
#[test]
fn regress_mujoco_generator_nothing_hidden_is_adequate() {
    let case = &hidden_cases(None)[0];
    let d = diagnose_only(case, &["pressure_sensor_lag", "transport_delay"], 1);
    assert_eq!(outcome(&d), "adequate", "{}", d.reason);
}

/// Load friction (Tc = 10, Ts = 15 N·m, seed 21) hidden in a table whose
/// load MuJoCo steps: frictionloss at Ts and the Stribeck drop as an aid,
/// not the plant's Karnopp law. fmscope's baseline (no friction, its flow
/// gain, bulk modulus, inertia and viscous friction fitted from 15–25 %
/// off) is diagnosed as missing `load_friction` among its load-side rivals
/// and the sensor lag that was everyone's runner-up before the half-step
/// lead was booked; it cuts the held-out load error by more than half (as
/// on the plant's own logs, where the suite's smallest cut is well above
/// that: docs/measurements.md).
#[test]
fn val_mujoco_generator_hidden_load_friction_is_diagnosed() {
    let case = &hidden_cases(Some("load_friction"))[0];
    let d = diagnose_only(
        case,
        &["load_friction", "friction_asymmetry", "pressure_sensor_lag"],
        1,
    );
    assert_eq!(outcome(&d), "load_friction", "{}", d.reason);
    assert!(d.ranking[0].reduction_pct > 50.0);
}

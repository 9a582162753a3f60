//! `model_check::check_run_at_speed`, the per-run part of `check_model`
//! that the viewer draws from: at the set's axis speed, the same
//! validations, and traces whose residual is the one validated.

use fmscope_analysis::checking::fit::Subsystem;
use fmscope_analysis::checking::model_check::{
    axis_speed_deg_s, check_model, check_run, check_run_at_speed,
};
use fmscope_analysis::checking::validate::ValidateOptions;

#[test]
fn regress_check_run_gives_check_model_its_validations_and_the_traces() {
    let mut table = fmscope_tests::model("displacement_pressure", &["orifice_nonlinearity"]);
    table.add_effect("valve_stiction").unwrap();
    let runs = vec![
        fmscope_tests::run_data("step 10", &fmscope_tests::run(&table, "step 10", 1.5)),
        fmscope_tests::run_data("sine 1 3", &fmscope_tests::run(&table, "sine 1 3", 2.0)),
    ];
    let model = fmscope_tests::model("displacement_pressure", &["orifice_nonlinearity"]);
    let opts = ValidateOptions::default();
    let report = check_model(&model, &runs, &[], &opts).unwrap();
    // The load's speeds are labelled alike in every run of the set.
    let speed = axis_speed_deg_s(&model, &runs);
    let mut compared = 0;
    let mut speeds_differ = false;
    for sub in [
        Subsystem::Compensator,
        Subsystem::Valve,
        Subsystem::Load,
        Subsystem::Loop,
    ] {
        let pooled = report
            .subsystems
            .iter()
            .find(|s| s.name == sub.name())
            .unwrap();
        for run in &runs {
            let alone = check_run(&model, sub, run, &opts).unwrap();
            for ((p, v), (_, v_alone)) in check_run_at_speed(&model, sub, run, speed, &opts)
                .unwrap()
                .into_iter()
                .zip(alone)
            {
                let v = v.unwrap();
                // Alone, a run's speeds are its own: the 1 Hz 3° sine's
                // high speed (above half its 19 deg/s) is not the 10° step's.
                speeds_differ |= v_alone.unwrap().worst_regimes != v.worst_regimes;
                let rc = pooled
                    .runs
                    .iter()
                    .find(|r| r.run == run.name && r.signal == p.signal)
                    .unwrap();
                assert_eq!(rc.validation, v, "{} {} {}", sub.name(), run.name, p.signal);
                // The validated residual is measured − predicted of the traces.
                let n = p.measured.len() as f64;
                let rms = (p
                    .measured
                    .iter()
                    .zip(&p.predicted)
                    .map(|(y, yh)| (y - yh).powi(2))
                    .sum::<f64>()
                    / n)
                    .sqrt();
                assert!(
                    (rms - v.rms).abs() <= 1e-12 * rms.max(1e-300),
                    "{rms} vs {}",
                    v.rms
                );
                compared += 1;
            }
        }
    }
    // compensator: dp_demand and drive; valve dp; load rate; loop pos and dp.
    assert_eq!(compared, 2 * 6);
    assert!(speeds_differ, "the sine alone has a speed scale of its own");
}

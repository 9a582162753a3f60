//! `model_check::check_run`, the per-run part of `check_model` that the
//! viewer draws from: the same validations, and traces whose residual is
//! the one validated.

use fmscope_analysis::fit::Subsystem;
use fmscope_analysis::model_check::{check_model, check_run};
use fmscope_analysis::validate::ValidateOptions;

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
    let mut compared = 0;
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
            for (p, v) in check_run(&model, sub, run, &opts).unwrap() {
                let v = v.unwrap();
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
}

//! The whole loop's held-out error beyond the noise on the independent
//! generator's nominal axis, the dither on and off, with fmscope's model
//! holding the generator's true numbers (nothing fitted): the floor the
//! loop is held to in a diagnosis's verdict. Per run and output, the lag
//! (in samples) at which the model's replay best matches the log, and the
//! gain there.
//!
//! `cargo run --release -p fmscope-tests --example loop_probe`

use fmscope_analysis::checking::diagnose::held_out_error;
use fmscope_analysis::checking::fit::{Subsystem, predict};
use fmscope_indep::Axis;
use fmscope_plant::DIAGNOSIS_HELD_SET;
use fmscope_tests::indep::{IndepCase, indep_logs, indep_model};

fn main() {
    for dither in [true, false] {
        let mut axis = Axis::nominal();
        if !dither {
            axis.dither_amp_v = 0.0;
        }
        let case = IndepCase {
            expected: None,
            form: "nothing",
            label: "nominal".into(),
            axis: axis.clone(),
            effects: Vec::new(),
            seed: 7,
        };
        let held = indep_logs(&case, &DIAGNOSIS_HELD_SET);
        let m = indep_model(&axis, case.seed);
        for sub in [
            Subsystem::Compensator,
            Subsystem::Valve,
            Subsystem::Load,
            Subsystem::Loop,
        ] {
            let e = held_out_error(&m, sub, &held);
            println!(
                "dither {}: {:<12} {:?}",
                if dither { "on " } else { "off" },
                sub.name(),
                e
            );
        }
        for run in &held {
            let e = held_out_error(&m, Subsystem::Loop, std::slice::from_ref(run));
            println!("    loop on {:<20} {:?}", run.name, e);
            for p in predict(&m, Subsystem::Loop, run).expect("replayable") {
                let (lag, gain, nrmse) = lag_and_gain(&p.measured, &p.predicted);
                println!(
                    "      {}: best lag {lag} samples, gain {gain:.4} there, NRMSE at lag 0 {nrmse:.4}; first samples log {:?} model {:?}",
                    p.signal,
                    &p.measured[..3],
                    &p.predicted[..3]
                );
            }
        }
    }
}

/// The loop's prediction against the log on one run: the best lag (in
/// samples, prediction behind the log when positive) and the gain at it.
fn lag_and_gain(measured: &[f64], predicted: &[f64]) -> (i64, f64, f64) {
    let n = measured.len();
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (mm, mp) = (mean(measured), mean(predicted));
    let mut best = (0i64, f64::MIN);
    for lag in -40i64..=40 {
        let mut s = 0.0;
        for i in 40..n - 40 {
            let j = (i as i64 + lag) as usize;
            s += (measured[i] - mm) * (predicted[j] - mp);
        }
        if s > best.1 {
            best = (lag, s);
        }
    }
    let lag = best.0;
    let (mut num, mut den, mut e2, mut y2) = (0.0, 0.0, 0.0, 0.0);
    for i in 40..n - 40 {
        let j = (i as i64 + lag) as usize;
        num += (measured[i] - mm) * (predicted[j] - mp);
        den += (predicted[j] - mp).powi(2);
        e2 += (measured[i] - predicted[i]).powi(2);
        y2 += (measured[i] - mm).powi(2);
    }
    (lag, num / den, (e2 / y2).sqrt())
}

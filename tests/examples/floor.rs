use fmscope_analysis::diagnose::noise_variance;
use fmscope_analysis::fit::{Subsystem, predict};
use fmscope_tests::*;
fn main() {
    let mut truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let args: Vec<String> = std::env::args().skip(1).collect();
    for kv in &args {
        let (k, v) = kv.split_once('=').unwrap();
        truth =
            fmscope_plant::Model::from_toml_with(&truth.to_toml(), &[(k.into(), v.into())], &[])
                .unwrap();
    }
    for (t, d) in fmscope_plant::DIAGNOSIS_HELD_SET
        .iter()
        .chain(fmscope_plant::DIAGNOSIS_FIT_SET.iter())
    {
        let rd = run_data(t, &run(&truth, t, *d));
        for sub in [Subsystem::Valve, Subsystem::Load] {
            let p = &predict(&truth, sub, &rd).unwrap()[0];
            let n = p.measured.len() as f64;
            let mean = p.measured.iter().sum::<f64>() / n;
            let var = p.measured.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / n;
            let mse = p
                .measured
                .iter()
                .zip(&p.predicted)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                / n;
            let nv = noise_variance(&p.measured);
            println!(
                "{t:<22} {:<6} sd {:.3} rmse {:.4} noise sd {:.4} err-beyond-noise {:.4}",
                sub.name(),
                var.sqrt(),
                mse.sqrt(),
                nv.sqrt(),
                ((mse - nv).max(0.0) / var).sqrt()
            );
        }
    }
}

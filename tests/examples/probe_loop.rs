use fmscope_analysis::fit::{Subsystem, predict};
use fmscope_tests::*;
fn main() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    for t in ["step 20", "sine 1 3", "multisine 1 60 1.5 4"] {
        let tr = run(&truth, t, 1.5);
        let rd = run_data(t, &tr);
        let p = &predict(&truth, Subsystem::Loop, &rd).unwrap()[0];
        let n = p.measured.len();
        let mut worst = (0, 0.0);
        for i in 0..n {
            let d = (p.measured[i] - p.predicted[i]).abs();
            if d > worst.1 {
                worst = (i, d);
            }
        }
        println!("{t}: worst |e| {:.4} at t {:.4}", worst.1, rd.t[worst.0]);
        for i in (0..n).step_by(n / 10) {
            println!(
                "  t {:.3} meas {:.4} pred {:.4} demand {:.4}",
                rd.t[i],
                p.measured[i],
                p.predicted[i],
                rd.get("demand_pos").unwrap()[i]
            );
        }
    }
}

use fmscope_analysis::fit::{Subsystem, predict};
use fmscope_tests::*;
fn main() {
    for effs in [
        vec!["orifice_nonlinearity"],
        vec!["orifice_nonlinearity", "valve_stiction"],
    ] {
        let truth = model("pressure_rate", &effs);
        let tr = run(&truth, "inner-stiction 2 0.3", 3.0);
        let rd = run_data("x", &tr);
        let p = &predict(&truth, Subsystem::Load, &rd).unwrap()[0];
        let n = p.measured.len();
        for i in (0..n).step_by(n / 12) {
            println!(
                "{:?} t {:.3} pos {:.4} rate meas {:.4} pred {:.4} dp {:.2}",
                effs.len(),
                rd.t[i],
                rd.get("pos").unwrap()[i],
                p.measured[i],
                p.predicted[i],
                rd.get("dp").unwrap()[i]
            );
        }
    }
}

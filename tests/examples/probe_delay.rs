use fmscope_analysis::diagnose::*;
use fmscope_analysis::fit::Subsystem;
use fmscope_analysis::model_check::check_model;
use fmscope_tests::*;
fn main() {
    let e = std::env::args().nth(1).unwrap();
    let truth = model("pressure_rate", &["orifice_nonlinearity", &e]);
    let (m, fit, held) = hidden_effect_case(&truth, Some(&e));
    let (with, _) = add_and_fit(&m, &e, &fit, &Default::default()).unwrap();
    for (name, mm) in [("truth", &truth), ("baseline", &m), ("refit", &with)] {
        let mut mm = mm.clone();
        mm.fit.fitted_on.clear();
        let c = check_model(&mm, &held, &[Subsystem::Loop], &Default::default()).unwrap();
        for r in &c.subsystems[0].runs {
            println!("{name} {} {}: {:?}", r.run, r.signal, r.validation.fit_pct);
        }
        for f in [
            "valve.rated_flow_lpm",
            "actuator.bulk_modulus_pa",
            "load.inertia_kg_m2",
            "load.viscous_n_m_s_per_rad",
        ] {
            print!("{f}={:.4e} ", mm.param(f).unwrap());
        }
        println!();
    }
}

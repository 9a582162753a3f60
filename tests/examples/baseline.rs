use fmscope_analysis::fit::Subsystem;
use fmscope_analysis::model_check::check_model;
use fmscope_tests::*;
fn main() {
    let e = std::env::args().nth(1).unwrap();
    let truth = if e == "none" {
        model("pressure_rate", &["orifice_nonlinearity"])
    } else {
        model("pressure_rate", &["orifice_nonlinearity", &e])
    };
    let (m, fit_runs, held) = hidden_effect_case(&truth, (e != "none").then_some(e.as_str()));
    for f in &m.fit.free {
        println!(
            "{} = {} (truth {})",
            f.path,
            m.param(&f.path).unwrap(),
            truth.param(&f.path).unwrap()
        );
    }
    let mut m2 = m.clone();
    m2.fit.fitted_on.clear();
    for (label, runs) in [("fit", &fit_runs), ("held", &held)] {
        let c = check_model(
            &m2,
            runs,
            &[Subsystem::Valve, Subsystem::Load],
            &Default::default(),
        )
        .unwrap();
        for s in &c.subsystems {
            for r in &s.runs {
                println!(
                    "{label} {} {} {}: fit {:?}",
                    s.name, r.run, r.signal, r.validation.fit_pct
                );
            }
        }
        let c = check_model(
            &truth,
            runs,
            &[Subsystem::Valve, Subsystem::Load, Subsystem::Loop],
            &Default::default(),
        )
        .unwrap();
        for s in &c.subsystems {
            for r in &s.runs {
                println!(
                    "{label} TRUTH {} {} {}: fit {:?}",
                    s.name, r.run, r.signal, r.validation.fit_pct
                );
            }
        }
        let c = check_model(
            &truth,
            runs,
            &[Subsystem::Valve, Subsystem::Load, Subsystem::Loop],
            &Default::default(),
        )
        .unwrap();
        for s in &c.subsystems {
            println!("{label} TRUTH {} fit {:?}", s.name, s.fit_pct);
        }
    }
}

//! Probe: the short-horizon, spool-restarted valve cost around a hidden
//! stiction, from the truth's other parameters and from the baseline fit's.
use fmscope_analysis::checking::fit::{
    Shooting, SpoolRestart, Subsystem, add_effect_for_fit, subsystem_cost_restarted,
};
use fmscope_plant::Model;
use fmscope_tests::*;

fn main() {
    let (fs, fd) = (0.02, 0.012);
    let truth = model("pressure_rate", &["orifice_nonlinearity", "valve_stiction"])
        .with_params(&[
            ("effects.valve_stiction.static_frac", fs),
            ("effects.valve_stiction.coulomb_frac", fd),
        ])
        .unwrap();
    let (m, fit_runs, _held) = hidden_effect_case(&truth, Some("valve_stiction"));
    let base = add_effect_for_fit(&m, "valve_stiction").unwrap();
    for p in ["valve.rated_flow_lpm", "actuator.bulk_modulus_pa"] {
        println!(
            "baseline {p} {:.4e} truth {:.4e}",
            m.param(p).unwrap(),
            truth.param(p).unwrap()
        );
    }
    let h: f64 = std::env::var("H")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.0025);
    // The cost of `m` with `set` on the fitting runs, restarted every `h`
    // with the spool.
    let cost = |m: &Model, set: &[(&str, f64)]| -> f64 {
        let shooting = Shooting {
            horizon_s: h,
            spool: SpoolRestart::AtRestarts,
        };
        subsystem_cost_restarted(
            &m.with_params(set).unwrap(),
            Subsystem::Valve,
            &fit_runs,
            shooting,
        )
        .unwrap()
    };
    for b in [3e8, 6e8, 9e8, 1.1e9, 1.2e9, 1.3e9, 1.6e9] {
        for q in [36.0, 38.0, 40.0, 42.0] {
            let set = [
                ("effects.valve_stiction.static_frac", fs),
                ("effects.valve_stiction.coulomb_frac", fd),
                ("actuator.bulk_modulus_pa", b),
                ("valve.rated_flow_lpm", q),
            ];
            let (ct, cb) = (cost(&truth, &set), cost(&base, &set));
            println!("beta {b:.2e} q {q}: truth-others {ct:.4e}  baseline-others {cb:.4e}");
        }
    }
    for ratio in [0.4, 0.6, 0.8] {
        for k in [-40, -20, -10, -5, -2, 0, 2, 5, 10, 20, 40] {
            let l = fs * (1.0 + 0.01 * k as f64);
            let set = [
                ("effects.valve_stiction.static_frac", l),
                ("effects.valve_stiction.coulomb_frac", l * ratio),
            ];
            let (ct, cb) = (cost(&truth, &set), cost(&base, &set));
            println!(
                "ratio {ratio} static {l:.5}: truth-others {ct:.4e}  baseline-others {cb:.4e}"
            );
        }
    }
}

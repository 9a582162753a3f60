//! Probe: how well each valve measure tells the table's own model from the
//! baseline that lacks its effect, for every valve-side hidden effect.
//! Prints, per case and measure, the held-out cost of the baseline, of
//! the table's model, and of the table's model with its stick-slip levels
//! 1 % and 3 % off (a fit's accuracy).
use fmscope_analysis::checking::fit::{Shooting, Subsystem, subsystem_cost_restarted};
use fmscope_tests::*;

fn main() {
    let measures = [
        ("50 ms", Shooting::STANDARD),
        (
            "50 ms+spool",
            Shooting {
                horizon_s: 0.05,
                spool: fmscope_analysis::checking::fit::SpoolRestart::AtRestarts,
            },
        ),
        (
            "10 ms+spool",
            Shooting {
                horizon_s: 0.01,
                spool: fmscope_analysis::checking::fit::SpoolRestart::AtRestarts,
            },
        ),
        ("2.5 ms+spool", Shooting::STICK_SLIP),
    ];
    for effect in [
        "valve_stiction",
        "internal_leakage",
        "valve_null_bias",
        "transport_delay",
        "pressure_sensor_lag",
    ] {
        for c in hidden_cases(Some(effect)) {
            let (m, _fit, held) = hidden_effect_case(&c.truth, c.hidden);
            print!("{effect:<20} {:<40}", c.label);
            for (name, s) in measures {
                let b = subsystem_cost_restarted(&m, Subsystem::Valve, &held, s).unwrap();
                let t = subsystem_cost_restarted(&c.truth, Subsystem::Valve, &held, s).unwrap();
                print!(" | {name}: base/truth {:.1}", b / t);
                if effect == "valve_stiction" {
                    for k in [0.99, 0.97] {
                        let p = "effects.valve_stiction.static_frac";
                        let off = c
                            .truth
                            .with_params(&[(p, c.truth.param(p).unwrap() * k)])
                            .unwrap();
                        let o = subsystem_cost_restarted(&off, Subsystem::Valve, &held, s).unwrap();
                        print!(" off{k}/truth {:.1}", o / t);
                    }
                }
            }
            println!();
        }
    }
}

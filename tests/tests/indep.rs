//! The independent generator (`fmscope-indep`, `val_indep_*`): a second
//! simulator written without fmscope's plant code. With nothing hidden,
//! fmscope's model holding the generator's true numbers must describe its
//! logs subsystem by subsystem as well as it describes fmscope's own plant
//! (the two simulators agree, which checks both); its integrator converges;
//! its noise is coloured and quantised; and every hidden effect shows in the
//! subsystem where it acts.
//!
//! The diagnosis on it: `cargo run --release -p fmscope-tests --example
//! confusion_indep`.

use fmscope_analysis::checking::diagnose::effect_subsystem;
use fmscope_analysis::checking::fit::RunData;
use fmscope_analysis::checking::model_check::{ModelCheck, check_model};
use fmscope_indep::{Axis, Effect, RunOptions, simulate};
use fmscope_plant::{DIAGNOSIS_FIT_SET, DIAGNOSIS_HELD_SET, Model};
use fmscope_tests::indep::*;
use fmscope_tests::{run, run_data};

const TESTS: [(&str, f64); 7] = [
    DIAGNOSIS_FIT_SET[0],
    DIAGNOSIS_FIT_SET[1],
    DIAGNOSIS_FIT_SET[2],
    DIAGNOSIS_FIT_SET[3],
    DIAGNOSIS_HELD_SET[0],
    DIAGNOSIS_HELD_SET[1],
    DIAGNOSIS_HELD_SET[2],
];

fn case_of(axis: Axis, effects: Vec<Effect>, seed: u64) -> IndepCase {
    IndepCase {
        expected: None,
        form: "nothing",
        label: format!("seed {seed}"),
        axis,
        effects,
        seed,
    }
}

fn check(m: &Model, runs: &[RunData]) -> ModelCheck {
    check_model(m, runs, &[], &Default::default()).expect("check runs")
}

/// (fit %, residual RMS) of one subsystem.
fn sub(c: &ModelCheck, name: &str) -> (f64, f64) {
    let s = c
        .subsystems
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("subsystem {name}"));
    (s.fit_pct.get().expect("a fit"), s.rms)
}

fn quiet(mut a: Axis) -> Axis {
    a.sensors.pos_noise_deg = 0.0;
    a.sensors.dp_noise_pa = 0.0;
    a.sensors.pos_quantum_deg = 0.0;
    a.sensors.dp_quantum_pa = 0.0;
    a
}

/// The generator's nominal axis, validated by the fmscope model with its
/// true numbers, beside fmscope's own plant running that same model
/// (the peer), on the diagnosis test set (20 s).
///
/// The compensator fits both alike (the same control law); the valve's
/// residual sits at the 0.25 bar transducer noise in both; the load's is
/// larger on the generator's logs (its coloured encoder noise puts more
/// noise into the zero-phase rate the load is compared on). Noise-free,
/// the two simulators' valves and loads agree closely, the remainder the
/// same for both (the fit's own zero-phase rate and multiple-shooting
/// restarts). The loop, replayed from the logged command, matches as
/// closely as the load. The figures (seed 5): docs/measurements.md.
#[test]
fn val_indep_nominal_model_matches_each_subsystem() {
    for noisy in [true, false] {
        let axis = if noisy {
            Axis::nominal()
        } else {
            quiet(Axis::nominal())
        };
        let m = indep_model(&axis, 5);
        let runs = indep_logs(&case_of(axis, vec![], 5), &TESTS);
        let peer: Vec<RunData> = TESTS
            .iter()
            .map(|(t, d)| run_data(t, &run(&m, t, *d)))
            .collect();
        let (ours, theirs) = (check(&m, &runs), check(&m, &peer));
        for name in ["compensator", "valve", "load", "loop"] {
            let (f, r) = sub(&ours, name);
            let (fp, rp) = sub(&theirs, name);
            eprintln!(
                "{} {name}: generator {f:.2} % (RMS {r:.4}), fmscope plant {fp:.2} % (RMS {rp:.4})",
                if noisy { "noisy" } else { "noise-free" }
            );
        }
        // The compensator is the same law on the logged inputs: exact but
        // for rounding.
        assert!(sub(&ours, "compensator").0 > 99.99);
        let (valve, valve_rms) = sub(&ours, "valve");
        let (load, load_rms) = sub(&ours, "load");
        let (valve_p, valve_rms_p) = sub(&theirs, "valve");
        let (load_p, load_rms_p) = sub(&theirs, "load");
        // The loop is replayed from the logged command, so the two
        // limiters' different designs do not enter it: the same bars as
        // the load's, on the same noise.
        let (lp, lp_p) = (sub(&ours, "loop").0, sub(&theirs, "loop").0);
        if noisy {
            assert!((lp - lp_p).abs() < 3.0, "loop {lp} vs {lp_p}");
        } else {
            assert!(lp > 99.5 && (lp - lp_p).abs() < 0.5, "loop {lp} vs {lp_p}");
        }
        if noisy {
            // Noise-limited: within 3 %-points of the peer's own fit, and
            // the valve's residual within 10 % of the transducer's 0.25 bar
            // noise plus the peer's own model error.
            assert!((valve - valve_p).abs() < 3.0, "{valve} vs {valve_p}");
            assert!((load - load_p).abs() < 3.0, "{load} vs {load_p}");
            assert!(
                valve_rms < 1.1 * valve_rms_p,
                "{valve_rms} vs {valve_rms_p}"
            );
        } else {
            // Without noise the fits expose the simulators' difference:
            // within 0.5 %-points and 1.25× the peer's RMS.
            assert!(
                valve > 98.5 && (valve - valve_p).abs() < 0.5,
                "{valve} vs {valve_p}"
            );
            assert!(
                load > 99.5 && (load - load_p).abs() < 0.5,
                "{load} vs {load_p}"
            );
            assert!(
                valve_rms < 1.25 * valve_rms_p,
                "{valve_rms} vs {valve_rms_p}"
            );
            assert!(load_rms < 1.25 * load_rms_p, "{load_rms} vs {load_rms_p}");
        }
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Halving the integrator's tolerance moves the true displacement and load
/// pressure by far less than the sensor noise (1.2e-5°, 0.25 bar), on a
/// large step and a chirp, for the nominal axis and with each continuous
/// effect on; against a reference at 1e-11, the error falls with the
/// tolerance. The sensors' quantisers are off here (the noise stays: the
/// same stream at every tolerance): a quantiser is a discontinuous map, so
/// in closed loop an integration error far below a quantum can flip one
/// reading and move the run by up to a quantum (2.1e-5°), whatever the
/// tolerance (with them on, the error at 1e-7 and at 5e-8 was the same:
/// docs/measurements.md).
#[test]
fn val_indep_integrator_converges() {
    let effects: Vec<Vec<Effect>> = vec![
        vec![],
        vec![Effect::LuGreFriction {
            coulomb_n_m: 45.0,
            static_n_m: 60.0,
            stribeck_rad_s: 0.05,
            sigma0_n_m_per_rad: 5e4,
            sigma1_n_m_s_per_rad: 250.0,
            viscous_n_m_s_per_rad: 6.0,
        }],
        vec![Effect::TanhFriction {
            coulomb_n_m: 45.0,
            static_n_m: 60.0,
            stribeck_rad_s: 0.05,
            tanh_rad_s: 1e-3,
            viscous_n_m_s_per_rad: 6.0,
        }],
        vec![
            Effect::PadeDelay { delay_s: 0.6e-3 },
            Effect::SensorLag2 {
                natural_freq_hz: 500.0,
                damping_ratio: 0.7,
            },
            Effect::TwoInertia {
                table_inertia_frac: 0.5,
                spring_n_m_per_rad: 6e5,
                damper_n_m_s_per_rad: 30.0,
                table_viscous_frac: 0.3,
            },
            Effect::MixedLeakage {
                laminar_m3_per_s_pa: 6e-12,
                turbulent_m3_per_s_sqrt_pa: 1.3e-8,
                transition_pa: 1e5,
            },
            Effect::PortOffset { offset_frac: 0.01 },
        ],
    ];
    let mut a = Axis::nominal();
    a.sensors.pos_quantum_deg = 0.0;
    a.sensors.dp_quantum_pa = 0.0;
    for eff in &effects {
        for (test, d) in [("step 20", 0.6), ("chirp 1 80 1 5", 2.0)] {
            let at = |rtol: f64| {
                simulate(
                    &a,
                    eff,
                    test,
                    &RunOptions {
                        duration_s: d,
                        seed: 3,
                        rtol,
                    },
                )
                .expect("run")
            };
            let (r0, r1, r2, rref) = (at(1e-7), at(5e-8), at(1e-9), at(1e-11));
            let dpos = max_diff(&r0.internals["true_pos"], &r1.internals["true_pos"]);
            let ddp = max_diff(&r0.internals["true_dp"], &r1.internals["true_dp"]);
            let epos = max_diff(&r0.internals["true_pos"], &rref.internals["true_pos"]);
            let edp = max_diff(&r0.internals["true_dp"], &rref.internals["true_dp"]);
            let epos2 = max_diff(&r2.internals["true_pos"], &rref.internals["true_pos"]);
            let edp2 = max_diff(&r2.internals["true_dp"], &rref.internals["true_dp"]);
            let forms: Vec<_> = eff.iter().map(|e| e.form()).collect();
            eprintln!(
                "{forms:?} {test}: halving rtol moves pos {dpos:.2e}°, dp {ddp:.2e} bar; error at 1e-7: pos {epos:.2e}°, dp {edp:.2e} bar; at 1e-9: pos {epos2:.2e}°, dp {edp2:.2e} bar; {} steps, {} rejected, {} events",
                r0.stats.accepted, r0.stats.rejected, r0.stats.events
            );
            // A tenth of the noise at most, by a wide margin.
            assert!(dpos < 1.2e-6, "{forms:?} {test}: {dpos}");
            assert!(ddp < 0.025, "{forms:?} {test}: {ddp}");
            assert!(
                epos < 1.2e-6 && edp < 0.025,
                "{forms:?} {test}: {epos} {edp}"
            );
            // And it converges: 100× tighter, at least 3× closer.
            assert!(
                epos2 < epos / 3.0 && edp2 < edp / 3.0,
                "{forms:?} {test}: {epos2} {edp2}"
            );
        }
    }
}

fn lag1(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    let v: f64 = x.iter().map(|a| (a - m).powi(2)).sum();
    x.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / v
}

/// The sensors' noise is coloured and quantised: the measured minus the
/// true signal correlates with its neighbour as the AR(1) law says (for
/// the displacement, diluted by the quantisation's own, nearly white, error
/// of variance q²/12), and every reading sits on its quantisation grid.
/// Each run of a case draws its own noise; the same run draws the same.
#[test]
fn inv_indep_noise_is_coloured_and_quantised() {
    let a = Axis::nominal();
    let opts = RunOptions {
        duration_s: 5.0,
        seed: 9,
        ..Default::default()
    };
    let r = simulate(&a, &[], "sine 1 5", &opts).expect("run");
    let s = &a.sensors;
    let e_pos: Vec<f64> = r.signals["pos"]
        .iter()
        .zip(&r.internals["true_pos"])
        .map(|(m, t)| m - t)
        .collect();
    let e_dp: Vec<f64> = r.signals["dp"]
        .iter()
        .zip(&r.internals["true_dp"])
        .map(|(m, t)| m - t)
        .collect();
    let q2 = s.pos_quantum_deg.powi(2) / 12.0;
    let expect_pos = s.pos_noise_lag1 * s.pos_noise_deg.powi(2) / (s.pos_noise_deg.powi(2) + q2);
    let (c_pos, c_dp) = (lag1(&e_pos), lag1(&e_dp));
    eprintln!(
        "lag-1 autocorrelation: pos noise {c_pos:.3} (expected {expect_pos:.3}), dp noise {c_dp:.3} (expected {:.3})",
        s.dp_noise_lag1
    );
    // 20 000 samples: the estimates' standard errors are below 0.01; 0.04.
    assert!((c_pos - expect_pos).abs() < 0.04, "{c_pos}");
    assert!((c_dp - s.dp_noise_lag1).abs() < 0.04, "{c_dp}");
    // White noise would give 0 ± 0.01: clearly coloured.
    assert!(c_pos > 0.3 && c_dp > 0.3);
    let on_grid = |x: &[f64], q: f64| x.iter().all(|v| ((v / q) - (v / q).round()).abs() < 1e-6);
    assert!(on_grid(&r.signals["pos"], s.pos_quantum_deg));
    assert!(on_grid(&r.signals["dp"], s.dp_quantum_pa / 1e5));
    // fmscope's white-noise estimate from second differences reads the
    // coloured noise low (it assumes a flat spectrum): printed for the
    // diagnosis' noise floors.
    let sd = fmscope_analysis::checking::diagnose::noise_variance(&r.signals["dp"]).sqrt();
    eprintln!(
        "dp noise σ {:.3} bar, fmscope's second-difference estimate {sd:.3} bar",
        s.dp_noise_pa / 1e5
    );
    let again = simulate(&a, &[], "sine 1 5", &opts).expect("run");
    assert_eq!(again.signals, r.signals);
    let other = simulate(&a, &[], "sine 1 3", &opts).expect("run");
    assert_ne!(other.signals["dp"][..100], r.signals["dp"][..100]);
}

/// Every hidden effect of the suite shows in the subsystem fmscope assigns
/// it to: validated by the model the engineer starts from (the true
/// numbers, the effect absent), that subsystem's residual RMS is at least
/// 3× the control's (the weakest: the 160 Hz resonance and the 0.3 ms
/// transducer lag; docs/measurements.md), while the compensator stays
/// exact. The stiction maps hold the spool command still for part of the
/// run (the clean valve's command never stands still: the dither moves it).
#[test]
fn val_indep_each_effect_shows_in_its_subsystem() {
    let cases = indep_cases();
    let control = cases
        .iter()
        .find(|c| c.expected.is_none())
        .expect("a control");
    let c0 = check(&indep_structure(control), &indep_logs(control, &TESTS));
    for c in cases.iter().filter(|c| c.expected.is_some()) {
        let effect = c.expected.expect("an effect");
        let name = effect_subsystem(effect).expect("catalogue effect").name();
        let runs = indep_logs(c, &TESTS);
        let chk = check(&indep_structure(c), &runs);
        let (_, rms) = sub(&chk, name);
        let (_, rms0) = sub(&c0, name);
        eprintln!(
            "{} [{}]: {name} RMS {rms:.3} against {rms0:.3} with nothing hidden ({:.1}×)",
            c.row(),
            c.label,
            rms / rms0
        );
        assert!(rms > 3.0 * rms0, "{}: {rms} vs {rms0}", c.row());
        assert!(sub(&chk, "compensator").0 > 99.99, "{}", c.row());
    }
    // The stiction maps: the spool command stands still between samples.
    let still = |c: &IndepCase| {
        let r = simulate(
            &c.axis,
            &c.effects,
            "sine 1 3",
            &RunOptions {
                duration_s: 3.0,
                seed: c.seed,
                ..Default::default()
            },
        )
        .expect("run");
        let u = &r.internals["spool_cmd"];
        u.windows(2).filter(|w| w[1] == w[0]).count() as f64 / (u.len() - 1) as f64
    };
    assert!(still(control) < 0.01);
    // (The LuGre spool stiction is a force on the spool, not a map of its
    // command, which it leaves moving.)
    for c in cases
        .iter()
        .filter(|c| matches!(c.form, "choudhury_stiction" | "kano_stiction"))
    {
        let f = still(c);
        eprintln!(
            "{} [{}]: spool command stuck {:.0} % of the samples",
            c.row(),
            c.label,
            100.0 * f
        );
        assert!(f > 0.2, "{}: {f}", c.label);
    }
}

/// The generator refuses bad input with the field and what was expected.
#[test]
fn bad_indep_input_is_refused_by_name() {
    let mut a = Axis::nominal();
    a.bulk_modulus_pa = -1.0;
    let e = simulate(&a, &[], "step 1", &RunOptions::default()).unwrap_err();
    assert!(e.to_string().contains("bulk_modulus_pa"), "{e}");
    let e = simulate(&Axis::nominal(), &[], "ramp 3", &RunOptions::default()).unwrap_err();
    assert!(e.to_string().contains("ramp"), "{e}");
    let e = simulate(
        &Axis::nominal(),
        &[
            Effect::KanoStiction {
                s_frac: 0.02,
                j_frac: 0.01,
            },
            Effect::ChoudhuryStiction {
                s_frac: 0.02,
                j_frac: 0.01,
            },
        ],
        "step 1",
        &RunOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("two effects of one kind"), "{e}");
    let e = simulate(
        &Axis::nominal(),
        &[Effect::KanoStiction {
            s_frac: 0.02,
            j_frac: 0.05,
        }],
        "step 1",
        &RunOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("j_frac"), "{e}");
}

/// The refit's flow gain and bulk modulus within 5 % of the generator's.
fn assert_valve_within_5_pct(case: &IndepCase, top: &fmscope_analysis::checking::diagnose::Ranked) {
    let fitted = top.model.as_ref().expect("the fitted model");
    let nominal = indep_model(&case.axis, case.seed);
    for path in ["valve.rated_flow_lpm", "actuator.bulk_modulus_pa"] {
        let (got, want) = (fitted.param(path).unwrap(), nominal.param(path).unwrap());
        eprintln!("{path}: {got:.4e} (generator {want:.4e})");
        assert!(
            (got / want - 1.0).abs() < 0.05,
            "{path}: {got} against {want}"
        );
    }
}

/// Checks that a diagnosis found `valve_stiction` in `form`, counting, and
/// that its refit came down to the generator's own model: the held-out
/// valve error within 1.5× of what that model (the nominal axis with the
/// generator's S and J in fmscope's form, [`indep_own_model`]) reaches on
/// the same runs, and the flow gain and bulk modulus within 5 % of the
/// generator's (the two bars).
fn assert_stiction_fitted_to_its_own_model(
    case: &IndepCase,
    d: &fmscope_analysis::checking::diagnose::Diagnosis,
    held: &[RunData],
    form: &str,
) {
    use fmscope_analysis::checking::diagnose::{Verdict, held_out_error};
    use fmscope_analysis::checking::fit::Subsystem;
    assert_eq!(d.verdict, Verdict::MissingEffect, "{}", d.reason);
    let top = &d.ranking[0];
    assert_eq!(top.effect, "valve_stiction", "{}", d.reason);
    assert!(top.significant, "{}", d.reason);
    assert_eq!(top.form, Some(form), "{}", d.reason);
    let own = indep_own_model(case).expect("a stiction case");
    let floor = held_out_error(&own, Subsystem::Valve, held).expect("scored");
    eprintln!(
        "{}: error after {:.4}, the generator's own model {floor:.4}",
        case.label, top.error_after
    );
    assert!(
        top.error_after <= 1.5 * floor,
        "error after {} against the own model's {floor}",
        top.error_after
    );
    assert_valve_within_5_pct(case, top);
}

/// Acceptance on data fmscope did not write: Kano's
/// deadband-and-jump stiction (S = 0.045, J = 0.018 of full drive) with the
/// generator's dither on, the valve hunting, is diagnosed `valve_stiction`
/// in the catalogue's `kano` form, ahead of the delay and the lag that read
/// like it, and adding it brings the held-out valve error down to the
/// generator's own model's with the flow gain and bulk modulus within 5 %.
/// Before the catalogue had the input-anchored forms the verdict was right
/// but the error stopped far above the control's; before the two-parameter
/// form it was `undecided` (docs/measurements.md). The `kano` map was
/// written in `plant/` from Kano et al. (2004), apart from the generator's
/// (a matched form, read from the same paper). No longer acceptance-only:
/// with the forms in, this case's error stopped far above its own
/// model's, and the polish's rounds were raised from three to ten for it.
#[test]
fn val_indep_kano_stiction_is_fitted_in_its_form_down_to_its_own_model() {
    let case = indep_cases()
        .into_iter()
        .filter(|c| c.form == "kano_stiction")
        .max_by(|a, b| a.seed.cmp(&b.seed))
        .expect("a Kano case");
    let (m, fit_runs, held) = indep_effect_case_shared(&case);
    let d = fmscope_tests::diagnose_all(&m, &fit_runs, &held);
    fmscope_tests::eprint_top3(&case.label, &d);
    assert_stiction_fitted_to_its_own_model(&case, &d, &held, "kano");
}

/// The pooled regimes of `sub` on the held-out runs of the independent
/// case `seed`, the engineer's baseline (fitted without the effect).
fn indep_regimes(
    seed: u64,
    sub: fmscope_analysis::checking::fit::Subsystem,
) -> (
    IndepCase,
    Vec<fmscope_analysis::checking::model_check::PooledRegime>,
) {
    use fmscope_analysis::checking::validate::ValidateOptions;
    let case = indep_cases()
        .into_iter()
        .find(|c| c.seed == seed)
        .expect("the case");
    let (m, _, held) = indep_effect_case_shared(&case);
    let c = check_model(&m, &held, &[sub], &ValidateOptions::default())
        .expect("the subsystem is checked");
    let regimes = c.subsystems[0].worst_regimes.clone();
    for r in &regimes {
        eprintln!(
            "{} {}: {:<22} excess {:+.3} (energy {:.3}, expected {:.3}, time {:.3})",
            case.form,
            case.label,
            r.regime,
            r.excess_share,
            r.energy_share,
            r.expected_share,
            r.time_share
        );
    }
    (case, regimes)
}

/// Where the valve fails, in its own terms, on data fmscope did not write:
/// the engineer's baseline (no stiction) on the held-out runs of each of
/// the generator's four stictions puts the valve's residual in a
/// stiction's regime (the spool command's reversals, where the map holds
/// the valve, or the null region, its stick band), never in `other`; at
/// S = 0.025 and on the hunting Kano valve (S = 0.045) at the command
/// reversals, 4 %-points beyond what their time explains; on the two
/// controls no regime holds 3 %-points more than its time explains.
///
/// The figures: `cargo run --release -p fmscope-tests --example
/// regime_probe` (docs/measurements.md). Choudhury 0.033 leads in its null
/// region by a thin margin over `other`, so it is not asserted beyond its
/// ranking. The hunting valves were not located while the ±20 ms reversal
/// windows merged across their turns (the hunting Kano command is within
/// 20 ms of a turn nearly all the time, and `other` led on a sliver of the
/// samples); each side of a window is now at most a quarter of the gap to
/// the next turn (`ValidateOptions::reversal_window_gap_frac`), which also
/// shrank the S = 0.025 leads (their windows had covered far more of the
/// time). Before the excess was read against each run's own time
/// (`PooledRegime::expected_share`) `other` led the Choudhury case and even
/// the control.
#[test]
fn val_indep_valve_regimes_locate_the_stictions_and_not_the_controls() {
    use fmscope_analysis::checking::fit::Subsystem;
    use fmscope_analysis::checking::validate::{COMMAND_REVERSAL, NULL_REGION};
    for seed in [103, 104, 105, 106, 121, 122] {
        let (case, regimes) = indep_regimes(seed, Subsystem::Valve);
        let top = &regimes[0];
        if case.expected.is_none() {
            assert!(top.excess_share < 0.03, "{}: {top:?}", case.label);
            continue;
        }
        assert!(
            [COMMAND_REVERSAL, NULL_REGION].contains(&top.regime),
            "{}: {regimes:?}",
            case.label
        );
        if seed != 104 {
            assert_eq!(top.regime, COMMAND_REVERSAL, "{}: {regimes:?}", case.label);
            assert!(top.excess_share > 0.04, "{}: {top:?}", case.label);
        }
    }
}

/// Where the load fails, in its own terms, on data fmscope did not write:
/// the engineer's baseline (no friction: its viscous coefficient and
/// inertia bent to absorb the generator's tanh and LuGre frictions, at
/// two levels each) on the held-out runs puts the load's rate residual at
/// high speed, where the bent viscous term is furthest from the truth
/// (the step's slew at the velocity limit), 9 %-points beyond what its
/// time explains, and never in `other`; on the two controls no regime
/// holds 3 %-points more than its time explains.
///
/// The speeds are the axis's, fractions of its velocity limit
/// (`model_check::axis_speed_deg_s`: 450 deg/s here, which the held-out
/// step reaches). The figures: `cargo run --release -p fmscope-tests
/// --example load_regime_probe` (docs/measurements.md); the high-speed
/// regime is a small share of the samples. Before, the speeds were
/// fractions of each run's own largest |velocity|, and the 1 Hz sine's
/// residual (at 1–10 deg/s, the generator's Stribeck band, but a middling
/// share of that slow run's peak) put `other` first for the tanh friction.
/// The resonances (95 and 160 Hz) are not asserted: their locus is the
/// residual's frequency band, not a speed (high speed leads for one,
/// `other` for the other).
#[test]
fn val_indep_load_regimes_locate_the_frictions_and_not_the_controls() {
    use fmscope_analysis::checking::fit::Subsystem;
    use fmscope_analysis::checking::validate::{HIGH_SPEED, OTHER};
    for seed in [107, 108, 109, 110, 121, 122] {
        let (case, regimes) = indep_regimes(seed, Subsystem::Load);
        let top = &regimes[0];
        if case.expected.is_none() {
            assert!(top.excess_share < 0.03, "{}: {top:?}", case.label);
            continue;
        }
        assert_eq!(case.expected, Some("load_friction"));
        assert_eq!(top.regime, HIGH_SPEED, "{}: {regimes:?}", case.label);
        assert!(top.excess_share > 0.09, "{}: {top:?}", case.label);
        let other = regimes.iter().find(|r| r.regime == OTHER).expect("other");
        assert!(other.excess_share < 0.02, "{}: {other:?}", case.label);
    }
}

/// The independent generator's laminar-plus-turbulent leak at 3e-12
/// m³/(s·Pa) at 50 bar (`Cl·PL + Ct·PL/(PL² + p0²)^¼`, halves at 50 bar,
/// about 3.5× steeper near null than there) is diagnosed `internal_leakage`
/// in the catalogue's power-law form (one exponent, not the generator's
/// sum), ahead of the stiction deadband that took the dither out of the
/// model's spool when the leak could only be laminar (it cut the error
/// more than the laminar leak did, a miss until this form;
/// docs/measurements.md). The power law's transition (1 % of Ps) and start
/// (n = 0.75, the range's midpoint) were set before this case was run. With
/// it, the valve's flow gain and bulk modulus come back within
/// 5 % of the generator's.
#[test]
fn val_indep_mixed_leak_is_internal_leakage_in_the_power_law_form() {
    use fmscope_analysis::checking::diagnose::Verdict;
    let case = indep_cases()
        .into_iter()
        .find(|c| c.seed == 111)
        .expect("the mixed leakage 3e-12 case");
    assert_eq!(case.form, "mixed_leakage");
    let (m, fit_runs, held) = indep_effect_case_shared(&case);
    let d = fmscope_tests::diagnose_all(&m, &fit_runs, &held);
    fmscope_tests::eprint_top3(&case.label, &d);
    assert_eq!(d.verdict, Verdict::MissingEffect, "{}", d.reason);
    let top = d.found().expect("an effect that counts");
    assert_eq!(top.effect, "internal_leakage", "{}", d.reason);
    assert_eq!(top.form, Some("power_law"), "{}", d.reason);
    assert_valve_within_5_pct(&case, top);
}

/// The independent generator's Choudhury stiction at S = 0.033 (above the
/// dither's peak-to-peak travel, 0.03 of full drive): Choudhury's map
/// re-anchors at every reversal of its input, so once the loop settles
/// after the 10° step the dither's reversals hold the valve at one opening
/// for good (its spool command frozen for most of the run while the
/// command climbs far past the band; `cargo run --release -p
/// fmscope-tests --example indep_case_probe -- 104`, docs/measurements.md).
/// The baseline bends to that run (flow gain and bulk modulus to their
/// lower bounds); the catalogue's `choudhury` form holds the valve as the
/// generator does, so with every fitting run `valve_stiction` counts in
/// that form and no run is left out, and its refit comes down to the
/// generator's own model.
/// Before the form, no catalogue stiction could hold a valve through that
/// many times its band, nothing counted with every run, and the diagnosis
/// had to leave `step 10` out (and even then the error stopped far above
/// the floor).
#[test]
fn val_indep_frozen_choudhury_valve_is_fitted_in_its_form_with_every_run() {
    let case = indep_cases()
        .into_iter()
        .find(|c| c.seed == 104)
        .expect("the Choudhury S = 0.033 case");
    assert_eq!(case.form, "choudhury_stiction");
    let (m, fit_runs, held) = indep_effect_case_shared(&case);
    let d = fmscope_tests::diagnose_all(&m, &fit_runs, &held);
    fmscope_tests::eprint_top3(&case.label, &d);
    assert!(d.left_out.is_none(), "{}", d.reason);
    assert!(
        d.fit_runs.iter().any(|r| r == "step 10"),
        "{:?}",
        d.fit_runs
    );
    assert_stiction_fitted_to_its_own_model(&case, &d, &held, "choudhury");
}

/// A valve that seized in one fitting run: the fitting runs of the
/// generator's Kano S = 0.025 case with its `step 10` replaced by the same
/// test on the Choudhury S = 0.033 valve, which freezes for good after the
/// step (the case above). No one valve is both, so with every fitting run
/// the baseline bends to the seized run, which holds more of its cost than
/// every other fitting run together, and no candidate counts: the valve
/// fails beyond the catalogue. The diagnosis then leaves that run out,
/// refits the valve's baseline on the others and diagnoses again:
/// `valve_stiction` counts there, and the verdict says which run it left
/// out and keeps the diagnosis with it in; `--iterate`'s next round keeps
/// the run out and leaves no other out. Nothing was tuned on this case.
#[test]
fn val_indep_run_of_a_seized_valve_is_left_out_and_stiction_found_without_it() {
    use fmscope_analysis::checking::diagnose::Verdict;
    let cases = indep_cases();
    let kano = cases
        .iter()
        .find(|c| c.seed == 105)
        .expect("Kano S = 0.025");
    let frozen = cases
        .iter()
        .find(|c| c.seed == 104)
        .expect("Choudhury S = 0.033");
    assert_eq!(
        (kano.form, frozen.form),
        ("kano_stiction", "choudhury_stiction")
    );
    let mut fit_runs = indep_logs(kano, &DIAGNOSIS_FIT_SET);
    let seized = indep_logs(frozen, &[("step 10", 1.5)]).remove(0);
    let slot = fit_runs
        .iter()
        .position(|r| r.name == "step 10")
        .expect("a step 10 run");
    fit_runs[slot] = seized;
    let held = indep_logs(kano, &DIAGNOSIS_HELD_SET);
    let m = indep_baseline(kano, &fit_runs);
    // Two rounds of `--iterate`: the first is the diagnosis itself.
    let it = fmscope_analysis::checking::diagnose::diagnose_iterate(
        &m,
        &fit_runs,
        &held,
        2,
        &Default::default(),
        &|_| {},
    )
    .expect("iterated diagnosis");
    let d = &it.iterations[0];
    eprintln!("{}", d.reason);
    let left = d.left_out.as_ref().expect("a run left out");
    assert_eq!(
        (left.subsystem, left.run.run.as_str()),
        ("valve", "step 10")
    );
    assert!(left.run.share > 0.5, "{:?}", left.run);
    // With every fitting run: the valve fails and nothing counts.
    let with_it = &left.with_it;
    assert_eq!(
        with_it.verdict,
        Verdict::MissingEffect,
        "{}",
        with_it.reason
    );
    assert!(with_it.ranking.iter().all(|r| !r.significant));
    assert!(
        with_it.unexplained.iter().any(|u| u.subsystem == "valve"
            && u.dominant_run.as_ref().is_some_and(|r| r.run == "step 10"))
    );
    // Without it: stiction, counting, and the verdict says what was done.
    assert!(
        !d.fit_runs.iter().any(|r| r == "step 10"),
        "{:?}",
        d.fit_runs
    );
    assert_eq!(d.verdict, Verdict::MissingEffect, "{}", d.reason);
    assert_eq!(d.ranking[0].effect, "valve_stiction", "{}", d.reason);
    assert!(d.ranking[0].significant, "{}", d.reason);
    assert!(
        d.reason.contains("with fitting run `step 10` left out"),
        "{}",
        d.reason
    );
    eprintln!("iterated: {:?} {}", it.added, it.reason);
    assert_eq!(it.added.first(), Some(&"valve_stiction"));
    let round2 = it.iterations.get(1).expect("a second round");
    assert!(
        !round2.fit_runs.iter().any(|r| r == "step 10"),
        "{:?}",
        round2.fit_runs
    );
    assert!(round2.left_out.is_none(), "{}", round2.reason);
}

/// Acceptance only (nothing in the diagnosis was tuned on it, and it was
/// added after the catalogue took Kano's and Choudhury's maps, so that a
/// stiction in no catalogue form stays in the suite): LuGre friction
/// between spool and sleeve (Fs = 0.013, Fc = 0.0078 of the full-drive
/// force, a smooth Stribeck fall over 0.05 stroke/s, bristles of σ0 = 300
/// per stroke), a force on the spool with pre-sliding creep and no stuck
/// state, is diagnosed `valve_stiction`, counting, and its refit in the
/// catalogue's nearest form leaves the flow gain and bulk modulus within
/// 5 % of the generator's. The catalogue has no model of the
/// bristles, so no own-model floor exists here; the error left (Karnopp
/// form) is somewhat above the two controls' (docs/measurements.md;
/// `confusion_indep lugre_spool_stiction nothing`).
#[test]
fn val_indep_lugre_spool_stiction_is_valve_stiction() {
    use fmscope_analysis::checking::diagnose::Verdict;
    let case = indep_cases()
        .into_iter()
        .find(|c| c.form == "lugre_spool_stiction")
        .expect("a LuGre spool case");
    let (m, fit_runs, held) = indep_effect_case_shared(&case);
    let d = fmscope_tests::diagnose_all(&m, &fit_runs, &held);
    fmscope_tests::eprint_top3(&case.label, &d);
    assert_eq!(d.verdict, Verdict::MissingEffect, "{}", d.reason);
    let top = &d.ranking[0];
    assert_eq!(top.effect, "valve_stiction", "{}", d.reason);
    assert!(top.significant, "{}", d.reason);
    assert_valve_within_5_pct(&case, top);
}

/// A table whose valve is linear (the generator's `FlowLaw::Linear`),
/// diagnosed from the engineer's model with the orifice law on, as every
/// other table has it. The diagnosis tries the law removed: without it,
/// the valve refitted, the held-out valve error falls by far more than a
/// candidate must cut to count, so the verdict is `unsupported_effect`
/// naming the orifice law, not an unrelated effect added to make up for
/// it (before the removal was tried: a false `structural_resonance`).
#[test]
fn val_indep_linear_valve_reads_as_an_unsupported_orifice_law() {
    use fmscope_analysis::checking::diagnose::Verdict;
    use fmscope_indep::FlowLaw;
    let mut axis = Axis::nominal();
    axis.flow_law = FlowLaw::Linear;
    let case = case_of(axis, Vec::new(), 211);
    let fit_runs = indep_logs(&case, &DIAGNOSIS_FIT_SET);
    let held = indep_logs(&case, &DIAGNOSIS_HELD_SET);
    let believed = indep_model(&Axis::nominal(), case.seed);
    assert!(believed.effect("orifice_nonlinearity").is_some());
    let m = indep_baseline_from(&believed, &fit_runs);
    let d = fmscope_tests::diagnose_all(&m, &fit_runs, &held);
    fmscope_tests::eprint_top3(&case.label, &d);
    for q in &d.questioned {
        eprintln!(
            "{}: {} tried removed: {:.4} with, {:.4} without",
            case.label, q.effect, q.error_with, q.error_without
        );
    }
    assert_eq!(d.verdict, Verdict::UnsupportedEffect, "{}", d.reason);
    let q = d.unsupported().expect("the effect found wrong");
    assert_eq!(q.effect, "orifice_nonlinearity", "{}", d.reason);
    assert!(!q.supported && q.removal_counts, "{q:?}");
    // The removal cuts at least the bar for an added effect (20 %), and the
    // valve without the law is within the adequate bar.
    assert!(q.removal_cut_pct() >= 20.0, "{q:?}");
    assert!(q.error_without <= 0.05, "{q:?}");
    assert!(
        d.reason.contains("do not support orifice_nonlinearity"),
        "{}",
        d.reason
    );
}

/// The same diagnosis on the nominal table (orifice law and all): the law
/// is supported (its removal raises the valve's held-out error past the
/// bar), so no effect is questioned out.
#[test]
fn val_indep_orifice_law_of_an_orifice_valve_is_supported() {
    let case = case_of(Axis::nominal(), Vec::new(), 212);
    let fit_runs = indep_logs(&case, &DIAGNOSIS_FIT_SET);
    let held = indep_logs(&case, &DIAGNOSIS_HELD_SET);
    let m = indep_baseline(&case, &fit_runs);
    let d = fmscope_analysis::checking::diagnose::diagnose(
        &m,
        &fit_runs,
        &held,
        &["valve_null_bias"],
        &Default::default(),
        &|_| {},
    )
    .expect("diagnosis runs");
    let q = d
        .questioned
        .iter()
        .find(|q| q.effect == "orifice_nonlinearity")
        .expect("the law questioned");
    assert!(q.judged && q.supported && !q.removal_counts, "{q:?}");
    assert!(d.unsupported().is_none(), "{}", d.reason);
}

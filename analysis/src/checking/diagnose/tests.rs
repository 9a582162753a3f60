//! Unit tests of the diagnosis's own pieces.

use super::*;
use crate::checking::score::{on_common_runs, where_it_helps};

#[test]
fn correlation_length_of_white_noise_is_one_and_of_a_slow_ar1_is_long() {
    // A deterministic pseudo-random sequence (LCG) for white noise.
    let mut s = 12345u64;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let white: Vec<f64> = (0..20000).map(|_| rnd()).collect();
    let tw = correlation_length(&white);
    assert!(tw < 1.2, "white: {tw}");
    // AR(1) with a = 0.9: τ = (1 + a)/(1 − a) = 19.
    let mut x = 0.0;
    let ar: Vec<f64> = (0..200000)
        .map(|_| {
            x = 0.9 * x + rnd();
            x
        })
        .collect();
    let ta = correlation_length(&ar);
    // Truncation at the first negative lag and sampling noise: ±15 %.
    assert!((ta - 19.0).abs() < 0.15 * 19.0, "AR(1): {ta}");
}

fn ranked(effect: &'static str, reduction_pct: f64, significant: bool) -> Ranked {
    Ranked {
        effect,
        subsystem: "valve",
        error_before: 1.0,
        error_after: 1.0 - reduction_pct / 100.0,
        reduction_pct,
        significant,
        evidence: Evidence {
            regime: "other",
            regime_removed_pct: 0.0,
            regime_excess_before: 0.0,
            regime_concentration: 0.0,
            bic_before: 0.0,
            bic_after: -1.0,
            effective_samples: 100.0,
            added_params: 1,
            per_subsystem: Vec::new(),
            warnings: Vec::new(),
        },
        params: Vec::new(),
        form: None,
        model: None,
    }
}

/// Two counting candidates within the margin: `undecided`, naming both;
/// apart by more: the first is the missing effect; none counting:
/// `adequate`, even when a candidate beneath the bar leads.
#[test]
fn verdict_follows_the_margin_and_the_threshold() {
    let o = DiagnoseOptions::default();
    let (v, why) = verdict(
        &[
            ranked("transport_delay", 62.0, true),
            ranked("pressure_sensor_lag", 58.5, true),
        ],
        &[],
        &[],
        &scored(),
        &o,
    );
    assert_eq!(v, Verdict::Undecided);
    assert!(
        why.contains("transport_delay and pressure_sensor_lag"),
        "{why}"
    );
    let (v, _) = verdict(
        &[
            ranked("transport_delay", 62.0, true),
            ranked("pressure_sensor_lag", 56.0, true),
        ],
        &[],
        &[],
        &scored(),
        &o,
    );
    assert_eq!(v, Verdict::MissingEffect);
    // A second candidate that does not count leaves no doubt.
    let (v, _) = verdict(
        &[
            ranked("transport_delay", 62.0, true),
            ranked("pressure_sensor_lag", 61.0, false),
        ],
        &[],
        &[],
        &scored(),
        &o,
    );
    assert_eq!(v, Verdict::MissingEffect);
    let (v, why) = verdict(
        &[ranked("internal_leakage", 12.0, false)],
        &[],
        &[],
        &scored(),
        &o,
    );
    assert_eq!(v, Verdict::Adequate);
    assert!(why.contains("internal_leakage"), "{why}");
    assert_eq!(verdict(&[], &[], &[], &scored(), &o).0, Verdict::Undecided);
    // A failing subsystem that no candidate fixes is never `adequate`.
    let u = Unexplained {
        subsystem: "load",
        error: 0.3,
        best_candidate_error: 0.28,
        regime: "velocity_reversal",
        regime_excess: 0.2,
        dominant_run: None,
    };
    let (v, why) = verdict(
        &[ranked("load_friction", 7.0, false)],
        &[],
        std::slice::from_ref(&u),
        &scored(),
        &o,
    );
    assert_eq!(v, Verdict::MissingEffect);
    assert!(
        why.contains("load subsystem fails")
            && why.contains("not in the catalogue")
            && !why.contains("bent to"),
        "{why}"
    );
    // With a fitting run that outweighs the others, the reason names it.
    let u = Unexplained {
        dominant_run: Some(DominantRun {
            run: "step 10".into(),
            share: 0.97,
            nrmse: 17.0,
            others_max_nrmse: 0.5,
        }),
        ..u
    };
    let (_, why) = verdict(&[], &[], &[u], &scored(), &o);
    assert!(
        why.contains(
            "bent to fitting run `step 10` (97 % of the fit's cost, NRMSE 17.000; the other runs at most 0.500)"
        ),
        "{why}"
    );
}

/// A candidate scored on the common runs only (the baseline on all of
/// them at 0.30, both on the common ones at 0.10 → 0.04: a 60 % cut)
/// does not fix the subsystem by its 0.04 on fewer runs: read on the
/// baseline's runs it reaches 0.12, above the 0.05 bar. The same
/// candidate scored on the baseline's own runs reaches its own 0.04.
#[test]
fn a_candidate_on_fewer_runs_is_read_on_the_baselines_runs() {
    let o = DiagnoseOptions::default();
    let mut subsystems = scored();
    subsystems[1].error = Some(0.3);
    subsystems[1].regime = "null_region";
    let mut r = ranked("valve_stiction", 60.0, false);
    r.error_before = 0.10;
    r.error_after = 0.04;
    r.evidence.per_subsystem = vec![SubsystemError {
        subsystem: "valve",
        error_before: 0.10,
        error_after: 0.04,
    }];
    let u = unexplained(&subsystems, std::slice::from_ref(&r), &o);
    assert_eq!(u.len(), 1, "{u:?}");
    assert!((u[0].best_candidate_error - 0.12).abs() < 1e-12, "{u:?}");
    assert_eq!(u[0].regime, "null_region");
    r.evidence.per_subsystem[0].error_before = 0.3;
    assert!(unexplained(&subsystems, &[r], &o).is_empty());
}

/// `adequate` is a claim about all four subsystems: with one of them
/// unscored the verdict is `undecided` and names it with its reason;
/// with the loop failing and no candidate bringing it under the bar, it
/// is a missing effect beyond the catalogue, named in the loop; a
/// candidate whose own loop error is under the bar clears it.
#[test]
fn adequate_needs_every_subsystem_scored_and_within_its_bar() {
    let o = DiagnoseOptions::default();
    let weak = [ranked("internal_leakage", 3.0, false)];
    let (v, why) = verdict(&weak, &[], &[], &scored(), &o);
    assert_eq!(v, Verdict::Adequate, "{why}");
    assert!(
        why.contains("compensator 0.0100") && why.contains("loop 0.0100"),
        "{why}"
    );
    let mut some = scored();
    some[3] = SubsystemScore::unscored(Subsystem::Loop, "no held-out run is replayable".into());
    let (v, why) = verdict(&weak, &[], &[], &some, &o);
    assert_eq!(v, Verdict::Undecided, "{why}");
    assert!(
        why.contains("the loop subsystem is not scored (no held-out run is replayable)"),
        "{why}"
    );
    // A list without the compensator at all: unscored too.
    let (v, why) = verdict(&weak, &[], &[], &scored()[1..], &o);
    assert_eq!(v, Verdict::Undecided, "{why}");
    assert!(
        why.contains("the compensator subsystem is not scored"),
        "{why}"
    );

    let mut failing = scored();
    failing[3].error = Some(0.2);
    failing[3].within = false;
    let mut r = ranked("internal_leakage", 3.0, false);
    r.evidence.per_subsystem = vec![SubsystemError {
        subsystem: "loop",
        error_before: 0.2,
        error_after: 0.15,
    }];
    let u = unexplained(&failing, std::slice::from_ref(&r), &o);
    assert_eq!(u.len(), 1, "{u:?}");
    assert_eq!((u[0].subsystem, u[0].best_candidate_error), ("loop", 0.15));
    let (v, why) = verdict(std::slice::from_ref(&r), &[], &u, &failing, &o);
    assert_eq!(v, Verdict::MissingEffect, "{why}");
    assert!(why.contains("the loop subsystem fails"), "{why}");
    r.evidence.per_subsystem[0].error_after = 0.04;
    assert!(unexplained(&failing, &[r], &o).is_empty());
}

/// Every subsystem scored and within the bar (the verdict's own
/// tests are in `verdict`).
fn scored() -> Vec<SubsystemScore> {
    SUBSYSTEMS
        .iter()
        .map(|s| SubsystemScore {
            error: Some(0.01),
            over_noise: Some(1.1),
            within: true,
            unscored: None,
            ..SubsystemScore::unscored(*s, String::new())
        })
        .collect()
}

/// The improvement sits where it removes more energy than the regime's
/// expected share explains; spread evenly, it is `other`.
#[test]
fn evidence_names_the_regime_the_improvement_concentrates_in() {
    let score = |rev: f64, other: f64| Score {
        over_noise: None,
        error: (rev + other).sqrt(),
        regimes: vec![
            ("velocity_reversal", rev, 0.0, 0.1),
            ("other", other, 0.0, 0.9),
        ],
        total_energy: rev + other,
        skipped: Vec::new(),
    };
    // 0.45 of the 0.5 removed (90 %) in 10 % of the time.
    let (r, pct, _, c) = where_it_helps(&score(0.5, 0.5), &score(0.05, 0.45));
    assert_eq!(r, "velocity_reversal");
    assert!(
        (pct - 90.0).abs() < 1e-9 && (c - 9.0).abs() < 1e-9,
        "{pct} {c}"
    );
    // Removed in proportion to time: 10 % of it at the reversals.
    let (r, _, _, c) = where_it_helps(&score(0.1, 0.9), &score(0.05, 0.45));
    assert_eq!(r, "other");
    assert!((c - 1.0).abs() < 1e-9, "{c}");
    // Nothing removed.
    assert_eq!(
        where_it_helps(&score(0.1, 0.9), &score(0.2, 0.9)).0,
        "other"
    );
}

/// A simulated 1 s sine of the default axis as a log.
fn sine_run(model: &Model, name: &str) -> RunData {
    let p = fmscope_plant::Procedure::parse("sine 1 3").unwrap();
    let run = fmscope_plant::RunOptions {
        duration_s: Some(1.0),
        ..Default::default()
    };
    let tr = fmscope_plant::Simulation::new(model, &p, run)
        .unwrap()
        .run()
        .unwrap();
    let mut signals = std::collections::BTreeMap::new();
    let mut t = Vec::new();
    for (s, c) in tr.signals().iter().zip(tr.columns()) {
        if s.name == "t" {
            t = c.clone();
        } else {
            signals.insert(s.name.to_string(), c.clone());
        }
    }
    RunData {
        name: name.into(),
        test: "sine 1 3".into(),
        t,
        signals,
    }
}

/// Held out: a sine both models can simulate, and a run that only the
/// leaky candidate can: the table driven at 900 °/s with the valve at
/// null (and a measured Δp of ±20 bar at 3 Hz), which a leak-free
/// valve subsystem can only answer by compressing the oil past 4×
/// supply within one 50 ms restart (4β/Vt·Dm·ω·50 ms is 5.4× supply at
/// this axis's defaults), while a leak of 1e-10 m³/(s·Pa) settles near
/// Dm·ω/Ctp. The candidate would be charged for the run the baseline
/// drops (its residual energy; the error counts only runs the baseline
/// predicts); both are scored on the sine alone, with a warning naming
/// the run left out.
#[test]
fn baseline_and_candidate_are_scored_on_the_same_held_out_runs() {
    let model = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
    let leaky = add_effect_for_fit(&model, "internal_leakage")
        .unwrap()
        .with_params(&[("effects.internal_leakage.ctp_m3_per_s_pa", 1e-10)])
        .unwrap();
    let sine = sine_run(&model, "sine");
    let mut slew = sine.clone();
    slew.name = "slew".into();
    let n = slew.t.len();
    let t = slew.t.clone();
    slew.signals.insert("drive".into(), vec![0.0; n]);
    slew.signals.insert(
        "dp".into(),
        t.iter()
            .map(|t| 20.0 * (std::f64::consts::TAU * 3.0 * t).sin())
            .collect(),
    );
    slew.signals
        .insert("pos".into(), t.iter().map(|t| 900.0 * t).collect());
    let held = vec![sine.clone(), slew];
    let subs = [Subsystem::Valve];
    let stats = measured_stats(&model, &subs, &held);
    let before = score(&model, Subsystem::Valve, &held, &stats).unwrap();
    let alone = score(&leaky, Subsystem::Valve, &held, &stats).unwrap();
    // The case is what it says: only the baseline drops the slew.
    let dropped = |s: &Score| s.skipped.iter().map(|r| r.0.clone()).collect::<Vec<_>>();
    assert_eq!(dropped(&before), ["slew"], "{:?}", before.skipped);
    assert!(alone.skipped.is_empty(), "{:?}", alone.skipped);
    let (b, a, w) =
        on_common_runs(&model, &leaky, Subsystem::Valve, &held, &stats, &before).unwrap();
    let sine_only = [sine];
    let want_after = score(&leaky, Subsystem::Valve, &sine_only, &stats).unwrap();
    assert_eq!(a.error, want_after.error);
    assert_eq!(a.total_energy, want_after.total_energy);
    assert_eq!(a.regimes, want_after.regimes);
    assert_eq!(
        b.error, before.error,
        "the baseline was on the sine alone already"
    );
    assert!(
        a.total_energy < alone.total_energy,
        "the slew's energy is left out: {} {}",
        a.total_energy,
        alone.total_energy
    );
    let w = w.expect("a warning");
    assert!(
        w.contains("`slew`")
            && w.contains("the baseline cannot")
            && w.contains("1 of the 2 held-out runs"),
        "{w}"
    );
    // The same runs: no rescoring, no warning.
    let (_, a2, w2) =
        on_common_runs(&model, &model, Subsystem::Valve, &held, &stats, &before).unwrap();
    assert!(w2.is_none() && a2.error == before.error);
}

/// Three runs of the model itself fit it to the noise, and none
/// dominates (each holds a third); one whose measured Δp is off by a 50 bar sine (a run the
/// model cannot follow) holds nearly all the cost and is named, with
/// its NRMSE and the others' largest.
#[test]
fn a_fitting_run_that_outweighs_the_others_is_named() {
    let model = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
    let runs: Vec<RunData> = ["a", "b", "c"]
        .iter()
        .map(|n| sine_run(&model, n))
        .collect();
    let d = dominant_run(&residuals(&model, Subsystem::Valve, &runs));
    assert!(d.is_none(), "{d:?}");
    let mut bad = runs.clone();
    let t = bad[1].t.clone();
    for (dp, t) in bad[1].signals.get_mut("dp").unwrap().iter_mut().zip(&t) {
        *dp += 50.0 * (std::f64::consts::TAU * 7.0 * t).sin();
    }
    let d = dominant_run(&residuals(&model, Subsystem::Valve, &bad)).expect("run b dominates");
    assert_eq!(d.run, "b");
    // b's residual is the 50 bar sine, which also makes most of its
    // spread (NRMSE measured 0.85, share 0.86); the others' 0.25 is
    // the Δp noise over the 1 s sine's small spread.
    assert!(
        d.share > 0.75 && d.nrmse > 3.0 * d.others_max_nrmse,
        "{d:?}"
    );
    // Two runs are too few to say (one always holds at least half).
    assert!(dominant_run(&residuals(&model, Subsystem::Valve, &bad[..2])).is_none());
}

/// The effect a diagnosis names is its first counting candidate, as
/// the verdict's reason says, even when a larger cut that fails the
/// BIC ranks above it; none when nothing counts or the verdict is not
/// `missing_effect`.
#[test]
fn the_found_effect_is_the_first_counting_one_the_verdict_names() {
    let o = DiagnoseOptions::default();
    let ranking = vec![
        ranked("valve_stiction", 60.0, false),
        ranked("internal_leakage", 40.0, true),
    ];
    let (verdict, reason) = verdict(&ranking, &[], &[], &scored(), &o);
    let d = Diagnosis {
        verdict,
        reason,
        ranking,
        questioned: Vec::new(),
        skipped: Vec::new(),
        unexplained: Vec::new(),
        subsystems: scored(),
        fit_runs: Vec::new(),
        held_out_runs: Vec::new(),
        left_out: None,
    };
    assert_eq!(d.verdict, Verdict::MissingEffect);
    assert_eq!(d.found().map(|r| r.effect), Some("internal_leakage"));
    assert!(d.reason.contains("internal_leakage"), "{}", d.reason);
    let none_counts = Diagnosis {
        ranking: vec![ranked("valve_stiction", 60.0, false)],
        ..d.clone()
    };
    assert!(none_counts.found().is_none());
    let adequate = Diagnosis {
        verdict: Verdict::Adequate,
        ..d
    };
    assert!(adequate.found().is_none());
}

#[test]
fn every_catalogue_effect_has_a_subsystem_and_a_bad_name_lists_them() {
    for e in EFFECT_NAMES {
        let want = if matches!(
            e,
            "load_friction" | "structural_resonance" | "friction_asymmetry"
        ) {
            Subsystem::Load
        } else {
            Subsystem::Valve
        };
        assert_eq!(effect_subsystem(e).unwrap(), want, "{e}");
    }
    let err = effect_subsystem("backlash").unwrap_err().to_string();
    assert!(err.contains("backlash") && err.contains("valve_stiction, load_friction"));
}

//! The diagnosis on data with a hidden effect (`val_hidden_*`): the
//! simulated table runs with one effect of the catalogue on, at two
//! magnitudes away from the catalogue's defaults and with their own noise
//! seeds; the engineer's model lacks it and has its flow gain, bulk modulus,
//! inertia and viscous friction fitted on the table's logs. The hidden
//! effect must rank first and cut the held-out error of its subsystem by at
//! least half; with nothing hidden the verdict is `adequate`. Then the same
//! with data made by *other forms* of the effects than the catalogue's
//! (`val_mismatch_*`), and the refusals (`bad_*`). The suite is spread
//! over `diagnose_valve`, `diagnose_signal`, `diagnose_load` and
//! `diagnose_leak`, a binary each so that none runs long; this one holds
//! the valve's null bias, the table with nothing hidden, two effects at
//! once and the refusals.
//!
//! The confusion matrix over the whole suite:
//! `cargo run --release -p fmscope-tests --example confusion`.

use fmscope_analysis::checking::diagnose::{DiagnoseOptions, Verdict, diagnose};
use fmscope_tests::*;

/// The valve's null bias: a hidden case of the suite (`hidden_ranks_first`).
#[test]
fn val_hidden_valve_null_bias_ranks_first() {
    hidden_ranks_first("valve_null_bias");
}

/// Nothing hidden: no candidate cuts the held-out error by the 20 %
/// threshold; the best spurious one stays under 5 %.
#[test]
fn val_hidden_nothing_is_adequate() {
    for c in hidden_cases(None) {
        let d = diagnose_case(&c);
        eprintln!(
            "[{}] {:?}: {} (best {} {:+.2} %)",
            c.label, d.verdict, d.reason, d.ranking[0].effect, d.ranking[0].reduction_pct
        );
        assert_eq!(d.verdict, Verdict::Adequate, "{}", d.reason);
        assert!(
            d.ranking.iter().all(|r| r.reduction_pct < 5.0),
            "{:?}",
            d.ranking
        );
    }
}

/// Two effects missing at once (valve stiction and load friction, each in
/// its own subsystem): `diagnose_iterate` adds one per round and reaches
/// `adequate` with both found, in two rounds and a third that confirms.
///
/// Round 1 adds `valve_stiction` (down below the table's own model's error
/// on these runs, `floor_probe`), round 2 `load_friction`, round 3 is
/// `adequate` (the figures: docs/measurements.md). Before the standard
/// fit's breakaway was searched on the needle
/// (`search::polish_stiction_levels_within`) the valve stopped above
/// `max_adequate_error` (0.05), and the verdict stayed `missing_effect` (a
/// known failure, ignored until now). The wide search
/// was worked out on this case (`polish_probe`), so this test shows it
/// works here, not that it generalises: the demo's and the independent
/// generator's stiction cases are the checks it did not see.
#[test]
fn val_two_hidden_effects_are_found_by_iterating() {
    use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose_iterate};
    let truth = two_hidden_effects_truth();
    let (m, fit_runs, held) = hidden_effects_case(&truth, &["valve_stiction", "load_friction"]);
    let it = diagnose_iterate(
        &m,
        &fit_runs,
        &held,
        4,
        &DiagnoseOptions::default(),
        &|_| {},
    )
    .expect("iterated diagnosis");
    for (i, d) in it.iterations.iter().enumerate() {
        eprintln!("{}", round_line(i + 1, d));
    }
    let mut added = it.added.clone();
    added.sort();
    assert_eq!(added, ["load_friction", "valve_stiction"], "{}", it.reason);
    assert_eq!(it.verdict, Verdict::Adequate, "{}", it.reason);
    assert_eq!(it.iterations.len(), 3);
}

/// Too little held-out data: `undecided`, with the reason, no ranking.
#[test]
fn bad_too_little_held_out_data_is_undecided() {
    let truth = model("pressure_rate", &["orifice_nonlinearity", "valve_stiction"]);
    let (m, fit_runs, _) = hidden_effect_case(&truth, Some("valve_stiction"));
    let held = vec![run_data("step 20", &run(&truth, "step 20", 0.5))];
    let d = diagnose_all(&m, &fit_runs, &held);
    assert_eq!(d.verdict, Verdict::Undecided);
    assert!(d.reason.contains("0.50 s of held-out data"), "{}", d.reason);
    assert!(d.ranking.is_empty());
    let d = diagnose_all(&m, &fit_runs, &[]);
    assert_eq!(d.verdict, Verdict::Undecided);
    assert!(d.reason.contains("0 held out"), "{}", d.reason);
}

/// Held-out logs that lack the signals both subsystems need (no `dp`):
/// nothing can be scored, every candidate is skipped with the reason, and
/// the verdict is `undecided` rather than a guess.
#[test]
fn bad_held_out_logs_without_the_signals_are_undecided() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let fit_runs = vec![run_data("step 10", &run(&truth, "step 10", 1.5))];
    let mut held = run_data("step 20", &run(&truth, "step 20", 1.5));
    held.signals.remove("dp");
    let d = diagnose_all(&truth, &fit_runs, &[held]);
    assert_eq!(d.verdict, Verdict::Undecided, "{}", d.reason);
    assert!(d.ranking.is_empty());
    // Every candidate but the orifice law already in the model, and the
    // orifice law tried removed.
    assert_eq!(d.skipped.len(), 9, "{:?}", d.skipped);
    assert!(
        d.skipped
            .iter()
            .any(|s| s.effect == "orifice_nonlinearity" && s.reason.starts_with("tried removed")),
        "{:?}",
        d.skipped
    );
    assert!(
        d.skipped.iter().all(|s| s.reason.contains("`dp`")),
        "{:?}",
        d.skipped
    );
}

/// A candidate that is not in the catalogue, or already in the model, is
/// refused with the valid names.
#[test]
fn bad_unknown_or_present_candidate_is_refused_with_the_names() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let runs = vec![run_data("step 10", &run(&truth, "step 10", 1.5))];
    let refusal = |only: &[&str]| -> String {
        diagnose(
            &truth,
            &runs,
            &runs,
            only,
            &DiagnoseOptions::default(),
            &|_| {},
        )
        .unwrap_err()
        .to_string()
    };
    let err = refusal(&["cavitation"]);
    assert!(
        err.contains("cavitation") && err.contains("valve_stiction, load_friction"),
        "{err}"
    );
    let err = refusal(&["orifice_nonlinearity"]);
    assert!(
        err.contains("already in the model")
            && err.contains("valve_stiction")
            && !err.contains("lacks: orifice"),
        "{err}"
    );
}

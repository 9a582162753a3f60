//! The hidden-effect suite's confusion matrix on data fmscope did not
//! write: every case of `indep_cases()` (the independent generator,
//! `fmscope-indep`, each effect at two magnitudes in forms written apart
//! from the catalogue's, plus two controls) diagnosed from the engineer's
//! baseline fit, as `hidden_effect_case` builds it. Prints one line per
//! case with its top three candidates and, for the effect found, its
//! held-out error after (against the generator's own model where the
//! catalogue has its form), then the matrix as Markdown, one row per form.
//!
//! `cargo run --release -p fmscope-tests --example confusion_indep [FORM...]`
//! (forms as in the rows: `kano_stiction`, `nothing`, ...; none: all).

use fmscope_analysis::checking::diagnose::{effect_subsystem, held_out_error};
use fmscope_plant::EFFECT_NAMES;
use fmscope_tests::confusion::print_markdown;
use fmscope_tests::indep::{indep_cases, indep_effect_case, indep_own_model};
use fmscope_tests::{diagnose_all, outcome};

fn main() {
    let started = std::time::Instant::now();
    let only: Vec<String> = std::env::args().skip(1).collect();
    let cases: Vec<_> = indep_cases()
        .into_iter()
        .filter(|c| only.is_empty() || only.iter().any(|o| o == c.form))
        .collect();
    let mut rows: Vec<String> = Vec::new();
    for c in &cases {
        if !rows.contains(&c.row()) {
            rows.push(c.row());
        }
    }
    let mut cols: Vec<&'static str> = EFFECT_NAMES.to_vec();
    cols.extend(["unexplained", "unsupported_effect", "adequate", "undecided"]);
    let mut matrix = vec![vec![0usize; cols.len()]; rows.len()];
    let (mut right, mut worst_reduction) = (0usize, f64::INFINITY);
    for c in &cases {
        let t0 = std::time::Instant::now();
        let (m, fit_runs, held) = indep_effect_case(c);
        let d = diagnose_all(&m, &fit_runs, &held);
        let o = outcome(&d);
        let i = rows.iter().position(|r| *r == c.row()).expect("row");
        let j = cols.iter().position(|x| *x == o).expect("known outcome");
        matrix[i][j] += 1;
        let expected = c.expected.unwrap_or("adequate");
        if o == expected {
            right += 1;
            if let Some(found) = d.found().filter(|_| c.expected.is_some()) {
                worst_reduction = worst_reduction.min(found.reduction_pct);
            }
        }
        let top: Vec<String> = d
            .ranking
            .iter()
            .take(3)
            .map(|r| {
                format!(
                    "{} Δerr {:+.1} % ({:.4} -> {:.4}{}, {})",
                    r.effect,
                    -r.reduction_pct,
                    r.error_before,
                    r.error_after,
                    if r.significant { "" } else { ", n.s." },
                    r.evidence.regime
                )
            })
            .collect();
        println!(
            "{:<44} {:<34} -> {:<20} {}  [{:.1} s]\n    {}\n    verdict: {}",
            c.row(),
            c.label,
            o,
            if o == expected { "ok" } else { "MISS" },
            t0.elapsed().as_secs_f64(),
            top.join("; "),
            d.reason
        );
        for s in &d.skipped {
            println!("    not scored: {}: {}", s.effect, s.reason);
        }
        // How far the added effect brought the error down: against the
        // generator's own model where the catalogue has its form.
        if let Some(found) = d.found().filter(|_| c.expected.is_some()) {
            let sub = effect_subsystem(found.effect).expect("catalogue effect");
            let own = indep_own_model(c)
                .and_then(|own| held_out_error(&own, sub, &held).ok())
                .map_or(String::new(), |e| {
                    format!(
                        "; the generator's own model {e:.4} ({:.2}×)",
                        found.error_after / e
                    )
                });
            println!(
                "    added: {}{}, held-out {} error {:.4}{own}",
                found.effect,
                found
                    .form
                    .map(|f| format!(" ({f} form)"))
                    .unwrap_or_default(),
                sub.name(),
                found.error_after
            );
        }
    }
    print_markdown("hidden (form) \\ diagnosed", &cols, &rows, &matrix);
    println!(
        "\n{right} of {} cases diagnosed right; smallest held-out error reduction of a correctly ranked hidden effect: {}; {:.0} s in all",
        cases.len(),
        if worst_reduction.is_finite() {
            format!("{worst_reduction:.1} %")
        } else {
            "none".into()
        },
        started.elapsed().as_secs_f64()
    );
}

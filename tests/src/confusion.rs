//! The hidden-effect suite's confusion matrix, printed: one line per case
//! and the matrix as Markdown (the `confusion` examples of fmscope-tests
//! and fmscope-mujoco).

use fmscope_analysis::checking::diagnose::Diagnosis;
use fmscope_plant::EFFECT_NAMES;

use crate::{HiddenCase, hidden_cases, outcome};

/// The rows `rows` (an effect hidden, or `None` for the control) filtered
/// by the program's arguments (effect names, `none` for the control; none:
/// every row).
pub fn rows_from_args(rows: &[Option<&'static str>]) -> Vec<Option<&'static str>> {
    let only: Vec<String> = std::env::args().skip(1).collect();
    rows.iter()
        .copied()
        .filter(|r| only.is_empty() || only.iter().any(|o| o == r.unwrap_or("none")))
        .collect()
}

/// Diagnose every case of `rows` with `diagnose`, print a line per case
/// and the matrix (rows hidden, columns diagnosed; `corner` heads the row
/// names), then the smallest cut of a correctly ranked hidden effect.
pub fn print_matrix(
    rows: &[Option<&'static str>],
    corner: &str,
    diagnose: &dyn Fn(&HiddenCase) -> Diagnosis,
) {
    let started = std::time::Instant::now();
    let mut cols: Vec<&'static str> = EFFECT_NAMES.to_vec();
    cols.extend(["unexplained", "unsupported_effect", "adequate", "undecided"]);
    let mut matrix = vec![vec![0usize; cols.len()]; rows.len()];
    let mut worst_reduction = f64::INFINITY;
    for (i, hidden) in rows.iter().enumerate() {
        for c in hidden_cases(*hidden) {
            let t0 = std::time::Instant::now();
            let d = diagnose(&c);
            let o = outcome(&d);
            let j = cols.iter().position(|x| *x == o).expect("known outcome");
            matrix[i][j] += 1;
            let top = &d.ranking[0];
            if let Some(found) = d.found().filter(|_| hidden.is_some() && Some(o) == *hidden) {
                worst_reduction = worst_reduction.min(found.reduction_pct);
            }
            println!(
                "{:<22} {:<46} -> {:<22} top {} {:.1} % (err {:.4} -> {:.4}), second {} {:.1} %  [{:.1} s]",
                hidden.unwrap_or("none"),
                c.label,
                o,
                top.effect,
                top.reduction_pct,
                top.error_before,
                top.error_after,
                d.ranking.get(1).map_or("-", |r| r.effect),
                d.ranking.get(1).map_or(0.0, |r| r.reduction_pct),
                t0.elapsed().as_secs_f64()
            );
        }
    }
    let names: Vec<String> = rows
        .iter()
        .map(|h| h.unwrap_or("nothing").to_string())
        .collect();
    print_markdown(corner, &cols, &names, &matrix);
    println!(
        "\nsmallest held-out error reduction of a correctly ranked hidden effect: {worst_reduction:.1} %; {:.0} s in all",
        started.elapsed().as_secs_f64()
    );
}

/// The matrix as a Markdown table: a row per name in `rows`, a column per
/// outcome in `cols` (shortened to four letters a word), `.` for zero.
pub fn print_markdown(corner: &str, cols: &[&str], rows: &[String], matrix: &[Vec<usize>]) {
    let short = |s: &str| -> String {
        s.split('_')
            .map(|w| w.chars().take(4).collect::<String>())
            .collect::<Vec<_>>()
            .join("_")
    };
    println!(
        "\n| {corner} | {} |",
        cols.iter()
            .map(|c| short(c))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|{}", "---|".repeat(cols.len()));
    for (row, counts) in rows.iter().zip(matrix) {
        println!(
            "| {row} | {} |",
            counts
                .iter()
                .map(|n| if *n == 0 {
                    ".".to_string()
                } else {
                    n.to_string()
                })
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
}

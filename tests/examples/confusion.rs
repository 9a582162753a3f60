//! The hidden-effect suite's confusion matrix: every catalogue effect hidden
//! in the simulated table at two magnitudes (and two noise seeds), plus the
//! control with nothing hidden; each diagnosed from the engineer's baseline
//! fit. Prints one line per case and the matrix as Markdown.
//!
//! `cargo run --release -p fmscope-tests --example confusion`

use fmscope_plant::EFFECT_NAMES;
use fmscope_tests::{diagnose_case, hidden_cases, outcome};

fn main() {
    let started = std::time::Instant::now();
    // Effect names as arguments (`none` for the control) run those rows only.
    let only: Vec<String> = std::env::args().skip(1).collect();
    let rows: Vec<Option<&'static str>> = EFFECT_NAMES
        .iter()
        .copied()
        .map(Some)
        .chain([None])
        .filter(|r| only.is_empty() || only.iter().any(|o| o == r.unwrap_or("none")))
        .collect();
    let mut cols: Vec<&'static str> = EFFECT_NAMES.to_vec();
    cols.extend(["unexplained", "adequate", "undecided"]);
    let mut matrix = vec![vec![0usize; cols.len()]; rows.len()];
    let mut worst_reduction = f64::INFINITY;
    for (i, hidden) in rows.iter().enumerate() {
        for c in hidden_cases(*hidden) {
            let t0 = std::time::Instant::now();
            let d = diagnose_case(&c);
            let o = outcome(&d);
            let j = cols.iter().position(|x| *x == o).expect("known outcome");
            matrix[i][j] += 1;
            let top = &d.ranking[0];
            if hidden.is_some() && Some(o) == *hidden {
                worst_reduction = worst_reduction.min(top.reduction_pct);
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
    let short = |s: &str| -> String {
        s.split('_')
            .map(|w| w.chars().take(4).collect::<String>())
            .collect::<Vec<_>>()
            .join("_")
    };
    println!(
        "\n| hidden \\ diagnosed | {} |",
        cols.iter()
            .map(|c| short(c))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|{}", "---|".repeat(cols.len()));
    for (i, hidden) in rows.iter().enumerate() {
        println!(
            "| {} | {} |",
            hidden.unwrap_or("nothing"),
            matrix[i]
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
    println!(
        "\nsmallest held-out error reduction of a correctly ranked hidden effect: {worst_reduction:.1} %; {:.0} s in all",
        started.elapsed().as_secs_f64()
    );
}

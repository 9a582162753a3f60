//! The diagnosis on random tables (`fmscope_tests::draws`): draws of the
//! independent generator with their datasheet off and none, one or two
//! hidden effects, the engineer's model fitted from the nominal datasheet.
//! Each draw is diagnosed, iterated while an effect counts (at most three
//! rounds); a draw is right when the effects added are the ones it hid (in
//! any order) and the last verdict is `adequate`. Prints a line per draw
//! with the outcome and every subsystem's held-out error beyond the noise
//! (and its RMS over the noise's) after the last round, then the confusion
//! matrix of the first round (rows: the first hidden effect's form).
//!
//! `cargo run --release -p fmscope-tests --example confusion_draws [N] [FIRST]`
//! (N draws from index FIRST; default 60 from 0).

use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose_iterate};
use fmscope_plant::EFFECT_NAMES;
use fmscope_tests::confusion::print_markdown;
use fmscope_tests::draws::{draw, draw_case};
use fmscope_tests::outcome;

fn main() {
    let started = std::time::Instant::now();
    let mut args = std::env::args()
        .skip(1)
        .map(|a| a.parse::<usize>().expect("a count"));
    let n = args.next().unwrap_or(60);
    let first = args.next().unwrap_or(0);
    let mut cols: Vec<&'static str> = EFFECT_NAMES.to_vec();
    cols.extend([
        "unexplained",
        "unsupported_effect",
        "adequate",
        "undecided",
        "fit failed",
    ]);
    let mut rows: Vec<String> = Vec::new();
    let mut cells: Vec<(String, &'static str)> = Vec::new();
    let mut right = 0;
    for i in first..first + n {
        let d = draw(i);
        let t0 = std::time::Instant::now();
        let row = d.case.form.to_string();
        if !rows.contains(&row) {
            rows.push(row.clone());
        }
        let (m, fit_runs, held) = match draw_case(&d) {
            Ok(c) => c,
            Err(e) => {
                println!("{:<60} -> fit failed MISS: {e}", d.case.label);
                cells.push((row, "fit failed"));
                continue;
            }
        };
        let it = match diagnose_iterate(
            &m,
            &fit_runs,
            &held,
            3,
            &DiagnoseOptions::default(),
            &|_| {},
        ) {
            Ok(it) => it,
            Err(e) => {
                println!("{:<60} -> diagnosis failed MISS: {e}", d.case.label);
                cells.push((row, "fit failed"));
                continue;
            }
        };
        let o = outcome(&it.iterations[0]);
        cells.push((row, o));
        let mut want = d.expected.clone();
        want.sort();
        let mut got = it.added.clone();
        got.sort();
        let ok = want == got && it.removed.is_empty() && it.verdict.name() == "adequate";
        right += ok as usize;
        let last = it.iterations.last().expect("a round");
        let subs: Vec<String> = last
            .subsystems
            .iter()
            .map(|s| match s.error {
                Some(e) => format!(
                    "{} {e:.4}{}",
                    s.subsystem,
                    s.over_noise
                        .map_or(String::new(), |r| format!(" ({r:.2}x)"))
                ),
                None => format!("{} unscored", s.subsystem),
            })
            .collect();
        println!(
            "{:<60} -> added [{}]{} verdict {} {}  [{:.0} s]\n    {}\n    {}",
            d.case.label,
            it.added.join(", "),
            if it.removed.is_empty() {
                String::new()
            } else {
                format!(" removed [{}]", it.removed.join(", "))
            },
            it.verdict.name(),
            if ok { "ok" } else { "MISS" },
            t0.elapsed().as_secs_f64(),
            subs.join(", "),
            it.reason
        );
    }
    let mut matrix = vec![vec![0usize; cols.len()]; rows.len()];
    for (row, o) in &cells {
        let i = rows.iter().position(|r| r == row).expect("row");
        let j = cols.iter().position(|c| c == o).expect("known outcome");
        matrix[i][j] += 1;
    }
    print_markdown("hidden (first form) \\ first round", &cols, &rows, &matrix);
    println!(
        "\n{right} of {n} draws right (effects added = effects hidden, then adequate); {:.0} s in all",
        started.elapsed().as_secs_f64()
    );
}

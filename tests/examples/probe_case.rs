use fmscope_tests::*;
fn main() {
    let e: &'static str = Box::leak(std::env::args().nth(1).unwrap().into_boxed_str());
    let i: usize = std::env::args().nth(2).unwrap().parse().unwrap();
    let c = &hidden_cases(Some(e))[i];
    let d = diagnose_case(c);
    let top = &d.ranking[0];
    println!(
        "{} {} {:.1}% {:?}",
        c.label, top.effect, top.reduction_pct, top.evidence.warnings
    );
    for p in &top.params {
        println!(
            "  {} = {:.5e} (start {:.5e}, truth {:?})",
            p.path,
            p.value,
            p.start,
            c.truth.param(&p.path).ok()
        );
    }
}

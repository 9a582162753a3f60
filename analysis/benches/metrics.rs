//! Benchmark: every metric of a 10-minute, 4 kHz run, and the Welch FRF of
//! its chirp against scipy.signal on the same data, in the same run.
//!
//! `cargo bench -p fmscope-analysis --bench metrics` prints a table. The run
//! is generated here (a second-order axis, 15 Hz, ζ = 0.5, following steps,
//! sine dwells at three amplitudes, low-amplitude dwells and a 200 s chirp, then a hold to 600 s).

#[allow(dead_code)]
#[path = "../tests/support.rs"]
mod support;

use std::time::Instant;

use fmscope_analysis::measures::report::{ReportOptions, RunSignals, analyse_run, sweep_points};
use fmscope_analysis::measures::welch::{WelchOptions, cross_spectra};
use serde_json::json;
use support::{Block, Programme, TWO_PI, simulate_run};

const FS: f64 = 4000.0;

fn programme() -> Programme {
    let mut b = vec![
        Block::Hold { dur_s: 1.0 },
        Block::Step {
            level_deg: 90.0,
            dur_s: 3.0,
        },
        Block::Step {
            level_deg: 0.0,
            dur_s: 3.0,
        },
        Block::Step {
            level_deg: 10.0,
            dur_s: 2.0,
        },
        Block::Step {
            level_deg: -10.0,
            dur_s: 2.0,
        },
        Block::Step {
            level_deg: 0.0,
            dur_s: 2.0,
        },
    ];
    for amp in [1.0, 5.0, 20.0] {
        for f in [
            0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0,
        ] {
            b.push(Block::Dwell {
                freq_hz: f,
                amp_deg: amp,
                periods: (3.0 * f).max(20.0).round(),
            });
            b.push(Block::Hold { dur_s: 0.2 });
        }
    }
    for amp in [0.25, 0.1] {
        b.push(Block::Dwell {
            freq_hz: 1.0,
            amp_deg: amp,
            periods: 20.0,
        });
        b.push(Block::Hold { dur_s: 0.2 });
    }
    b.push(Block::Chirp {
        f0_hz: 0.2,
        f1_hz: 60.0,
        amp_deg: 2.0,
        dur_s: 200.0,
    });
    let used = Programme::new(&b).duration_s;
    assert!(
        used < 600.0,
        "programme of {used} s does not fit 10 minutes"
    );
    b.push(Block::Hold {
        dur_s: 600.0 - used,
    });
    Programme::new(&b)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let prog = programme();
    let t0 = Instant::now();
    let r = simulate_run(&prog, FS, TWO_PI * 15.0, 0.5, 1e-4, 7);
    let gen_s = t0.elapsed().as_secs_f64();
    let n = r.t.len();
    let sig = RunSignals {
        t: Some(&r.t),
        demand_pos: Some(&r.demand_pos),
        pos: Some(&r.pos),
        vel: Some(&r.vel),
        dp: Some(&r.dp),
        dp_demand: Some(&r.dp_demand),
        drive: None,
    };
    let opts = ReportOptions::default();
    let mut times = vec![];
    let mut rep = None;
    for _ in 0..5 {
        let t0 = Instant::now();
        rep = Some(analyse_run(&sig, &opts));
        times.push(t0.elapsed().as_secs_f64());
    }
    let rep = rep.unwrap();
    let all_s = median(times);

    // The chirp segment's FRF: ours vs scipy on the same samples.
    let chirp = rep
        .segments
        .iter()
        .filter(|s| {
            matches!(
                s.kind,
                fmscope_analysis::measures::segment::SegmentKind::Sweep { .. }
            )
        })
        .max_by_key(|s| s.end - s.start)
        .expect("the chirp is found as a sweep");
    let (x, y) = (
        &r.demand_pos[chirp.start..chirp.end],
        &r.pos[chirp.start..chirp.end],
    );
    let opts_w = WelchOptions::half_overlap(16_000);
    let mut ours_t = vec![];
    let mut spectra = None;
    for _ in 0..5 {
        let t0 = Instant::now();
        let s = cross_spectra(x, y, FS, &opts_w).unwrap();
        let h1 = s.h1();
        let coh = s.coherence();
        ours_t.push(t0.elapsed().as_secs_f64());
        spectra = Some((s, h1, coh));
    }
    let (s, h1, coh) = spectra.unwrap();
    let ours_frf_s = median(ours_t);
    // The report's own sweep estimate of the same chirp (local rational,
    // on the band the chirp excites).
    let t_chirp = &r.t[chirp.start..chirp.end];
    let mut local_t = vec![];
    let mut n_local = 0;
    for _ in 0..5 {
        let t0 = Instant::now();
        n_local = sweep_points(t_chirp, x, y, FS, &opts).unwrap().points.len();
        local_t.push(t0.elapsed().as_secs_f64());
    }
    let local_s = median(local_t);
    let path = std::env::temp_dir().join(format!("fmscope-bench-{}.f64", std::process::id()));
    let mut bytes = Vec::with_capacity(16 * x.len());
    for v in x.iter().chain(y) {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(&path, bytes).expect("write bench data");
    let t0 = Instant::now();
    let peer = support::run_python(
        "spectra.py",
        &json!({"fs": FS, "nperseg": opts_w.nperseg, "noverlap": opts_w.noverlap}),
        &[path.to_str().unwrap()],
    );
    let scipy_wall_s = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    let scipy_s = peer["elapsed_s"].as_f64().unwrap();
    let sg = support::f64s(&peer["h1_gain"]);
    let sc = support::f64s(&peer["coh"]);
    let band: Vec<usize> = (0..s.freq_hz.len())
        .filter(|&k| s.freq_hz[k] >= 0.5 && s.freq_hz[k] <= 60.0)
        .collect();
    let dg = band
        .iter()
        .map(|&k| ((h1[k].norm() - sg[k]) / sg[k]).abs())
        .fold(0.0, f64::max);
    let dc = band
        .iter()
        .map(|&k| (coh[k] - sc[k]).abs())
        .fold(0.0, f64::max);

    let fr = rep.frequency_response.value().expect("frequency response");
    println!(
        "fmscope-analysis benchmark: {n} samples ({:.0} s at {FS} Hz), generated in {gen_s:.2} s",
        n as f64 / FS
    );
    println!(
        "segments found: {} ({} steps, {} dwells), main response {} points, bandwidth {:?} Hz",
        rep.segments.len(),
        rep.steps.value().map_or(0, |s| s.len()),
        rep.dwells.len(),
        fr.points.len(),
        fr.bandwidth_hz.get()
    );
    println!();
    println!("| what | ours [s] | scipy [s] | scipy / ours |");
    println!("|---|---:|---:|---:|");
    println!("| every metric of the run (`analyse_run`, median of 5) | {all_s:.3} | | |");
    println!(
        "| Welch FRF of the {:.0} s chirp (Pxx, Pyy, Pxy, coherence, H1; nperseg 16000), median of 5 | {ours_frf_s:.4} | {scipy_s:.4} | {:.1} |",
        x.len() as f64 / FS,
        scipy_s / ours_frf_s
    );
    println!(
        "| local rational FRF of the same chirp (the report's estimate, {n_local} bins), median of 5 | {local_s:.4} | | |"
    );
    println!();
    println!(
        "scipy {} (welch ×2, csd, coherence, H1; timed inside Python, {scipy_wall_s:.2} s with start-up and I/O)",
        peer["scipy_version"].as_str().unwrap_or("?")
    );
    println!("agreement on 0.5–60 Hz: max |ΔH1|/|H1| = {dg:.2e}, max |Δcoherence| = {dc:.2e}");
    println!(
        "target: every metric in under 1 s: {}",
        if all_s < 1.0 { "MET" } else { "NOT MET" }
    );
}

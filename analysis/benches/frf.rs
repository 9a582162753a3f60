//! Benchmark: the chirp frequency response against closed forms, fmscope's
//! local rational and local polynomial estimates and its Welch H1 against
//! scipy.signal's Welch H1 on the same samples, in the same run.
//!
//! `scripts/setup && cargo bench -p fmscope-analysis --bench frf` prints a
//! table. The data: a 30 s logarithmic chirp 0.5 → 40 Hz at 1°,
//! sampled at 4 kHz, through three analytic systems (RK4 with 8 substeps
//! per sample, exact to < 1e-8 of the response), plus 1e-4° of white noise
//! on the response. Errors are the largest over the 1–30 Hz points each
//! estimator reports and trusts; runtime is the median of 5 of the whole
//! estimate of that record (ours: the report's own path, the band, the
//! estimate and the points; scipy: `csd` and `welch`, timed inside Python).

#[allow(dead_code)]
#[path = "../tests/support.rs"]
mod support;

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Instant;

use fmscope_analysis::measures::frf::{self, Estimator, FrequencyResponse, ResponsePoint};
use fmscope_analysis::measures::lpm::LocalOptions;
use fmscope_analysis::measures::report::{ReportOptions, sweep_points};
use serde_json::json;
use support::{
    Noise, TWO_PI, log_chirp, second_order_frf, second_order_peak, simulate_second_order, time_grid,
};

const FS: f64 = 4000.0;
const F0: f64 = 0.5;
const F1: f64 = 40.0;
const DUR: f64 = 30.0;
const NOISE_DEG: f64 = 1e-4;
/// The report's Welch segment: 4 s (0.25 Hz bins), 50 % overlap.
const NPERSEG: usize = 16_000;

struct Case {
    name: &'static str,
    y: Vec<f64>,
    truth: Box<dyn Fn(f64) -> (f64, f64)>,
    /// (frequency, height) of the resonance peak, if any.
    peak: Option<(f64, f64)>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// (max gain error %, max phase error °, points in 1–30 Hz).
fn errors(pts: &[(f64, f64, f64)], truth: &dyn Fn(f64) -> (f64, f64)) -> (f64, f64, usize) {
    let (mut eg, mut ep, mut n) = (0.0f64, 0.0f64, 0);
    for &(f, g, ph) in pts.iter().filter(|p| (1.0..=30.0).contains(&p.0)) {
        let (g0, ph0) = truth(f);
        eg = eg.max((g / g0 - 1.0).abs());
        // Compare phases modulo 360° (Welch's raw points are not unwrapped).
        let d = (ph - ph0 + 540.0).rem_euclid(360.0) - 180.0;
        ep = ep.max(d.abs());
        n += 1;
    }
    (100.0 * eg, ep, n)
}

fn trusted(fr: &FrequencyResponse) -> Vec<(f64, f64, f64)> {
    fr.points
        .iter()
        .filter_map(|p| Some((p.freq_hz, p.gain.get()?, p.phase_deg.get()?)))
        .collect()
}

fn scipy_h1(u: &[f64], y: &[f64]) -> serde_json::Value {
    let path = std::env::temp_dir().join(format!("fmscope-frf-bench-{}.f64", std::process::id()));
    let mut bytes = Vec::with_capacity(16 * u.len());
    for v in u.iter().chain(y) {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(&path, bytes).expect("write bench data");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/frf_peer.py");
    let mut child = Command::new("python3")
        .arg(script)
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3: install Python 3 and run scripts/setup");
    let req = json!({"fs": FS, "nperseg": NPERSEG, "noverlap": NPERSEG / 2, "repeats": 5});
    child
        .stdin
        .take()
        .unwrap()
        .write_all(req.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(
        out.status.success(),
        "frf_peer.py failed: {} -- run scripts/setup",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn main() {
    let t = time_grid((DUR * FS) as usize, FS);
    let chirp = log_chirp(F0, F1, DUR, 1.0);
    let u: Vec<f64> = t.iter().map(|&tt| chirp(tt)).collect();
    let noisy = |y: Vec<f64>, seed: u64| -> Vec<f64> {
        let mut nz = Noise::new(seed);
        y.into_iter().map(|v| v + NOISE_DEG * nz.gauss()).collect()
    };
    let wn = TWO_PI * 8.0;
    let td = 5.3e-3;
    let cases = vec![
        Case {
            name: "2nd order, 8 Hz, ζ 0.5",
            y: noisy(
                simulate_second_order(wn, 0.5, log_chirp(F0, F1, DUR, 1.0), &t, 8),
                1,
            ),
            truth: Box::new(move |f| second_order_frf(wn, 0.5, f)),
            peak: Some(second_order_peak(wn, 0.5)),
        },
        Case {
            name: "2nd order, 8 Hz, ζ 0.05",
            y: noisy(
                simulate_second_order(wn, 0.05, log_chirp(F0, F1, DUR, 1.0), &t, 8),
                2,
            ),
            truth: Box::new(move |f| second_order_frf(wn, 0.05, f)),
            peak: Some(second_order_peak(wn, 0.05)),
        },
        Case {
            name: "delay 5.3 ms",
            y: noisy(t.iter().map(|&tt| chirp(tt - td)).collect(), 3),
            truth: Box::new(move |f| (1.0, -360.0 * f * td)),
            peak: None,
        },
    ];
    let estimators = [
        ("fmscope local rational (default)", Estimator::default()),
        (
            "fmscope local polynomial",
            Estimator::Local(LocalOptions::polynomial()),
        ),
        ("fmscope Welch H1", Estimator::H1),
    ];
    println!(
        "FRF benchmark: log chirp {F0}–{F1} Hz, {DUR} s at {FS} Hz ({} samples), 1e-4° noise; errors over 1–30 Hz",
        t.len()
    );
    println!();
    println!(
        "| system | estimator | points 1–30 Hz | max gain error [%] | max phase error [°] | resonance (exact) | runtime [ms] | runtime / scipy H1 |"
    );
    println!("|---|---|---:|---:|---:|---|---:|---:|");
    let mut scipy_version = String::new();
    for c in &cases {
        let peak_text = |pts: &[(f64, f64, f64)]| -> String {
            let Some((fr, mr)) = c.peak else {
                return "—".into();
            };
            let f: Vec<f64> = pts.iter().map(|p| p.0).collect();
            let g: Vec<f64> = pts.iter().map(|p| p.1).collect();
            match frf::resonance(&f, &g) {
                Ok((m, fq)) => format!("{m:.4} at {fq:.3} Hz ({mr:.4} at {fr:.3})"),
                Err(e) => e.to_string(),
            }
        };
        let peer = scipy_h1(&u, &c.y);
        scipy_version = peer["scipy_version"].as_str().unwrap_or("?").to_string();
        let scipy_s = peer["elapsed_s"].as_f64().unwrap();
        let f = support::f64s(&peer["f"]);
        let g = support::f64s(&peer["gain"]);
        let ph = support::f64s(&peer["phase_deg"]);
        let pts: Vec<(f64, f64, f64)> = (0..f.len())
            .filter(|&k| (F0..=F1).contains(&f[k]))
            .map(|k| (f[k], g[k], ph[k]))
            .collect();
        let (eg, ep, n) = errors(&pts, &*c.truth);
        println!(
            "| {} | scipy Welch H1 | {n} | {eg:.4} | {ep:.4} | {} | {:.1} | 1 |",
            c.name,
            peak_text(&pts),
            1e3 * scipy_s,
        );
        for (label, est) in estimators {
            let opts = ReportOptions {
                estimator: est,
                ..ReportOptions::default()
            };
            let mut times = vec![];
            let mut fr = None;
            for _ in 0..5 {
                let t0 = Instant::now();
                let pts: Vec<ResponsePoint> = sweep_points(&t, &u, &c.y, FS, &opts).unwrap().points;
                let r = frf::summarise(est.name(), 1.0, &pts, opts.min_coherence);
                times.push(t0.elapsed().as_secs_f64());
                fr = Some(r);
            }
            let pts = trusted(&fr.unwrap());
            let (eg, ep, n) = errors(&pts, &*c.truth);
            let ours_s = median(times);
            println!(
                "| {} | {label} | {n} | {eg:.4} | {ep:.4} | {} | {:.1} | {:.2} |",
                c.name,
                peak_text(&pts),
                1e3 * ours_s,
                ours_s / scipy_s
            );
        }
    }
    println!();
    println!(
        "scipy {scipy_version}: csd + welch, nperseg {NPERSEG} (4 s, 0.25 Hz bins), 50 % overlap, all bins in {F0}–{F1} Hz; fmscope's Welch H1 uses the same segments on the sweep's band."
    );
}

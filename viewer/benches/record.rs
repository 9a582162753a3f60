//! How long recording a 10-minute 4 kHz run with two models and their
//! residuals takes, and how large the .rrd is, against the official rerun
//! Python SDK writing the same columns in the same run
//! (`benches/record_python.py`).
//!
//! `cargo bench -p fmscope-viewer --bench record` (needs `scripts/setup`).
//! Prints a table; the simulations (the run, the two models' subsystems)
//! are timed apart and are not part of the recording time.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use fmscope_analysis::checking::fit::RunData;
use fmscope_plant::{Model, Procedure, RunOptions, Simulation};
use fmscope_viewer::{Measured, ModelInput, Scene, SceneOptions, Sink};

const DURATION_S: f64 = 600.0;

fn table_run() -> RunData {
    let mut table = Model::default_axis();
    table.add_effect("valve_stiction").unwrap();
    let p = Procedure::parse("multisine 0.5 40 2 600").unwrap();
    let tr = Simulation::new(
        &table,
        &p,
        RunOptions {
            duration_s: Some(DURATION_S),
            ..Default::default()
        },
    )
    .unwrap()
    .run()
    .unwrap();
    let (signals, columns, _) = tr.into_parts();
    let mut t = Vec::new();
    let mut map = std::collections::BTreeMap::new();
    for (s, c) in signals.iter().zip(columns) {
        if s.name == "t" {
            t = c;
        } else {
            map.insert(s.name.to_string(), c);
        }
    }
    RunData {
        name: "ten_minutes.mcap".into(),
        test: "multisine 0.5 40 2 600".into(),
        t,
        signals: map,
    }
}

/// Every time-series entity of the scene with its series (one instance
/// each), as the Python peer gets them.
fn series<'a>(scene: &'a Scene) -> Vec<(String, Vec<&'a [f64]>)> {
    let mut out = Vec::new();
    for r in &scene.runs {
        for (name, col) in &r.data.signals {
            out.push((
                format!("runs/{}/signals/{name}", r.key),
                vec![col.as_slice()],
            ));
        }
        for ss in &r.subsystems {
            for o in &ss.outputs {
                let base = format!("runs/{}/{}/{}", r.key, ss.sub.name(), o.signal);
                if let Measured::Derived(m) = &o.measured {
                    out.push((format!("{base}/measured"), vec![m.as_slice()]));
                }
                out.push((
                    format!("{base}/model"),
                    o.models.iter().map(|m| m.predicted.as_slice()).collect(),
                ));
                out.push((
                    format!("{base}/residual"),
                    o.models.iter().map(|m| m.residual.as_slice()).collect(),
                ));
            }
        }
    }
    out
}

fn write_f64(path: &Path, v: &[f64]) {
    let mut b = Vec::with_capacity(v.len() * 8);
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
    std::fs::write(path, b).unwrap();
}

/// Median of `reps` timings of `f` [s], with what the last one returned.
fn median<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..reps {
        let t0 = Instant::now();
        last = Some(f());
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], last.unwrap())
}

/// Writes `series` with fmscope-viewer, then with the Python SDK, `reps`
/// times each: (Rust s, Rust MB, Python s, Python MB).
fn race(
    dir: &Path,
    tag: &str,
    t: &[f64],
    series: &[(String, Vec<&[f64]>)],
    reps: usize,
) -> (f64, f64, f64, f64) {
    let only = dir.join(format!("{tag}.rrd"));
    let (rust_s, _) = median(reps, || {
        let sink = Sink::Save(only.clone());
        let rec = fmscope_viewer::open(fmscope_viewer::App::Runs, &sink, None).unwrap();
        for (p, v) in series {
            fmscope_viewer::columns::send_many(&rec, p, t, v).unwrap();
        }
        fmscope_viewer::finish(&rec, &sink).unwrap();
    });
    let rust_mb = std::fs::metadata(&only).unwrap().len() as f64 / 1e6;
    std::fs::remove_file(&only).unwrap();
    // The same columns, row-major (the instances of each row together),
    // for the Python peer; loading them is not timed there.
    let cols = dir.join(format!("{tag}-cols"));
    std::fs::create_dir(&cols).unwrap();
    write_f64(&cols.join("t.f64"), t);
    let mut manifest = Vec::new();
    for (k, (p, v)) in series.iter().enumerate() {
        let rows: Vec<f64> = (0..t.len())
            .flat_map(|i| v.iter().map(move |s| s[i]))
            .collect();
        write_f64(&cols.join(format!("{k}.f64")), &rows);
        manifest
            .push(serde_json::json!({"entity": p, "file": format!("{k}.f64"), "width": v.len()}));
    }
    std::fs::write(
        cols.join("manifest.json"),
        serde_json::to_vec(&manifest).unwrap(),
    )
    .unwrap();
    let py_out = dir.join(format!("{tag}-python.rrd"));
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/benches/record_python.py"
        ))
        .arg(&cols)
        .arg(&py_out)
        .arg(fmscope_viewer::columns::SLICE_ROWS.to_string())
        .arg(reps.to_string())
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    std::fs::remove_dir_all(&cols).unwrap();
    std::fs::remove_file(&py_out).ok();
    (
        rust_s,
        rust_mb,
        py["seconds"].as_f64().unwrap(),
        py["bytes"].as_f64().unwrap() / 1e6,
    )
}

fn main() {
    const REPS: usize = 3;
    let t0 = Instant::now();
    let runs = [table_run()];
    let sim_s = t0.elapsed().as_secs_f64();
    let mut clean = Model::default_axis();
    clean.effects.retain(|e| e.name() != "valve_stiction");
    let mut sticky = Model::default_axis();
    sticky.add_effect("valve_stiction").unwrap();
    let models = [
        ModelInput::new("baseline", clean),
        ModelInput::new("with_valve_stiction", sticky),
    ];
    let t0 = Instant::now();
    let scene = Scene::compute(&runs, &models, &SceneOptions::default());
    let compute_s = t0.elapsed().as_secs_f64();
    let t = &runs[0].t;
    let n = t.len();
    let all = series(&scene);
    let count = |s: &[(String, Vec<&[f64]>)]| -> usize { s.iter().map(|(_, v)| v.len()).sum() };
    // The run's position, the two models' simulation of it (the loop) and
    // their residuals.
    let core: Vec<(String, Vec<&[f64]>)> = all
        .iter()
        .filter(|(p, _)| {
            p.ends_with("/signals/pos")
                || p.ends_with("/loop/pos/model")
                || p.ends_with("/loop/pos/residual")
        })
        .cloned()
        .collect();
    assert_eq!(count(&core), 5);
    let dir = tempfile::tempdir().unwrap();

    // The whole recording, as `fmscope view` writes it.
    let full = dir.path().join("full.rrd");
    let (full_s, _) = median(REPS, || {
        let sink = Sink::Save(full.clone());
        let rec = fmscope_viewer::open_scene(&sink, &scene).unwrap();
        scene.record(&rec).unwrap();
        fmscope_viewer::finish(&rec, &sink).unwrap();
    });
    let full_mb = std::fs::metadata(&full).unwrap().len() as f64 / 1e6;
    std::fs::remove_file(&full).unwrap();
    let (core_r, core_rmb, core_p, core_pmb) = race(dir.path(), "core", t, &core, REPS);
    let (all_r, all_rmb, all_p, all_pmb) = race(dir.path(), "all", t, &all, REPS);

    println!(
        "\nRecording a {:.0}-minute {:.0} Hz run ({n} samples) with two models and their residuals; median of {REPS}",
        DURATION_S / 60.0,
        (n - 1) as f64 / DURATION_S,
    );
    println!(
        "(simulating the run {sim_s:.2} s and the models' subsystems {compute_s:.2} s: not counted)\n"
    );
    println!(
        "| what | series | M samples | fmscope-viewer [s] | rerun-sdk Python [s] | Rust / Python | .rrd MB (Rust / Python) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let row = |what: &str, k: usize, r: f64, p: f64, rmb: f64, pmb: f64| {
        println!(
            "| {what} | {k} | {:.1} | {r:.2} | {p:.2} | {:.2} | {rmb:.0} / {pmb:.0} |",
            (k * n) as f64 / 1e6,
            r / p
        )
    };
    row(
        "position, its two models, their residuals",
        count(&core),
        core_r,
        core_p,
        core_rmb,
        core_pmb,
    );
    row(
        "every series `fmscope view` writes (18 signals, 6 outputs × 2 models × model and residual, 1 derived rate)",
        count(&all),
        all_r,
        all_p,
        all_rmb,
        all_pmb,
    );
    println!(
        "| the whole recording of `fmscope view` (those, plus blueprint, documents, lanes, Bode plot) | {} | {:.1} | {full_s:.2} | - | - | {full_mb:.0} / - |",
        count(&all),
        (count(&all) * n) as f64 / 1e6
    );
}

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

use fmscope_analysis::fit::RunData;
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

/// Every series of the scene with its values, as the Python peer gets them.
fn series<'a>(scene: &'a Scene) -> Vec<(String, &'a [f64])> {
    let mut out = Vec::new();
    for r in &scene.runs {
        for (name, col) in &r.data.signals {
            out.push((format!("runs/{}/signals/{name}", r.key), col.as_slice()));
        }
        for ss in &r.subsystems {
            for o in &ss.outputs {
                let base = format!("runs/{}/{}/{}", r.key, ss.sub.name(), o.signal);
                if let Measured::Derived(m) = &o.measured {
                    out.push((format!("{base}/measured"), m.as_slice()));
                }
                for m in &o.models {
                    out.push((format!("{base}/model/{}", m.label), m.predicted.as_slice()));
                    out.push((
                        format!("{base}/residual/{}", m.label),
                        m.residual.as_slice(),
                    ));
                }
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

fn main() {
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
    let series = series(&scene);
    let n = runs[0].t.len();
    let samples = series.len() * n;
    let dir = tempfile::tempdir().unwrap();

    // The whole recording, as `fmscope view` writes it.
    let full = dir.path().join("full.rrd");
    let sink = Sink::Save(full.clone());
    let t0 = Instant::now();
    let rec = fmscope_viewer::open("fmscope-bench", &sink, Some(scene.blueprint())).unwrap();
    scene.record(&rec).unwrap();
    fmscope_viewer::finish(&rec, &sink).unwrap();
    drop(rec);
    let full_s = t0.elapsed().as_secs_f64();
    let full_mb = std::fs::metadata(&full).unwrap().len() as f64 / 1e6;

    // The time series alone, the columns the Python peer writes.
    let only = dir.path().join("series.rrd");
    let sink = Sink::Save(only.clone());
    let t0 = Instant::now();
    let rec = fmscope_viewer::open("fmscope-bench", &sink, None).unwrap();
    for (p, v) in &series {
        fmscope_viewer::columns::send(&rec, p, &runs[0].t, v).unwrap();
    }
    fmscope_viewer::finish(&rec, &sink).unwrap();
    drop(rec);
    let rust_s = t0.elapsed().as_secs_f64();
    let rust_mb = std::fs::metadata(&only).unwrap().len() as f64 / 1e6;

    // The Python SDK, same columns, same slices.
    let cols = dir.path().join("cols");
    std::fs::create_dir(&cols).unwrap();
    write_f64(&cols.join("t.f64"), &runs[0].t);
    let mut manifest = Vec::new();
    for (k, (p, v)) in series.iter().enumerate() {
        write_f64(&cols.join(format!("{k}.f64")), v);
        manifest.push(serde_json::json!({"entity": p, "file": format!("{k}.f64")}));
    }
    std::fs::write(
        cols.join("manifest.json"),
        serde_json::to_vec(&manifest).unwrap(),
    )
    .unwrap();
    let py_out = dir.path().join("python.rrd");
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/benches/record_python.py"
        ))
        .arg(&cols)
        .arg(&py_out)
        .arg(fmscope_viewer::columns::SLICE_ROWS.to_string())
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let py_s = py["seconds"].as_f64().unwrap();
    let py_mb = py["bytes"].as_f64().unwrap() / 1e6;

    println!(
        "\nRecording a {:.0}-minute {:.0} Hz run with two models and their residuals: {} series, {} samples ({:.1} M)",
        DURATION_S / 60.0,
        (n - 1) as f64 / DURATION_S,
        series.len(),
        samples,
        samples as f64 / 1e6
    );
    println!(
        "(simulating the run {sim_s:.2} s and the models' subsystems {compute_s:.2} s, not counted)\n"
    );
    println!("| writer | what | seconds | .rrd MB | M samples/s |");
    println!("|---|---|---|---|---|");
    let row = |w: &str, what: &str, s: f64, mb: f64| {
        println!(
            "| {w} | {what} | {s:.2} | {mb:.0} | {:.1} |",
            samples as f64 / s / 1e6
        )
    };
    row(
        "fmscope-viewer (Rust)",
        "the whole recording (`fmscope view`)",
        full_s,
        full_mb,
    );
    row(
        "fmscope-viewer (Rust)",
        "the time series only",
        rust_s,
        rust_mb,
    );
    row(
        "rerun-sdk 0.36.3 (Python)",
        "the same time series",
        py_s,
        py_mb,
    );
    println!(
        "\nRust / Python time: {:.2} (the time series); whole recording {:.2} s (target < 2 s)",
        rust_s / py_s,
        full_s
    );
}

//! Helpers of the viewer's tests: simulated runs, the official rerun
//! reader, the rerun binary of the pip package.

use std::path::{Path, PathBuf};
use std::process::Command;

use fmscope_analysis::checking::fit::RunData;
use fmscope_plant::{Model, Procedure, RunOptions, Simulation};

/// `test` run for `duration_s` on `model`, as the analysis sees a log.
pub fn run(model: &Model, name: &str, test: &str, duration_s: f64) -> RunData {
    let p = Procedure::parse(test).expect("test grammar");
    let tr = Simulation::new(
        model,
        &p,
        RunOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .expect("valid run")
    .run()
    .expect("finite");
    let (signals, columns, meta) = tr.into_parts();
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
        name: name.into(),
        test: meta
            .iter()
            .find(|(k, _)| k == "test")
            .map(|(_, v)| v.clone())
            .unwrap_or_default(),
        t,
        signals: map,
    }
}

/// The default axis with a sticky valve (levels off the catalogue's).
pub fn sticky() -> Model {
    let mut m = Model::default_axis();
    m.add_effect("valve_stiction").unwrap();
    m.with_params(&[
        ("effects.valve_stiction.static_frac", 0.02),
        ("effects.valve_stiction.coulomb_frac", 0.012),
    ])
    .unwrap()
}

/// The official SDK's summary of an .rrd (`py/read_rrd.py`), with the
/// named entities' times [ns] and values dumped into `dir`.
pub fn read_rrd(path: &Path, dir: &Path, dump: &[String]) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/read_rrd.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(path)
        .arg(dir)
        .args(
            dump.iter()
                .map(|p| format!("/{}", p.trim_start_matches('/'))),
        )
        .output()
        .expect("python3 (scripts/setup installs rerun-sdk)");
    assert!(
        out.status.success(),
        "read_rrd.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json")
}

/// Dumped series `k` of [`read_rrd`]: (times [ns], values).
pub fn dumped(dir: &Path, k: usize) -> (Vec<i64>, Vec<f64>) {
    let t = std::fs::read(dir.join(format!("{k}.t"))).unwrap();
    let v = std::fs::read(dir.join(format!("{k}.v"))).unwrap();
    (
        t.chunks(8)
            .map(|b| i64::from_le_bytes(b.try_into().unwrap()))
            .collect(),
        v.chunks(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect(),
    )
}

/// The real `rerun` binary of the pip package (not its Python wrapper,
/// which can leave the binary running when killed).
pub fn rerun_bin() -> PathBuf {
    let out = Command::new("python3")
        .args([
            "-c",
            "import os, rerun_cli; print(os.path.join(rerun_cli.__path__[0], 'rerun'))",
        ])
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "rerun-sdk is not installed: run scripts/setup"
    );
    PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
}

/// A TCP port free just now on 127.0.0.1.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

//! What the viewer writes, read back by the official rerun SDK.

use fmscope_analysis::checking::fit::RunData;
use fmscope_plant::Model;
use fmscope_viewer::{Measured, ModelInput, Scene, SceneOptions, Sink};

use crate::support::{dumped, read_rrd, run, sticky};

/// Two runs of a sticky table (a step and a multisine), the clean model and
/// the sticky one side by side.
fn scene_runs() -> Vec<RunData> {
    let table = sticky();
    vec![
        run(&table, "step 10.mcap", "step 10", 1.5),
        run(&table, "multisine.mcap", "multisine 1 40 1.5 4", 4.0),
    ]
}

fn models() -> Vec<ModelInput> {
    vec![
        ModelInput::new("baseline", Model::default_axis()),
        ModelInput::new("with_valve_stiction", sticky()),
    ]
}

fn write(scene: &Scene, path: &std::path::Path) {
    let sink = Sink::Save(path.to_path_buf());
    let rec = fmscope_viewer::open_scene(&sink, &scene).unwrap();
    scene.record(&rec).unwrap();
    fmscope_viewer::finish(&rec, &sink).unwrap();
}

/// The recording id is the scene's content: the same runs and models
/// computed again give the same id (a viewer shown the view twice holds
/// one recording), one sample changed or another model gives another; a
/// scene with a diagnosis is of its own application.
#[test]
fn inv_recording_id_follows_the_runs_and_models_and_the_kind_its_application() {
    let runs = scene_runs();
    let models = models();
    let opts = SceneOptions {
        measures: false,
        ..SceneOptions::default()
    };
    let a = Scene::compute(&runs, &models, &opts);
    let b = Scene::compute(&runs, &models, &opts);
    assert_eq!(a.recording_id(), b.recording_id());
    assert!(
        a.recording_id().starts_with("fmscope-"),
        "{}",
        a.recording_id()
    );
    let mut changed = runs.clone();
    changed[1].signals.get_mut("pos").unwrap()[100] += 1e-9;
    let c = Scene::compute(&changed, &models, &opts);
    assert_ne!(a.recording_id(), c.recording_id());
    let d = Scene::compute(&runs, &models[..1], &opts);
    assert_ne!(a.recording_id(), d.recording_id());
    assert_eq!(a.app(), fmscope_viewer::App::Runs);
    let mut e = Scene::compute(&runs, &models, &opts);
    e.documents.diagnosis = Some("ranking".into());
    assert_eq!(e.app(), fmscope_viewer::App::Diagnosis);
    assert_ne!(e.app().id(), a.app().id());
}

#[test]
fn val_rerun_sdk_reads_back_entities_timelines_counts_and_values() {
    let runs = scene_runs();
    let models = models();
    let scene = Scene::compute(&runs, &models, &SceneOptions::default());
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two.rrd");
    write(&scene, &path);

    let pos = "runs/step_10/signals/pos".to_string();
    let dp = "runs/step_10/signals/dp".to_string();
    let model_dp = "runs/step_10/valve/dp/model".to_string();
    let resid_dp = "runs/step_10/valve/dp/residual".to_string();
    let rate = "runs/multisine/load/rate/measured".to_string();
    let dump = vec![pos, dp, model_dp, resid_dp, rate];
    let v = read_rrd(&path, dir.path(), &dump);
    assert_eq!(v["recordings"], 1);
    assert_eq!(v["blueprints"], 1, "the recording holds its blueprint");
    // A view of runs, under the id its content makes, saying what it holds.
    assert_eq!(v["stores"][0]["application_id"], "fmscope-runs");
    assert_eq!(v["stores"][0]["recording_id"], scene.recording_id());
    let props = &v["entities"]["/__properties/runs/step_10"];
    assert!(
        props["components"].as_array().is_some_and(|c| c
            .iter()
            .any(|c| c.as_str().is_some_and(|c| c.contains("test")))),
        "{props}"
    );
    assert!(v["entities"]["/__properties/models/with_valve_stiction"].is_object());
    let ents = &v["entities"];

    // Every time series: on the `t` timeline, one row per sample with one
    // instance per model, and the same sum of values as written (the sum
    // of up to 32 000 doubles in another order: 1e-12 relative per value,
    // far above rounding, far below any lost or changed sample).
    let series = scene.series_entities();
    assert!(series.len() > 40, "{}", series.len());
    let sum_of = |path: &str| -> f64 {
        for r in &scene.runs {
            for (name, col) in &r.data.signals {
                if path == format!("runs/{}/signals/{name}", r.key) {
                    return col.iter().sum();
                }
            }
            for ss in &r.subsystems {
                for o in &ss.outputs {
                    let base = format!("runs/{}/{}/{}", r.key, ss.sub.name(), o.signal);
                    if let Measured::Derived(m) = &o.measured
                        && path == format!("{base}/measured")
                    {
                        return m.iter().sum();
                    }
                    if path == format!("{base}/model") {
                        return o
                            .models
                            .iter()
                            .map(|m| m.predicted.iter().sum::<f64>())
                            .sum();
                    }
                    if path == format!("{base}/residual") {
                        return o
                            .models
                            .iter()
                            .map(|m| m.residual.iter().sum::<f64>())
                            .sum();
                    }
                }
            }
        }
        panic!("{path} not in the scene")
    };
    for (p, n, w) in &series {
        let e = &ents[format!("/{p}")];
        assert_eq!(e["static"], false, "{p}");
        assert_eq!(e["timelines"], serde_json::json!(["t"]), "{p}");
        assert_eq!(e["scalars"]["rows"].as_u64(), Some(*n as u64), "{p}");
        assert_eq!(e["scalars"]["width"].as_u64(), Some(*w as u64), "{p}");
        assert_eq!(e["scalars"]["uniform_width"], true, "{p}");
        let want = sum_of(p);
        let got = e["scalars"]["sum"].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-12 * want.abs().max(1.0) * (n * w) as f64,
            "{p}: sum {got} vs {want}"
        );
    }
    // The legend names each model's instance, in order.
    assert_eq!(
        ents["/runs/step_10/valve/dp/model"]["names"],
        serde_json::json!(["baseline", "with_valve_stiction"])
    );
    // Both models in every subsystem of both runs.
    assert!(series.iter().filter(|(_, _, w)| *w == 2).count() >= 2 * 2 * 6);
    // Bit for bit: times (the run's seconds to whole ns, as rerun rounds)
    // and values of a signal, a model, a residual and a derived rate.
    let step = &scene.runs[0];
    let ms = &scene.runs[1];
    let ns = |t: &[f64]| -> Vec<i64> { t.iter().map(|t| (t * 1e9).round() as i64).collect() };
    let (t, got) = dumped(dir.path(), 0);
    assert_eq!(t, ns(&step.data.t));
    assert_eq!(got, step.data.signals["pos"]);
    let valve = step
        .subsystems
        .iter()
        .find(|s| s.sub.name() == "valve")
        .unwrap();
    let out = &valve.outputs[0];
    assert_eq!(out.models[0].label, "baseline");
    assert_eq!(out.models[1].label, "with_valve_stiction");
    let (_, measured_dp) = dumped(dir.path(), 1);
    let (_, model) = dumped(dir.path(), 2);
    let (_, resid) = dumped(dir.path(), 3);
    // Row-major, one instance per model in the order given.
    let col = |x: &[f64], k: usize| -> Vec<f64> { x.iter().skip(k).step_by(2).copied().collect() };
    for (k, m) in out.models.iter().enumerate() {
        assert_eq!(col(&model, k), m.predicted, "{}", m.label);
        assert_eq!(col(&resid, k), m.residual, "{}", m.label);
        // The residual drawn is the measurement drawn minus the model drawn.
        for ((r, p), y) in col(&resid, k).iter().zip(col(&model, k)).zip(&measured_dp) {
            assert_eq!(*r, y - p);
        }
    }
    let load = ms
        .subsystems
        .iter()
        .find(|s| s.sub.name() == "load")
        .unwrap();
    let Measured::Derived(rate_w) = &load.outputs[0].measured else {
        panic!("the load's rate is derived from pos")
    };
    let (t, rate_r) = dumped(dir.path(), 4);
    assert_eq!(t, ns(&ms.data.t));
    assert_eq!(&rate_r, rate_w);

    // The failure lanes: a step series per (model, output, regime) with
    // intervals, rows = 2 per interval + start and end, values on the lane
    // or 0.8 above it.
    let mut lanes = 0;
    for (p, e) in ents.as_object().unwrap() {
        if !p.contains("/failing/") {
            continue;
        }
        lanes += 1;
        let n = e["scalars"]["n"].as_u64().unwrap();
        assert!(n >= 4 && n % 2 == 0, "{p}: {n} rows");
        let first = e["scalars"]["first"][0].as_f64().unwrap();
        assert_eq!(first.fract(), 0.0, "{p} starts on its lane");
        assert_eq!(
            e["scalars"]["last"][0].as_f64().unwrap(),
            first,
            "{p} ends on it"
        );
        let (lo, hi) = (first, first + 0.8);
        let sum = e["scalars"]["sum"].as_f64().unwrap();
        let k = (n - 2) / 2; // intervals
        assert!(
            (sum - (n as f64 * lo + k as f64 * (hi - lo))).abs() < 1e-9,
            "{p}"
        );
    }
    assert!(
        lanes >= 2,
        "the clean model fails somewhere on a sticky table"
    );
    // The error falling, as drawn: the sticky model's valve residual is
    // smaller than the clean model's on the sticky table's step.
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let (clean, with) = (rms(&col(&resid, 0)), rms(&col(&resid, 1)));
    assert!(
        with < 0.8 * clean,
        "with stiction {with} vs baseline {clean}"
    );

    // Documents: models side by side, fit per model, the measures with
    // pass/fail, a log line per step, the Bode plot of the multisine.
    let text = |p: &str| -> String {
        ents[p]["texts"]
            .as_array()
            .unwrap_or_else(|| panic!("{p} missing"))
            .iter()
            .map(|x| x.as_str().unwrap().to_string())
            .collect::<Vec<_>>()
            .join("\n")
    };
    let m = text("/documents/models");
    assert!(
        m.contains("baseline") && m.contains("with_valve_stiction") && m.contains("valve_stiction"),
        "{m}"
    );
    let s = text("/runs/step_10/valve/summary");
    assert!(
        s.contains("fit %") && s.contains("with_valve_stiction"),
        "{s}"
    );
    let meas = text("/runs/step_10/measures");
    assert!(meas.contains("Steps") && meas.contains("pass"), "{meas}");
    let steps = text("/runs/step_10/steps");
    assert!(
        steps.contains("step +10.00°") && steps.contains("[pass]"),
        "{steps}"
    );
    assert_eq!(
        ents["/runs/step_10/steps"]["timelines"],
        serde_json::json!(["t"])
    );
    for p in [
        "/runs/multisine/frf/gain/amp_0",
        "/runs/multisine/frf/phase/amp_0",
        "/runs/multisine/frf/gain/grid",
        "/runs/multisine/frf/gain/amp_0/spec_upper",
        "/runs/multisine/frf/phase/amp_0/spec",
    ] {
        assert_eq!(ents[p]["static"], true, "{p}: {}", ents[p]);
    }
    let meas = text("/runs/multisine/measures");
    assert!(
        meas.contains("bandwidth") && meas.contains("Eq. 2"),
        "{meas}"
    );
}

/// A log without `drive`: the views that need it (compensator, valve) say
/// so in the recording and in the warnings; everything else is written.
#[test]
fn inv_a_log_without_a_signal_says_what_is_missing_and_writes_the_rest() {
    let mut runs = vec![run(&sticky(), "no drive.csv", "sine 1 3", 2.0)];
    runs[0].signals.remove("drive");
    let models = models();
    let scene = Scene::compute(&runs, &models, &SceneOptions::default());
    for sub in ["compensator", "valve"] {
        assert!(
            scene
                .warnings
                .iter()
                .any(|w| w.contains(sub) && w.contains("`drive`")),
            "{sub}: {:?}",
            scene.warnings
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nodrive.rrd");
    write(&scene, &path);
    let v = read_rrd(&path, dir.path(), &[]);
    let ents = &v["entities"];
    for sub in ["compensator", "valve"] {
        let t = ents[format!("/runs/no_drive/{sub}/summary")]["texts"][0]
            .as_str()
            .unwrap()
            .to_string();
        assert!(t.contains("not shown") && t.contains("`drive`"), "{t}");
    }
    let w = ents["/documents/warnings"]["texts"][0].as_str().unwrap();
    assert!(w.contains("drive"), "{w}");
    let missing = ents["/runs/no_drive/signals/missing"]["texts"][0]
        .as_str()
        .unwrap();
    assert!(missing.contains("`drive`"), "{missing}");
    // The load and the loop need no drive: drawn, with every sample.
    let n = runs[0].t.len() as u64;
    for (p, w) in [
        ("/runs/no_drive/load/rate/model", 2),
        ("/runs/no_drive/loop/pos/residual", 2),
        ("/runs/no_drive/signals/pos", 1),
    ] {
        assert_eq!(ents[p]["scalars"]["rows"].as_u64(), Some(n), "{p}");
        assert_eq!(ents[p]["scalars"]["width"], w, "{p}");
    }
    assert!(ents.get("/runs/no_drive/valve/dp/model").is_none());
}

/// A replay sends the same samples as a recording, slice by slice.
#[test]
fn inv_replay_sends_every_sample_once() {
    let runs = vec![run(&sticky(), "step 10.mcap", "step 10", 1.5)];
    let models = models();
    let scene = Scene::compute(&runs, &models, &SceneOptions::default());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("replay.rrd");
    let sink = Sink::Save(path.clone());
    let rec = fmscope_viewer::open_scene(&sink, &scene).unwrap();
    let mut slices = 0;
    // 40× the recorded pace: 1.5 s of run in about 40 ms.
    let took = fmscope_viewer::stream::replay(&rec, &scene, 40.0, |_, _| slices += 1).unwrap();
    fmscope_viewer::finish(&rec, &sink).unwrap();
    // 1.5 s in slices of 50 ms: 30 (31 with the last sample's own).
    assert!((30..=31).contains(&slices), "{slices}");
    // Paced: not faster than 1.5 s / 40 (less the last slice's 50 ms).
    assert!(took.as_secs_f64() >= (1.5 - 0.05) / 40.0, "{took:?}");
    let v = read_rrd(&path, dir.path(), &[]);
    for (p, n, w) in scene.series_entities() {
        assert_eq!(
            v["entities"][format!("/{p}")]["scalars"]["n"].as_u64(),
            Some((n * w) as u64),
            "{p}"
        );
    }
}

//! `fmscope serve`: a real server on loopback (the `fmscope` binary) and a
//! real HTTP client (ureq), end to end against the CLI's own numbers for
//! the same files; bad input; faults (kill -9 during an upload and a job).

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn fmscope(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fmscope"))
        .args(args)
        .output()
        .expect("run fmscope");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A server process on a free loopback port, killed (SIGKILL) when dropped.
pub struct Server {
    child: Child,
    pub base: String,
}

/// `cmd` started with its stdout piped, and the first line it prints (the
/// address a server listens on, the name a worker runs as).
pub fn spawn_first_line(mut cmd: Command) -> (Child, String) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("fmscope serve starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    (child, line)
}

impl Server {
    pub fn start(dir: &Path, extra: &[&str]) -> Server {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_fmscope"));
        cmd.args(["serve", "--data-dir", dir.to_str().unwrap()])
            .args(["--listen", "127.0.0.1:0"])
            .args(extra);
        let (child, line) = spawn_first_line(cmd);
        let base = line
            .split_whitespace()
            .find(|w| w.starts_with("http://"))
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .to_string();
        Server { child, base }
    }

    /// SIGKILL: no chance to clean up.
    pub fn kill9(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn token(dir: &Path, scope: &str) -> String {
    let (code, out, err) = fmscope(&[
        "serve",
        "token",
        "create",
        "--data-dir",
        dir.to_str().unwrap(),
        "--scope",
        scope,
    ]);
    assert_eq!(code, 0, "{err}");
    let t = out.trim().to_string();
    assert!(t.starts_with("fms_") && t.len() > 40, "{t}");
    t
}

/// An agent that returns 4xx/5xx answers instead of erring on them.
pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(300)))
        .build()
        .into()
}

/// (status, body bytes).
pub fn get(a: &ureq::Agent, url: &str, token: Option<&str>) -> (u16, Vec<u8>) {
    let mut r = a.get(url);
    if let Some(t) = token {
        r = r.header("Authorization", &format!("Bearer {t}"));
    }
    let resp = r.call().unwrap();
    let status = resp.status().as_u16();
    let mut body = Vec::new();
    resp.into_body()
        .into_reader()
        .read_to_end(&mut body)
        .unwrap();
    (status, body)
}

pub fn get_json(a: &ureq::Agent, url: &str) -> Value {
    let (s, b) = get(a, url, None);
    assert_eq!(s, 200, "{url}: {}", String::from_utf8_lossy(&b));
    serde_json::from_slice(&b).unwrap()
}

/// POST raw bytes: (status, JSON answer).
pub fn post(a: &ureq::Agent, url: &str, token: Option<&str>, body: &[u8]) -> (u16, Value) {
    let mut r = a.post(url);
    if let Some(t) = token {
        r = r.header("Authorization", &format!("Bearer {t}"));
    }
    let resp = r.send(body).unwrap();
    let status = resp.status().as_u16();
    let text = resp.into_body().read_to_string().unwrap();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// DELETE: (status, JSON answer).
pub fn delete(a: &ureq::Agent, url: &str, token: Option<&str>) -> (u16, Value) {
    let mut r = a.delete(url);
    if let Some(t) = token {
        r = r.header("Authorization", &format!("Bearer {t}"));
    }
    let resp = r.call().unwrap();
    let status = resp.status().as_u16();
    let text = resp.into_body().read_to_string().unwrap();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

pub fn upload(s: &Server, a: &ureq::Agent, tok: &str, file: &Path) -> (u16, Value) {
    let name = file.file_name().unwrap().to_str().unwrap();
    post(
        a,
        &s.url(&format!("/api/v1/runs?name={name}")),
        Some(tok),
        &std::fs::read(file).unwrap(),
    )
}

/// Polls a job until it is done or failed.
pub fn wait_job(s: &Server, a: &ureq::Agent, id: i64, within: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let j = get_json(a, &s.url(&format!("/api/v1/jobs/{id}")));
        if j["status"] == "done" || j["status"] == "failed" {
            return j;
        }
        assert!(t0.elapsed() < within, "job {id} not finished: {j}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

pub fn submit(s: &Server, a: &ureq::Agent, tok: &str, kind: &str, model: i64, runs: &[i64]) -> i64 {
    submit_job(
        s,
        a,
        tok,
        &serde_json::json!({"kind": kind, "model": model, "runs": runs}),
    )
}

/// [`submit`] of a whole job request (`options` and all).
pub fn submit_job(s: &Server, a: &ureq::Agent, tok: &str, job: &Value) -> i64 {
    let body = job.to_string();
    let (st, v) = post(a, &s.url("/api/v1/jobs"), Some(tok), body.as_bytes());
    assert_eq!(st, 202, "{v}");
    // The answer reads the job back after inserting it, and a worker
    // polling the queue may claim it in between (seen on 2 busy cores with
    // the PostgreSQL queue): queued or already running, never anything else.
    assert!(
        matches!(v["status"].as_str(), Some("queued" | "running")),
        "{v}"
    );
    v["id"].as_i64().unwrap()
}

/// `a` equals `b` as JSON, numbers within 1e-12 relative.
pub fn assert_close(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1e-300),
                "{at}: {x} vs {y}"
            );
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                assert_close(p, q, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}: keys"
            );
            for (k, p) in x {
                assert_close(p, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

/// Files under `dir/blobs` and `dir/tmp`.
pub fn stored_files(dir: &Path) -> (usize, usize) {
    fn count(p: &Path) -> usize {
        std::fs::read_dir(p).map_or(0, |rd| {
            rd.flatten()
                .map(|e| {
                    if e.path().is_dir() {
                        count(&e.path())
                    } else {
                        1
                    }
                })
                .sum()
        })
    }
    (count(&dir.join("blobs")), count(&dir.join("tmp")))
}

/// The model of the CLI's fit end-to-end test: the default axis with J
/// mistuned to 1.6 kg·m² and free.
fn mistuned_model() -> String {
    let (code, model, _) = fmscope(&["model", "--default", "--effects", "orifice_nonlinearity"]);
    assert_eq!(code, 0);
    model.replace("inertia_kg_m2 = 1.0", "inertia_kg_m2 = 1.6")
        + "\n[[fit.free]]\npath = \"load.inertia_kg_m2\"\nmin = 0.2\nmax = 5.0\n"
}

/// Simulated logs in three containers (as the CLI's fit test).
fn simulated(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for (test, file) in [
        ("step 10", "a.mcap"),
        ("chirp 1 40 2 4", "b.parquet"),
        ("multisine 1 30 2 3", "held.csv"),
    ] {
        let p = dir.join(file);
        let (code, _, err) = fmscope(&["simulate", "--test", test, "--out", p.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        out.push(p);
    }
    out
}

/// Upload → list → metrics → fit job → diagnose job → report → .rrd, each
/// number the CLI's for the same files.
#[test]
fn val_cli_serve_end_to_end_gives_the_cli_numbers() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let logs = simulated(work.path());
    let model_path = work.path().join("m.toml");
    std::fs::write(&model_path, mistuned_model()).unwrap();
    let w = token(&data, "write");
    let s = Server::start(&data, &[]);
    let a = agent();

    // Upload: 201 with an id; the same file again is the same run (200).
    let mut ids = Vec::new();
    for f in &logs {
        let (st, v) = upload(&s, &a, &w, f);
        assert_eq!(st, 201, "{v}");
        assert_eq!(v["created"], true);
        ids.push(v["id"].as_i64().unwrap());
    }
    let (st, v) = upload(&s, &a, &w, &logs[0]);
    assert_eq!(st, 200, "{v}");
    assert_eq!(
        (v["id"].as_i64(), v["created"].as_bool()),
        (Some(ids[0]), Some(false))
    );
    let formats: Vec<String> = ids
        .iter()
        .map(|id| {
            get_json(&a, &s.url(&format!("/api/v1/runs/{id}")))["format"]
                .as_str()
                .unwrap()
                .into()
        })
        .collect();
    assert_eq!(
        formats,
        ["mcap", "parquet", "csv"],
        "detected from the content"
    );

    // List and filter.
    let list = get_json(&a, &s.url("/api/v1/runs"));
    assert_eq!(list["runs"].as_array().unwrap().len(), 3);
    let steps = get_json(&a, &s.url("/api/v1/runs?test=step"));
    let steps: Vec<i64> = steps["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_i64().unwrap())
        .collect();
    assert_eq!(steps, [ids[0]]);
    let none = get_json(&a, &s.url("/api/v1/runs?axis=nonexistent"));
    assert!(none["runs"].as_array().unwrap().is_empty());
    let detail = get_json(&a, &s.url(&format!("/api/v1/runs/{}", ids[0])));
    assert!(
        detail["signals"]
            .as_array()
            .unwrap()
            .iter()
            .any(|x| x == "pos"),
        "{detail}"
    );

    // Metrics: the CLI's `metrics --json` entry for the same file (the
    // same function on the same samples; 1e-12 relative only for the JSON
    // text's decimal-to-f64 parse, see `assert_close`).
    for (id, f) in ids.iter().zip(&logs) {
        let (code, out, err) = fmscope(&["metrics", "--json", f.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        let cli: Value = serde_json::from_str(&out).unwrap();
        let srv = get_json(&a, &s.url(&format!("/api/v1/runs/{id}/metrics")));
        assert_close(&srv["report"], &cli[0]["report"], &f.display().to_string());
        assert_eq!(srv["axis"], cli[0]["axis"]);
        assert_eq!(srv["log"], f.file_name().unwrap().to_str().unwrap());
    }

    // The model, then a fit job on the first two runs.
    let (st, m) = post(
        &a,
        &s.url("/api/v1/models?name=axis1"),
        Some(w.as_str()),
        &std::fs::read(&model_path).unwrap(),
    );
    assert_eq!(st, 201, "{m}");
    assert_eq!(m["version"], 1);
    let fit = submit(&s, &a, &w, "fit", m["id"].as_i64().unwrap(), &ids[..2]);
    let job = wait_job(&s, &a, fit, Duration::from_secs(600));
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["progress"], 1.0);
    // The CLI's fit on the same files.
    let cli_fitted = work.path().join("fitted.toml");
    let (code, out, err) = fmscope(&[
        "fit",
        "--json",
        "--model",
        model_path.to_str().unwrap(),
        logs[0].to_str().unwrap(),
        logs[1].to_str().unwrap(),
        "--out",
        cli_fitted.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let cli_fit: Value = serde_json::from_str(&out).unwrap();
    let srv_fit = &job["result"];
    assert_eq!(
        srv_fit.as_array().unwrap().len(),
        cli_fit.as_array().unwrap().len()
    );
    for (x, y) in srv_fit
        .as_array()
        .unwrap()
        .iter()
        .zip(cli_fit.as_array().unwrap())
    {
        assert_eq!(x["subsystem"], y["subsystem"]);
        assert_eq!(x["iterations"], y["iterations"]);
        // Same code, same samples: the estimates agree to rounding (1e-9
        // relative leaves room for a different summation order only).
        for (p, q) in x["params"]
            .as_array()
            .unwrap()
            .iter()
            .zip(y["params"].as_array().unwrap())
        {
            let (u, v) = (p["value"].as_f64().unwrap(), q["value"].as_f64().unwrap());
            assert!((u - v).abs() <= 1e-9 * v.abs(), "{} {u} vs {v}", p["path"]);
        }
    }
    // The fitted model is stored as version 2 of the name, recording its runs.
    let fitted_id = job["out_model"].as_i64().unwrap();
    let fm = get_json(&a, &s.url(&format!("/api/v1/models/{fitted_id}")));
    assert_eq!(
        (fm["name"].as_str(), fm["version"].as_i64()),
        (Some("axis1"), Some(2))
    );
    let fitted_on: Vec<i64> = fm["fitted_on"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect();
    assert_eq!(fitted_on, &ids[..2]);
    let (st, toml) = get(
        &a,
        &s.url(&format!("/api/v1/models/{fitted_id}/toml")),
        None,
    );
    assert_eq!(st, 200);
    let srv_model = fmscope_plant::Model::from_toml(&String::from_utf8(toml).unwrap()).unwrap();
    let j = srv_model.param("load.inertia_kg_m2").unwrap();
    // As the CLI's test: J = 1 kg·m² recovered within 3 % from two runs.
    assert!((j - 1.0).abs() < 0.03, "{j}");

    // Diagnose with the fitted model on all three: the third is held out.
    // With the CLI's flags as the job's options: a bar only the
    // compensator's exact law meets (its error is 0), so on either side a
    // subsystem is within it exactly when its error is at most 1e-9, where
    // the default bar (0.05) would pass the others' few thousandths.
    let options = serde_json::json!({"max_adequate_error": 1e-9, "min_margin_pct": 4.0});
    let diag = submit_job(
        &s,
        &a,
        &w,
        &serde_json::json!({"kind": "diagnose", "model": fitted_id, "runs": ids, "options": options}),
    );
    let dj = wait_job(&s, &a, diag, Duration::from_secs(900));
    assert_eq!(dj["status"], "done", "{dj}");
    assert_eq!(dj["options"]["max_adequate_error"], 1e-9, "{dj}");
    let mut args = vec![
        "diagnose",
        "--json",
        "--max-adequate-error",
        "1e-9",
        "--min-margin-pct",
        "4",
        "--model",
        cli_fitted.to_str().unwrap(),
    ];
    args.extend(logs.iter().map(|p| p.to_str().unwrap()));
    let (code, out, err) = fmscope(&args);
    assert_eq!(code, 0, "{err}");
    let cli_d: Value = serde_json::from_str(&out).unwrap();
    let srv_d = &dj["result"];
    assert_eq!(srv_d["verdict"], cli_d["verdict"], "{srv_d}\n{cli_d}");
    for d in [srv_d, &cli_d] {
        let subs: Vec<&Value> = d["subsystems"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|x| x["error"].is_number())
            .collect();
        assert!(subs.iter().any(|x| x["within"] == false), "{d}");
        for x in subs {
            let within = x["error"].as_f64().unwrap() <= 1e-9;
            assert_eq!(x["within"], within, "{x}");
        }
    }
    assert_eq!(srv_d["held_out_runs"].as_array().unwrap().len(), 1);
    assert_eq!(srv_d["held_out_runs"][0], format!("run{}", ids[2]));
    let effects = |d: &Value| -> Vec<String> {
        d["ranking"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["effect"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(effects(srv_d), effects(&cli_d));
    for (x, y) in srv_d["ranking"]
        .as_array()
        .unwrap()
        .iter()
        .zip(cli_d["ranking"].as_array().unwrap())
    {
        let (u, v) = (
            x["error_after"].as_f64().unwrap(),
            y["error_after"].as_f64().unwrap(),
        );
        // As above: the same computation; 1e-9 relative for summation order.
        assert!(
            (u - v).abs() <= 1e-9 * v.abs().max(1e-12),
            "{} {u} vs {v}",
            x["effect"]
        );
    }

    // The recordings: the job's and a run's, read by the official SDK.
    for path in [
        format!("/api/v1/jobs/{diag}/recording.rrd"),
        format!("/api/v1/runs/{}/recording.rrd", ids[0]),
    ] {
        let (st, rrd) = get(&a, &s.url(&path), None);
        assert_eq!(st, 200, "{path}");
        let f = work.path().join("x.rrd");
        std::fs::write(&f, &rrd).unwrap();
        let r = crate::read_rrd(&f);
        assert!(
            !r["entities"].as_object().unwrap().is_empty(),
            "{path}: {r}"
        );
    }
    // The view link opens the web viewer on the recording.
    let no_redirect: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .max_redirects(0)
        .build()
        .into();
    let r = no_redirect
        .get(&s.url(&format!("/api/v1/jobs/{diag}/view")))
        .call()
        .unwrap();
    assert_eq!(r.status().as_u16(), 303);
    let loc = r.headers()["location"].to_str().unwrap().to_string();
    assert_eq!(
        loc,
        format!(
            "http://127.0.0.1:9090/?url={}",
            s.url(&format!("/api/v1/jobs/{diag}/recording.rrd"))
                .replace(':', "%3A")
                .replace('/', "%2F")
        )
    );
}

/// Each bad input gets its 4xx and stores nothing.
#[test]
fn inv_cli_serve_bad_input_is_refused_and_nothing_stored() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let good = work.path().join("a.mcap");
    let (code, _, err) = fmscope(&[
        "simulate",
        "--test",
        "step 2",
        "--duration",
        "3",
        "--out",
        good.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(&good).unwrap();
    let w = token(&data, "write");
    let r = token(&data, "read");
    // The limit above the good file (2 MB), below the oversized one.
    assert!(bytes.len() < 4 << 20, "{} bytes", bytes.len());
    let s = Server::start(&data, &["--max-upload-mb", "4"]);
    let a = agent();
    let nothing_stored = |what: &str| {
        let runs = get_json(&a, &s.url("/api/v1/runs"));
        assert!(
            runs["runs"].as_array().unwrap().is_empty(),
            "{what}: {runs}"
        );
        let models = get_json(&a, &s.url("/api/v1/models"));
        assert!(
            models["models"].as_array().unwrap().is_empty(),
            "{what}: {models}"
        );
        assert_eq!(stored_files(&data), (0, 0), "{what}: files left");
    };
    // (what, path, token, body, the status, a word of the message)
    type Case<'a> = (&'a str, String, Option<&'a str>, Vec<u8>, u16, &'a str);
    let cases: Vec<Case> = vec![
        (
            "truncated MCAP",
            "/api/v1/runs?name=cut.mcap".into(),
            Some(w.as_str()),
            bytes[..bytes.len() / 2].to_vec(),
            422,
            "cut.mcap",
        ),
        (
            "CSV without pos",
            "/api/v1/runs?name=nopos.csv".into(),
            Some(w.as_str()),
            b"t,demand_pos\n0,0\n0.001,0.1\n0.002,0.2\n".to_vec(),
            422,
            "pos",
        ),
        (
            "over the size limit",
            "/api/v1/runs?name=big.csv".into(),
            Some(w.as_str()),
            vec![b'1'; 5 << 20],
            413,
            "limit",
        ),
        (
            "no token",
            "/api/v1/runs?name=a.mcap".into(),
            None,
            bytes.clone(),
            401,
            "token",
        ),
        (
            "a read token",
            "/api/v1/runs?name=a.mcap".into(),
            Some(r.as_str()),
            bytes.clone(),
            403,
            "write token",
        ),
        (
            "an unknown token",
            "/api/v1/runs?name=a.mcap".into(),
            Some("fms_nope"),
            bytes.clone(),
            401,
            "unknown token",
        ),
        (
            "a path as the name",
            "/api/v1/runs?name=..%2F..%2Fetc%2Fpasswd".into(),
            Some(w.as_str()),
            bytes.clone(),
            400,
            "bare file name",
        ),
        (
            "binary junk",
            "/api/v1/runs?name=x.bin".into(),
            Some(w.as_str()),
            vec![0u8, 159, 146, 150, 0, 1, 2],
            415,
            "not MCAP",
        ),
        (
            "a model that does not parse",
            "/api/v1/models?name=m".into(),
            Some(w.as_str()),
            b"[load\ninertia_kg_m2 = ".to_vec(),
            422,
            "model m",
        ),
        (
            "a model with no token",
            "/api/v1/models?name=m".into(),
            None,
            b"".to_vec(),
            401,
            "token",
        ),
        (
            "a job with a read token",
            "/api/v1/jobs".into(),
            Some(r.as_str()),
            br#"{"kind":"fit","model":1,"runs":[1]}"#.to_vec(),
            403,
            "write token",
        ),
        (
            "a job of no kind",
            "/api/v1/jobs".into(),
            Some(w.as_str()),
            br#"{"kind":"bake","model":1,"runs":[1]}"#.to_vec(),
            400,
            "bake",
        ),
        (
            "a job on nothing",
            "/api/v1/jobs".into(),
            Some(w.as_str()),
            br#"{"kind":"fit","model":1,"runs":[1]}"#.to_vec(),
            404,
            "model 1",
        ),
        (
            "a diagnosis threshold out of range",
            "/api/v1/jobs".into(),
            Some(w.as_str()),
            br#"{"kind":"diagnose","model":1,"runs":[1],"options":{"min_reduction_pct":150}}"#
                .to_vec(),
            400,
            "options.min_reduction_pct",
        ),
        (
            "options for a job that takes none",
            "/api/v1/jobs".into(),
            Some(w.as_str()),
            br#"{"kind":"fit","model":1,"runs":[1],"options":{"max_iterations":5}}"#.to_vec(),
            400,
            "only a diagnose job",
        ),
        (
            "an option of no name",
            "/api/v1/jobs".into(),
            Some(w.as_str()),
            br#"{"kind":"diagnose","model":1,"runs":[1],"options":{"bogus":1}}"#.to_vec(),
            400,
            "bogus",
        ),
    ];
    for (what, path, tok, body, want, says) in cases {
        let (st, v) = post(&a, &s.url(&path), tok, &body);
        assert_eq!(st, want, "{what}: {v}");
        let msg = v["error"].as_str().unwrap_or_else(|| panic!("{what}: {v}"));
        assert!(msg.contains(says), "{what}: {msg}");
        nothing_stored(what);
    }
    // A read token reads; the good file then goes in with the write token.
    assert_eq!(get(&a, &s.url("/api/v1/runs"), Some(r.as_str())).0, 200);
    let (st, v) = upload(&s, &a, &w, &good);
    assert_eq!(st, 201, "{v}");
    assert_eq!(stored_files(&data), (1, 0));
    // The stored file is named by its content, never by the upload's name.
    let sha = v["run"]["sha256"].as_str().unwrap();
    assert!(data.join("blobs").join(&sha[..2]).join(sha).is_file());
    drop(s);

    // --private: every read needs a token too.
    let s = Server::start(&data, &["--private"]);
    assert_eq!(get(&a, &s.url("/api/v1/runs"), None).0, 401);
    assert_eq!(get(&a, &s.url("/api/v1/runs"), Some(r.as_str())).0, 200);
    drop(s);

    // The rate limit: 5 per second (bursts of 10) turns a burst of 40 away
    // in part, with 429 and Retry-After.
    let s = Server::start(&data, &["--rate-limit", "5"]);
    let codes: Vec<u16> = (0..40)
        .map(|_| get(&a, &s.url("/api/v1/runs"), None).0)
        .collect();
    let limited = codes.iter().filter(|&&c| c == 429).count();
    assert!(limited >= 20 && codes[0] == 200, "{codes:?}");
}

/// One process per data directory: while a server holds it, a second
/// server, a `--worker` and the token command refuse, naming the holder's
/// pid, and touch nothing (the scratch directory keeps what is in it);
/// once the holder is killed (`kill -9`: its lock file stays behind) the
/// next server starts and recovers as usual.
#[test]
fn inv_cli_serve_one_process_per_data_dir() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let d = data.to_str().unwrap();
    token(&data, "write");
    let s = Server::start(&data, &[]);
    let holder = format!("pid {} (fmscope serve)", s.child.id());
    let marker = data.join("tmp").join("in-flight");
    std::fs::write(&marker, b"an upload being written").unwrap();
    for args in [
        vec!["serve", "--data-dir", d, "--listen", "127.0.0.1:0"],
        vec!["serve", "--worker", "--data-dir", d],
        vec![
            "serve",
            "token",
            "create",
            "--data-dir",
            d,
            "--scope",
            "read",
        ],
    ] {
        let (code, out, err) = fmscope(&args);
        assert_ne!(code, 0, "{args:?} started beside the server: {out}");
        assert!(
            err.contains(&holder) && err.contains("one process per data directory"),
            "{args:?}: {err}"
        );
        assert!(marker.exists(), "{args:?} emptied the server's tmp/");
    }
    s.kill9();
    assert!(data.join("fmscope.lock").exists());
    let s = Server::start(&data, &[]);
    assert!(!marker.exists(), "the new holder's start empties tmp/");
    let (st, _) = get(&agent(), &s.url("/api/v1/runs"), None);
    assert_eq!(st, 200);
}

/// `DELETE /api/v1/jobs/{id}` cancels a queued job (a write token only;
/// a job that is not there is 404), and SIGTERM stops the server
/// gracefully: exit 0, and the next start finds the job as it was left.
/// (A running job's cancel and a shutdown's requeue are proved on the
/// worker itself, `service/src/jobs.rs`.)
#[test]
fn inv_cli_serve_cancels_a_job_and_stops_on_sigterm() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let logs = simulated(work.path());
    let w = token(&data, "write");
    let r = token(&data, "read");
    let a = agent();
    // No worker: the job stays queued until it is cancelled.
    let mut s = Server::start(&data, &["--workers", "0"]);
    let (st, v) = upload(&s, &a, &w, &logs[0]);
    assert_eq!(st, 201, "{v}");
    let run = v["id"].as_i64().unwrap();
    let (st, m) = post(
        &a,
        &s.url("/api/v1/models?name=axis1"),
        Some(w.as_str()),
        mistuned_model().as_bytes(),
    );
    assert_eq!(st, 201, "{m}");
    let id = submit(&s, &a, &w, "validate", m["id"].as_i64().unwrap(), &[run]);
    let url = s.url(&format!("/api/v1/jobs/{id}"));
    assert_eq!(delete(&a, &url, Some(&r)).0, 403);
    assert_eq!(delete(&a, &url, None).0, 401);
    let (st, v) = delete(&a, &url, Some(&w));
    assert_eq!((st, v["status"].as_str()), (200, Some("cancelled")), "{v}");
    assert_eq!(get_json(&a, &url)["status"], "cancelled");
    let (st, v) = delete(&a, &s.url("/api/v1/jobs/999"), Some(&w));
    assert_eq!(st, 404, "{v}");
    // The job list by status and kind, a page at a time.
    let count = |q: &str| {
        get_json(&a, &s.url(&format!("/api/v1/jobs?{q}")))["jobs"]
            .as_array()
            .unwrap()
            .len()
    };
    assert_eq!(count("status=cancelled"), 1);
    assert_eq!(count("status=queued"), 0);
    assert_eq!(count("kind=fit"), 0);
    let page = get_json(&a, &s.url("/api/v1/jobs?kind=validate&limit=1"));
    assert_eq!(
        (page["jobs"][0]["id"].as_i64(), page["next_offset"].as_i64()),
        (Some(id), Some(1))
    );
    let (st, b) = get(&a, &s.url("/api/v1/jobs?status=lost"), None);
    assert_eq!(st, 400);
    assert!(String::from_utf8_lossy(&b).contains("status=lost: expected one of queued"));
    // SIGTERM: a clean stop, exit 0.
    let pid = s.child.id() as i32;
    // SAFETY: kill(2) on the server this test started.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = s.child.try_wait().unwrap() {
            break st;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the server did not stop on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(0), "{status:?}");
    let s = Server::start(&data, &["--workers", "0"]);
    let j = get_json(&a, &s.url(&format!("/api/v1/jobs/{id}")));
    assert_eq!(
        (j["status"].as_str(), j["attempts"].as_i64()),
        (Some("cancelled"), Some(0)),
        "{j}"
    );
}

/// Options a server cannot honour are refused by name before anything is
/// touched, and the probes answer without a token even on a private
/// server (whose API still wants one).
#[test]
fn inv_cli_serve_refuses_bad_options_and_answers_its_probes() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let d = data.to_str().unwrap();
    for (args, says) in [
        (
            ["--rate-limit", "0"],
            "--rate-limit 0: expected a positive number",
        ),
        (
            ["--max-attempts", "0"],
            "--max-attempts 0: expected at least 1",
        ),
        (
            ["--job-timeout-s", "fit=soon"],
            "--job-timeout-s fit=soon: expected KIND=SECONDS",
        ),
        (["--job-timeout-s", "cook=60"], "unknown job kind `cook`"),
    ] {
        let mut all = vec!["serve", "--data-dir", d, "--listen", "127.0.0.1:0"];
        all.extend(args);
        let (code, _, err) = fmscope(&all);
        assert_ne!(code, 0, "{args:?}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!data.exists(), "{args:?} touched the data directory");
    }
    let s = Server::start(
        &data,
        &[
            "--private",
            "--job-timeout-s",
            "diagnose=60",
            "--max-attempts",
            "2",
        ],
    );
    let a = agent();
    assert_eq!(get(&a, &s.url("/healthz"), None), (200, b"ok\n".to_vec()));
    assert_eq!(get(&a, &s.url("/readyz"), None), (200, b"ready\n".to_vec()));
    assert_eq!(get(&a, &s.url("/api/v1/runs"), None).0, 401);
}

/// A stored file that went bad on the disk is never served: its recording
/// is a server error whose answer carries a request id (in the body and
/// the `X-Request-Id` header) and none of the server's internals (no path,
/// no hash), while a client's mistake still says what was wrong.
#[test]
fn inv_cli_serve_a_corrupt_file_is_a_server_error_without_internals() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let logs = simulated(work.path());
    let w = token(&data, "write");
    let a = agent();
    let s = Server::start(&data, &[]);
    let (st, v) = upload(&s, &a, &w, &logs[0]);
    assert_eq!(st, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let sha = v["run"]["sha256"].as_str().unwrap().to_string();
    let blob = data.join("blobs").join(&sha[..2]).join(&sha);
    let mut bytes = std::fs::read(&blob).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x20;
    std::fs::write(&blob, &bytes).unwrap();
    let resp = a
        .get(&s.url(&format!("/api/v1/runs/{id}/recording.rrd")))
        .call()
        .unwrap();
    assert_eq!(resp.status().as_u16(), 500);
    let header = resp.headers()["x-request-id"].to_str().unwrap().to_string();
    let body: Value = serde_json::from_str(&resp.into_body().read_to_string().unwrap()).unwrap();
    assert_eq!(body["request_id"], header.as_str());
    let e = body["error"].as_str().unwrap();
    assert!(e.contains("internal error") && e.contains(&header), "{e}");
    for internal in [data.to_str().unwrap(), sha.as_str(), "corrupt"] {
        assert!(!e.contains(internal), "the answer shows `{internal}`: {e}");
    }
    // A client's own mistake is told as it is, with its id.
    let (st, v) = get_job_404(&a, &s);
    assert_eq!(st, 404);
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("job 999 does not exist"),
        "{v}"
    );
    assert_eq!(v["request_id"].as_str().map(str::len), Some(16), "{v}");
}

fn get_job_404(a: &ureq::Agent, s: &Server) -> (u16, Value) {
    let (st, b) = get(a, &s.url("/api/v1/jobs/999"), None);
    (st, serde_json::from_slice(&b).unwrap())
}

/// A run's file comes back byte for byte, named as uploaded; on a private
/// server a HEAD needs a read token as a GET does (it tells whether a run
/// is there).
#[test]
fn inv_cli_serve_gives_back_the_uploaded_bytes_and_private_heads_need_a_token() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let logs = simulated(work.path());
    let w = token(&data, "write");
    let r = token(&data, "read");
    let a = agent();
    let s = Server::start(&data, &["--private"]);
    let (st, v) = upload(&s, &a, &w, &logs[0]);
    assert_eq!(st, 201, "{v}");
    let url = s.url(&format!("/api/v1/runs/{}/file", v["id"]));
    let resp = a
        .get(&url)
        .header("Authorization", &format!("Bearer {r}"))
        .call()
        .unwrap();
    assert_eq!(resp.status().as_u16(), 200);
    let name = logs[0].file_name().unwrap().to_str().unwrap();
    let disposition = resp.headers()["content-disposition"]
        .to_str()
        .unwrap()
        .to_string();
    assert_eq!(disposition, format!("attachment; filename=\"{name}\""));
    let mut got = Vec::new();
    resp.into_body()
        .into_reader()
        .read_to_end(&mut got)
        .unwrap();
    assert!(got == std::fs::read(&logs[0]).unwrap(), "the bytes differ");
    assert_eq!(get(&a, &s.url("/api/v1/runs/999/file"), Some(&r)).0, 404);
    // The run list a page at a time.
    for f in &logs[1..] {
        assert_eq!(upload(&s, &a, &w, f).0, 201);
    }
    let list = |q: &str| {
        let (st, b) = get(&a, &s.url(&format!("/api/v1/runs?{q}")), Some(&r));
        (st, serde_json::from_slice::<Value>(&b).unwrap())
    };
    let (_, first) = list("limit=2");
    assert_eq!(
        (
            first["runs"].as_array().unwrap().len(),
            first["next_offset"].as_i64()
        ),
        (2, Some(2))
    );
    let (_, last) = list("limit=2&offset=2");
    assert_eq!(last["runs"].as_array().unwrap().len(), 1);
    assert!(last["next_offset"].is_null(), "{last}");
    assert_ne!(first["runs"][1]["id"], last["runs"][0]["id"]);
    let (_, all) = list("");
    assert_eq!(
        (
            all["runs"].as_array().unwrap().len(),
            all["next_offset"].is_null()
        ),
        (3, true)
    );
    for (q, says) in [
        ("limit=0", "limit=0: expected 1 to 10000"),
        ("offset=-1", "offset=-1: expected 0"),
    ] {
        let (st, v) = list(q);
        assert_eq!(st, 400, "{q}");
        assert!(v["error"].as_str().unwrap().contains(says), "{q}: {v}");
    }
    let head = |token: Option<&str>| {
        let mut q = a.head(&s.url("/api/v1/runs"));
        if let Some(t) = token {
            q = q.header("Authorization", &format!("Bearer {t}"));
        }
        q.call().unwrap().status().as_u16()
    };
    assert_eq!(head(None), 401);
    assert_eq!(head(Some(&r)), 200);
}

/// `kill -9` in the middle of an upload and of a job: after a restart no
/// partial run or file, the job runs again to the result of an
/// uninterrupted run, and nothing stored before is lost.
#[test]
fn inv_cli_serve_survives_kill_9_during_upload_and_job() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let logs = simulated(work.path());
    let w = token(&data, "write");
    let a = agent();
    let s = Server::start(&data, &[]);
    let (st, v) = upload(&s, &a, &w, &logs[0]);
    assert_eq!(st, 201, "{v}");
    let first = v["id"].as_i64().unwrap();
    let (st, v) = upload(&s, &a, &w, &logs[1]);
    assert_eq!(st, 201, "{v}");
    let second = v["id"].as_i64().unwrap();
    let (st, m) = post(
        &a,
        &s.url("/api/v1/models?name=m"),
        Some(w.as_str()),
        mistuned_model().as_bytes(),
    );
    assert_eq!(st, 201, "{m}");
    let model = m["id"].as_i64().unwrap();
    let files_before = stored_files(&data).0;

    // Half of an upload, then SIGKILL.
    let bytes = std::fs::read(&logs[2]).unwrap();
    let addr = s.base.trim_start_matches("http://").to_string();
    let mut tcp = std::net::TcpStream::connect(&addr).unwrap();
    write!(
        tcp,
        "POST /api/v1/runs?name=held.csv HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {w}\r\nContent-Length: {}\r\n\r\n",
        bytes.len()
    )
    .unwrap();
    tcp.write_all(&bytes[..bytes.len() / 2]).unwrap();
    tcp.flush().unwrap();
    // Until the server holds part of it in its temporary file.
    let t0 = Instant::now();
    while stored_files(&data).1 == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the upload never reached the disk"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    s.kill9();
    drop(tcp);

    let s = Server::start(&data, &[]);
    let runs = get_json(&a, &s.url("/api/v1/runs"));
    let ids: Vec<i64> = runs["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids, [first, second], "no partial run");
    assert_eq!(stored_files(&data), (files_before, 0), "no partial file");

    // A fit job, killed while it runs.
    let job = submit(&s, &a, &w, "fit", model, &[first, second]);
    let t0 = Instant::now();
    loop {
        let j = get_json(&a, &s.url(&format!("/api/v1/jobs/{job}")));
        // Killed as soon as it runs: on a quiet machine the fit is short
        // (docs/measurements.md), and its progress moves only between
        // subsystems, so waiting for progress > 0 at a 50 ms poll let it
        // finish first.
        if j["status"] == "running" {
            break;
        }
        assert_ne!(
            j["status"], "done",
            "the job finished before it could be killed"
        );
        assert!(t0.elapsed() < Duration::from_secs(120), "{j}");
        std::thread::sleep(Duration::from_millis(5));
    }
    s.kill9();
    let s = Server::start(&data, &[]);
    let j = wait_job(&s, &a, job, Duration::from_secs(600));
    assert_eq!(j["status"], "done", "{j}");
    assert_eq!(j["attempts"], 2, "it ran again after the restart");
    // The same job uninterrupted: the same estimates and cost.
    let again = submit(&s, &a, &w, "fit", model, &[first, second]);
    let k = wait_job(&s, &a, again, Duration::from_secs(600));
    assert_eq!(k["attempts"], 1);
    for (x, y) in j["result"]
        .as_array()
        .unwrap()
        .iter()
        .zip(k["result"].as_array().unwrap())
    {
        assert_eq!(x["params"], y["params"]);
        assert_eq!(x["cost_end"], y["cost_end"]);
    }
    // Nothing stored before is lost: both runs, the model and its two fits.
    assert_eq!(
        get_json(&a, &s.url("/api/v1/runs"))["runs"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    let versions: Vec<i64> = get_json(&a, &s.url("/api/v1/models"))["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["version"].as_i64().unwrap())
        .collect();
    assert_eq!(versions, [1, 2, 3]);
}

/// The OpenAPI document names the interface that scripts rely on.
#[test]
fn inv_cli_serve_openapi_documents_the_interface() {
    let work = tempfile::tempdir().unwrap();
    let s = Server::start(&work.path().join("data"), &[]);
    let doc = get_json(&agent(), &s.url("/openapi.json"));
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."), "{doc}");
    let paths = doc["paths"].as_object().unwrap();
    for p in [
        "/api/v1/runs",
        "/api/v1/runs/{id}",
        "/api/v1/runs/{id}/metrics",
        "/api/v1/runs/{id}/recording.rrd",
        "/api/v1/jobs",
        "/api/v1/jobs/{id}",
        "/api/v1/models",
    ] {
        assert!(paths.contains_key(p), "{p} missing: {:?}", paths.keys());
    }
    assert!(paths["/api/v1/runs"]["post"]["responses"]["422"].is_object());
    assert!(paths["/api/v1/jobs/{id}"]["delete"]["responses"]["409"].is_object());
    for p in ["/api/v1/runs/{id}/file", "/healthz", "/readyz"] {
        assert!(paths.contains_key(p), "{p} missing");
    }
    assert_eq!(
        doc["components"]["securitySchemes"]["bearer"]["scheme"],
        "bearer"
    );
    // Valid for an independent reader: openapi-spec-validator
    // (requirements-test.txt), as a generated client would need it.
    let file = work.path().join("openapi.json");
    std::fs::write(&file, doc.to_string()).unwrap();
    let out = Command::new("python3")
        .args([
            "-c",
            "import sys; from openapi_spec_validator import validate; \
             from openapi_spec_validator.readers import read_from_filename; \
             validate(read_from_filename(sys.argv[1])[0])",
        ])
        .arg(&file)
        .output()
        .expect("python3 runs (scripts/setup installs openapi-spec-validator)");
    assert!(
        out.status.success(),
        "openapi-spec-validator refuses /openapi.json: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn chromium() -> &'static str {
    ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect("chromium is not installed: run scripts/setup")
}

/// Headless Chromium on `url`: `--dump-dom` (the DOM after the page's
/// scripts ran) or a screenshot into `shot`.
fn browse(url: &str, shot: Option<&Path>) -> String {
    let profile = tempfile::tempdir().unwrap();
    let mut c = Command::new(chromium());
    c.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--no-first-run",
        "--disable-sync",
        "--window-size=1280,1000",
    ])
    .arg(format!("--user-data-dir={}", profile.path().display()));
    match shot {
        Some(p) => c.arg(format!("--screenshot={}", p.display())),
        None => c.arg("--dump-dom"),
    };
    let out = c.arg(url).output().expect("chromium");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs of one table and axis with growing valve stiction: the trend
/// endpoint is `analysis::trend` of the same files (estimated on the
/// default axis, as the service does), it follows the runs as they
/// arrive, and the web page shows the runs, their measures and the trend
/// plot in a real browser (headless Chromium), with the viewer links.
#[test]
fn val_cli_serve_trend_and_page_follow_the_uploaded_runs() {
    use fmscope_analysis::stiction_estimate::{EstimateOptions, estimate_stiction};
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    // Four weekly runs of a sine dwell, the valve stickier each time.
    let levels = [0.004, 0.012, 0.022, 0.032];
    let mut files = Vec::new();
    for (k, s) in levels.iter().enumerate() {
        let p = work.path().join(format!("week{k}.mcap"));
        let (code, _, err) = fmscope(&[
            "simulate",
            "--effect",
            "valve_stiction",
            "--set",
            &format!("effects.valve_stiction.static_frac={s}"),
            "--set",
            &format!("effects.valve_stiction.coulomb_frac={}", s / 2.0),
            "--test",
            "sine 0.5 2",
            "--duration",
            "6",
            "--out",
            p.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        files.push(p);
    }
    let w = token(&data, "write");
    let s = Server::start(&data, &[]);
    let a = agent();
    let mut ids = Vec::new();
    let mut expected = Vec::new();
    for (k, f) in files.iter().enumerate() {
        let started = format!("2026-0{}-01T09:00:00Z", k + 1);
        let (st, v) = post(
            &a,
            &s.url(&format!(
                "/api/v1/runs?name=week{k}.mcap&table=fms-2&started_at={started}"
            )),
            Some(w.as_str()),
            &std::fs::read(f).unwrap(),
        );
        assert_eq!(st, 201, "{v}");
        let id = v["id"].as_i64().unwrap();
        assert_eq!(v["run"]["table"], "fms-2");
        assert_eq!(v["run"]["started_at"], started.as_str());
        ids.push(id);
        // What the analysis says of the same file.
        let log = fmscope_ingest::read(f, None).unwrap();
        let rd = fmscope_glue::run_data_of(&log, &format!("run{id}"));
        expected.push(
            estimate_stiction(
                &rd,
                &started,
                &fmscope_plant::Model::default_axis(),
                &EstimateOptions::default(),
            )
            .unwrap(),
        );
        // Updated as runs arrive: the trend lists every run so far.
        let tr = get_json(&a, &s.url("/api/v1/trend?table=fms-2&axis=inner"));
        assert_eq!(tr["runs"].as_array().unwrap().len(), k + 1, "{tr}");
    }
    let axis = fmscope_ingest::read(&files[0], None).unwrap().axis;
    assert_eq!(axis, "inner");
    let want =
        fmscope_analysis::trend::trend("fms-2", "inner", &expected, &Default::default()).unwrap();
    let got = get_json(&a, &s.url("/api/v1/trend?table=fms-2&axis=inner"));
    // The same estimates of the same samples, stored as JSON and read back:
    // equal but for the last bit of a float (serde_json's default parser
    // may round a decimal to the neighbouring f64), so 1e-12 relative.
    assert_close(&got, &serde_json::to_value(&want).unwrap(), "trend");
    // The estimates grow with the stiction simulated (Spearman ρ = 1 over
    // four levels 3x apart or more, each far above the estimate's spread).
    let est: Vec<f64> = got["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["estimate"].as_f64().unwrap_or(f64::NAN))
        .collect();
    assert!(est.windows(2).all(|p| p[1] > p[0]), "{est:?}");
    // Past the 0.02 default threshold: the alert names the first run above it.
    assert_eq!(got["alert"]["kind"], "threshold", "{got}");
    assert_eq!(get(&a, &s.url("/api/v1/trend?table=fms-2"), None).0, 400);

    // The page, in a real browser.
    let url = s.url("/?table=fms-2&axis=inner");
    let dom = browse(&url, None);
    assert!(dom.contains("fms-2 / inner — 4 run(s)"), "{dom}");
    assert_eq!(dom.matches("<tr class=\"run\"").count(), 4);
    assert_eq!(
        dom.matches("class=\"pt\"").count(),
        4,
        "one trend point per run"
    );
    assert!(dom.contains("ALERT (threshold)"), "{dom}");
    assert!(dom.contains("id=\"upload\""));
    for id in &ids {
        let link = format!(
            "http://127.0.0.1:9090/?url={}",
            s.url(&format!("/api/v1/runs/{id}/recording.rrd"))
                .replace(':', "%3A")
                .replace('/', "%2F")
        );
        assert!(dom.contains(&link), "no viewer link for run {id}");
    }
    let shot = work.path().join("page.png");
    browse(&url, Some(&shot));
    assert!(
        std::fs::metadata(&shot).unwrap().len() > 10_000,
        "a screenshot with content"
    );
    if std::env::var_os("FMSCOPE_UPDATE_SCREENSHOT").is_some() {
        let to = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/img/service-page.png");
        std::fs::copy(&shot, to).unwrap();
    }
}

/// The rerun web viewer of the pip package (`rerun_cli/rerun`, the binary
/// itself so that killing it ends it), in its own process group.
struct WebViewer(Child);

impl Drop for WebViewer {
    fn drop(&mut self) {
        // SAFETY: signalling the process group this test started.
        unsafe {
            libc::kill(-(self.0.id() as i32), libc::SIGKILL);
        }
        let _ = self.0.wait();
    }
}

/// The viewer tests' helpers: the pip package's `rerun` binary, free ports.
#[allow(dead_code)]
#[path = "../../../viewer/tests/support.rs"]
mod viewer_support;
use viewer_support::{free_port, rerun_bin};

fn wait_for_port(port: u16, within: Duration) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < within {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    false
}

/// A run's `view` link in a real browser: the redirect opens the rerun web
/// viewer, which fetches the run's .rrd from the service (the recording is
/// made on that first request, so a new file in the store proves the
/// viewer followed the link) and draws it.
#[test]
fn val_cli_serve_view_link_opens_the_web_viewer_on_the_recording() {
    use std::os::unix::process::CommandExt;
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let f = work.path().join("a.mcap");
    let (code, _, err) = fmscope(&[
        "simulate",
        "--test",
        "sine 1 3",
        "--duration",
        "3",
        "--out",
        f.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let rerun = rerun_bin();
    let (grpc, web) = (free_port(), free_port());
    let _viewer = WebViewer(
        Command::new(rerun)
            .args(["--web-viewer", "--bind", "127.0.0.1"])
            .args([
                "--port",
                &grpc.to_string(),
                "--web-viewer-port",
                &web.to_string(),
            ])
            .env("RERUN_ANALYTICS", "0")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("rerun binary"),
    );
    assert!(
        wait_for_port(web, Duration::from_secs(60)),
        "web viewer did not start"
    );
    let w = token(&data, "write");
    let s = Server::start(&data, &["--web-viewer", &format!("http://127.0.0.1:{web}")]);
    let a = agent();
    let (st, v) = upload(&s, &a, &w, &f);
    assert_eq!(st, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let before = stored_files(&data).0;
    let shot = work.path().join("viewer.png");
    let mut driver = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../viewer/tests/py/screenshot.py"
        ))
        .arg(chromium())
        .arg(s.url(&format!("/api/v1/runs/{id}/view")))
        .arg(&shot)
        .args(["1280", "800"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3");
    let mut to = driver.stdin.take().unwrap();
    let mut from = BufReader::new(driver.stdout.take().unwrap());
    let t0 = Instant::now();
    let mut fetched = false;
    // Once fetched, three more captures (6 s) for the viewer to draw it.
    let mut settle = 3;
    loop {
        let mut line = String::new();
        if from.read_line(&mut line).unwrap() == 0 {
            break;
        }
        fetched = fetched || stored_files(&data).0 > before;
        if fetched {
            settle -= 1;
        }
        let stop = settle == 0 || t0.elapsed() > Duration::from_secs(180);
        writeln!(to, "{}", if stop { "done" } else { "again" }).unwrap();
        if stop {
            break;
        }
    }
    drop(to);
    let _ = driver.wait();
    assert!(fetched, "the web viewer never fetched the run's recording");
    assert!(shot.exists());
    if std::env::var_os("FMSCOPE_UPDATE_SCREENSHOT").is_some() {
        let to = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/img/service-viewer.png");
        std::fs::copy(&shot, to).unwrap();
    }
}

mod pg;

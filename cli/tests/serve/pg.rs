//! `fmscope serve` beyond one machine: a PostgreSQL catalog (a real
//! server, Debian's `postgresql` binaries, started here in a temporary
//! directory on a free loopback port), files in a store directory that
//! every process shares, and `fmscope serve --worker` processes claiming
//! jobs from the one queue.
//!
//! Without PostgreSQL binaries these tests fail, saying so, unless
//! `FMSCOPE_SKIP_PG=1` (`scripts/setup` installs them).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use super::{
    Server, agent, assert_close, fmscope, get_json, mistuned_model, post, simulated, submit,
    upload, wait_job,
};

/// The user the PostgreSQL server runs as when the tests run as root
/// (postgres refuses to run as root).
const PG_USER: &str = "nobody";

/// The newest `/usr/lib/postgresql/<version>/bin` holding `initdb`.
fn pg_bin() -> Option<PathBuf> {
    let mut found: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .ok()?
        .flatten()
        .filter_map(|e| {
            let v = e.file_name().to_str()?.parse::<u32>().ok()?;
            let bin = e.path().join("bin");
            bin.join("initdb").exists().then_some((v, bin))
        })
        .collect();
    found.sort();
    found.pop().map(|(_, b)| b)
}

/// A PostgreSQL server of its own, stopped (immediately) when dropped.
struct Pg {
    _dir: tempfile::TempDir,
    data: PathBuf,
    bin: PathBuf,
    port: u16,
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() == 0 }
}

/// `bin/tool args` as the server's user.
fn as_pg_user(bin: &Path, tool: &str, args: &[&str]) -> Command {
    let exe = bin.join(tool);
    if is_root() {
        let mut c = Command::new("runuser");
        c.args(["-u", PG_USER, "--"]).arg(exe).args(args);
        c
    } else {
        let mut c = Command::new(exe);
        c.args(args);
        c
    }
}

fn run_ok(mut c: Command, what: &str) {
    let out = c.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Pg {
    /// Starts one, or `None` when the binaries are absent and
    /// `FMSCOPE_SKIP_PG=1` says to skip.
    fn start() -> Option<Pg> {
        let Some(bin) = pg_bin() else {
            if std::env::var("FMSCOPE_SKIP_PG").as_deref() == Ok("1") {
                eprintln!("FMSCOPE_SKIP_PG=1: no PostgreSQL here; the PostgreSQL test is skipped");
                return None;
            }
            panic!(
                "no PostgreSQL server binaries (no /usr/lib/postgresql/*/bin/initdb): \
                 `apt-get install postgresql` (scripts/setup does), or set FMSCOPE_SKIP_PG=1 to skip this test"
            );
        };
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let sock = dir.path().join("sock");
        std::fs::create_dir_all(&sock).unwrap();
        if is_root() {
            // The server's user must reach and own its directories.
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
            std::fs::create_dir_all(&data).unwrap();
            run_ok(
                {
                    let mut c = Command::new("chown");
                    c.arg(format!("{PG_USER}:")).arg(&data).arg(&sock);
                    c
                },
                "chown the PostgreSQL directories",
            );
        }
        run_ok(
            as_pg_user(
                &bin,
                "initdb",
                &[
                    "-D",
                    data.to_str().unwrap(),
                    "-U",
                    "fmscope",
                    "--auth=trust",
                    "-E",
                    "UTF8",
                    "--locale=C",
                    "--no-sync",
                ],
            ),
            "initdb",
        );
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        // Loopback only, its socket in its own directory; fsync off: the
        // test's data lives as long as the test.
        let opts = format!(
            "-p {port} -k {} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=100",
            sock.display()
        );
        let log = dir.path().join("server.log");
        let mut c = as_pg_user(
            &bin,
            "pg_ctl",
            &[
                "-D",
                data.to_str().unwrap(),
                "-o",
                &opts,
                "-l",
                log.to_str().unwrap(),
                "-w",
                "-t",
                "60",
                "start",
            ],
        );
        if is_root() {
            // The log is written by the server's user.
            run_ok(
                {
                    let mut c = Command::new("chown");
                    c.arg(format!("{PG_USER}:")).arg(dir.path());
                    c
                },
                "chown the PostgreSQL log directory",
            );
        }
        let out = c.output().expect("pg_ctl start");
        assert!(
            out.status.success(),
            "pg_ctl start: {}\n{}",
            String::from_utf8_lossy(&out.stderr),
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        Some(Pg {
            _dir: dir,
            data,
            bin,
            port,
        })
    }

    /// The catalog URL (the server trusts loopback; the password is there
    /// to show it never reaches a message).
    fn url(&self) -> String {
        format!(
            "postgres://fmscope:pw-never-shown@127.0.0.1:{}/postgres",
            self.port
        )
    }
}

impl Drop for Pg {
    fn drop(&mut self) {
        let _ = as_pg_user(
            &self.bin,
            "pg_ctl",
            &["-D", self.data.to_str().unwrap(), "-m", "immediate", "stop"],
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    }
}

/// A token in the PostgreSQL catalog.
fn pg_token(work: &Path, url: &str, scope: &str) -> String {
    let dir = work.join("token-scratch");
    let (code, out, err) = fmscope(&[
        "serve",
        "token",
        "create",
        "--data-dir",
        dir.to_str().unwrap(),
        "--catalog",
        url,
        "--scope",
        scope,
    ]);
    assert_eq!(code, 0, "{err}");
    out.trim().to_string()
}

/// `fmscope serve --worker`, killed (SIGKILL) when dropped.
struct Worker {
    child: Child,
    /// Its worker name prefix, `host:pid`.
    name: String,
}

impl Worker {
    fn start(scratch: &Path, url: &str, store: &Path, lease_s: &str) -> Worker {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_fmscope"));
        cmd.args(["serve", "--worker", "--data-dir", scratch.to_str().unwrap()])
            .args(["--catalog", url, "--store", store.to_str().unwrap()])
            .args(["--lease-s", lease_s]);
        let (child, line) = super::spawn_first_line(cmd);
        let name = line
            .split_whitespace()
            .skip_while(|w| *w != "as")
            .nth(1)
            .unwrap_or_else(|| panic!("no worker name in {line:?}"))
            .to_string();
        assert!(!line.contains("pw-never-shown"), "{line}");
        Worker { child, name }
    }

    fn kill9(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    fn owns(&self, job: &Value) -> bool {
        job["worker"]
            .as_str()
            .is_some_and(|w| w.starts_with(&format!("{}/", self.name)))
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Uploads `logs` and the mistuned model: (run ids, model id).
fn load(s: &Server, a: &ureq::Agent, w: &str, logs: &[PathBuf]) -> (Vec<i64>, i64) {
    // One table, a week apart, so that the trend has its runs.
    let ids = logs
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let name = f.file_name().unwrap().to_str().unwrap();
            let (st, v) = post(
                a,
                &s.url(&format!(
                    "/api/v1/runs?name={name}&table=fms-pg&started_at=2024-01-{:02}T08:00:00Z",
                    1 + 7 * k
                )),
                Some(w),
                &std::fs::read(f).unwrap(),
            );
            assert_eq!(st, 201, "{v}");
            v["id"].as_i64().unwrap()
        })
        .collect();
    let (st, m) = post(
        a,
        &s.url("/api/v1/models?name=m"),
        Some(w),
        mistuned_model().as_bytes(),
    );
    assert_eq!(st, 201, "{m}");
    (ids, m["id"].as_i64().unwrap())
}

/// The same flow on a PostgreSQL catalog as on SQLite, with the same
/// answers: upload (a second upload of one file is the same run), list and
/// filter, a run, its metrics, a model, a validate job run by the server's
/// own worker, the trend.
#[test]
fn val_cli_serve_pg_catalog_answers_as_sqlite() {
    let Some(pg) = Pg::start() else { return };
    let work = tempfile::tempdir().unwrap();
    let logs = simulated(work.path());
    let url = pg.url();
    let w = pg_token(work.path(), &url, "write");
    let s_pg = Server::start(&work.path().join("pg-data"), &["--catalog", &url]);
    let lite_dir = work.path().join("lite-data");
    let w_lite = super::token(&lite_dir, "write");
    let s_lite = Server::start(&lite_dir, &[]);
    let a = agent();

    let (ids, model) = load(&s_pg, &a, &w, &logs);
    let (lite_ids, lite_model) = load(&s_lite, &a, &w_lite, &logs);
    let (st, v) = upload(&s_pg, &a, &w, &logs[0]);
    assert_eq!(st, 200, "{v}");
    assert_eq!(
        (v["id"].as_i64(), v["created"].as_bool()),
        (Some(ids[0]), Some(false))
    );

    // Every listing and run as SQLite's (upload times aside).
    let strip = |mut v: Value| {
        for r in v["runs"].as_array_mut().unwrap() {
            r.as_object_mut().unwrap().remove("uploaded_at");
        }
        v
    };
    for q in [
        "",
        "?test=step",
        "?axis=nonexistent",
        "?test=chirp&from=2000-01-01T00:00:00Z",
    ] {
        let pg_list = strip(get_json(&a, &s_pg.url(&format!("/api/v1/runs{q}"))));
        let lite_list = strip(get_json(&a, &s_lite.url(&format!("/api/v1/runs{q}"))));
        assert_eq!(pg_list, lite_list, "runs{q}");
    }
    assert_eq!(
        get_json(&a, &s_pg.url("/api/v1/runs"))["runs"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    for (id, lite) in ids.iter().zip(&lite_ids) {
        let mut p = get_json(&a, &s_pg.url(&format!("/api/v1/runs/{id}")));
        let mut l = get_json(&a, &s_lite.url(&format!("/api/v1/runs/{lite}")));
        p.as_object_mut().unwrap().remove("uploaded_at");
        l.as_object_mut().unwrap().remove("uploaded_at");
        assert_eq!(p, l, "run {id}");
        let pm = get_json(&a, &s_pg.url(&format!("/api/v1/runs/{id}/metrics")));
        let lm = get_json(&a, &s_lite.url(&format!("/api/v1/runs/{lite}/metrics")));
        assert_close(&pm, &lm, &format!("metrics of run {id}"));
    }

    // A validate job, run by each server's worker thread.
    let j = submit(&s_pg, &a, &w, "validate", model, &ids);
    let jl = submit(&s_lite, &a, &w_lite, "validate", lite_model, &lite_ids);
    let pj = wait_job(&s_pg, &a, j, Duration::from_secs(600));
    let lj = wait_job(&s_lite, &a, jl, Duration::from_secs(600));
    assert_eq!(pj["status"], "done", "{pj}");
    assert_eq!(pj["attempts"], 1);
    assert!(
        pj["worker"]
            .as_str()
            .is_some_and(|w| w.contains("/worker-0")),
        "{pj}"
    );
    // The reports name runs by id (run1, ...): equal ids on both.
    assert_eq!(ids, lite_ids);
    assert_close(&pj["result"], &lj["result"], "validate report");
    let (st, rrd) = super::get(
        &a,
        &s_pg.url(&format!("/api/v1/jobs/{j}/recording.rrd")),
        None,
    );
    assert_eq!(st, 200);
    assert!(rrd.len() > 1000, "{} bytes", rrd.len());

    // The trend of the table the logs name.
    let run = get_json(&a, &s_pg.url(&format!("/api/v1/runs/{}", ids[0])));
    assert_eq!(run["table"], "fms-pg");
    let q = format!(
        "/api/v1/trend?table=fms-pg&axis={}",
        run["axis"].as_str().unwrap()
    );
    let (sp, bp) = super::get(&a, &s_pg.url(&q), None);
    let (sl, bl) = super::get(&a, &s_lite.url(&q), None);
    assert_eq!(sp, sl, "{}", String::from_utf8_lossy(&bp));
    assert_eq!(bp, bl, "trend");
}

/// A server on the PostgreSQL catalog that takes jobs but runs none
/// (`--workers 0`): the catalog's URL, the shared store, a write token.
fn queue_server(pg: &Pg, work: &Path) -> (String, PathBuf, String, Server) {
    let url = pg.url();
    let store = work.join("store");
    let w = pg_token(work, &url, "write");
    let s = Server::start(
        &work.join("srv"),
        &[
            "--catalog",
            &url,
            "--store",
            store.to_str().unwrap(),
            "--workers",
            "0",
        ],
    );
    (url, store, w, s)
}

/// Two `--worker` processes drain one queue of 12 fit jobs that a server
/// without workers took: each job done once (attempts 1), by one of the
/// two, both working; the fits' model versions 2..=13 are distinct (taken
/// concurrently under the catalog's lock) and every fit found the same
/// estimates (the analysis is deterministic: each worker read the same
/// files from the shared store).
#[test]
fn inv_cli_serve_pg_two_workers_run_each_job_once() {
    let Some(pg) = Pg::start() else { return };
    let work = tempfile::tempdir().unwrap();
    let logs = simulated(work.path());
    let (url, store, w, s) = queue_server(&pg, work.path());
    let a = agent();
    let (ids, model) = load(&s, &a, &w, &logs[..2]);
    let wa = Worker::start(&work.path().join("wa"), &url, &store, "5");
    let wb = Worker::start(&work.path().join("wb"), &url, &store, "5");
    assert_ne!(wa.name, wb.name);
    let jobs: Vec<i64> = (0..12)
        .map(|_| submit(&s, &a, &w, "fit", model, &ids))
        .collect();
    let done: Vec<Value> = jobs
        .iter()
        .map(|&j| wait_job(&s, &a, j, Duration::from_secs(900)))
        .collect();
    let (mut by_a, mut by_b) = (0, 0);
    for j in &done {
        assert_eq!(j["status"], "done", "{j}");
        assert_eq!(j["attempts"], 1, "started once: {j}");
        match (wa.owns(j), wb.owns(j)) {
            (true, false) => by_a += 1,
            (false, true) => by_b += 1,
            _ => panic!("job {} run by neither worker: {}", j["id"], j["worker"]),
        }
        for (x, y) in j["result"]
            .as_array()
            .unwrap()
            .iter()
            .zip(done[0]["result"].as_array().unwrap())
        {
            assert_eq!(x["params"], y["params"], "job {}", j["id"]);
            assert_eq!(x["cost_end"], y["cost_end"], "job {}", j["id"]);
        }
    }
    assert!(
        by_a >= 1 && by_b >= 1,
        "both workers ran jobs: {by_a} and {by_b}"
    );
    assert_eq!(by_a + by_b, 12);
    let mut versions: Vec<i64> = get_json(&a, &s.url("/api/v1/models"))["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["version"].as_i64().unwrap())
        .collect();
    versions.sort();
    assert_eq!(
        versions,
        (1..=13).collect::<Vec<_>>(),
        "one version per fit"
    );
    let out: Vec<i64> = done
        .iter()
        .map(|j| j["out_model"].as_i64().unwrap())
        .collect();
    let mut distinct = out.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), 12, "each fit its own model: {out:?}");
}

/// A worker killed (SIGKILL) while it runs a job: the job stays its own
/// while its lease lasts, even though another worker starts meanwhile and
/// claims nothing; once the lease has run out the live worker claims it
/// (attempts 2) and finishes it.
#[test]
fn inv_cli_serve_pg_killed_workers_job_is_reclaimed_after_its_lease() {
    let Some(pg) = Pg::start() else { return };
    let work = tempfile::tempdir().unwrap();
    let logs = simulated(work.path());
    let (url, store, w, s) = queue_server(&pg, work.path());
    let a = agent();
    let (ids, model) = load(&s, &a, &w, &logs);
    // Lease 2 s: heartbeats every 0.67 s.
    let lease = Duration::from_secs(2);
    let wa = Worker::start(&work.path().join("wa"), &url, &store, "2");
    // A diagnosis: the longest job (every missing effect refitted).
    let job = submit(&s, &a, &w, "diagnose", model, &ids);
    let t0 = Instant::now();
    loop {
        let j = get_json(&a, &s.url(&format!("/api/v1/jobs/{job}")));
        if j["status"] == "running" {
            assert!(wa.owns(&j), "{j}");
            break;
        }
        assert_eq!(j["status"], "queued", "{j}");
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "never claimed: {j}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Another worker starting (or restarting) takes nothing live: for
    // twice the lease, the job stays A's first attempt.
    let wb = Worker::start(&work.path().join("wb"), &url, &store, "2");
    let t1 = Instant::now();
    while t1.elapsed() < 2 * lease {
        let j = get_json(&a, &s.url(&format!("/api/v1/jobs/{job}")));
        assert_eq!(
            j["status"], "running",
            "the diagnosis outlived the check: {j}"
        );
        assert!(wa.owns(&j) && j["attempts"] == 1, "{j}");
        std::thread::sleep(Duration::from_millis(100));
    }
    wa.kill9();
    let killed = Instant::now();
    let reclaimed = loop {
        let j = get_json(&a, &s.url(&format!("/api/v1/jobs/{job}")));
        if wb.owns(&j) {
            break killed.elapsed();
        }
        assert!(
            killed.elapsed() < Duration::from_secs(60),
            "never reclaimed: {j}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    // The last heartbeat was at most a third of the lease before the
    // kill, so the job was free no sooner than 2/3 of the lease after it
    // (less 0.2 s for the polls' and clocks' granularity).
    assert!(
        reclaimed >= lease * 2 / 3 - Duration::from_millis(200),
        "reclaimed {reclaimed:?} after the kill, before the lease ran out"
    );
    let j = wait_job(&s, &a, job, Duration::from_secs(1200));
    assert_eq!(j["status"], "done", "{j}");
    assert_eq!(j["attempts"], 2, "{j}");
    assert!(wb.owns(&j), "{j}");
    assert!(j["result"].is_object() || j["result"].is_array(), "{j}");
}

/// Bad `--catalog` and `--worker` use: clear errors, the URL named without
/// its password, and no PostgreSQL needed.
#[test]
fn inv_cli_serve_bad_catalog_is_named_without_its_password() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("d");
    let d = dir.to_str().unwrap();
    // Nothing listens on port 1.
    let (code, _, err) = fmscope(&[
        "serve",
        "--data-dir",
        d,
        "--listen",
        "127.0.0.1:0",
        "--catalog",
        "postgres://lab:hunter2@127.0.0.1:1/fms",
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("postgres://lab:***@127.0.0.1:1/fms"), "{err}");
    assert!(!err.contains("hunter2"), "{err}");
    let (code, _, err) = fmscope(&["serve", "--data-dir", d, "--catalog", "mysql://x@h/db"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("mysql://x@h/db") && err.contains("postgres://"),
        "{err}"
    );
    let (code, _, err) = fmscope(&["serve", "--worker", "--data-dir", d]);
    assert_ne!(code, 0);
    assert!(
        err.contains("--worker") && err.contains("postgres://"),
        "{err}"
    );
    let (code, _, err) = fmscope(&["serve", "--data-dir", d, "--store", "gs://b/p"]);
    assert_ne!(code, 0);
    assert!(err.contains("gs://b/p"), "{err}");
}

//! Load benchmark of the service: a real server on loopback (in this
//! process, on its own runtime) and real HTTP clients (ureq threads).
//! 16 concurrent uploads of distinct 10 MB CSV logs, then a minute of
//! concurrent reads (run list, run detail, metrics); prints a table of
//! throughput and p50/p99 latency, and checks that nothing was lost.
//!
//! `cargo bench -p fmscope-service --bench load [-- --uploads 16 --mb 10 --read-s 60 --readers 8]
//! [--catalog postgres://USER@HOST:PORT/DB]` (an empty database: the
//! catalog of the run; default a SQLite file in a temporary directory).

use std::io::Read;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn arg(name: &str, default: f64) -> f64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A CSV log of about `mb` MB: a 1 Hz sine demand and a lagging response,
/// offset by `k` so that every file is different.
fn string_arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    let i = args.iter().position(|a| a == name)?;
    args.get(i + 1).cloned()
}

fn csv_log(k: usize, mb: f64) -> Vec<u8> {
    let mut s =
        String::from("# table: bench\n# axis: inner\n# test: sine 1 Hz\nt,demand_pos,pos\n");
    let mut i = 0usize;
    while (s.len() as f64) < mb * 1e6 {
        let t = i as f64 / 4000.0;
        let d = (std::f64::consts::TAU * t).sin();
        let p = (std::f64::consts::TAU * (t - 0.004)).sin() + 1e-6 * k as f64;
        s.push_str(&format!("{t:.6},{d:.9},{p:.9}\n"));
        i += 1;
    }
    s.into_bytes()
}

fn pct(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let uploads = arg("--uploads", 16.0) as usize;
    let mb = arg("--mb", 10.0);
    let read_s = arg("--read-s", 60.0);
    let readers = arg("--readers", 8.0) as usize;
    let dir = tempfile::tempdir().unwrap();
    let catalog = string_arg("--catalog");
    let token = fmscope_service::create_token(
        dir.path(),
        catalog.as_deref(),
        fmscope_service::Scope::Write,
    )
    .unwrap();
    eprintln!(
        "catalog: {}",
        catalog
            .as_deref()
            .unwrap_or("SQLite in a temporary directory")
    );
    let mut config = fmscope_service::Config::new(dir.path().to_path_buf());
    config.catalog = catalog;
    config.listen = "127.0.0.1:0".parse().unwrap();
    config.rate_per_s = 1e6;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        fmscope_service::serve(config, move |a| tx.send(a).unwrap()).unwrap();
    });
    let base = format!("http://{}", rx.recv().unwrap());
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .timeout_global(Some(Duration::from_secs(600)))
        .build()
        .into();

    eprintln!("making {uploads} logs of {mb} MB ...");
    let files: Vec<Vec<u8>> = (0..uploads).map(|k| csv_log(k, mb)).collect();
    let total_mb: f64 = files.iter().map(|f| f.len() as f64 / 1e6).sum();

    // 16 concurrent uploads.
    let t0 = Instant::now();
    let results: Vec<(f64, i64, String)> = std::thread::scope(|s| {
        let hs: Vec<_> = files
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let (agent, base, token) = (agent.clone(), base.clone(), token.clone());
                s.spawn(move || {
                    let t = Instant::now();
                    let mut r = agent
                        .post(format!("{base}/api/v1/runs?name=bench{k}.csv"))
                        .header("Authorization", &format!("Bearer {token}"))
                        .send(&f[..])
                        .expect("upload");
                    let v: serde_json::Value =
                        serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap();
                    (
                        t.elapsed().as_secs_f64(),
                        v["id"].as_i64().unwrap(),
                        v["run"]["sha256"].as_str().unwrap().to_string(),
                    )
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let up_wall = t0.elapsed().as_secs_f64();
    // Nothing lost: every file is one run, under its own hash.
    let list: serde_json::Value = serde_json::from_str(
        &agent
            .get(format!("{base}/api/v1/runs"))
            .call()
            .unwrap()
            .body_mut()
            .read_to_string()
            .unwrap(),
    )
    .unwrap();
    let runs = list["runs"].as_array().unwrap();
    assert_eq!(runs.len(), uploads, "every upload is a run");
    for ((_, _, sha), f) in results.iter().zip(&files) {
        assert_eq!(sha, &fmscope_service::store::sha256_hex(f), "stored intact");
    }
    let ids: Vec<i64> = results.iter().map(|r| r.1).collect();
    let mut up_lat: Vec<f64> = results.iter().map(|r| r.0).collect();
    up_lat.sort_by(f64::total_cmp);

    // A minute of concurrent reads.
    let lat = Arc::new(Mutex::new(Vec::<f64>::new()));
    let t0 = Instant::now();
    let until = t0 + Duration::from_secs_f64(read_s);
    std::thread::scope(|s| {
        for r in 0..readers {
            let (agent, base, lat, ids) = (agent.clone(), base.clone(), lat.clone(), ids.clone());
            s.spawn(move || {
                let mut mine = Vec::new();
                let mut i = r;
                while Instant::now() < until {
                    let id = ids[i % ids.len()];
                    let path = match i % 3 {
                        0 => "/api/v1/runs".to_string(),
                        1 => format!("/api/v1/runs/{id}"),
                        _ => format!("/api/v1/runs/{id}/metrics"),
                    };
                    let t = Instant::now();
                    let resp = agent.get(format!("{base}{path}")).call().expect("read");
                    let mut body = Vec::new();
                    resp.into_body()
                        .into_reader()
                        .read_to_end(&mut body)
                        .unwrap();
                    assert!(!body.is_empty());
                    mine.push(t.elapsed().as_secs_f64());
                    i += 1;
                }
                lat.lock().unwrap().extend(mine);
            });
        }
    });
    let read_wall = t0.elapsed().as_secs_f64();
    let mut rl = lat.lock().unwrap().clone();
    rl.sort_by(f64::total_cmp);

    println!("| phase | requests | wall [s] | throughput | p50 [ms] | p99 [ms] |");
    println!("|---|---:|---:|---:|---:|---:|");
    println!(
        "| {uploads} concurrent uploads of {mb} MB CSV | {uploads} | {up_wall:.2} | {:.1} MB/s | {:.0} | {:.0} |",
        total_mb / up_wall,
        1e3 * pct(&up_lat, 0.5),
        1e3 * pct(&up_lat, 0.99)
    );
    println!(
        "| {readers} concurrent readers, {read_s:.0} s (list, run, metrics) | {} | {read_wall:.2} | {:.0} req/s | {:.2} | {:.2} |",
        rl.len(),
        rl.len() as f64 / read_wall,
        1e3 * pct(&rl, 0.5),
        1e3 * pct(&rl, 0.99)
    );
    println!(
        "nothing lost: {uploads} runs listed, each stored under the SHA-256 of the bytes sent"
    );
}

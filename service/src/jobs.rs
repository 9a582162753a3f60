//! Jobs: fit, validate and diagnose against a stored model, run by worker
//! threads that claim them from the catalog one at a time: the threads of
//! a server, or of `fmscope serve --worker` processes on other machines
//! sharing a PostgreSQL catalog. A job's report, recording and fitted
//! model are stored when it finishes. While a job runs, its worker renews
//! the job's lease every third of the lease; a job whose worker died is
//! run again from the beginning (the analysis is deterministic, so it
//! comes to the same result): on one machine because the next start
//! queues it again, on a shared catalog because its lease runs out and
//! another worker claims it.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose};
use fmscope_analysis::checking::fit::{FitOptions, RunData};
use fmscope_analysis::checking::validate::ValidateOptions;
use fmscope_plant::Model;

use crate::catalog::{Catalog, Claim, Job};
use crate::store::Store;
use fmscope_glue as glue;

/// The kinds of job.
pub const KINDS: [&str; 3] = ["fit", "validate", "diagnose"];

/// Wakes idle workers when a job is queued.
#[derive(Default)]
pub struct Bell {
    rung: Mutex<u64>,
    cv: Condvar,
}

impl Bell {
    pub fn ring(&self) {
        *self.rung.lock().expect("bell") += 1;
        self.cv.notify_all();
    }
    fn wait(&self, seen: &mut u64, timeout: Duration) {
        let g = self.rung.lock().expect("bell");
        let (g, _) = self
            .cv
            .wait_timeout_while(g, timeout, |n| *n == *seen)
            .expect("bell");
        *seen = *g;
    }
}

/// What the workers need.
pub struct Ctx {
    pub catalog: Arc<dyn Catalog>,
    pub store: Store,
    pub bell: Arc<Bell>,
    /// How long a running job's lease lasts without a heartbeat before
    /// another worker may claim it (shared catalogs only).
    pub lease: Duration,
}

/// This process's name for workers: `host:pid`, unique across the
/// machines that share a catalog.
pub fn process_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "host".into());
    format!("{host}:{}", std::process::id())
}

/// Starts `n` worker threads named `{name}/worker-{k}`.
pub fn spawn_workers(ctx: Arc<Ctx>, name: &str, n: usize) -> Vec<std::thread::JoinHandle<()>> {
    (0..n)
        .map(|k| {
            let ctx = ctx.clone();
            let me = format!("{name}/worker-{k}");
            std::thread::Builder::new()
                .name(format!("worker-{k}"))
                .spawn(move || worker(&ctx, &me))
                .expect("a worker thread")
        })
        .collect()
}

fn worker(ctx: &Ctx, me: &str) {
    let mut seen = 0;
    loop {
        match ctx.catalog.claim_job(me, ctx.lease) {
            Ok(Some(job)) => {
                let claim = Claim::of(&job);
                let outcome = with_heartbeat(ctx, &claim, || {
                    run_job(ctx, &job, &claim).map_err(|e| format!("{e:#}"))
                });
                match ctx.catalog.finish_job(&claim, &outcome) {
                    Ok(true) => {}
                    Ok(false) => eprintln!(
                        "{me}: job {} (attempt {}) was claimed again by another worker after its lease ran out: this outcome is dropped",
                        claim.job, claim.attempt
                    ),
                    Err(e) => {
                        eprintln!("{me}: job {}: storing the outcome failed: {e:#}", claim.job)
                    }
                }
            }
            Ok(None) => ctx.bell.wait(&mut seen, Duration::from_millis(500)),
            Err(e) => {
                eprintln!("{me}: claiming a job failed: {e:#}");
                std::thread::sleep(Duration::from_secs(1));
            }
        }
    }
}

/// Runs `f` while a thread renews `claim`'s lease every third of it.
fn with_heartbeat<R>(ctx: &Ctx, claim: &Claim, f: impl FnOnce() -> R) -> R {
    let done = AtomicBool::new(false);
    let wake = (Mutex::new(()), Condvar::new());
    let every = ctx.lease / 3;
    std::thread::scope(|s| {
        s.spawn(|| {
            let mut g = wake.0.lock().expect("heartbeat");
            loop {
                if done.load(Ordering::Acquire) {
                    return;
                }
                g = wake.1.wait_timeout(g, every).expect("heartbeat").0;
                if done.load(Ordering::Acquire) {
                    return;
                }
                match ctx.catalog.heartbeat(claim) {
                    Ok(true) => {}
                    Ok(false) => {
                        eprintln!(
                            "{}: job {} was claimed again by another worker (its lease ran out)",
                            claim.worker, claim.job
                        );
                        return;
                    }
                    Err(e) => eprintln!(
                        "{}: job {}: heartbeat failed: {e:#}",
                        claim.worker, claim.job
                    ),
                }
            }
        });
        let r = f();
        done.store(true, Ordering::Release);
        let _g = wake.0.lock().expect("heartbeat");
        wake.1.notify_all();
        r
    })
}

/// Progress into the catalog, at most a few times a second.
struct Reporter<'a> {
    catalog: &'a dyn Catalog,
    claim: &'a Claim,
    last: Mutex<Instant>,
}

impl Reporter<'_> {
    fn report(&self, fraction: f64, message: &str) {
        let mut last = self.last.lock().expect("reporter");
        if last.elapsed() < Duration::from_millis(250) {
            return;
        }
        *last = Instant::now();
        let _ = self
            .catalog
            .job_progress(self.claim, fraction.clamp(0.0, 1.0), message);
    }
}

/// The name a stored run has in fits and reports: `run<ID>`.
pub fn run_label(id: i64) -> String {
    format!("run{id}")
}

/// Reads stored run `id` as the analysis sees it.
pub fn load_run(catalog: &dyn Catalog, store: &Store, id: i64) -> anyhow::Result<RunData> {
    let r = catalog
        .run(id)?
        .ok_or_else(|| anyhow::anyhow!("run {id} does not exist"))?;
    let bytes = store.read(&r.run.sha256)?;
    let format = fmscope_ingest::Format::named(&r.run.format)
        .ok_or_else(|| anyhow::anyhow!("unknown stored format `{}`", r.run.format))?;
    let log = fmscope_ingest::read_bytes(format, Path::new(&r.run.name), &bytes, Some(&r.run.axis))?;
    Ok(glue::run_data_of(&log, &run_label(id)))
}

/// Reads stored model `id`: its TOML text and the checked model.
pub fn load_model(
    catalog: &dyn Catalog,
    store: &Store,
    id: i64,
) -> anyhow::Result<(String, Model)> {
    let m = catalog
        .model(id)?
        .ok_or_else(|| anyhow::anyhow!("model {id} does not exist"))?;
    let text = String::from_utf8(store.read(&m.sha256)?)?;
    let model = Model::from_toml_with(&text, &[], &[])?;
    Ok((m.name, model))
}

type Outcome = (serde_json::Value, Option<String>, Option<i64>);

fn run_job(ctx: &Ctx, job: &Job, claim: &Claim) -> anyhow::Result<Outcome> {
    let rep = Reporter {
        catalog: &*ctx.catalog,
        claim,
        last: Mutex::new(Instant::now() - Duration::from_secs(1)),
    };
    rep.report(0.0, "reading the runs");
    let (name, model) = load_model(&*ctx.catalog, &ctx.store, job.model)?;
    let runs = job
        .runs
        .iter()
        .map(|&id| load_run(&*ctx.catalog, &ctx.store, id))
        .collect::<anyhow::Result<Vec<_>>>()?;
    match job.kind.as_str() {
        "fit" => fit_job(ctx, job, &rep, &name, &model, &runs),
        "validate" => validate_job(ctx, &rep, &model, &runs),
        "diagnose" => diagnose_job(ctx, &rep, &model, runs),
        k => anyhow::bail!("unknown job kind `{k}`: expected fit, validate or diagnose"),
    }
}

/// Saves a scene as an .rrd in the store.
fn store_scene(ctx: &Ctx, scene: &fmscope_viewer::Scene) -> anyhow::Result<String> {
    let tmp = ctx.store.tmp_path("rrd");
    glue::save_scene("fmscope", &tmp, scene)?;
    Ok(ctx.store.put_file(&tmp)?)
}

fn fit_job(
    ctx: &Ctx,
    job: &Job,
    rep: &Reporter,
    name: &str,
    model: &Model,
    runs: &[RunData],
) -> anyhow::Result<Outcome> {
    let subs = glue::DEFAULT_FIT_SUBSYSTEMS;
    let opts = FitOptions {
        max_iterations: 30,
        ..FitOptions::default()
    };
    let fitted = glue::fit_model(model, runs, &subs, &[], &opts, &mut |k, p| {
        let f =
            (k as f64 + p.iteration as f64 / p.max_iterations.max(1) as f64) / subs.len() as f64;
        rep.report(
            f,
            &format!(
                "{}: iteration {}/{}, cost {:.4e}",
                p.subsystem.name(),
                p.iteration,
                p.max_iterations,
                p.cost
            ),
        );
    })?;
    let text = format!(
        "# fitted by fmscope serve (job {}) from {}\n{}",
        job.id,
        runs.iter()
            .map(|r| r.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        fitted.model.to_toml()
    );
    let sha = ctx.store.put(text.as_bytes())?;
    let fitted_on: Vec<i64> = job
        .runs
        .iter()
        .copied()
        .filter(|&id| fitted.model.fit.fitted_on.contains(&run_label(id)))
        .collect();
    // A rerun of a job killed after it stored its model keeps that version
    // (the same bytes: the fit is deterministic) instead of adding another.
    let info = match ctx.catalog.model_of_job(job.id)? {
        Some(m) => m,
        None => ctx
            .catalog
            .insert_model(name, &sha, &fitted_on, Some(job.id))?,
    };
    rep.report(0.95, "recording");
    let models = [
        fmscope_viewer::ModelInput::new("before", model.clone()),
        fmscope_viewer::ModelInput::new("fitted", fitted.model.clone()),
    ];
    let scene = fmscope_viewer::Scene::compute(runs, &models, &Default::default()).with_documents(
        fmscope_viewer::Documents {
            fit: Some(fmscope_viewer::docs::fit_table(&fitted.results)),
            diagnosis: None,
        },
    );
    let rrd = store_scene(ctx, &scene)?;
    Ok((
        serde_json::to_value(&fitted.results)?,
        Some(rrd),
        Some(info.id),
    ))
}

fn validate_job(
    ctx: &Ctx,
    rep: &Reporter,
    model: &Model,
    runs: &[RunData],
) -> anyhow::Result<Outcome> {
    rep.report(0.1, "checking each subsystem");
    let report = glue::validate_runs(model, runs, &[], &ValidateOptions::default())?;
    rep.report(0.8, "recording");
    let models = [fmscope_viewer::ModelInput::new("model", model.clone())];
    let scene = fmscope_viewer::Scene::compute(runs, &models, &Default::default());
    let rrd = store_scene(ctx, &scene)?;
    Ok((serde_json::to_value(&report)?, Some(rrd), None))
}

fn diagnose_job(
    ctx: &Ctx,
    rep: &Reporter,
    model: &Model,
    runs: Vec<RunData>,
) -> anyhow::Result<Outcome> {
    let (fit_runs, held, how) = glue::split_runs(runs, &model.fit.fitted_on);
    // As `fmscope diagnose` with its defaults.
    let opts = DiagnoseOptions {
        min_reduction: 0.2,
        fit: FitOptions {
            max_iterations: 30,
            ..FitOptions::default()
        },
        ..DiagnoseOptions::default()
    };
    let total = fmscope_plant::EFFECT_NAMES
        .iter()
        .filter(|e| model.effect(e).is_none())
        .count()
        .max(1);
    let done = AtomicUsize::new(0);
    rep.report(0.0, &how);
    let d = diagnose(model, &fit_runs, &held, &[], &opts, &|e| {
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        rep.report(
            0.9 * n as f64 / total as f64,
            &format!("candidate {n}/{total}: {e}"),
        );
    })?;
    rep.report(0.9, "recording");
    let scene = glue::diagnosis_scene(model, &fit_runs, &held, &d, &opts.fit)?;
    let rrd = store_scene(ctx, &scene)?;
    Ok((serde_json::to_value(&d)?, Some(rrd), None))
}

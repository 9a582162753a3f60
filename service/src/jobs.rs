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
//!
//! No job can hang its worker: each runs under `catch_unwind` with a time
//! limit of its kind, and stops at its next progress report (the analysis
//! reports several times a second) when it is cancelled, when its claim is
//! lost, when its time is up or when the process shuts down. A panicking,
//! failed or timed-out job is marked failed with its reason and attempt,
//! and its worker goes on with the next; a job whose earlier attempts all
//! died with their process is given up after `max_attempts`; a job stopped
//! by a shutdown goes back in the queue.

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use fmscope_analysis::checking::diagnose::diagnose;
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
    pub limits: Limits,
    /// Set when the process is stopping: workers take no new job, and the
    /// running ones go back in the queue.
    pub shutdown: crate::Shutdown,
}

/// How long a job of each kind may run, and how many times a job is
/// started before it is given up.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    pub timeouts: BTreeMap<String, Duration>,
    /// Attempts at most: a job claimed for the next attempt beyond it is
    /// marked failed instead of run (its earlier attempts ended without an
    /// outcome, each time with their process).
    pub max_attempts: i64,
}

impl Default for Limits {
    /// An hour for a fit, a quarter of an hour for a validation, two hours
    /// for a diagnosis (each many times what the seed's test set takes);
    /// three attempts.
    fn default() -> Self {
        Limits {
            timeouts: [("fit", 3600), ("validate", 900), ("diagnose", 7200)]
                .into_iter()
                .map(|(k, s)| (k.to_string(), Duration::from_secs(s)))
                .collect(),
            max_attempts: 3,
        }
    }
}

impl Limits {
    /// The time limit of a kind (the longest of all for an unknown kind,
    /// which then fails by name in `run_job`).
    pub fn timeout(&self, kind: &str) -> Duration {
        self.timeouts.get(kind).copied().unwrap_or_else(|| {
            self.timeouts
                .values()
                .copied()
                .max()
                .unwrap_or(Duration::from_secs(3600))
        })
    }
}

/// Why a running job stops before it ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StopReason {
    /// The job is no longer this claim's: cancelled, or claimed again.
    Lost = 1,
    TimedOut = 2,
    Shutdown = 3,
}

/// The panic payload that unwinds a stopped job out of the analysis.
struct JobStopped(StopReason);

/// A running job's stop flag, checked at each progress report and between
/// the job's steps.
pub struct Stop {
    reason: AtomicU8,
    deadline: Instant,
    shutdown: crate::Shutdown,
}

impl Stop {
    fn new(limit: Duration, shutdown: crate::Shutdown) -> Stop {
        Stop {
            reason: AtomicU8::new(0),
            deadline: Instant::now() + limit,
            shutdown,
        }
    }

    fn set(&self, r: StopReason) {
        let _ = self
            .reason
            .compare_exchange(0, r as u8, Ordering::AcqRel, Ordering::Acquire);
    }

    fn reason(&self) -> Option<StopReason> {
        match self.reason.load(Ordering::Acquire) {
            1 => return Some(StopReason::Lost),
            2 => return Some(StopReason::TimedOut),
            3 => return Some(StopReason::Shutdown),
            _ => {}
        }
        if self.shutdown.requested() {
            self.set(StopReason::Shutdown);
        } else if Instant::now() >= self.deadline {
            self.set(StopReason::TimedOut);
        } else {
            return None;
        }
        self.reason()
    }

    /// Unwinds the job when it is to stop.
    pub fn check(&self) {
        if let Some(r) = self.reason() {
            std::panic::panic_any(JobStopped(r));
        }
    }
}

/// A stopped job's unwinding is not a bug: the panic hook stays quiet for
/// it (and speaks as before for every other panic).
fn quiet_stops() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if info.payload().downcast_ref::<JobStopped>().is_none() {
                prev(info);
            }
        }));
    });
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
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

/// Starts `n` worker threads named `{name}/worker-{k}`; each ends once
/// the process's shutdown is requested.
pub fn spawn_workers(ctx: Arc<Ctx>, name: &str, n: usize) -> Vec<std::thread::JoinHandle<()>> {
    quiet_stops();
    (0..n)
        .map(|k| {
            let ctx = ctx.clone();
            let me = format!("{name}/worker-{k}");
            std::thread::Builder::new()
                .name(format!("worker-{k}"))
                .spawn(move || worker(&ctx, &me, &run_job))
                .expect("a worker thread")
        })
        .collect()
}

/// What runs a claimed job (`run_job`; tests give their own).
pub type Runner<'a> = dyn Fn(&Ctx, &Job, &Reporter) -> anyhow::Result<Outcome> + Sync + 'a;

pub fn worker(ctx: &Ctx, me: &str, run: &Runner<'_>) {
    quiet_stops();
    let mut seen = 0;
    while !ctx.shutdown.requested() {
        match ctx.catalog.claim_job(me, ctx.lease) {
            Ok(Some(job)) => run_claimed(ctx, me, &job, run),
            Ok(None) => ctx.bell.wait(&mut seen, Duration::from_millis(200)),
            Err(e) => {
                eprintln!("{me}: claiming a job failed: {e:#}");
                std::thread::sleep(Duration::from_secs(1));
            }
        }
    }
}

/// How a claimed job's attempt ended.
enum Ended {
    Done(Outcome),
    Failed(String),
    Stopped(StopReason),
}

fn run_claimed(ctx: &Ctx, me: &str, job: &Job, run: &Runner<'_>) {
    let claim = Claim::of(job);
    let attempt = format!(
        "attempt {} of at most {}",
        job.attempts, ctx.limits.max_attempts
    );
    if job.attempts > ctx.limits.max_attempts {
        let why = format!(
            "not run again ({attempt}, --max-attempts): the earlier attempts ended without an outcome (the process running each died or stopped)"
        );
        finish(ctx, me, &claim, &Err(why));
        return;
    }
    let limit = ctx.limits.timeout(&job.kind);
    let stop = Stop::new(limit, ctx.shutdown.clone());
    let ended = with_heartbeat(ctx, &claim, &stop, || {
        let rep = Reporter {
            catalog: &*ctx.catalog,
            claim: &claim,
            last: Mutex::new(Instant::now() - Duration::from_secs(1)),
            stop: &stop,
        };
        match std::panic::catch_unwind(AssertUnwindSafe(|| run(ctx, job, &rep))) {
            Ok(Ok(outcome)) => Ended::Done(outcome),
            Ok(Err(e)) => Ended::Failed(format!("{e:#}")),
            Err(payload) => match payload.downcast_ref::<JobStopped>() {
                Some(JobStopped(r)) => Ended::Stopped(*r),
                None => Ended::Failed(format!(
                    "the job panicked: {}",
                    panic_message(payload.as_ref())
                )),
            },
        }
    });
    match ended {
        Ended::Done(outcome) => finish(ctx, me, &claim, &Ok(outcome)),
        Ended::Failed(e) => finish(ctx, me, &claim, &Err(format!("{e} ({attempt})"))),
        Ended::Stopped(StopReason::TimedOut) => {
            let why = format!(
                "timed out after {} s, the limit of a {} job (--job-timeout-s {}=SECONDS) ({attempt})",
                limit.as_secs_f64(),
                job.kind,
                job.kind
            );
            finish(ctx, me, &claim, &Err(why));
        }
        Ended::Stopped(StopReason::Lost) => eprintln!(
            "{me}: job {} stopped: it was cancelled or claimed again by another worker",
            job.id
        ),
        Ended::Stopped(StopReason::Shutdown) => {
            match ctx
                .catalog
                .requeue_claim(&claim, "queued again: the worker's process stopped")
            {
                Ok(true) => eprintln!("{me}: job {} queued again (shutting down)", job.id),
                Ok(false) => {}
                Err(e) => eprintln!("{me}: job {}: queueing it again failed: {e:#}", job.id),
            }
        }
    }
}

fn finish(ctx: &Ctx, me: &str, claim: &Claim, outcome: &crate::catalog::Outcome) {
    match ctx.catalog.finish_job(claim, outcome) {
        Ok(true) => {}
        Ok(false) => eprintln!(
            "{me}: job {} (attempt {}) is no longer this worker's (cancelled, or claimed again after its lease ran out): this outcome is dropped",
            claim.job, claim.attempt
        ),
        Err(e) => eprintln!("{me}: job {}: storing the outcome failed: {e:#}", claim.job),
    }
}

/// Runs `f` while a thread renews `claim`'s lease every third of it; when
/// the claim is gone (cancelled, or reclaimed), the job's `stop` says so.
fn with_heartbeat<R>(ctx: &Ctx, claim: &Claim, stop: &Stop, f: impl FnOnce() -> R) -> R {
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
                        stop.set(StopReason::Lost);
                        return;
                    }
                    Err(e) => eprintln!(
                        "{}: job {}: heartbeat failed: {e:#}",
                        claim.worker, claim.job
                    ),
                }
            }
        });
        // Ends the heartbeat however `f` ends.
        struct Ending<'a>(&'a AtomicBool, &'a (Mutex<()>, Condvar));
        impl Drop for Ending<'_> {
            fn drop(&mut self) {
                self.0.store(true, Ordering::Release);
                let _g = self.1.0.lock();
                self.1.1.notify_all();
            }
        }
        let _ending = Ending(&done, &wake);
        f()
    })
}

/// Progress into the catalog, at most a few times a second; each report
/// first stops the job if it is to stop.
pub struct Reporter<'a> {
    catalog: &'a dyn Catalog,
    claim: &'a Claim,
    last: Mutex<Instant>,
    pub stop: &'a Stop,
}

impl Reporter<'_> {
    pub fn report(&self, fraction: f64, message: &str) {
        self.stop.check();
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
    let log =
        fmscope_ingest::read_bytes(format, Path::new(&r.run.name), &bytes, Some(&r.run.axis))?;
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

/// A finished job's report, recording and fitted model.
pub type Outcome = (serde_json::Value, Option<String>, Option<i64>);

fn run_job(ctx: &Ctx, job: &Job, rep: &Reporter) -> anyhow::Result<Outcome> {
    rep.report(0.0, "reading the runs");
    let (name, model) = load_model(&*ctx.catalog, &ctx.store, job.model)?;
    let runs = job
        .runs
        .iter()
        .map(|&id| {
            rep.stop.check();
            load_run(&*ctx.catalog, &ctx.store, id)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    match job.kind.as_str() {
        "fit" => fit_job(ctx, job, rep, &name, &model, &runs),
        "validate" => validate_job(ctx, rep, &model, &runs),
        "diagnose" => diagnose_job(ctx, job, rep, &model, runs),
        k => anyhow::bail!("unknown job kind `{k}`: expected fit, validate or diagnose"),
    }
}

/// Saves a scene as an .rrd in the store.
fn store_scene(ctx: &Ctx, scene: &fmscope_viewer::Scene) -> anyhow::Result<String> {
    let tmp = ctx.store.tmp_path("rrd");
    glue::save_scene(&tmp, scene)?;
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
    job: &Job,
    rep: &Reporter,
    model: &Model,
    runs: Vec<RunData>,
) -> anyhow::Result<Outcome> {
    let (fit_runs, held, how) = glue::split_runs(runs, &model.fit.fitted_on);
    // As `fmscope diagnose` with the job's flags (checked when queued).
    let opts = glue::diagnose_options(&job.options.clone().unwrap_or_default().thresholds())?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog;
    use std::sync::atomic::AtomicBool;

    struct Bench {
        _dir: tempfile::TempDir,
        _rt: tokio::runtime::Runtime,
        ctx: Arc<Ctx>,
        model: i64,
    }

    fn bench(limits: Limits, lease: Duration) -> Bench {
        let dir = tempfile::tempdir().unwrap();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let catalog: Arc<dyn Catalog> = Arc::from(catalog::open(None, dir.path()).unwrap());
        let loc = crate::store::Location::parse(None, dir.path()).unwrap();
        let store = Store::open(dir.path(), &loc, rt.handle().clone()).unwrap();
        let sha = store.put(b"[model]").unwrap();
        let model = catalog.insert_model("m", &sha, &[], None).unwrap().id;
        let ctx = Arc::new(Ctx {
            catalog,
            store,
            bell: Arc::new(Bell::default()),
            lease,
            limits,
            shutdown: crate::Shutdown::default(),
        });
        Bench {
            _dir: dir,
            _rt: rt,
            ctx,
            model,
        }
    }

    fn ok() -> anyhow::Result<Outcome> {
        Ok((serde_json::json!({"ok": true}), None, None))
    }

    /// Reports until it is stopped (the way the analysis calls back),
    /// setting `left` as it unwinds.
    fn until_stopped(rep: &Reporter, left: &AtomicBool) -> anyhow::Result<Outcome> {
        struct Left<'a>(&'a AtomicBool);
        impl Drop for Left<'_> {
            fn drop(&mut self) {
                self.0.store(true, Ordering::Release);
            }
        }
        let _left = Left(left);
        loop {
            rep.report(0.5, "working");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn wait_for(ctx: &Ctx, id: i64, status: &str) -> Job {
        let t0 = Instant::now();
        loop {
            let j = ctx.catalog.job(id).unwrap().unwrap();
            if j.status == status {
                return j;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "job {id} never became {status}: {j:?}"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Runs a worker with `run` on its own thread until `until` holds,
    /// then shuts it down and waits for it to return.
    fn run_worker(b: &Bench, run: &Runner<'_>, until: impl Fn() -> bool) {
        std::thread::scope(|s| {
            let w = s.spawn(|| worker(&b.ctx, "test/worker-0", run));
            let t0 = Instant::now();
            while !until() {
                assert!(
                    t0.elapsed() < Duration::from_secs(60),
                    "the worker never got there"
                );
                std::thread::sleep(Duration::from_millis(10));
            }
            b.ctx.shutdown.request();
            w.join().expect("the worker returns");
        });
    }

    #[test]
    fn inv_a_panicking_job_fails_by_name_and_its_worker_goes_on() {
        let b = bench(Limits::default(), Duration::from_secs(30));
        let bad = b
            .ctx
            .catalog
            .insert_job("validate", b.model, &[], None)
            .unwrap();
        let good = b
            .ctx
            .catalog
            .insert_job("validate", b.model, &[], None)
            .unwrap();
        let run = |_: &Ctx, job: &Job, _: &Reporter| -> anyhow::Result<Outcome> {
            if job.id == bad {
                panic!("boom in the analysis");
            }
            ok()
        };
        let done = || b.ctx.catalog.job(good).unwrap().unwrap().status == "done";
        run_worker(&b, &run, done);
        let j = b.ctx.catalog.job(bad).unwrap().unwrap();
        assert_eq!(j.status, "failed");
        let e = j.error.unwrap();
        assert!(
            e.contains("the job panicked: boom in the analysis")
                && e.contains("attempt 1 of at most 3"),
            "{e}"
        );
    }

    #[test]
    fn inv_a_job_past_its_time_limit_is_failed_and_the_next_one_runs() {
        let mut limits = Limits::default();
        limits
            .timeouts
            .insert("diagnose".into(), Duration::from_millis(200));
        let b = bench(limits, Duration::from_secs(30));
        let slow = b
            .ctx
            .catalog
            .insert_job("diagnose", b.model, &[], None)
            .unwrap();
        let next = b
            .ctx
            .catalog
            .insert_job("validate", b.model, &[], None)
            .unwrap();
        let left = AtomicBool::new(false);
        let run = |_: &Ctx, job: &Job, rep: &Reporter| -> anyhow::Result<Outcome> {
            if job.id == slow {
                until_stopped(rep, &left)
            } else {
                ok()
            }
        };
        let t0 = Instant::now();
        let done = || b.ctx.catalog.job(next).unwrap().unwrap().status == "done";
        run_worker(&b, &run, done);
        let j = b.ctx.catalog.job(slow).unwrap().unwrap();
        assert_eq!(j.status, "failed");
        let e = j.error.unwrap();
        assert!(
            e.contains("timed out after 0.2 s, the limit of a diagnose job")
                && e.contains("attempt 1"),
            "{e}"
        );
        assert!(left.load(Ordering::Acquire), "the job was not unwound");
        assert!(t0.elapsed() >= Duration::from_millis(200));
    }

    #[test]
    fn inv_a_cancelled_running_job_stops_and_stores_nothing() {
        // A short lease: the heartbeat that finds the claim gone comes
        // every 0.1 s.
        let b = bench(Limits::default(), Duration::from_millis(300));
        let long = b.ctx.catalog.insert_job("fit", b.model, &[], None).unwrap();
        let next = b
            .ctx
            .catalog
            .insert_job("validate", b.model, &[], None)
            .unwrap();
        let left = AtomicBool::new(false);
        let run = |_: &Ctx, job: &Job, rep: &Reporter| -> anyhow::Result<Outcome> {
            if job.id == long {
                until_stopped(rep, &left)
            } else {
                ok()
            }
        };
        std::thread::scope(|s| {
            s.spawn(|| {
                wait_for(&b.ctx, long, "running");
                let j = b.ctx.catalog.cancel_job(long).unwrap().unwrap();
                assert_eq!(j.status, "cancelled");
            });
            let done = || b.ctx.catalog.job(next).unwrap().unwrap().status == "done";
            run_worker(&b, &run, done);
        });
        let j = b.ctx.catalog.job(long).unwrap().unwrap();
        assert_eq!((j.status.as_str(), j.result.is_none()), ("cancelled", true));
        assert!(
            left.load(Ordering::Acquire),
            "the cancelled job kept running"
        );
        // Cancelling what has ended changes nothing.
        let j = b.ctx.catalog.cancel_job(next).unwrap().unwrap();
        assert_eq!(j.status, "done");
        assert!(b.ctx.catalog.cancel_job(999).unwrap().is_none());
    }

    #[test]
    fn inv_a_shutdown_puts_the_running_job_back_in_the_queue() {
        let b = bench(Limits::default(), Duration::from_secs(30));
        let long = b.ctx.catalog.insert_job("fit", b.model, &[], None).unwrap();
        let left = AtomicBool::new(false);
        let run = |_: &Ctx, _: &Job, rep: &Reporter| until_stopped(rep, &left);
        let running = || b.ctx.catalog.job(long).unwrap().unwrap().status == "running";
        run_worker(&b, &run, running);
        let j = b.ctx.catalog.job(long).unwrap().unwrap();
        assert_eq!(j.status, "queued", "{j:?}");
        assert!(j.message.contains("the worker's process stopped"), "{j:?}");
        assert!(left.load(Ordering::Acquire));
    }

    #[test]
    fn inv_a_job_over_its_attempts_is_given_up_not_run() {
        let limits = Limits {
            max_attempts: 2,
            ..Limits::default()
        };
        let b = bench(limits, Duration::from_secs(30));
        let id = b.ctx.catalog.insert_job("fit", b.model, &[], None).unwrap();
        // Two attempts whose process died: claimed, then requeued at the
        // next start.
        for _ in 0..2 {
            let j = b
                .ctx
                .catalog
                .claim_job("dead:1/worker-0", b.ctx.lease)
                .unwrap()
                .unwrap();
            assert_eq!(j.id, id);
            assert_eq!(b.ctx.catalog.requeue_running().unwrap(), 1);
        }
        let ran = AtomicBool::new(false);
        let run = |_: &Ctx, _: &Job, _: &Reporter| -> anyhow::Result<Outcome> {
            ran.store(true, Ordering::Release);
            ok()
        };
        let ended = || b.ctx.catalog.job(id).unwrap().unwrap().status == "failed";
        run_worker(&b, &run, ended);
        let e = b.ctx.catalog.job(id).unwrap().unwrap().error.unwrap();
        assert!(e.contains("not run again (attempt 3 of at most 2"), "{e}");
        assert!(!ran.load(Ordering::Acquire));
    }
}

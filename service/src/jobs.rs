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

/// A finished job's report, recording and fitted model.
pub type Outcome = (serde_json::Value, Option<String>, Option<i64>);

mod kinds;
#[cfg(test)]
mod tests;

use kinds::run_job;
pub use kinds::{load_model, load_run, run_label};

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
        e.contains("timed out after 0.2 s, the limit of a diagnose job") && e.contains("attempt 1"),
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

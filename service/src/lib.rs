//! `fmscope serve`: fmscope over HTTP. A lab uploads every test-run log of
//! every table; the service keeps one catalog of runs, models and jobs
//! (fit, validate, diagnose), serves their reports and recordings, and a
//! web page. Glue only: the logs are read by ingest, the numbers come from
//! analysis, the recordings from the viewer ([`fmscope_glue`] is shared
//! with the command line and the Python binding, so all give the same
//! numbers for the same files).
//!
//! On first start the data directory gets an embedded SQLite catalog
//! (write-ahead log) and a content-addressed file store
//! ([`store`]); nothing else is installed. Beyond one machine, the
//! catalog is a PostgreSQL database (`--catalog postgres://…`), the files
//! an object store, and `fmscope serve --worker` processes on any machine
//! ([`work`]) claim jobs from the one queue in the catalog.

pub mod api;
pub mod catalog;
pub mod jobs;
pub mod lock;
pub mod page;
pub mod store;
pub mod trend;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::routing::get;

pub use catalog::{Catalog, Scope};

/// Asks a running server or `--worker` process to stop (the CLI sets it
/// on SIGINT and SIGTERM): it answers no new request, its workers take no
/// new job, the jobs they run stop at their next progress report and go
/// back in the queue, and `serve` / `work` return.
#[derive(Debug, Clone, Default)]
pub struct Shutdown(Arc<std::sync::atomic::AtomicBool>);

impl Shutdown {
    pub fn request(&self) {
        self.0.store(true, std::sync::atomic::Ordering::Release);
    }
    pub fn requested(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Acquire)
    }
    /// Resolves once a stop is requested (polled: a signal handler cannot
    /// wake a future).
    async fn wait(self) {
        while !self.requested() {
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        }
    }
}

/// How long a running job's lease lasts without a heartbeat (default).
pub const DEFAULT_LEASE: std::time::Duration = std::time::Duration::from_secs(30);

/// How a server runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Local data: the SQLite catalog and the files by default, and the
    /// scratch directory `tmp/` always (one per process).
    pub data_dir: PathBuf,
    /// The catalog: `None` for `DIR/catalog.sqlite`, or `postgres://…`
    /// ([`catalog::open`]).
    pub catalog: Option<String>,
    /// The files: `None` for `DIR/blobs`, a directory, or `s3://bucket/prefix`
    /// ([`store::Location::parse`]).
    pub store: Option<String>,
    /// A running job's lease: renewed every third of it by its worker;
    /// past it, on a shared catalog, another worker claims the job.
    pub lease: std::time::Duration,
    /// Where to listen (default loopback `127.0.0.1:8080`; port 0 picks one).
    pub listen: SocketAddr,
    /// Largest upload accepted [bytes].
    pub max_upload_bytes: u64,
    /// Requests per second per client address (bursts of twice that).
    pub rate_per_s: f64,
    /// Job worker threads (0: this server runs none; `--worker` processes do).
    pub workers: usize,
    /// Every read needs a read token too (writes always need a write token).
    pub private: bool,
    /// The rerun web viewer the view links open (`rerun --web-viewer
    /// --web-viewer-port 9090` serves one there).
    pub web_viewer: String,
    /// This server's address as the web viewer reaches it (default
    /// `http://` + the address it listens on).
    pub public_url: Option<String>,
    /// Each job kind's time limit and the attempts a job gets.
    pub limits: jobs::Limits,
    /// Set to stop the process gracefully.
    pub shutdown: Shutdown,
}

impl Config {
    pub fn new(data_dir: PathBuf) -> Config {
        Config {
            data_dir,
            catalog: None,
            store: None,
            lease: DEFAULT_LEASE,
            listen: "127.0.0.1:8080".parse().expect("an address"),
            max_upload_bytes: 256 << 20,
            rate_per_s: 200.0,
            workers: 1,
            private: false,
            web_viewer: "http://127.0.0.1:9090".into(),
            public_url: None,
            limits: jobs::Limits::default(),
            shutdown: Shutdown::default(),
        }
    }
}

/// The running service's state.
pub struct App {
    pub config: Config,
    pub catalog: Arc<dyn Catalog>,
    pub store: store::Store,
    pub bell: Arc<jobs::Bell>,
    pub limiter: api::Limiter,
    pub local_addr: SocketAddr,
}

impl App {
    /// This server's base URL (no trailing slash).
    pub fn public_url(&self) -> String {
        self.config
            .public_url
            .clone()
            .unwrap_or_else(|| format!("http://{}", self.local_addr))
            .trim_end_matches('/')
            .to_string()
    }
}

/// The routes.
pub fn router(app: Arc<App>) -> Router {
    use axum::routing::post;
    Router::new()
        .route("/", get(page::index))
        .route("/healthz", get(api::healthz))
        .route("/readyz", get(api::readyz))
        .route("/openapi.json", get(api::openapi_json))
        .route("/api/v1/runs", post(api::upload).get(api::list_runs))
        .route("/api/v1/runs/{id}", get(api::get_run))
        .route("/api/v1/runs/{id}/file", get(api::run_file))
        .route("/api/v1/runs/{id}/metrics", get(api::run_metrics))
        .route("/api/v1/runs/{id}/recording.rrd", get(api::run_rrd))
        .route("/api/v1/runs/{id}/view", get(api::run_view))
        .route(
            "/api/v1/models",
            post(api::upload_model).get(api::list_models),
        )
        .route("/api/v1/models/{id}", get(api::get_model))
        .route("/api/v1/models/{id}/toml", get(api::get_model_toml))
        .route("/api/v1/jobs", post(api::create_job).get(api::list_jobs))
        .route(
            "/api/v1/jobs/{id}",
            get(api::get_job).delete(api::cancel_job),
        )
        .route("/api/v1/jobs/{id}/recording.rrd", get(api::job_rrd))
        .route("/api/v1/jobs/{id}/view", get(api::job_view))
        .route("/api/v1/trend", get(api::get_trend))
        .layer(axum::middleware::from_fn_with_state(
            app.clone(),
            api::guard,
        ))
        // Bodies are limited by the handlers themselves (streamed uploads).
        .layer(axum::extract::DefaultBodyLimit::disable())
        .with_state(app)
}

/// Creates a token of `scope` in the catalog (`catalog` as `--catalog`,
/// default the SQLite file under `data_dir`); printed once by the CLI,
/// only its hash is stored.
pub fn create_token(
    data_dir: &std::path::Path,
    catalog: Option<&str>,
    scope: Scope,
) -> anyhow::Result<String> {
    let _lock = lock::DataDirLock::acquire(data_dir, "fmscope serve token create")?;
    catalog::open(catalog, data_dir)?.create_token(scope)
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// The catalog and the store of `config`, opened on this (non-async)
/// thread: the PostgreSQL client runs a runtime of its own.
fn open_data(
    config: &Config,
    rt: &tokio::runtime::Runtime,
) -> anyhow::Result<(Arc<dyn Catalog>, store::Store)> {
    let catalog: Arc<dyn Catalog> =
        Arc::from(catalog::open(config.catalog.as_deref(), &config.data_dir)?);
    let location = store::Location::parse(config.store.as_deref(), &config.data_dir)?;
    let store = store::Store::open(&config.data_dir, &location, rt.handle().clone())?;
    Ok((catalog, store))
}

/// Runs the server until `config.shutdown` is requested: opens the
/// catalog and store, queues again the jobs a stopped server left running
/// (one machine's catalog; a shared one relies on leases), starts the
/// workers, and answers; once stopped, its workers put their running jobs
/// back in the queue, and it returns. `ready` hears the address it
/// listens on.
pub fn serve(config: Config, ready: impl FnOnce(SocketAddr)) -> anyhow::Result<()> {
    // Before anything under the directory is touched: emptying tmp/ and
    // requeueing are recovery only when no other process uses it.
    let _lock = lock::DataDirLock::acquire(&config.data_dir, "fmscope serve")?;
    let rt = runtime()?;
    let (catalog, store) = open_data(&config, &rt)?;
    if !catalog.shared() {
        let requeued = catalog.requeue_running()?;
        if requeued > 0 {
            eprintln!("{requeued} job(s) were running when the server stopped: queued again");
        }
        if config.workers == 0 {
            eprintln!(
                "warning: --workers 0 on a catalog of one machine ({}): no job will run (--worker processes need --catalog postgres://...)",
                catalog.describe()
            );
        }
    }
    // Kept beyond the runtime: a PostgreSQL connection must not be
    // dropped on an async thread.
    let keep = catalog.clone();
    let r = rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.listen)
            .await
            .map_err(|e| anyhow::anyhow!("listening on {}: {e}", config.listen))?;
        let local_addr = listener.local_addr()?;
        if !local_addr.ip().is_loopback() && !config.private {
            eprintln!(
                "warning: listening on {local_addr}, beyond this machine, and reads need no token: add --private"
            );
        }
        let bell = Arc::new(jobs::Bell::default());
        let ctx = Arc::new(jobs::Ctx {
            catalog: catalog.clone(),
            store: store.clone(),
            bell: bell.clone(),
            lease: config.lease,
            limits: config.limits.clone(),
            shutdown: config.shutdown.clone(),
        });
        let workers = jobs::spawn_workers(ctx, &jobs::process_name(), config.workers);
        let shutdown = config.shutdown.clone();
        let app = Arc::new(App {
            limiter: api::Limiter::new(config.rate_per_s),
            config,
            catalog,
            store,
            bell,
            local_addr,
        });
        ready(local_addr);
        axum::serve(
            listener,
            router(app).into_make_service_with_connect_info::<SocketAddr>(),
        )
        .with_graceful_shutdown(shutdown.clone().wait())
        .await?;
        // Stopped: the workers end their jobs (each back in the queue at
        // its next progress report) and return.
        shutdown.request();
        let joined = tokio::task::spawn_blocking(move || {
            workers.into_iter().map(|t| t.join().is_ok()).all(|ok| ok)
        })
        .await?;
        if !joined {
            anyhow::bail!("a worker thread panicked while stopping");
        }
        anyhow::Ok(())
    });
    drop(rt);
    drop(keep);
    r
}

/// `fmscope serve --worker`: no HTTP listener; `config.workers` threads
/// claim jobs from the shared catalog and run them until the process
/// ends or `config.shutdown` is requested. `ready` hears this process's worker name (`host:pid`).
pub fn work(config: Config, ready: impl FnOnce(&str, &str, &str)) -> anyhow::Result<()> {
    let _lock = lock::DataDirLock::acquire(&config.data_dir, "fmscope serve --worker")?;
    let rt = runtime()?;
    let (catalog, store) = open_data(&config, &rt)?;
    if !catalog.shared() {
        anyhow::bail!(
            "--worker shares a job queue through a PostgreSQL catalog: give --catalog postgres://USER@HOST:PORT/DB (the catalog is {})",
            catalog.describe()
        );
    }
    let name = jobs::process_name();
    ready(&name, &catalog.describe(), store.describe());
    let ctx = Arc::new(jobs::Ctx {
        catalog,
        store,
        bell: Arc::new(jobs::Bell::default()),
        lease: config.lease,
        limits: config.limits.clone(),
        shutdown: config.shutdown.clone(),
    });
    for t in jobs::spawn_workers(ctx, &name, config.workers.max(1)) {
        if t.join().is_err() {
            anyhow::bail!("a worker thread of {name} panicked");
        }
    }
    Ok(())
}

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
//! ([`store`]); nothing else is installed.

pub mod api;
pub mod catalog;
pub mod jobs;
pub mod page;
pub mod store;
pub mod trend;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::routing::get;

pub use catalog::{Catalog, Scope};

/// How a server runs.
#[derive(Debug, Clone)]
pub struct Config {
    pub data_dir: PathBuf,
    /// Where to listen (default loopback `127.0.0.1:8080`; port 0 picks one).
    pub listen: SocketAddr,
    /// Largest upload accepted [bytes].
    pub max_upload_bytes: u64,
    /// Requests per second per client address (bursts of twice that).
    pub rate_per_s: f64,
    /// Job worker threads.
    pub workers: usize,
    /// Every read needs a read token too (writes always need a write token).
    pub private: bool,
    /// The rerun web viewer the view links open (`rerun --web-viewer
    /// --web-viewer-port 9090` serves one there).
    pub web_viewer: String,
    /// This server's address as the web viewer reaches it (default
    /// `http://` + the address it listens on).
    pub public_url: Option<String>,
}

impl Config {
    pub fn new(data_dir: PathBuf) -> Config {
        Config {
            data_dir,
            listen: "127.0.0.1:8080".parse().expect("an address"),
            max_upload_bytes: 256 << 20,
            rate_per_s: 200.0,
            workers: 1,
            private: false,
            web_viewer: "http://127.0.0.1:9090".into(),
            public_url: None,
        }
    }
}

/// The running service's state.
pub struct App {
    pub config: Config,
    pub catalog: Arc<Catalog>,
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
        .route("/openapi.json", get(api::openapi_json))
        .route("/api/v1/runs", post(api::upload).get(api::list_runs))
        .route("/api/v1/runs/{id}", get(api::get_run))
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
        .route("/api/v1/jobs/{id}", get(api::get_job))
        .route("/api/v1/jobs/{id}/recording.rrd", get(api::job_rrd))
        .route("/api/v1/jobs/{id}/view", get(api::job_view))
        .route("/api/v1/trend", get(trend::get_trend))
        .layer(axum::middleware::from_fn_with_state(
            app.clone(),
            api::guard,
        ))
        // Bodies are limited by the handlers themselves (streamed uploads).
        .layer(axum::extract::DefaultBodyLimit::disable())
        .with_state(app)
}

/// Creates a token of `scope` in the catalog under `data_dir` (printed once
/// by the CLI; only its hash is stored).
pub fn create_token(data_dir: &std::path::Path, scope: Scope) -> anyhow::Result<String> {
    Catalog::open(data_dir)?.create_token(scope)
}

/// Runs the server until the process ends: opens the catalog and store,
/// queues again the jobs a stopped server left running, starts the
/// workers, and answers. `ready` hears the address it listens on.
pub fn serve(config: Config, ready: impl FnOnce(SocketAddr)) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let catalog = Arc::new(Catalog::open(&config.data_dir)?);
        let store = store::Store::open(&config.data_dir)?;
        let requeued = catalog.requeue_running()?;
        if requeued > 0 {
            eprintln!("{requeued} job(s) were running when the server stopped: queued again");
        }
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
        });
        jobs::spawn_workers(ctx, "worker", config.workers);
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
        .await?;
        Ok(())
    })
}

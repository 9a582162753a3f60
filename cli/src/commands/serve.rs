//! `fmscope serve [--data-dir DIR] [--listen 127.0.0.1:8080] [--catalog
//! postgres://…] [--store DIR|s3://…]`: the service (`fmscope_service`);
//! `fmscope serve --worker --catalog postgres://…`: a job worker without
//! an HTTP listener; and `fmscope serve token create --data-dir DIR
//! --scope read|write`, which prints a new token once.

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    pub command: Option<Sub>,
    /// Where the catalog and the files live (created on first start);
    /// with --catalog and --store elsewhere, this process's scratch only
    /// (give each process its own).
    #[arg(long, value_name = "DIR", default_value = "fmscope-data")]
    pub data_dir: PathBuf,
    /// The catalog: default the SQLite file DIR/catalog.sqlite; a
    /// `postgres://USER[:PASSWORD]@HOST:PORT/DB` URL to share one between
    /// machines (servers and --worker processes).
    #[arg(long, value_name = "URL")]
    pub catalog: Option<String>,
    /// The files: default DIR/blobs; a directory (`file:///DIR` or a
    /// path) or `s3://BUCKET/PREFIX` (built with `--features s3`).
    #[arg(long, value_name = "URL")]
    pub store: Option<String>,
    /// A job worker only: no HTTP listener; claims jobs from the shared
    /// catalog (needs --catalog postgres://…) and runs them.
    #[arg(long)]
    pub worker: bool,
    /// A running job's lease [s]: its worker renews it every third of
    /// this; a job whose worker stopped renewing it for this long is
    /// claimed again by another worker (shared catalogs).
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub lease_s: f64,
    /// Address to listen on: loopback unless told otherwise (port 0 picks a free one).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: SocketAddr,
    /// Largest upload accepted [MB].
    #[arg(long, value_name = "MB", default_value_t = 256)]
    pub max_upload_mb: u64,
    /// Requests per second from one client address (bursts of twice that).
    #[arg(long, value_name = "N", default_value_t = 200.0)]
    pub rate_limit: f64,
    /// Job worker threads (0: none in a server; --worker processes run the jobs).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub workers: usize,
    /// Every read needs a token too (writes always need a write token).
    #[arg(long)]
    pub private: bool,
    /// The rerun web viewer that the view links open (`rerun --web-viewer
    /// --bind 127.0.0.1 --web-viewer-port 9090` serves one there).
    #[arg(long, value_name = "URL", default_value = "http://127.0.0.1:9090")]
    pub web_viewer: String,
    /// This server's address as browsers reach it (default: http:// + --listen).
    #[arg(long, value_name = "URL")]
    pub public_url: Option<String>,
    /// A job kind's time limit, `KIND=SECONDS` (repeat for each kind; the
    /// defaults: fit=3600, validate=900, diagnose=7200). A job past it
    /// stops at its next progress report and is marked failed.
    #[arg(long, value_name = "KIND=S")]
    pub job_timeout_s: Vec<String>,
    /// Attempts a job gets: one whose earlier attempts all ended with their
    /// process (killed, out of memory) is marked failed instead of run again.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub max_attempts: i64,
}

/// The job limits of the arguments, each refused by name when it is off.
fn limits(a: &Args) -> anyhow::Result<fmscope_service::jobs::Limits> {
    let mut limits = fmscope_service::jobs::Limits::default();
    if a.max_attempts < 1 {
        anyhow::bail!("--max-attempts {}: expected at least 1", a.max_attempts);
    }
    limits.max_attempts = a.max_attempts;
    for spec in &a.job_timeout_s {
        let parsed = spec.split_once('=').and_then(|(k, v)| {
            let s: f64 = v.trim().parse().ok()?;
            (s.is_finite() && s > 0.0).then(|| (k.trim(), s))
        });
        let Some((kind, seconds)) = parsed else {
            anyhow::bail!(
                "--job-timeout-s {spec}: expected KIND=SECONDS, a job kind and a positive number (e.g. diagnose=7200)"
            );
        };
        if !fmscope_service::jobs::KINDS.contains(&kind) {
            anyhow::bail!(
                "--job-timeout-s {spec}: unknown job kind `{kind}`: expected one of {}",
                fmscope_service::jobs::KINDS.join(", ")
            );
        }
        limits.timeouts.insert(
            kind.to_string(),
            std::time::Duration::from_secs_f64(seconds),
        );
    }
    Ok(limits)
}

#[derive(clap::Subcommand, Debug)]
pub enum Sub {
    /// Manage access tokens.
    Token {
        #[command(subcommand)]
        command: TokenSub,
    },
}

#[derive(clap::Subcommand, Debug)]
pub enum TokenSub {
    /// Create a token and print it (once: only its hash is stored).
    Create {
        /// The data directory of the server.
        #[arg(long, value_name = "DIR", default_value = "fmscope-data")]
        data_dir: PathBuf,
        /// The server's --catalog, if it has one.
        #[arg(long, value_name = "URL")]
        catalog: Option<String>,
        /// `read` (every GET) or `write` (also uploads, models and jobs).
        #[arg(long, value_parser = ["read", "write"])]
        scope: String,
    },
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if let Some(Sub::Token {
        command:
            TokenSub::Create {
                data_dir,
                catalog,
                scope,
            },
    }) = a.command
    {
        let scope = fmscope_service::Scope::parse(&scope).expect("clap checked it");
        let token = fmscope_service::create_token(&data_dir, catalog.as_deref(), scope)?;
        println!("{token}");
        return Ok(());
    }
    if !(a.rate_limit.is_finite() && a.rate_limit > 0.0) {
        anyhow::bail!(
            "--rate-limit {}: expected a positive number of requests per second from one address (there is no \"off\": give a large one)",
            a.rate_limit
        );
    }
    if !(a.lease_s.is_finite() && a.lease_s >= 0.3) {
        anyhow::bail!(
            "--lease-s {}: expected a number of seconds of at least 0.3",
            a.lease_s
        );
    }
    let limits = limits(&a)?;
    let shutdown = fmscope_service::Shutdown::default();
    // SIGINT and SIGTERM stop the process gracefully: no new request or
    // job, the running jobs back in the queue, exit 0.
    let on_signal = shutdown.clone();
    ctrlc::set_handler(move || {
        eprintln!("fmscope serve: stopping (running jobs go back in the queue)");
        on_signal.request();
    })
    .map_err(|e| anyhow::anyhow!("installing the SIGINT/SIGTERM handler: {e}"))?;
    let config = fmscope_service::Config {
        data_dir: a.data_dir,
        catalog: a.catalog,
        store: a.store,
        lease: std::time::Duration::from_secs_f64(a.lease_s),
        listen: a.listen,
        max_upload_bytes: a.max_upload_mb << 20,
        rate_per_s: a.rate_limit,
        workers: a.workers,
        private: a.private,
        web_viewer: a.web_viewer,
        public_url: a.public_url,
        limits,
        shutdown,
    };
    if a.worker {
        let n = config.workers.max(1);
        return fmscope_service::work(config, |name, catalog, store| {
            println!(
                "fmscope serve --worker: {n} worker(s) as {name} on {catalog}, files in {store}"
            );
            let _ = std::io::stdout().flush();
        });
    }
    let dir = config.data_dir.display().to_string();
    fmscope_service::serve(config, |addr| {
        println!("fmscope serve: listening on http://{addr} (data in {dir})");
        let _ = std::io::stdout().flush();
    })
}

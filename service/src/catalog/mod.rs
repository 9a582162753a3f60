//! The catalog: runs, models, jobs and tokens, behind one trait
//! ([`Catalog`]) with two implementations: embedded SQLite
//! ([`sqlite::SqliteCatalog`], `DIR/catalog.sqlite`, the default: one
//! machine) and PostgreSQL ([`postgres::PgCatalog`], `--catalog
//! postgres://...`: several servers and `--worker` processes on several
//! machines sharing one catalog and one job queue). Both hold the same
//! schema, migrated by the same numbered steps, and give the same answers.
//!
//! Every row that names a file names it by content address
//! ([`crate::store`]); a run row is written only after its file is in
//! place, so a crash never leaves a run without its file.
//!
//! Jobs are claimed from the catalog in one statement, so no two workers
//! take the same job. A claimed job carries a lease: its worker renews
//! `heartbeat_at` while it runs ([`Catalog::heartbeat`]); on PostgreSQL a
//! job whose heartbeat is older than the lease is claimed again by any
//! worker (its worker died), and every write of a job's progress and
//! outcome names the claim ([`Claim`]: worker and attempt), so a worker
//! that lost its lease cannot overwrite the new attempt's result.

pub mod postgres;
pub mod sqlite;

use std::path::Path;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

pub use sqlite::SqliteCatalog;

/// What a token may do: `read` (every GET) or `write` (also uploads and jobs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Scope {
    Read,
    Write,
}

impl Scope {
    pub fn parse(s: &str) -> Option<Scope> {
        match s {
            "read" => Some(Scope::Read),
            "write" => Some(Scope::Write),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Scope::Read => "read",
            Scope::Write => "write",
        }
    }
}

/// A run as the catalog lists it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Run {
    pub id: i64,
    /// The name it was uploaded under (metadata only: never a path).
    pub name: String,
    /// SHA-256 of the stored file.
    pub sha256: String,
    /// `mcap`, `parquet` or `csv`, detected from the content.
    pub format: String,
    pub bytes: i64,
    /// The log's `table` metadata (or the request's `table=`).
    pub table: Option<String>,
    pub axis: String,
    pub test: Option<String>,
    /// RFC 3339 start of the run (`started_at` metadata).
    pub started_at: Option<String>,
    pub samples: i64,
    pub duration_s: f64,
    pub uploaded_at: String,
}

/// A run with its signals, metadata and the reader's warnings.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RunDetail {
    #[serde(flatten)]
    pub run: Run,
    pub signals: Vec<String>,
    #[schema(value_type = Object)]
    pub meta: serde_json::Value,
    pub warnings: Vec<String>,
}

/// A run to insert.
pub struct NewRun {
    pub sha256: String,
    pub axis: String,
    pub name: String,
    pub format: String,
    pub bytes: i64,
    pub table: Option<String>,
    pub test: Option<String>,
    pub started_at: Option<String>,
    pub meta: serde_json::Value,
    pub signals: Vec<String>,
    pub samples: i64,
    pub duration_s: f64,
    pub warnings: Vec<String>,
    pub metrics: serde_json::Value,
    /// The stiction estimate (`RunEstimate`) as JSON.
    pub stiction: serde_json::Value,
}

/// Filters of the run list; `from`/`to` bound `started_at` (RFC 3339, inclusive).
#[derive(Debug, Clone, Default, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct RunFilter {
    pub table: Option<String>,
    pub axis: Option<String>,
    /// Runs whose `test` contains this text.
    pub test: Option<String>,
    pub from: Option<String>,
    pub to: Option<String>,
    /// At most this many runs (1 to 10000; default all), in the list's
    /// order; the answer's `next_offset` gives the next page.
    #[param(minimum = 1, maximum = 10000)]
    pub limit: Option<i64>,
    /// Runs skipped before the first one returned (default 0).
    #[param(minimum = 0)]
    pub offset: Option<i64>,
}

/// A stored model version.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ModelInfo {
    pub id: i64,
    pub name: String,
    /// 1, 2, ... per name: every upload or fit of a name is a new version.
    pub version: i64,
    pub sha256: String,
    /// The runs a fit by the service used (ids); empty for an upload.
    pub fitted_on: Vec<i64>,
    /// The fit job that made it, if one did.
    pub job: Option<i64>,
    pub created_at: String,
}

/// A job and where it stands.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Job {
    pub id: i64,
    /// `fit`, `validate` or `diagnose`.
    pub kind: String,
    pub model: i64,
    pub runs: Vec<i64>,
    /// `queued`, `running`, `done`, `failed` or `cancelled`.
    pub status: String,
    /// 0 to 1.
    pub progress: f64,
    pub message: String,
    /// The report: the CLI's `fit --json`, `validate --json` or `diagnose --json`.
    #[schema(value_type = Object)]
    pub result: Option<serde_json::Value>,
    pub error: Option<String>,
    /// The fitted model a fit job stored.
    pub out_model: Option<i64>,
    /// How many times it was started (more than 1: it was running when a
    /// server stopped, and ran again).
    pub attempts: i64,
    /// The worker that took it last (`host:pid/thread`), if one did.
    pub worker: Option<String>,
    #[serde(skip)]
    pub rrd: Option<String>,
    pub created_at: String,
    /// When the last attempt started.
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// What the job was asked to run with beyond the defaults (a
    /// diagnosis's thresholds); absent: the defaults.
    pub options: Option<JobOptions>,
}

/// A diagnose job's settings, each as `fmscope diagnose`'s flag of the
/// same name; a field left out takes the flag's default.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JobOptions {
    /// Least held-out error reduction for an effect to count [%], in
    /// (0, 100); default 20.
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 100.0)]
    pub min_reduction_pct: Option<f64>,
    /// %-points the first counting effect must beat the next of its
    /// subsystem by, in [0, 100); default 5.
    #[schema(minimum = 0.0, exclusive_maximum = 100.0)]
    pub min_margin_pct: Option<f64>,
    /// Held-out error beyond the noise above which a subsystem fails,
    /// in (0, 1]; default 0.05.
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub max_adequate_error: Option<f64>,
    /// Iterations of each candidate's refit, at least 1; default 30.
    #[schema(minimum = 1)]
    pub max_iterations: Option<u32>,
    /// Never leave a dominant fitting run out; default false.
    pub keep_every_run: Option<bool>,
}

impl JobOptions {
    /// The diagnosis's thresholds: the defaults where a field is absent.
    pub fn thresholds(&self) -> fmscope_glue::Thresholds {
        let d = fmscope_glue::Thresholds::default();
        fmscope_glue::Thresholds {
            min_reduction_pct: self.min_reduction_pct.unwrap_or(d.min_reduction_pct),
            min_margin_pct: self.min_margin_pct.unwrap_or(d.min_margin_pct),
            max_adequate_error: self.max_adequate_error.unwrap_or(d.max_adequate_error),
            max_iterations: self.max_iterations.map_or(d.max_iterations, |n| n as usize),
            keep_every_run: self.keep_every_run.unwrap_or(d.keep_every_run),
        }
    }
}

/// One attempt at a job: the worker that claimed it and the attempt
/// number it claimed (`attempts` after the claim). Progress, heartbeats and
/// the outcome are written only while the row still carries this claim.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Claim {
    pub job: i64,
    pub worker: String,
    pub attempt: i64,
}

impl Claim {
    pub fn of(job: &Job) -> Claim {
        Claim {
            job: job.id,
            worker: job.worker.clone().unwrap_or_default(),
            attempt: job.attempts,
        }
    }
}

/// A job's outcome: its report, recording and fitted model, or its error.
pub type Outcome = Result<(serde_json::Value, Option<String>, Option<i64>), String>;

/// What the service asks of a catalog. Every method blocks (call it from a
/// blocking thread, never from an async task: the PostgreSQL client runs
/// its own small runtime).
pub trait Catalog: Send + Sync {
    /// Where it is, for messages: a path, or a URL without its password.
    fn describe(&self) -> String;

    /// Whether several machines may share it (jobs then rely on leases
    /// alone: no process requeues running jobs at its start).
    fn shared(&self) -> bool;

    // ---- tokens

    /// Stores the SHA-256 `hash` of a new token of `scope`.
    fn insert_token_hash(&self, hash: &str, scope: Scope) -> anyhow::Result<()>;

    /// The scope of the token whose SHA-256 is `hash`, if there is one.
    fn scope_of_hash(&self, hash: &str) -> anyhow::Result<Option<Scope>>;

    /// A new token of `scope`: returned once, stored as its SHA-256 only.
    fn create_token(&self, scope: Scope) -> anyhow::Result<String> {
        let token = format!("fms_{}", crate::store::random_hex(24));
        self.insert_token_hash(&crate::store::sha256_hex(token.as_bytes()), scope)?;
        Ok(token)
    }

    /// The scope of `token`, if it is one.
    fn token_scope(&self, token: &str) -> anyhow::Result<Option<Scope>> {
        self.scope_of_hash(&crate::store::sha256_hex(token.as_bytes()))
    }

    // ---- runs

    /// Inserts a run, or finds the same file (hash and axis) stored before:
    /// `(id, true)` when new. Two uploads of one file at once make one run.
    fn insert_run(&self, n: &NewRun) -> anyhow::Result<(i64, bool)>;
    /// Runs matching `f`, by `started_at` (else upload time), then id.
    fn list_runs(&self, f: &RunFilter) -> anyhow::Result<Vec<Run>>;
    fn run(&self, id: i64) -> anyhow::Result<Option<RunDetail>>;
    /// The stored metrics report of a run (the CLI's `metrics --json` entry).
    fn run_metrics(&self, id: i64) -> anyhow::Result<Option<serde_json::Value>>;
    /// The stored stiction estimates of a table and axis with their run
    /// ids, in `started_at` order.
    fn stiction_estimates_with_ids(
        &self,
        table: &str,
        axis: &str,
    ) -> anyhow::Result<Vec<(i64, serde_json::Value)>>;
    fn run_rrd(&self, id: i64) -> anyhow::Result<Option<String>>;
    fn set_run_rrd(&self, id: i64, sha: &str) -> anyhow::Result<()>;

    // ---- models

    /// Stores a new version of model `name` (versions 1, 2, ... per name,
    /// never two equal ones however many insert at once).
    fn insert_model(
        &self,
        name: &str,
        sha: &str,
        fitted_on: &[i64],
        job: Option<i64>,
    ) -> anyhow::Result<ModelInfo>;
    fn models(&self) -> anyhow::Result<Vec<ModelInfo>>;
    fn model(&self, id: i64) -> anyhow::Result<Option<ModelInfo>>;
    /// The model a fit job stored, if it stored one.
    fn model_of_job(&self, job: i64) -> anyhow::Result<Option<ModelInfo>>;

    // ---- jobs

    fn insert_job(
        &self,
        kind: &str,
        model: i64,
        runs: &[i64],
        options: Option<&JobOptions>,
    ) -> anyhow::Result<i64>;
    fn job(&self, id: i64) -> anyhow::Result<Option<Job>>;
    fn jobs(&self) -> anyhow::Result<Vec<Job>>;

    /// Takes the oldest job that is queued, or running under a lease older
    /// than `lease` (a shared catalog only), for `worker`: marks it
    /// running, counts the attempt, starts its heartbeat. One statement, so
    /// two workers never take the same job.
    fn claim_job(&self, worker: &str, lease: Duration) -> anyhow::Result<Option<Job>>;

    /// Renews the lease of `claim`; false when the job is no longer this
    /// claim's (it was reclaimed after the lease ran out).
    fn heartbeat(&self, claim: &Claim) -> anyhow::Result<bool>;

    /// Jobs that were running when the server stopped go back in the queue
    /// (their results were never stored, so they run again from the start).
    /// Only for a catalog of one machine ([`Catalog::shared`] false): on a
    /// shared one, other workers' running jobs are alive, and leases
    /// return the dead ones.
    fn requeue_running(&self) -> anyhow::Result<usize>;

    fn job_progress(&self, claim: &Claim, progress: f64, message: &str) -> anyhow::Result<()>;

    /// Stores a job's outcome, if the job is still `claim`'s; false if
    /// it is not (the outcome is dropped: another attempt owns the job).
    fn finish_job(&self, claim: &Claim, outcome: &Outcome) -> anyhow::Result<bool>;

    /// Cancels job `id` if it is queued or running: it becomes `cancelled`
    /// at once, so its worker's claim is gone (its heartbeat says so, the
    /// worker stops it and drops its outcome). The job as it is now, or
    /// `None` when there is no such job.
    fn cancel_job(&self, id: i64) -> anyhow::Result<Option<Job>>;

    /// Puts a job this claim is running back in the queue (a worker that
    /// stops before the job ends); false if the job is no longer its.
    fn requeue_claim(&self, claim: &Claim, why: &str) -> anyhow::Result<bool>;

    /// Counts of runs, models and jobs, for tests and the page.
    fn counts(&self) -> anyhow::Result<(i64, i64, i64)>;
}

/// Where the catalog is: `--catalog` as given. `None` is the SQLite file
/// in the data directory; `postgres://` or `postgresql://` URLs are
/// PostgreSQL; `sqlite:PATH` (or a plain path) is a SQLite file elsewhere.
pub fn open(spec: Option<&str>, data_dir: &Path) -> anyhow::Result<Box<dyn Catalog>> {
    match spec {
        None => Ok(Box::new(SqliteCatalog::open(data_dir)?)),
        Some(s) if s.starts_with("postgres://") || s.starts_with("postgresql://") => {
            Ok(Box::new(postgres::PgCatalog::connect(s)?))
        }
        Some(s) => {
            let path = s.strip_prefix("sqlite:").unwrap_or(s);
            if path.contains("://") {
                anyhow::bail!(
                    "--catalog {}: expected postgres://USER@HOST:PORT/DB, sqlite:PATH or a path to a SQLite file",
                    postgres::redact(s)
                );
            }
            Ok(Box::new(SqliteCatalog::open_file(Path::new(path))?))
        }
    }
}

// ---- rows, shared by the backends

/// A JSON text column, its type's default when it does not parse.
pub(crate) fn json_col<T: serde::de::DeserializeOwned + Default>(s: String) -> T {
    serde_json::from_str(&s).unwrap_or_default()
}

/// The columns [`run_from_row`] reads, in its order.
pub(crate) const RUN_COLS: &str = "id, name, sha256, format, bytes, tbl, axis, test, started_at, samples, duration_s, uploaded_at";
/// The columns [`job_from_row`] reads, in its order.
pub(crate) const JOB_COLS: &str = "id, kind, model, runs, status, progress, message, result, error, out_model, attempts, worker, rrd, created_at, started_at, finished_at, options";
/// The columns [`model_from_row`] reads, in its order.
pub(crate) const MODEL_COLS: &str = "id, name, version, sha256, fitted_on, job, created_at";

/// A [`Run`] from a row of [`RUN_COLS`]; `$get` is the backend's fallible
/// column getter (rusqlite's `get`, postgres' `try_get`).
macro_rules! run_from_row {
    ($r:expr, $get:ident) => {
        $crate::catalog::Run {
            id: $r.$get(0)?,
            name: $r.$get(1)?,
            sha256: $r.$get(2)?,
            format: $r.$get(3)?,
            bytes: $r.$get(4)?,
            table: $r.$get(5)?,
            axis: $r.$get(6)?,
            test: $r.$get(7)?,
            started_at: $r.$get(8)?,
            samples: $r.$get(9)?,
            duration_s: $r.$get(10)?,
            uploaded_at: $r.$get(11)?,
        }
    };
}

/// A [`Job`] from a row of [`JOB_COLS`] (see [`run_from_row`]).
macro_rules! job_from_row {
    ($r:expr, $get:ident) => {
        $crate::catalog::Job {
            id: $r.$get(0)?,
            kind: $r.$get(1)?,
            model: $r.$get(2)?,
            runs: $crate::catalog::json_col($r.$get(3)?),
            status: $r.$get(4)?,
            progress: $r.$get(5)?,
            message: $r.$get(6)?,
            result: $r
                .$get::<_, Option<String>>(7)?
                .and_then(|s| serde_json::from_str(&s).ok()),
            error: $r.$get(8)?,
            out_model: $r.$get(9)?,
            attempts: $r.$get(10)?,
            worker: $r.$get(11)?,
            rrd: $r.$get(12)?,
            created_at: $r.$get(13)?,
            started_at: $r.$get(14)?,
            finished_at: $r.$get(15)?,
            options: $r
                .$get::<_, Option<String>>(16)?
                .and_then(|s| serde_json::from_str(&s).ok()),
        }
    };
}

/// A [`ModelInfo`] from a row of [`MODEL_COLS`] (see [`run_from_row`]).
macro_rules! model_from_row {
    ($r:expr, $get:ident) => {
        $crate::catalog::ModelInfo {
            id: $r.$get(0)?,
            name: $r.$get(1)?,
            version: $r.$get(2)?,
            sha256: $r.$get(3)?,
            fitted_on: $crate::catalog::json_col($r.$get(4)?),
            job: $r.$get(5)?,
            created_at: $r.$get(6)?,
        }
    };
}
pub(crate) use {job_from_row, model_from_row, run_from_row};

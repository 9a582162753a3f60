//! The catalog: runs, models, jobs and tokens in an embedded SQLite
//! database (`DIR/catalog.sqlite`, write-ahead log, so readers never wait
//! for a writer and a crash loses no committed row). Every row that names a
//! file names it by content address ([`crate::store`]); a run row is
//! written only after its file is in place, so a crash never leaves a run
//! without its file.

use std::path::Path;
use std::sync::Mutex;

use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use rusqlite_migration::{M, Migrations};
use serde::Serialize;
use utoipa::ToSchema;

/// The schema, one migration per version (`PRAGMA user_version`).
fn migrations() -> Migrations<'static> {
    Migrations::new(vec![
        M::up(
            "CREATE TABLE runs (
            id INTEGER PRIMARY KEY,
            sha256 TEXT NOT NULL,
            axis TEXT NOT NULL,
            name TEXT NOT NULL,
            format TEXT NOT NULL,
            bytes INTEGER NOT NULL,
            tbl TEXT,
            test TEXT,
            started_at TEXT,
            meta TEXT NOT NULL,
            signals TEXT NOT NULL,
            samples INTEGER NOT NULL,
            duration_s REAL NOT NULL,
            warnings TEXT NOT NULL,
            metrics TEXT NOT NULL,
            rrd TEXT,
            uploaded_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now')),
            UNIQUE (sha256, axis)
        );
        CREATE INDEX runs_table_axis ON runs (tbl, axis, started_at);
        CREATE TABLE models (
            id INTEGER PRIMARY KEY,
            name TEXT NOT NULL,
            version INTEGER NOT NULL,
            sha256 TEXT NOT NULL,
            fitted_on TEXT NOT NULL,
            job INTEGER,
            created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now')),
            UNIQUE (name, version)
        );
        CREATE TABLE jobs (
            id INTEGER PRIMARY KEY,
            kind TEXT NOT NULL,
            model INTEGER NOT NULL,
            runs TEXT NOT NULL,
            status TEXT NOT NULL DEFAULT 'queued',
            progress REAL NOT NULL DEFAULT 0,
            message TEXT NOT NULL DEFAULT '',
            result TEXT,
            error TEXT,
            rrd TEXT,
            out_model INTEGER,
            attempts INTEGER NOT NULL DEFAULT 0,
            worker TEXT,
            created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now')),
            started_at TEXT,
            finished_at TEXT
        );
        CREATE INDEX jobs_status ON jobs (status, id);
        CREATE TABLE tokens (
            id INTEGER PRIMARY KEY,
            hash TEXT NOT NULL UNIQUE,
            scope TEXT NOT NULL,
            created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%SZ', 'now'))
        );",
        ),
        // The run's valve-stiction estimate on the default axis
        // (`stiction_estimate::estimate_stiction`), for the trend.
        M::up("ALTER TABLE runs ADD COLUMN stiction TEXT;"),
    ])
}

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
    /// `queued`, `running`, `done` or `failed`.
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
    #[serde(skip)]
    pub rrd: Option<String>,
    pub created_at: String,
    pub finished_at: Option<String>,
}

/// The catalog. Connections are pooled; each is in WAL mode with a busy
/// timeout, so concurrent writers queue instead of failing. A transaction
/// that reads before it writes begins IMMEDIATE (takes the write lock
/// first): a deferred one that has read cannot wait for the lock once
/// another connection has written since, and SQLite fails it at once with
/// "database is locked" whatever the busy timeout (seen in the kill -9
/// test, an upload beside the previous upload's metrics job).
pub struct Catalog {
    path: std::path::PathBuf,
    pool: Mutex<Vec<Connection>>,
}

fn open_conn(path: &Path) -> rusqlite::Result<Connection> {
    let c = Connection::open(path)?;
    c.busy_timeout(std::time::Duration::from_secs(30))?;
    c.pragma_update(None, "journal_mode", "WAL")?;
    c.pragma_update(None, "synchronous", "NORMAL")?;
    c.pragma_update(None, "foreign_keys", "ON")?;
    Ok(c)
}

fn json_col<T: serde::de::DeserializeOwned + Default>(s: String) -> T {
    serde_json::from_str(&s).unwrap_or_default()
}

const RUN_COLS: &str = "id, name, sha256, format, bytes, tbl, axis, test, started_at, samples, duration_s, uploaded_at";

fn run_row(r: &rusqlite::Row) -> rusqlite::Result<Run> {
    Ok(Run {
        id: r.get(0)?,
        name: r.get(1)?,
        sha256: r.get(2)?,
        format: r.get(3)?,
        bytes: r.get(4)?,
        table: r.get(5)?,
        axis: r.get(6)?,
        test: r.get(7)?,
        started_at: r.get(8)?,
        samples: r.get(9)?,
        duration_s: r.get(10)?,
        uploaded_at: r.get(11)?,
    })
}

const JOB_COLS: &str = "id, kind, model, runs, status, progress, message, result, error, out_model, attempts, rrd, created_at, finished_at";

fn job_row(r: &rusqlite::Row) -> rusqlite::Result<Job> {
    Ok(Job {
        id: r.get(0)?,
        kind: r.get(1)?,
        model: r.get(2)?,
        runs: json_col(r.get(3)?),
        status: r.get(4)?,
        progress: r.get(5)?,
        message: r.get(6)?,
        result: r
            .get::<_, Option<String>>(7)?
            .and_then(|s| serde_json::from_str(&s).ok()),
        error: r.get(8)?,
        out_model: r.get(9)?,
        attempts: r.get(10)?,
        rrd: r.get(11)?,
        created_at: r.get(12)?,
        finished_at: r.get(13)?,
    })
}

fn model_row(r: &rusqlite::Row) -> rusqlite::Result<ModelInfo> {
    Ok(ModelInfo {
        id: r.get(0)?,
        name: r.get(1)?,
        version: r.get(2)?,
        sha256: r.get(3)?,
        fitted_on: json_col(r.get(4)?),
        job: r.get(5)?,
        created_at: r.get(6)?,
    })
}

const MODEL_COLS: &str = "id, name, version, sha256, fitted_on, job, created_at";

impl Catalog {
    /// Opens (creating, migrating) `DIR/catalog.sqlite`.
    pub fn open(dir: &Path) -> anyhow::Result<Catalog> {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("catalog.sqlite");
        let mut c = open_conn(&path)?;
        migrations().to_latest(&mut c)?;
        Ok(Catalog {
            path,
            pool: Mutex::new(vec![c]),
        })
    }

    /// Runs `f` on a pooled connection.
    pub fn with<R>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<R>,
    ) -> anyhow::Result<R> {
        let conn = self.pool.lock().expect("pool").pop();
        let mut conn = match conn {
            Some(c) => c,
            None => open_conn(&self.path)?,
        };
        let r = f(&mut conn);
        let mut pool = self.pool.lock().expect("pool");
        if pool.len() < 8 {
            pool.push(conn);
        }
        Ok(r?)
    }

    // ---- tokens

    /// A new token of `scope`: returned once, stored as its SHA-256 only.
    pub fn create_token(&self, scope: Scope) -> anyhow::Result<String> {
        let token = format!("fms_{}", crate::store::random_hex(24));
        let hash = crate::store::sha256_hex(token.as_bytes());
        self.with(|c| {
            c.execute(
                "INSERT INTO tokens (hash, scope) VALUES (?1, ?2)",
                params![hash, scope.name()],
            )
        })?;
        Ok(token)
    }

    /// The scope of `token`, if it is one.
    pub fn token_scope(&self, token: &str) -> anyhow::Result<Option<Scope>> {
        let hash = crate::store::sha256_hex(token.as_bytes());
        let s: Option<String> = self.with(|c| {
            c.query_row("SELECT scope FROM tokens WHERE hash = ?1", [hash], |r| {
                r.get(0)
            })
            .optional()
        })?;
        Ok(s.as_deref().and_then(Scope::parse))
    }

    // ---- runs

    /// Inserts a run, or finds the same file (hash and axis) stored before:
    /// `(id, true)` when new.
    pub fn insert_run(&self, n: &NewRun) -> anyhow::Result<(i64, bool)> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let existing: Option<i64> = tx
                .query_row(
                    "SELECT id FROM runs WHERE sha256 = ?1 AND axis = ?2",
                    params![n.sha256, n.axis],
                    |r| r.get(0),
                )
                .optional()?;
            if let Some(id) = existing {
                return Ok((id, false));
            }
            tx.execute(
                "INSERT INTO runs (sha256, axis, name, format, bytes, tbl, test, started_at, meta, signals, samples, duration_s, warnings, metrics, stiction)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)",
                params![
                    n.sha256,
                    n.axis,
                    n.name,
                    n.format,
                    n.bytes,
                    n.table,
                    n.test,
                    n.started_at,
                    n.meta.to_string(),
                    serde_json::to_string(&n.signals).expect("json"),
                    n.samples,
                    n.duration_s,
                    serde_json::to_string(&n.warnings).expect("json"),
                    n.metrics.to_string(),
                    n.stiction.to_string(),
                ],
            )?;
            let id = tx.last_insert_rowid();
            tx.commit()?;
            Ok((id, true))
        })
    }

    pub fn list_runs(&self, f: &RunFilter) -> anyhow::Result<Vec<Run>> {
        self.with(|c| {
            let mut st = c.prepare_cached(&format!(
                "SELECT {RUN_COLS} FROM runs
                 WHERE (?1 IS NULL OR tbl = ?1) AND (?2 IS NULL OR axis = ?2)
                   AND (?3 IS NULL OR instr(test, ?3) > 0)
                   AND (?4 IS NULL OR started_at >= ?4) AND (?5 IS NULL OR started_at <= ?5)
                 ORDER BY coalesce(started_at, uploaded_at), id"
            ))?;
            let rows = st.query_map(params![f.table, f.axis, f.test, f.from, f.to], run_row)?;
            rows.collect()
        })
    }

    pub fn run(&self, id: i64) -> anyhow::Result<Option<RunDetail>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {RUN_COLS}, signals, meta, warnings FROM runs WHERE id = ?1"),
                [id],
                |r| {
                    Ok(RunDetail {
                        run: run_row(r)?,
                        signals: json_col(r.get(12)?),
                        meta: serde_json::from_str(&r.get::<_, String>(13)?).unwrap_or_default(),
                        warnings: json_col(r.get(14)?),
                    })
                },
            )
            .optional()
        })
    }

    /// The stored metrics report of a run (the CLI's `metrics --json` entry).
    pub fn run_metrics(&self, id: i64) -> anyhow::Result<Option<serde_json::Value>> {
        let s: Option<String> = self.with(|c| {
            c.query_row("SELECT metrics FROM runs WHERE id = ?1", [id], |r| r.get(0))
                .optional()
        })?;
        Ok(s.and_then(|s| serde_json::from_str(&s).ok()))
    }

    /// The stored stiction estimates of a table and axis with their run
    /// ids, in `started_at` order.
    pub fn stiction_estimates_with_ids(
        &self,
        table: &str,
        axis: &str,
    ) -> anyhow::Result<Vec<(i64, serde_json::Value)>> {
        let rows: Vec<(i64, Option<String>)> = self.with(|c| {
            let mut st = c.prepare_cached(
                "SELECT id, stiction FROM runs WHERE tbl = ?1 AND axis = ?2 ORDER BY coalesce(started_at, uploaded_at), id",
            )?;
            let rows = st.query_map(params![table, axis], |r| Ok((r.get(0)?, r.get(1)?)))?;
            rows.collect()
        })?;
        Ok(rows
            .into_iter()
            .filter_map(|(id, s)| Some((id, serde_json::from_str(&s?).ok()?)))
            .collect())
    }

    pub fn run_rrd(&self, id: i64) -> anyhow::Result<Option<String>> {
        Ok(self
            .with(|c| {
                c.query_row("SELECT rrd FROM runs WHERE id = ?1", [id], |r| {
                    r.get::<_, Option<String>>(0)
                })
                .optional()
            })?
            .flatten())
    }

    pub fn set_run_rrd(&self, id: i64, sha: &str) -> anyhow::Result<()> {
        self.with(|c| c.execute("UPDATE runs SET rrd = ?2 WHERE id = ?1", params![id, sha]))?;
        Ok(())
    }

    // ---- models

    /// Stores a new version of model `name`.
    pub fn insert_model(
        &self,
        name: &str,
        sha: &str,
        fitted_on: &[i64],
        job: Option<i64>,
    ) -> anyhow::Result<ModelInfo> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let v: i64 = tx.query_row(
                "SELECT coalesce(max(version), 0) + 1 FROM models WHERE name = ?1",
                [name],
                |r| r.get(0),
            )?;
            tx.execute(
                "INSERT INTO models (name, version, sha256, fitted_on, job) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![name, v, sha, serde_json::to_string(fitted_on).expect("json"), job],
            )?;
            let id = tx.last_insert_rowid();
            let m = tx.query_row(
                &format!("SELECT {MODEL_COLS} FROM models WHERE id = ?1"),
                [id],
                model_row,
            )?;
            tx.commit()?;
            Ok(m)
        })
    }

    pub fn models(&self) -> anyhow::Result<Vec<ModelInfo>> {
        self.with(|c| {
            let mut st = c.prepare_cached(&format!(
                "SELECT {MODEL_COLS} FROM models ORDER BY name, version"
            ))?;
            let rows = st.query_map([], model_row)?;
            rows.collect()
        })
    }

    pub fn model(&self, id: i64) -> anyhow::Result<Option<ModelInfo>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {MODEL_COLS} FROM models WHERE id = ?1"),
                [id],
                model_row,
            )
            .optional()
        })
    }

    /// The model a fit job stored, if it stored one.
    pub fn model_of_job(&self, job: i64) -> anyhow::Result<Option<ModelInfo>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {MODEL_COLS} FROM models WHERE job = ?1 ORDER BY id LIMIT 1"),
                [job],
                model_row,
            )
            .optional()
        })
    }

    // ---- jobs

    pub fn insert_job(&self, kind: &str, model: i64, runs: &[i64]) -> anyhow::Result<i64> {
        self.with(|c| {
            c.execute(
                "INSERT INTO jobs (kind, model, runs) VALUES (?1, ?2, ?3)",
                params![kind, model, serde_json::to_string(runs).expect("json")],
            )?;
            Ok(c.last_insert_rowid())
        })
    }

    pub fn job(&self, id: i64) -> anyhow::Result<Option<Job>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {JOB_COLS} FROM jobs WHERE id = ?1"),
                [id],
                job_row,
            )
            .optional()
        })
    }

    pub fn jobs(&self) -> anyhow::Result<Vec<Job>> {
        self.with(|c| {
            let mut st = c.prepare_cached(&format!("SELECT {JOB_COLS} FROM jobs ORDER BY id"))?;
            let rows = st.query_map([], job_row)?;
            rows.collect()
        })
    }

    /// Takes the oldest queued job for `worker` (one statement, so two
    /// workers never take the same job), marking it running.
    pub fn claim_job(&self, worker: &str) -> anyhow::Result<Option<Job>> {
        self.with(|c| {
            c.query_row(
                &format!(
                    "UPDATE jobs SET status = 'running', worker = ?1, attempts = attempts + 1,
                        progress = 0, started_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now')
                     WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1)
                     RETURNING {JOB_COLS}"
                ),
                [worker],
                job_row,
            )
            .optional()
        })
    }

    /// Jobs that were running when the server stopped go back in the queue:
    /// their results were never stored, so they run again from the start.
    pub fn requeue_running(&self) -> anyhow::Result<usize> {
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET status = 'queued', progress = 0, message = 'requeued after a restart' WHERE status = 'running'",
                [],
            )
        })
    }

    pub fn job_progress(&self, id: i64, progress: f64, message: &str) -> anyhow::Result<()> {
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET progress = ?2, message = ?3 WHERE id = ?1 AND status = 'running'",
                params![id, progress, message],
            )
        })?;
        Ok(())
    }

    /// Stores a job's outcome: its report, recording and fitted model, or its error.
    pub fn finish_job(
        &self,
        id: i64,
        outcome: Result<(serde_json::Value, Option<String>, Option<i64>), String>,
    ) -> anyhow::Result<()> {
        self.with(|c| match &outcome {
            Ok((result, rrd, out_model)) => c.execute(
                "UPDATE jobs SET status = 'done', progress = 1, message = 'done', result = ?2, rrd = ?3, out_model = ?4,
                    finished_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now') WHERE id = ?1",
                params![id, result.to_string(), rrd, out_model],
            ),
            Err(e) => c.execute(
                "UPDATE jobs SET status = 'failed', message = 'failed', error = ?2,
                    finished_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now') WHERE id = ?1",
                params![id, e],
            ),
        })?;
        Ok(())
    }

    /// Counts of rows, for tests and the page.
    pub fn counts(&self) -> anyhow::Result<(i64, i64, i64)> {
        self.with(|c| {
            c.query_row(
                "SELECT (SELECT count(*) FROM runs), (SELECT count(*) FROM models), (SELECT count(*) FROM jobs)",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
        })
    }
}

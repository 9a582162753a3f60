//! The catalog of one machine: an embedded SQLite database
//! (`DIR/catalog.sqlite`, write-ahead log, so readers never wait for a
//! writer and a crash loses no committed row).

use std::path::Path;
use std::sync::Mutex;

use super::{
    Catalog, Claim, Job, JobOptions, ModelInfo, NewRun, Outcome, Run, RunDetail, RunFilter, Scope,
};
use super::{JOB_COLS, MODEL_COLS, RUN_COLS, job_from_row, json_col, model_from_row, run_from_row};
use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use rusqlite_migration::{M, Migrations};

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
        // The lease of a running job: renewed by its worker while it runs.
        M::up("ALTER TABLE jobs ADD COLUMN heartbeat_at TEXT;"),
        // A job's settings beyond the defaults (`JobOptions`, JSON).
        M::up("ALTER TABLE jobs ADD COLUMN options TEXT;"),
    ])
}

/// The catalog. Connections are pooled; each is in WAL mode with a busy
/// timeout, so concurrent writers queue instead of failing. A transaction
/// that reads before it writes begins IMMEDIATE (takes the write lock
/// first): a deferred one that has read cannot wait for the lock once
/// another connection has written since, and SQLite fails it at once with
/// "database is locked" whatever the busy timeout (seen in the kill -9
/// test, an upload beside the previous upload's metrics job).
pub struct SqliteCatalog {
    path: std::path::PathBuf,
    pool: Mutex<Vec<Connection>>,
}

fn open_conn(path: &Path) -> rusqlite::Result<Connection> {
    let c = Connection::open(path)?;
    c.busy_timeout(std::time::Duration::from_secs(30))?;
    c.pragma_update(None, "journal_mode", "WAL")?;
    // FULL: a commit is on the disk when it returns, so a power loss
    // keeps every run the server answered for (NORMAL in WAL mode may lose
    // the last commits, and a run's answer then names a row that is gone).
    c.pragma_update(None, "synchronous", "FULL")?;
    c.pragma_update(None, "foreign_keys", "ON")?;
    Ok(c)
}

fn run_row(r: &rusqlite::Row) -> rusqlite::Result<Run> {
    Ok(run_from_row!(r, get))
}

fn job_row(r: &rusqlite::Row) -> rusqlite::Result<Job> {
    Ok(job_from_row!(r, get))
}

fn model_row(r: &rusqlite::Row) -> rusqlite::Result<ModelInfo> {
    Ok(model_from_row!(r, get))
}

impl SqliteCatalog {
    /// Opens (creating, migrating) `DIR/catalog.sqlite`.
    pub fn open(dir: &Path) -> anyhow::Result<SqliteCatalog> {
        SqliteCatalog::open_file(&dir.join("catalog.sqlite"))
    }

    /// Opens (creating, migrating) the SQLite file at `path`.
    pub fn open_file(path: &Path) -> anyhow::Result<SqliteCatalog> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| anyhow::anyhow!("creating {}: {e}", dir.display()))?;
        }
        let mut c =
            open_conn(path).map_err(|e| anyhow::anyhow!("opening {}: {e}", path.display()))?;
        migrations()
            .to_latest(&mut c)
            .map_err(|e| anyhow::anyhow!("migrating {}: {e}", path.display()))?;
        Ok(SqliteCatalog {
            path: path.to_path_buf(),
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
}

/// Now, as the catalog writes times: `2024-05-01T12:00:00Z`.
const NOW: &str = "strftime('%Y-%m-%dT%H:%M:%SZ', 'now')";

impl Catalog for SqliteCatalog {
    fn describe(&self) -> String {
        format!("SQLite {}", self.path.display())
    }

    fn shared(&self) -> bool {
        false
    }

    fn insert_token_hash(&self, hash: &str, scope: Scope) -> anyhow::Result<()> {
        self.with(|c| {
            c.execute(
                "INSERT INTO tokens (hash, scope) VALUES (?1, ?2)",
                params![hash, scope.name()],
            )
        })?;
        Ok(())
    }

    fn scope_of_hash(&self, hash: &str) -> anyhow::Result<Option<Scope>> {
        let s: Option<String> = self.with(|c| {
            c.query_row("SELECT scope FROM tokens WHERE hash = ?1", [hash], |r| {
                r.get(0)
            })
            .optional()
        })?;
        Ok(s.as_deref().and_then(Scope::parse))
    }

    fn insert_run(&self, n: &NewRun) -> anyhow::Result<(i64, bool)> {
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

    fn list_runs(&self, f: &RunFilter) -> anyhow::Result<Vec<Run>> {
        self.with(|c| {
            let mut st = c.prepare_cached(&format!(
                "SELECT {RUN_COLS} FROM runs
                 WHERE (?1 IS NULL OR tbl = ?1) AND (?2 IS NULL OR axis = ?2)
                   AND (?3 IS NULL OR instr(test, ?3) > 0)
                   AND (?4 IS NULL OR started_at >= ?4) AND (?5 IS NULL OR started_at <= ?5)
                 ORDER BY coalesce(started_at, uploaded_at), id
                 LIMIT ?6 OFFSET ?7"
            ))?;
            // SQLite's LIMIT -1 is no limit.
            let (limit, offset) = (f.limit.unwrap_or(-1), f.offset.unwrap_or(0));
            let rows = st.query_map(
                params![f.table, f.axis, f.test, f.from, f.to, limit, offset],
                run_row,
            )?;
            rows.collect()
        })
    }

    fn run(&self, id: i64) -> anyhow::Result<Option<RunDetail>> {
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

    fn run_metrics(&self, id: i64) -> anyhow::Result<Option<serde_json::Value>> {
        let s: Option<String> = self.with(|c| {
            c.query_row("SELECT metrics FROM runs WHERE id = ?1", [id], |r| r.get(0))
                .optional()
        })?;
        Ok(s.and_then(|s| serde_json::from_str(&s).ok()))
    }

    fn stiction_estimates_with_ids(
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

    fn run_rrd(&self, id: i64) -> anyhow::Result<Option<String>> {
        Ok(self
            .with(|c| {
                c.query_row("SELECT rrd FROM runs WHERE id = ?1", [id], |r| {
                    r.get::<_, Option<String>>(0)
                })
                .optional()
            })?
            .flatten())
    }

    fn set_run_rrd(&self, id: i64, sha: &str) -> anyhow::Result<()> {
        self.with(|c| c.execute("UPDATE runs SET rrd = ?2 WHERE id = ?1", params![id, sha]))?;
        Ok(())
    }

    fn insert_model(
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

    fn models(&self) -> anyhow::Result<Vec<ModelInfo>> {
        self.with(|c| {
            let mut st = c.prepare_cached(&format!(
                "SELECT {MODEL_COLS} FROM models ORDER BY name, version"
            ))?;
            let rows = st.query_map([], model_row)?;
            rows.collect()
        })
    }

    fn model(&self, id: i64) -> anyhow::Result<Option<ModelInfo>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {MODEL_COLS} FROM models WHERE id = ?1"),
                [id],
                model_row,
            )
            .optional()
        })
    }

    fn model_of_job(&self, job: i64) -> anyhow::Result<Option<ModelInfo>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {MODEL_COLS} FROM models WHERE job = ?1 ORDER BY id LIMIT 1"),
                [job],
                model_row,
            )
            .optional()
        })
    }

    fn insert_job(
        &self,
        kind: &str,
        model: i64,
        runs: &[i64],
        options: Option<&JobOptions>,
    ) -> anyhow::Result<i64> {
        let options = options.map(|o| serde_json::to_string(o).expect("json"));
        self.with(|c| {
            c.execute(
                "INSERT INTO jobs (kind, model, runs, options) VALUES (?1, ?2, ?3, ?4)",
                params![
                    kind,
                    model,
                    serde_json::to_string(runs).expect("json"),
                    options
                ],
            )?;
            Ok(c.last_insert_rowid())
        })
    }

    fn job(&self, id: i64) -> anyhow::Result<Option<Job>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {JOB_COLS} FROM jobs WHERE id = ?1"),
                [id],
                job_row,
            )
            .optional()
        })
    }

    fn jobs(&self) -> anyhow::Result<Vec<Job>> {
        self.with(|c| {
            let mut st = c.prepare_cached(&format!("SELECT {JOB_COLS} FROM jobs ORDER BY id"))?;
            let rows = st.query_map([], job_row)?;
            rows.collect()
        })
    }

    /// The queued jobs only: one machine owns this file, and its running
    /// jobs are requeued when its server starts ([`Catalog::requeue_running`]).
    fn claim_job(&self, worker: &str, _lease: std::time::Duration) -> anyhow::Result<Option<Job>> {
        self.with(|c| {
            c.query_row(
                &format!(
                    "UPDATE jobs SET status = 'running', worker = ?1, attempts = attempts + 1,
                        progress = 0, started_at = {NOW}, heartbeat_at = {NOW}
                     WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1)
                     RETURNING {JOB_COLS}"
                ),
                [worker],
                job_row,
            )
            .optional()
        })
    }

    fn heartbeat(&self, claim: &Claim) -> anyhow::Result<bool> {
        let n = self.with(|c| {
            c.execute(
                &format!(
                    "UPDATE jobs SET heartbeat_at = {NOW}
                     WHERE id = ?1 AND worker = ?2 AND attempts = ?3 AND status = 'running'"
                ),
                params![claim.job, claim.worker, claim.attempt],
            )
        })?;
        Ok(n == 1)
    }

    fn requeue_running(&self) -> anyhow::Result<usize> {
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET status = 'queued', progress = 0, message = 'requeued after a restart' WHERE status = 'running'",
                [],
            )
        })
    }

    fn job_progress(&self, claim: &Claim, progress: f64, message: &str) -> anyhow::Result<()> {
        self.with(|c| {
            c.execute(
                &format!(
                    "UPDATE jobs SET progress = ?4, message = ?5, heartbeat_at = {NOW}
                     WHERE id = ?1 AND worker = ?2 AND attempts = ?3 AND status = 'running'"
                ),
                params![claim.job, claim.worker, claim.attempt, progress, message],
            )
        })?;
        Ok(())
    }

    fn finish_job(&self, claim: &Claim, outcome: &Outcome) -> anyhow::Result<bool> {
        const MINE: &str = "id = ?1 AND worker = ?2 AND attempts = ?3 AND status = 'running'";
        let n = self.with(|c| match outcome {
            Ok((result, rrd, out_model)) => c.execute(
                &format!(
                    "UPDATE jobs SET status = 'done', progress = 1, message = 'done', result = ?4, rrd = ?5, out_model = ?6,
                        finished_at = {NOW} WHERE {MINE}"
                ),
                params![claim.job, claim.worker, claim.attempt, result.to_string(), rrd, out_model],
            ),
            Err(e) => c.execute(
                &format!(
                    "UPDATE jobs SET status = 'failed', message = 'failed', error = ?4,
                        finished_at = {NOW} WHERE {MINE}"
                ),
                params![claim.job, claim.worker, claim.attempt, e],
            ),
        })?;
        Ok(n == 1)
    }

    fn cancel_job(&self, id: i64) -> anyhow::Result<Option<Job>> {
        self.with(|c| {
            c.execute(
                &format!(
                    "UPDATE jobs SET status = 'cancelled', message = 'cancelled', finished_at = {NOW}
                     WHERE id = ?1 AND status IN ('queued', 'running')"
                ),
                [id],
            )
        })?;
        self.job(id)
    }

    fn requeue_claim(&self, claim: &Claim, why: &str) -> anyhow::Result<bool> {
        let n = self.with(|c| {
            c.execute(
                "UPDATE jobs SET status = 'queued', progress = 0, message = ?4
                 WHERE id = ?1 AND worker = ?2 AND attempts = ?3 AND status = 'running'",
                params![claim.job, claim.worker, claim.attempt, why],
            )
        })?;
        Ok(n == 1)
    }

    fn counts(&self) -> anyhow::Result<(i64, i64, i64)> {
        self.with(|c| {
            c.query_row(
                "SELECT (SELECT count(*) FROM runs), (SELECT count(*) FROM models), (SELECT count(*) FROM jobs)",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every connection of the pool commits durably: WAL with
    /// `synchronous = FULL` (2), foreign keys on.
    #[test]
    fn inv_every_connection_commits_durably() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("catalog.sqlite");
        for _ in 0..2 {
            let c = open_conn(&path).unwrap();
            let sync: i64 = c
                .pragma_query_value(None, "synchronous", |r| r.get(0))
                .unwrap();
            let journal: String = c
                .pragma_query_value(None, "journal_mode", |r| r.get(0))
                .unwrap();
            let fk: i64 = c
                .pragma_query_value(None, "foreign_keys", |r| r.get(0))
                .unwrap();
            assert_eq!((sync, journal.as_str(), fk), (2, "wal", 1));
        }
    }
}

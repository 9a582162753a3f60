//! The HTTP interface: `/api/v1/...` (JSON), `/openapi.json`, and the web
//! page at `/` ([`crate::page`]).

use std::net::IpAddr;
use std::path::Path;
use std::sync::Arc;

use axum::Json;
use axum::body::Body;
use axum::extract::{ConnectInfo, Path as UrlPath, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Redirect, Response};
use http_body_util::BodyExt;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, OpenApi, ToSchema};

use crate::App;
use crate::catalog::{Job, ModelInfo, NewRun, Run, RunDetail, RunFilter, Scope};

/// An error answer: a status and `{"error": message}`.
#[derive(Debug)]
pub struct ApiError(pub StatusCode, pub String);

/// The body of every error answer.
#[derive(Serialize, ToSchema)]
pub struct ErrorBody {
    /// What was wrong, naming the file, field or signal.
    pub error: String,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, Json(ErrorBody { error: self.1 })).into_response()
    }
}

impl From<anyhow::Error> for ApiError {
    fn from(e: anyhow::Error) -> Self {
        ApiError(StatusCode::INTERNAL_SERVER_ERROR, format!("{e:#}"))
    }
}

fn bad(status: StatusCode, msg: impl Into<String>) -> ApiError {
    ApiError(status, msg.into())
}

type ApiResult<T> = Result<T, ApiError>;

/// Runs blocking work (SQLite, file reads, analysis) off the async threads.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| bad(StatusCode::INTERNAL_SERVER_ERROR, format!("task: {e}")))?
}

/// The bearer token of a request: `Authorization: Bearer T`, or `?token=T`
/// on a GET (so that a browser link and the web viewer can carry it).
fn token_of(headers: &HeaderMap, query: Option<&str>) -> Option<String> {
    if let Some(v) = headers.get(header::AUTHORIZATION)
        && let Ok(s) = v.to_str()
        && let Some(t) = s.strip_prefix("Bearer ")
    {
        return Some(t.trim().to_string());
    }
    query?
        .split('&')
        .find_map(|kv| kv.strip_prefix("token="))
        .map(str::to_string)
}

/// Refuses a request without a token of scope `need` (a write token also reads).
async fn require(app: &Arc<App>, headers: &HeaderMap, need: Scope) -> ApiResult<()> {
    let Some(token) = token_of(headers, None) else {
        return Err(bad(
            StatusCode::UNAUTHORIZED,
            format!(
                "this needs a {} token: send `Authorization: Bearer TOKEN` (create one with `fmscope serve token create --data-dir DIR --scope {}`)",
                need.name(),
                need.name()
            ),
        ));
    };
    let cat = app.catalog.clone();
    let scope = blocking(move || Ok(cat.token_scope(&token)?)).await?;
    match scope {
        None => Err(bad(StatusCode::UNAUTHORIZED, "unknown token")),
        Some(s) if s < need => Err(bad(
            StatusCode::FORBIDDEN,
            format!(
                "a {} token cannot do this: it needs a {} token",
                s.name(),
                need.name()
            ),
        )),
        Some(_) => Ok(()),
    }
}

/// Every request: the rate limit per client address, then (when the
/// server was started with `--private`) a read token on every GET.
pub async fn guard(
    State(app): State<Arc<App>>,
    ConnectInfo(addr): ConnectInfo<std::net::SocketAddr>,
    req: Request,
    next: Next,
) -> Response {
    if !app.limiter.allow(addr.ip()) {
        let mut r = bad(
            StatusCode::TOO_MANY_REQUESTS,
            format!(
                "rate limit: at most {} requests per second from one address",
                app.config.rate_per_s
            ),
        )
        .into_response();
        r.headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        return r;
    }
    if app.config.private && req.method() == axum::http::Method::GET {
        let token = token_of(req.headers(), req.uri().query());
        let ok = match token {
            Some(t) => {
                let cat = app.catalog.clone();
                matches!(
                    tokio::task::spawn_blocking(move || cat.token_scope(&t)).await,
                    Ok(Ok(Some(_)))
                )
            }
            None => false,
        };
        if !ok {
            return bad(
                StatusCode::UNAUTHORIZED,
                "this server is private: every read needs a read token (`Authorization: Bearer TOKEN` or `?token=`)",
            )
            .into_response();
        }
    }
    next.run(req).await
}

/// A token bucket per client address: `rate` requests a second, bursts of
/// twice that.
pub struct Limiter {
    rate: f64,
    buckets: std::sync::Mutex<std::collections::HashMap<IpAddr, (f64, std::time::Instant)>>,
}

impl Limiter {
    pub fn new(rate: f64) -> Limiter {
        Limiter {
            rate,
            buckets: Default::default(),
        }
    }
    pub fn allow(&self, ip: IpAddr) -> bool {
        let cap = 2.0 * self.rate;
        let now = std::time::Instant::now();
        let mut b = self.buckets.lock().expect("limiter");
        let e = b.entry(ip).or_insert((cap, now));
        e.0 = (e.0 + now.duration_since(e.1).as_secs_f64() * self.rate).min(cap);
        e.1 = now;
        if e.0 >= 1.0 {
            e.0 -= 1.0;
            true
        } else {
            false
        }
    }
}

/// A file name as given by a client: a bare name of printable characters,
/// no path. It is kept as metadata and used in messages; it never names a
/// file on the server.
fn check_name(name: &str) -> ApiResult<()> {
    let ok = !name.is_empty()
        && name.len() <= 255
        && !name.contains(['/', '\\'])
        && !name.contains("..")
        && !name.chars().any(char::is_control);
    if ok {
        Ok(())
    } else {
        Err(bad(
            StatusCode::BAD_REQUEST,
            format!(
                "name `{}`: expected a bare file name (no `/`, `\\`, `..` or control characters, at most 255 bytes)",
                name.escape_default()
            ),
        ))
    }
}

// ---- runs

/// Reads and drops up to `cap` bytes of a body nobody will use.
async fn drain(mut body: Body, cap: u64) {
    let mut seen = 0u64;
    while seen <= cap
        && let Some(Ok(frame)) = body.frame().await
    {
        if let Ok(d) = frame.into_data() {
            seen += d.len() as u64;
        }
    }
}

/// Query of an upload.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UploadQuery {
    /// The file's name (metadata and messages only).
    pub name: String,
    /// The axis to read in a file holding several.
    pub axis: Option<String>,
    /// Run metadata: given here, it overrides the file's own (the upload's
    /// warnings say so when they differ).
    pub table: Option<String>,
    pub test: Option<String>,
    pub started_at: Option<String>,
    /// `accept`: store a file the reader found incomplete (truncated, no
    /// footer: a capture that was interrupted), the part that reads. By
    /// default such a file is refused with 422.
    pub partial: Option<String>,
}

/// A reader's warning that the file itself is incomplete (cut short or
/// without its footer), not a gap in one channel: ingest names the
/// location `file`, or drops the rest of the file.
fn incomplete_file(w: &fmscope_ingest::Warning) -> bool {
    w.location == "file" || w.message.contains("bytes of the file")
}

/// The answer to an upload.
#[derive(Serialize, ToSchema)]
pub struct Uploaded {
    pub id: i64,
    /// false: the same file (same content and axis) was stored before, as this run.
    pub created: bool,
    pub run: Run,
    /// The reader's warnings.
    pub warnings: Vec<String>,
}

/// Upload a test-run log (the raw file as the body). It is read by ingest
/// before it is accepted; a file that does not read is refused with the
/// reader's message and nothing is stored.
#[utoipa::path(post, path = "/api/v1/runs", params(UploadQuery),
    request_body(content = Vec<u8>, content_type = "application/octet-stream", description = "the log file: MCAP, Parquet or CSV, detected from its content"),
    responses(
        (status = 201, description = "stored as a new run", body = Uploaded),
        (status = 200, description = "the same file was stored before", body = Uploaded),
        (status = 400, description = "bad name", body = ErrorBody),
        (status = 401, description = "no token", body = ErrorBody),
        (status = 403, description = "a read token", body = ErrorBody),
        (status = 413, description = "over the size limit", body = ErrorBody),
        (status = 415, description = "not MCAP, Parquet or CSV", body = ErrorBody),
        (status = 422, description = "the reader refused it", body = ErrorBody)),
    security(("bearer" = [])))]
pub async fn upload(
    State(app): State<Arc<App>>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<(StatusCode, Json<Uploaded>)> {
    let limit = app.config.max_upload_bytes;
    let refused = match require(&app, &headers, Scope::Write).await {
        Ok(()) => check_name(&q.name).err(),
        Err(e) => Some(e),
    };
    if let Some(e) = refused {
        // Read (and drop) the body first, so that the client, still
        // sending it, hears the refusal instead of a reset connection.
        drain(body, limit).await;
        return Err(e);
    }
    let too_big = || {
        bad(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!(
                "{}: larger than the upload limit of {} bytes",
                q.name, limit
            ),
        )
    };
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|s| s.parse::<u64>().ok());
    // Streamed to a temporary file in the store, hashed on the way; over
    // the limit, the rest is read and dropped (up to 8 times the limit, so
    // that the client hears the 413 instead of a reset connection).
    let mut pending = app.store.pending().map_err(anyhow::Error::from)?;
    let mut body = body;
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 20);
    let mut over = declared.is_some_and(|n| n > limit);
    let mut seen: u64 = 0;
    while let Some(frame) = body.frame().await {
        let frame =
            frame.map_err(|e| bad(StatusCode::BAD_REQUEST, format!("reading the body: {e}")))?;
        if let Ok(data) = frame.into_data() {
            seen += data.len() as u64;
            if over || seen > limit {
                over = true;
                if seen > 8 * limit {
                    break;
                }
                continue;
            }
            buf.extend_from_slice(&data);
            if buf.len() >= 1 << 20 {
                tokio::task::block_in_place(|| pending.write(&buf)).map_err(anyhow::Error::from)?;
                buf.clear();
            }
        }
    }
    if over {
        return Err(too_big());
    }
    tokio::task::block_in_place(|| pending.write(&buf)).map_err(anyhow::Error::from)?;
    drop(buf);
    let app2 = app.clone();
    let (id, created, warnings) = blocking(move || {
        let bytes = std::fs::read(&pending.path).map_err(anyhow::Error::from)?;
        let format = fmscope_ingest::Format::sniff(&bytes).map_err(|e| {
            bad(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                format!("{}: {e}", q.name),
            )
        })?;
        let log = fmscope_ingest::read_bytes(format, Path::new(&q.name), &bytes, q.axis.as_deref())
            .map_err(|e| bad(StatusCode::UNPROCESSABLE_ENTITY, e.to_string()))?;
        match q.partial.as_deref() {
            None | Some("accept") => {}
            Some(p) => {
                return Err(bad(
                    StatusCode::BAD_REQUEST,
                    format!("partial={p}: expected partial=accept or nothing"),
                ));
            }
        }
        if q.partial.is_none()
            && let Some(w) = log.warnings.iter().find(|w| incomplete_file(w))
        {
            return Err(bad(
                StatusCode::UNPROCESSABLE_ENTITY,
                format!(
                    "{w}; the file is incomplete: upload the whole file, or add partial=accept to store the part that reads"
                ),
            ));
        }
        let metrics = fmscope_glue::metrics_entry(&log, &q.name, &Default::default());
        let mut warnings: Vec<String> = log.warnings.iter().map(|w| w.to_string()).collect();
        // The request's metadata over the file's (an empty value is none);
        // where they differ, a warning says which was kept.
        let mut meta = |k: &str, given: &Option<String>| {
            let file = log.meta.get(k).filter(|v| !v.trim().is_empty()).cloned();
            match (file, given) {
                (Some(f), Some(g)) if &f != g => {
                    warnings.push(format!(
                        "{}: {k}: the request's `{g}` replaces the file's `{f}`",
                        q.name
                    ));
                    Some(g.clone())
                }
                (f, g) => g.clone().or(f),
            }
        };
        let table = meta("table", &q.table);
        let test = meta("test", &q.test);
        let started = meta("started_at", &q.started_at);
        let t = log.t_s();
        let n = NewRun {
            sha256: String::new(),
            axis: log.axis.clone(),
            name: q.name.clone(),
            format: format.name().into(),
            bytes: pending.bytes as i64,
            table,
            test,
            started_at: started.clone(),
            meta: serde_json::to_value(&log.meta).map_err(anyhow::Error::from)?,
            signals: log.signals(),
            samples: log.len() as i64,
            duration_s: if t.len() > 1 {
                t[t.len() - 1] - t[0]
            } else {
                0.0
            },
            warnings: warnings.clone(),
            metrics,
            stiction: serde_json::Value::Null,
        };
        drop(bytes);
        // The per-run stiction estimate of the trend, on the default axis
        // as the reference model (the nominal table), made as it arrives.
        let stiction = crate::trend::estimate(&log, &started.unwrap_or_default())?;
        let n = NewRun { stiction, ..n };
        // The file first, then the row: a crash between them leaves an
        // unreferenced file, never a run without its file.
        let sha = app2.store.commit(pending).map_err(anyhow::Error::from)?;
        let (id, created) = app2.catalog.insert_run(&NewRun { sha256: sha, ..n })?;
        Ok((id, created, warnings))
    })
    .await?;
    let cat = app.catalog.clone();
    let run = blocking(move || Ok(cat.run(id)?))
        .await?
        .expect("just stored")
        .run;
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((
        status,
        Json(Uploaded {
            id,
            created,
            run,
            warnings,
        }),
    ))
}

/// The run list.
#[derive(Serialize, ToSchema)]
pub struct RunList {
    pub runs: Vec<Run>,
}

/// List runs, filtered by table, axis, test (substring) and start dates.
#[utoipa::path(get, path = "/api/v1/runs", params(RunFilter),
    responses((status = 200, body = RunList)))]
pub async fn list_runs(
    State(app): State<Arc<App>>,
    Query(f): Query<RunFilter>,
) -> ApiResult<Json<RunList>> {
    let cat = app.catalog.clone();
    let runs = blocking(move || Ok(cat.list_runs(&f)?)).await?;
    Ok(Json(RunList { runs }))
}

fn not_found(what: &str, id: i64) -> ApiError {
    bad(StatusCode::NOT_FOUND, format!("{what} {id} does not exist"))
}

/// A run: its signals, metadata and the reader's warnings.
#[utoipa::path(get, path = "/api/v1/runs/{id}", params(("id" = i64, Path)),
    responses((status = 200, body = RunDetail), (status = 404, body = ErrorBody)))]
pub async fn get_run(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Json<RunDetail>> {
    let cat = app.catalog.clone();
    blocking(move || cat.run(id)?.ok_or_else(|| not_found("run", id)))
        .await
        .map(Json)
}

/// A run's metrics: exactly one entry of `fmscope metrics --json`
/// (`{"log", "axis", "report"}`), computed when it was uploaded.
#[utoipa::path(get, path = "/api/v1/runs/{id}/metrics", params(("id" = i64, Path)),
    responses((status = 200, body = Object), (status = 404, body = ErrorBody)))]
pub async fn run_metrics(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Json<serde_json::Value>> {
    let cat = app.catalog.clone();
    blocking(move || cat.run_metrics(id)?.ok_or_else(|| not_found("run", id)))
        .await
        .map(Json)
}

fn rrd_response(bytes: Vec<u8>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "application/octet-stream"),
            // The web viewer is served from another origin and fetches this.
            (header::ACCESS_CONTROL_ALLOW_ORIGIN, "*"),
        ],
        bytes,
    )
        .into_response()
}

/// A run's recording (.rrd, made on first request): its signals and the
/// seed's measures, for `rerun FILE.rrd` or the web viewer.
#[utoipa::path(get, path = "/api/v1/runs/{id}/recording.rrd", params(("id" = i64, Path)),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>), (status = 404, body = ErrorBody)))]
pub async fn run_rrd(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Response> {
    let app2 = app.clone();
    let bytes = blocking(move || {
        if let Some(sha) = app2.catalog.run_rrd(id)? {
            return Ok(app2.store.read(&sha).map_err(anyhow::Error::from)?);
        }
        if app2.catalog.run(id)?.is_none() {
            return Err(not_found("run", id));
        }
        let run = crate::jobs::load_run(&*app2.catalog, &app2.store, id)?;
        let runs = [run];
        let scene = fmscope_viewer::Scene::compute(&runs, &[], &Default::default());
        let tmp = app2.store.tmp_path("rrd");
        fmscope_glue::save_scene("fmscope", &tmp, &scene)?;
        let sha = app2.store.put_file(&tmp).map_err(anyhow::Error::from)?;
        app2.catalog.set_run_rrd(id, &sha)?;
        Ok(app2.store.read(&sha).map_err(anyhow::Error::from)?)
    })
    .await?;
    Ok(rrd_response(bytes))
}

/// `s` percent-encoded for a query value.
pub fn url_encode(s: &str) -> String {
    let mut o = String::new();
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-_.~".contains(&b) {
            o.push(b as char);
        } else {
            o.push_str(&format!("%{b:02X}"));
        }
    }
    o
}

/// The web viewer's address opening the recording at `path` of this server.
/// The path ends in `.rrd`: the web viewer takes an http URL as a
/// recording to stream only by that extension.
pub fn viewer_link(app: &App, path: &str) -> String {
    format!(
        "{}/?url={}",
        app.config.web_viewer.trim_end_matches('/'),
        url_encode(&format!("{}{path}", app.public_url()))
    )
}

/// Opens the run's recording in the rerun web viewer (a redirect to it).
#[utoipa::path(get, path = "/api/v1/runs/{id}/view", params(("id" = i64, Path)),
    responses((status = 303, description = "to the web viewer")))]
pub async fn run_view(State(app): State<Arc<App>>, UrlPath(id): UrlPath<i64>) -> Redirect {
    Redirect::to(&viewer_link(
        &app,
        &format!("/api/v1/runs/{id}/recording.rrd"),
    ))
}

// ---- models

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ModelQuery {
    /// The model's name: each upload under a name is its next version.
    pub name: String,
}

/// Upload a model (TOML as the body); it must parse and check as a model.
#[utoipa::path(post, path = "/api/v1/models", params(ModelQuery),
    request_body(content = String, content_type = "application/toml"),
    responses((status = 201, body = ModelInfo), (status = 422, body = ErrorBody), (status = 401, body = ErrorBody)),
    security(("bearer" = [])))]
pub async fn upload_model(
    State(app): State<Arc<App>>,
    Query(q): Query<ModelQuery>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<(StatusCode, Json<ModelInfo>)> {
    let refused = match require(&app, &headers, Scope::Write).await {
        Ok(()) => check_name(&q.name).err(),
        Err(e) => Some(e),
    };
    if let Some(e) = refused {
        drain(body, 4 << 20).await;
        return Err(e);
    }
    let bytes = axum::body::to_bytes(body, 4 << 20).await.map_err(|e| {
        bad(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("model {}: {e} (limit 4 MB)", q.name),
        )
    })?;
    let app2 = app.clone();
    let info = blocking(move || {
        let text = std::str::from_utf8(&bytes).map_err(|_| {
            bad(
                StatusCode::UNPROCESSABLE_ENTITY,
                format!("model {}: not UTF-8 text", q.name),
            )
        })?;
        fmscope_plant::Model::from_toml_with(text, &[], &[]).map_err(|e| {
            bad(
                StatusCode::UNPROCESSABLE_ENTITY,
                format!("model {}: {e}", q.name),
            )
        })?;
        let sha = app2.store.put(&bytes).map_err(anyhow::Error::from)?;
        Ok(app2.catalog.insert_model(&q.name, &sha, &[], None)?)
    })
    .await?;
    Ok((StatusCode::CREATED, Json(info)))
}

#[derive(Serialize, ToSchema)]
pub struct ModelList {
    pub models: Vec<ModelInfo>,
}

/// Every stored model version.
#[utoipa::path(get, path = "/api/v1/models", responses((status = 200, body = ModelList)))]
pub async fn list_models(State(app): State<Arc<App>>) -> ApiResult<Json<ModelList>> {
    let cat = app.catalog.clone();
    let models = blocking(move || Ok(cat.models()?)).await?;
    Ok(Json(ModelList { models }))
}

/// One model version: its record.
#[utoipa::path(get, path = "/api/v1/models/{id}", params(("id" = i64, Path)),
    responses((status = 200, body = ModelInfo), (status = 404, body = ErrorBody)))]
pub async fn get_model(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Json<ModelInfo>> {
    let cat = app.catalog.clone();
    blocking(move || cat.model(id)?.ok_or_else(|| not_found("model", id)))
        .await
        .map(Json)
}

/// One model version: the TOML file.
#[utoipa::path(get, path = "/api/v1/models/{id}/toml", params(("id" = i64, Path)),
    responses((status = 200, content_type = "application/toml", body = String), (status = 404, body = ErrorBody)))]
pub async fn get_model_toml(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Response> {
    let app2 = app.clone();
    let bytes = blocking(move || {
        let m = app2
            .catalog
            .model(id)?
            .ok_or_else(|| not_found("model", id))?;
        Ok(app2.store.read(&m.sha256).map_err(anyhow::Error::from)?)
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "application/toml")], bytes).into_response())
}

// ---- jobs

/// A job to run.
#[derive(Deserialize, ToSchema)]
pub struct NewJob {
    /// `fit`, `validate` or `diagnose`.
    pub kind: String,
    /// A stored model's id.
    pub model: i64,
    /// Stored runs' ids. For a diagnosis, those the model was fitted on are
    /// fitted on and the others held out (as `fmscope diagnose`).
    pub runs: Vec<i64>,
}

/// Queue a fit, validation or diagnosis; poll `GET /api/v1/jobs/{id}`.
#[utoipa::path(post, path = "/api/v1/jobs", request_body = NewJob,
    responses((status = 202, body = Job), (status = 400, body = ErrorBody), (status = 401, body = ErrorBody), (status = 404, body = ErrorBody)),
    security(("bearer" = [])))]
pub async fn create_job(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<(StatusCode, Json<Job>)> {
    if let Err(e) = require(&app, &headers, Scope::Write).await {
        drain(body, 1 << 20).await;
        return Err(e);
    }
    let body = axum::body::to_bytes(body, 1 << 20).await.map_err(|e| {
        bad(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("job: {e} (limit 1 MB)"),
        )
    })?;
    let j: NewJob = serde_json::from_slice(&body).map_err(|e| {
        bad(
            StatusCode::BAD_REQUEST,
            format!("job: {e} (expected {{\"kind\": \"fit\" | \"validate\" | \"diagnose\", \"model\": ID, \"runs\": [IDs]}})"),
        )
    })?;
    if !crate::jobs::KINDS.contains(&j.kind.as_str()) {
        return Err(bad(
            StatusCode::BAD_REQUEST,
            format!("job kind `{}`: expected fit, validate or diagnose", j.kind),
        ));
    }
    if j.runs.is_empty() {
        return Err(bad(StatusCode::BAD_REQUEST, "job: `runs` is empty"));
    }
    let app2 = app.clone();
    let job = blocking(move || {
        if app2.catalog.model(j.model)?.is_none() {
            return Err(not_found("model", j.model));
        }
        for &r in &j.runs {
            if app2.catalog.run(r)?.is_none() {
                return Err(not_found("run", r));
            }
        }
        let id = app2.catalog.insert_job(&j.kind, j.model, &j.runs)?;
        Ok(app2.catalog.job(id)?.expect("just queued"))
    })
    .await?;
    app.bell.ring();
    Ok((StatusCode::ACCEPTED, Json(job)))
}

#[derive(Serialize, ToSchema)]
pub struct JobList {
    pub jobs: Vec<Job>,
}

/// Every job.
#[utoipa::path(get, path = "/api/v1/jobs", responses((status = 200, body = JobList)))]
pub async fn list_jobs(State(app): State<Arc<App>>) -> ApiResult<Json<JobList>> {
    let cat = app.catalog.clone();
    let jobs = blocking(move || Ok(cat.jobs()?)).await?;
    Ok(Json(JobList { jobs }))
}

/// A job: status, progress, and when done its report.
#[utoipa::path(get, path = "/api/v1/jobs/{id}", params(("id" = i64, Path)),
    responses((status = 200, body = Job), (status = 404, body = ErrorBody)))]
pub async fn get_job(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Json<Job>> {
    let cat = app.catalog.clone();
    blocking(move || cat.job(id)?.ok_or_else(|| not_found("job", id)))
        .await
        .map(Json)
}

/// Cancel a queued or running job: it is `cancelled` at once, and a
/// running one stops at its next progress report, storing nothing.
#[utoipa::path(delete, path = "/api/v1/jobs/{id}", params(("id" = i64, Path)),
    responses(
        (status = 200, description = "cancelled", body = Job),
        (status = 401, description = "no token", body = ErrorBody),
        (status = 403, description = "a read token", body = ErrorBody),
        (status = 404, description = "no such job", body = ErrorBody),
        (status = 409, description = "the job has ended already", body = ErrorBody)),
    security(("bearer" = [])))]
pub async fn cancel_job(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Json<Job>> {
    require(&app, &headers, Scope::Write).await?;
    let cat = app.catalog.clone();
    blocking(move || {
        let j = cat.cancel_job(id)?.ok_or_else(|| not_found("job", id))?;
        if j.status != "cancelled" {
            return Err(bad(
                StatusCode::CONFLICT,
                format!(
                    "job {id} is {} already: only a queued or running job can be cancelled",
                    j.status
                ),
            ));
        }
        Ok(j)
    })
    .await
    .map(Json)
}

/// A finished job's recording (.rrd): the runs with the model(s), the fit
/// table or the diagnosis.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/recording.rrd", params(("id" = i64, Path)),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>), (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub async fn job_rrd(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Response> {
    let app2 = app.clone();
    let bytes = blocking(move || {
        let j = app2.catalog.job(id)?.ok_or_else(|| not_found("job", id))?;
        let Some(sha) = j.rrd else {
            return Err(bad(
                StatusCode::CONFLICT,
                format!("job {id} is {}: no recording yet", j.status),
            ));
        };
        Ok(app2.store.read(&sha).map_err(anyhow::Error::from)?)
    })
    .await?;
    Ok(rrd_response(bytes))
}

/// Opens the job's recording in the rerun web viewer (a redirect to it).
#[utoipa::path(get, path = "/api/v1/jobs/{id}/view", params(("id" = i64, Path)),
    responses((status = 303, description = "to the web viewer")))]
pub async fn job_view(State(app): State<Arc<App>>, UrlPath(id): UrlPath<i64>) -> Redirect {
    Redirect::to(&viewer_link(
        &app,
        &format!("/api/v1/jobs/{id}/recording.rrd"),
    ))
}

// ---- the document

struct Security;

impl utoipa::Modify for Security {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let c = openapi.components.get_or_insert_with(Default::default);
        c.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The OpenAPI document of the interface.
#[derive(OpenApi)]
#[openapi(
    info(title = "fmscope service", description = "Upload test-run logs of hydraulic flight motion simulators; validate, diagnose and view them."),
    paths(upload, list_runs, get_run, run_metrics, run_rrd, run_view,
          upload_model, list_models, get_model, get_model_toml,
          create_job, list_jobs, get_job, cancel_job, job_rrd, job_view, crate::trend::get_trend),
    modifiers(&Security)
)]
pub struct ApiDoc;

pub async fn openapi_json() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        ApiDoc::openapi()
            .to_pretty_json()
            .expect("the document serialises"),
    )
        .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inv_no_uploaded_name_can_name_a_path() {
        for bad in [
            "../../etc/passwd",
            "a/b.csv",
            "..",
            "a\\b",
            "x\0y",
            "",
            "a\nb",
        ] {
            assert!(check_name(bad).is_err(), "{bad:?} accepted");
        }
        let long = "a".repeat(256);
        assert!(check_name(&long).is_err());
        for good in ["run 1.mcap", "fms-2_inner.parquet", "ä.csv"] {
            assert!(check_name(good).is_ok(), "{good:?} refused");
        }
    }

    #[test]
    fn inv_rate_limiter_allows_a_burst_of_twice_the_rate_then_refuses() {
        let l = Limiter::new(5.0);
        let ip: IpAddr = "127.0.0.1".parse().unwrap();
        let allowed = (0..30).filter(|_| l.allow(ip)).count();
        // Within the microseconds of this loop the bucket refills by ~0.
        assert_eq!(allowed, 10);
        // Another address has its own bucket.
        assert!(l.allow("127.0.0.2".parse().unwrap()));
    }

    #[test]
    fn inv_url_encoding_leaves_only_unreserved_characters() {
        assert_eq!(
            url_encode("http://127.0.0.1:8080/api/v1/runs/3/recording.rrd"),
            "http%3A%2F%2F127.0.0.1%3A8080%2Fapi%2Fv1%2Fruns%2F3%2Frecording.rrd"
        );
    }
}

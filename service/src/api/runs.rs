//! Runs: upload (streamed, hashed, read, then stored), list, detail, metrics, recording and the viewer link.

use super::*;

/// Reads and drops up to `cap` bytes of a body nobody will use.
pub(super) async fn drain(mut body: Body, cap: u64) {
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
pub(super) fn incomplete_file(w: &fmscope_ingest::Warning) -> bool {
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
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|s| s.parse::<u64>().ok());
    let pending = receive(&app, &q.name, declared, body).await?;
    let app2 = app.clone();
    let (id, created, warnings) = blocking(move || store_upload(&app2, &q, pending)).await?;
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

/// The body of the upload of `name`, of `declared` length when the
/// client said, streamed to a temporary file in the store.
async fn receive(
    app: &App,
    name: &str,
    declared: Option<u64>,
    mut body: Body,
) -> ApiResult<crate::store::Pending> {
    let limit = app.config.max_upload_bytes;
    let too_big = || {
        bad(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("{}: larger than the upload limit of {} bytes", name, limit),
        )
    };
    // Streamed to a temporary file in the store, hashed on the way; over
    // the limit, the rest is read and dropped (up to 8 times the limit, so
    // that the client hears the 413 instead of a reset connection).
    let mut pending = app.store.pending().map_err(anyhow::Error::from)?;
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
    Ok(pending)
}

/// Reads the received file and stores it as a run with its metrics and
/// stiction estimate: (id, whether it is new, the warnings).
fn store_upload(
    app: &App,
    q: &UploadQuery,
    pending: crate::store::Pending,
) -> ApiResult<(i64, bool, Vec<String>)> {
    let bytes = std::fs::read(&pending.path).map_err(anyhow::Error::from)?;
    let (format, log) = read_upload(q, &bytes)?;
    let metrics = fmscope_glue::metrics_entry(&log, &q.name, &Default::default());
    let mut warnings: Vec<String> = log.warnings.iter().map(|w| w.to_string()).collect();
    let [table, test, started] = metadata(q, &log, &mut warnings);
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
    let sha = app.store.commit(pending).map_err(anyhow::Error::from)?;
    let (id, created) = app.catalog.insert_run(&NewRun { sha256: sha, ..n })?;
    Ok((id, created, warnings))
}

/// The file read as its format says; refused when it does not read, or
/// is incomplete and `partial=accept` was not given.
fn read_upload(
    q: &UploadQuery,
    bytes: &[u8],
) -> ApiResult<(fmscope_ingest::Format, fmscope_ingest::RunLog)> {
    let format = fmscope_ingest::Format::sniff(bytes).map_err(|e| {
        bad(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!("{}: {e}", q.name),
        )
    })?;
    let log = fmscope_ingest::read_bytes(format, Path::new(&q.name), bytes, q.axis.as_deref())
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
    Ok((format, log))
}

/// The run's table, test and start time: the request's metadata over the
/// file's (an empty value is none); where they differ, a warning says
/// which was kept.
fn metadata(
    q: &UploadQuery,
    log: &fmscope_ingest::RunLog,
    warnings: &mut Vec<String>,
) -> [Option<String>; 3] {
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
    [
        meta("table", &q.table),
        meta("test", &q.test),
        meta("started_at", &q.started_at),
    ]
}

/// The run list.
#[derive(Serialize, ToSchema)]
pub struct RunList {
    pub runs: Vec<Run>,
    /// The `offset` of the next page when `limit` was given and the page
    /// is full; `null` on the last page.
    pub next_offset: Option<i64>,
}

/// A page's `limit` and `offset`, checked: the reason names the one that is off.
pub(super) fn page(limit: Option<i64>, offset: Option<i64>) -> ApiResult<(Option<i64>, i64)> {
    if let Some(l) = limit
        && !(1..=10_000).contains(&l)
    {
        return Err(bad(
            StatusCode::BAD_REQUEST,
            format!("limit={l}: expected 1 to 10000"),
        ));
    }
    let offset = offset.unwrap_or(0);
    if offset < 0 {
        return Err(bad(
            StatusCode::BAD_REQUEST,
            format!("offset={offset}: expected 0 or more"),
        ));
    }
    Ok((limit, offset))
}

/// The next page's offset: only after a full page of a limited list.
pub(super) fn next_offset(limit: Option<i64>, offset: i64, got: usize) -> Option<i64> {
    limit.filter(|&l| got as i64 == l).map(|l| offset + l)
}

/// List runs, filtered by table, axis, test (substring) and start dates,
/// a page at a time with `limit` and `offset`.
#[utoipa::path(get, path = "/api/v1/runs", params(RunFilter),
    responses(
        (status = 200, description = "the runs, oldest first", body = RunList),
        (status = 400, description = "bad request: the reason names the field", body = ErrorBody)))]
pub async fn list_runs(
    State(app): State<Arc<App>>,
    Query(f): Query<RunFilter>,
) -> ApiResult<Json<RunList>> {
    let (limit, offset) = page(f.limit, f.offset)?;
    let cat = app.catalog.clone();
    let runs = blocking(move || Ok(cat.list_runs(&f)?)).await?;
    let next_offset = next_offset(limit, offset, runs.len());
    Ok(Json(RunList { runs, next_offset }))
}

pub(super) fn not_found(what: &str, id: i64) -> ApiError {
    bad(StatusCode::NOT_FOUND, format!("{what} {id} does not exist"))
}

/// A run: its signals, metadata and the reader's warnings.
#[utoipa::path(get, path = "/api/v1/runs/{id}", params(("id" = i64, Path)),
    responses((status = 200, description = "the answer", body = RunDetail), (status = 404, description = "no such id", body = ErrorBody)))]
pub async fn get_run(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Json<RunDetail>> {
    let cat = app.catalog.clone();
    blocking(move || cat.run(id)?.ok_or_else(|| not_found("run", id)))
        .await
        .map(Json)
}

/// A run's file as it was uploaded, byte for byte (hashed again on the
/// way out: a file that no longer matches its hash is a server error,
/// never sent).
#[utoipa::path(get, path = "/api/v1/runs/{id}/file", params(("id" = i64, Path)),
    responses(
        (status = 200, description = "the uploaded bytes; Content-Disposition names the file", content_type = "application/octet-stream", body = Vec<u8>),
        (status = 404, description = "no such run", body = ErrorBody),
        (status = 500, description = "the stored file is damaged", body = ErrorBody)))]
pub async fn run_file(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Response> {
    let app2 = app.clone();
    let (name, bytes) = blocking(move || {
        let r = app2.catalog.run(id)?.ok_or_else(|| not_found("run", id))?;
        let bytes = app2
            .store
            .read(&r.run.sha256)
            .map_err(anyhow::Error::from)?;
        Ok((r.run.name, bytes))
    })
    .await?;
    // The name was checked at upload (printable, no path); quotes and
    // backslashes are all that could break the header's quoted string.
    let quoted = name.replace(['"', '\\'], "_");
    let disposition = HeaderValue::from_str(&format!("attachment; filename=\"{quoted}\""))
        .unwrap_or_else(|_| HeaderValue::from_static("attachment"));
    Ok((
        [
            (
                header::CONTENT_TYPE,
                HeaderValue::from_static("application/octet-stream"),
            ),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        bytes,
    )
        .into_response())
}

/// A run's metrics: exactly one entry of `fmscope metrics --json`
/// (`{"log", "axis", "report"}`), computed when it was uploaded.
#[utoipa::path(get, path = "/api/v1/runs/{id}/metrics", params(("id" = i64, Path)),
    responses((status = 200, description = "the answer", body = Object), (status = 404, description = "no such id", body = ErrorBody)))]
pub async fn run_metrics(
    State(app): State<Arc<App>>,
    UrlPath(id): UrlPath<i64>,
) -> ApiResult<Json<serde_json::Value>> {
    let cat = app.catalog.clone();
    blocking(move || cat.run_metrics(id)?.ok_or_else(|| not_found("run", id)))
        .await
        .map(Json)
}

pub(super) fn rrd_response(bytes: Vec<u8>) -> Response {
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
    responses((status = 200, description = "the answer", content_type = "application/octet-stream", body = Vec<u8>), (status = 404, description = "no such id", body = ErrorBody)))]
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
        fmscope_glue::save_scene(&tmp, &scene)?;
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

//! Jobs: queue, list, get, cancel, and a finished job's recording and viewer link.

use super::*;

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
    /// A diagnosis's thresholds (diagnose jobs only; absent: the
    /// defaults). A value out of range is refused by its field's name.
    #[serde(default)]
    pub options: Option<crate::catalog::JobOptions>,
}

/// `j`'s options checked as the diagnosis would take them: only a
/// diagnose job has any, and each must be in its range. The refusal
/// names the field (`options.min_reduction_pct`).
fn check_options(j: &NewJob) -> Result<(), String> {
    let Some(o) = &j.options else {
        return Ok(());
    };
    if j.kind != "diagnose" {
        return Err(format!(
            "job `options`: only a diagnose job takes options, not a {} job",
            j.kind
        ));
    }
    fmscope_glue::diagnose_options(&o.thresholds())
        .map(|_| ())
        .map_err(|e| {
            // The shared check names the CLI's flag (`--min-reduction-pct
            // 150: ...`); the request's field is its snake_case twin.
            let text = e.to_string();
            match text.find("--") {
                Some(i) => {
                    let rest = &text[i + 2..];
                    let end = rest.find(' ').unwrap_or(rest.len());
                    format!(
                        "job `options.{}`{}",
                        rest[..end].replace('-', "_"),
                        &rest[end..]
                    )
                }
                None => format!("job `options`: {text}"),
            }
        })
}

/// Queue a fit, validation or diagnosis; poll `GET /api/v1/jobs/{id}`.
#[utoipa::path(post, path = "/api/v1/jobs", request_body = NewJob,
    responses((status = 202, description = "queued", body = Job), (status = 400, description = "bad request: the reason names the field", body = ErrorBody), (status = 401, description = "no token, or an unknown one", body = ErrorBody), (status = 404, description = "no such id", body = ErrorBody)),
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
            format!("job: {e} (expected {{\"kind\": \"fit\" | \"validate\" | \"diagnose\", \"model\": ID, \"runs\": [IDs], \"options\": {{...}} (diagnose only)}})"),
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
    check_options(&j).map_err(|e| bad(StatusCode::BAD_REQUEST, e))?;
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
        let id = app2
            .catalog
            .insert_job(&j.kind, j.model, &j.runs, j.options.as_ref())?;
        Ok(app2.catalog.job(id)?.expect("just queued"))
    })
    .await?;
    app.bell.ring();
    Ok((StatusCode::ACCEPTED, Json(job)))
}

#[derive(Serialize, ToSchema)]
pub struct JobList {
    pub jobs: Vec<Job>,
    /// The `offset` of the next page when `limit` was given and the page
    /// is full; `null` on the last page.
    pub next_offset: Option<i64>,
}

/// The job statuses, for the filter.
pub const STATUSES: [&str; 5] = ["queued", "running", "done", "failed", "cancelled"];

/// Filters of the job list.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobFilter {
    /// `queued`, `running`, `done`, `failed` or `cancelled`.
    pub status: Option<String>,
    /// `fit`, `validate` or `diagnose`.
    pub kind: Option<String>,
    /// At most this many jobs (1 to 10000; default all), oldest first.
    #[param(minimum = 1, maximum = 10000)]
    pub limit: Option<i64>,
    /// Jobs skipped before the first one returned (default 0).
    #[param(minimum = 0)]
    pub offset: Option<i64>,
}

/// The jobs, oldest first, filtered by status and kind, a page at a time.
#[utoipa::path(get, path = "/api/v1/jobs", params(JobFilter),
    responses(
        (status = 200, description = "the jobs, oldest first", body = JobList),
        (status = 400, description = "bad request: the reason names the field", body = ErrorBody)))]
pub async fn list_jobs(
    State(app): State<Arc<App>>,
    Query(f): Query<JobFilter>,
) -> ApiResult<Json<JobList>> {
    let (limit, offset) = super::runs::page(f.limit, f.offset)?;
    for (name, value, allowed) in [
        ("status", &f.status, &STATUSES[..]),
        ("kind", &f.kind, &crate::jobs::KINDS[..]),
    ] {
        if let Some(v) = value
            && !allowed.contains(&v.as_str())
        {
            return Err(bad(
                StatusCode::BAD_REQUEST,
                format!("{name}={v}: expected one of {}", allowed.join(", ")),
            ));
        }
    }
    let cat = app.catalog.clone();
    let all = blocking(move || Ok(cat.jobs()?)).await?;
    let jobs: Vec<Job> = all
        .into_iter()
        .filter(|j| f.status.as_ref().is_none_or(|s| &j.status == s))
        .filter(|j| f.kind.as_ref().is_none_or(|k| &j.kind == k))
        .skip(offset as usize)
        .take(limit.map_or(usize::MAX, |l| l as usize))
        .collect();
    let next_offset = super::runs::next_offset(limit, offset, jobs.len());
    Ok(Json(JobList { jobs, next_offset }))
}

/// A job: status, progress, and when done its report.
#[utoipa::path(get, path = "/api/v1/jobs/{id}", params(("id" = i64, Path)),
    responses((status = 200, description = "the answer", body = Job), (status = 404, description = "no such id", body = ErrorBody)))]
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
    responses((status = 200, description = "the answer", content_type = "application/octet-stream", body = Vec<u8>), (status = 404, description = "no such id", body = ErrorBody), (status = 409, description = "not in a state that allows it", body = ErrorBody)))]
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

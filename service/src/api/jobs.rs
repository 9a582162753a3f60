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
#[utoipa::path(get, path = "/api/v1/jobs", responses((status = 200, description = "the answer", body = JobList)))]
pub async fn list_jobs(State(app): State<Arc<App>>) -> ApiResult<Json<JobList>> {
    let cat = app.catalog.clone();
    let jobs = blocking(move || Ok(cat.jobs()?)).await?;
    Ok(Json(JobList { jobs }))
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

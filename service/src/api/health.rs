//! Probes for a load balancer or a supervisor: `/healthz` (the process
//! answers) and `/readyz` (its catalog answers too, so requests can be
//! served). Neither needs a token or counts against the rate limit.

use super::*;

/// The process answers.
#[utoipa::path(get, path = "/healthz",
    responses((status = 200, description = "the process answers", content_type = "text/plain", body = String)))]
pub async fn healthz() -> &'static str {
    "ok\n"
}

/// The process and its catalog answer: ready for requests.
#[utoipa::path(get, path = "/readyz",
    responses(
        (status = 200, description = "ready", content_type = "text/plain", body = String),
        (status = 503, description = "the catalog does not answer", body = ErrorBody)))]
pub async fn readyz(State(app): State<Arc<App>>) -> Response {
    let cat = app.catalog.clone();
    match tokio::task::spawn_blocking(move || cat.counts()).await {
        Ok(Ok(_)) => "ready\n".into_response(),
        Ok(Err(e)) => {
            eprintln!("readyz: the catalog does not answer: {e:#}");
            bad(
                StatusCode::SERVICE_UNAVAILABLE,
                "not ready: the catalog does not answer",
            )
            .into_response()
        }
        Err(e) => bad(StatusCode::SERVICE_UNAVAILABLE, format!("not ready: {e}")).into_response(),
    }
}

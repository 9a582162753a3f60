//! The HTTP interface: `/api/v1/...` (JSON), `/openapi.json`, and the web
//! page at `/` ([`crate::page`]). This module holds what every route
//! shares (errors, tokens, the guard, the rate limit, names) and the
//! OpenAPI document; the routes are by resource: [`runs`], [`models`],
//! [`jobs`], [`trend`].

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

mod health;
mod jobs;
mod models;
mod runs;
mod trend;

use crate::catalog::{Job, ModelInfo, NewRun, Run, RunDetail, RunFilter, Scope};
pub use health::*;
pub use jobs::*;
pub use models::*;
pub use runs::*;
pub use trend::*;

/// An error answer: a status and `{"error": message, "request_id": id}`.
#[derive(Debug)]
pub struct ApiError(pub StatusCode, pub String);

/// The body of every error answer.
#[derive(Serialize, ToSchema)]
pub struct ErrorBody {
    /// What was wrong, naming the file, field or signal; for a server
    /// error (5xx), only that there was one: the details (paths, the
    /// catalog's address) go to the server's log under `request_id`.
    pub error: String,
    /// This answer's id, also in its `X-Request-Id` header and, for a
    /// server error, in the server's log beside the details.
    pub request_id: String,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let id = crate::store::random_hex(8);
        let error = if self.0.is_server_error() {
            eprintln!("fmscope serve: request {id}: {} {}", self.0, self.1);
            format!(
                "internal error ({}): the server's log has the details under request {id}",
                self.0
            )
        } else {
            self.1
        };
        let mut r = (
            self.0,
            Json(ErrorBody {
                error,
                request_id: id.clone(),
            }),
        )
            .into_response();
        if let Ok(v) = HeaderValue::from_str(&id) {
            r.headers_mut().insert("x-request-id", v);
        }
        r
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
    // A load balancer's probes: no token, no rate limit (they tell
    // nothing but that the process and its catalog answer).
    if matches!(req.uri().path(), "/healthz" | "/readyz") {
        return next.run(req).await;
    }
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
    // A HEAD is a GET without its body: it reads as much (it tells whether
    // a run, a model or a job is there), so it needs the same token.
    let reads = matches!(
        *req.method(),
        axum::http::Method::GET | axum::http::Method::HEAD
    );
    if app.config.private && reads {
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
/// twice that. A bucket that has filled up again is the same as none, so
/// such buckets are dropped whenever the map has grown past
/// [`Limiter::PRUNE_AT`] addresses: the map holds the addresses seen in
/// the last two seconds, not every address ever seen.
pub struct Limiter {
    rate: f64,
    buckets: std::sync::Mutex<std::collections::HashMap<IpAddr, (f64, std::time::Instant)>>,
}

impl Limiter {
    /// Addresses held before the full buckets are dropped.
    pub const PRUNE_AT: usize = 1024;

    /// `rate` must be positive and finite (the CLI refuses anything else).
    pub fn new(rate: f64) -> Limiter {
        Limiter {
            rate,
            buckets: Default::default(),
        }
    }

    /// Addresses with a bucket now.
    pub fn len(&self) -> usize {
        self.buckets.lock().expect("limiter").len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn allow(&self, ip: IpAddr) -> bool {
        let cap = 2.0 * self.rate;
        let now = std::time::Instant::now();
        let mut b = self.buckets.lock().expect("limiter");
        if b.len() >= Self::PRUNE_AT && !b.contains_key(&ip) {
            let rate = self.rate;
            b.retain(|_, (tokens, t)| *tokens + now.duration_since(*t).as_secs_f64() * rate < cap);
        }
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
    paths(upload, list_runs, get_run, run_file, run_metrics, run_rrd, run_view,
          upload_model, list_models, get_model, get_model_toml,
          create_job, list_jobs, get_job, cancel_job, job_rrd, job_view, get_trend, healthz, readyz),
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

    /// Past `PRUNE_AT` addresses, the buckets that have filled up again
    /// are dropped, so the map does not keep every address ever seen; a
    /// bucket not yet full again (an address still limited) is kept.
    #[test]
    fn inv_rate_limiter_forgets_only_the_addresses_whose_bucket_is_full() {
        let addr = |i: u32| IpAddr::from(i.to_be_bytes());
        let newcomer: IpAddr = "192.0.2.1".parse().unwrap();
        // At 1000 a second, a bucket one request down refills in 1 ms.
        let fast = Limiter::new(1000.0);
        for i in 0..Limiter::PRUNE_AT as u32 {
            assert!(fast.allow(addr(i)));
        }
        assert_eq!(fast.len(), Limiter::PRUNE_AT);
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert!(fast.allow(newcomer));
        assert_eq!(fast.len(), 1, "only the newcomer's bucket is left");
        // At 10 a second nothing refills in 20 ms: nothing is dropped, and
        // the drained address stays refused.
        let slow = Limiter::new(10.0);
        let busy = addr(u32::MAX);
        while slow.allow(busy) {}
        for i in 0..Limiter::PRUNE_AT as u32 - 1 {
            assert!(slow.allow(addr(i)));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert!(slow.allow(newcomer));
        assert_eq!(slow.len(), Limiter::PRUNE_AT + 1);
        assert!(!slow.allow(busy));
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

//! The stiction trend of a table and axis over HTTP (`crate::trend`
//! computes it).

use super::*;
use serde_json::Value;

/// Query of the trend.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrendQuery {
    pub table: Option<String>,
    pub axis: Option<String>,
    /// Alert and forecast threshold [fraction of the spool span] (default 0.02).
    pub threshold: Option<f64>,
}

/// The valve-stiction trend of a table and axis: every run's estimate, the
/// Theil–Sen fit, change points, the alert and the forecast (the shape of
/// `analysis::trend::Trend`).
#[utoipa::path(get, path = "/api/v1/trend", params(TrendQuery),
    responses((status = 200, description = "the answer", body = Object), (status = 400, description = "bad request: the reason names the field", body = ErrorBody)))]
pub async fn get_trend(
    State(app): State<Arc<App>>,
    Query(q): Query<TrendQuery>,
) -> Result<Json<Value>, ApiError> {
    let (Some(table), Some(axis)) = (q.table, q.axis) else {
        return Err(ApiError(
            StatusCode::BAD_REQUEST,
            "trend: give both table= and axis=".into(),
        ));
    };
    let threshold = q.threshold;
    let t =
        tokio::task::spawn_blocking(move || crate::trend::compute(&app, &table, &axis, threshold))
            .await
            .map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
            .map_err(|e| ApiError(StatusCode::BAD_REQUEST, format!("trend: {e:#}")))?;
    Ok(Json(serde_json::to_value(&t).map_err(anyhow::Error::from)?))
}

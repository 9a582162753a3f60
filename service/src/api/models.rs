//! Models: upload a version under a name, list, get, its TOML.

use super::*;

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ModelQuery {
    /// The model's name: each upload under a name is its next version.
    pub name: String,
}

/// Upload a model (TOML as the body); it must parse and check as a model.
#[utoipa::path(post, path = "/api/v1/models", params(ModelQuery),
    request_body(content = String, content_type = "application/toml"),
    responses((status = 201, description = "stored", body = ModelInfo), (status = 422, description = "the content was read and refused: the reason names what is wrong", body = ErrorBody), (status = 401, description = "no token, or an unknown one", body = ErrorBody)),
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
#[utoipa::path(get, path = "/api/v1/models", responses((status = 200, description = "the answer", body = ModelList)))]
pub async fn list_models(State(app): State<Arc<App>>) -> ApiResult<Json<ModelList>> {
    let cat = app.catalog.clone();
    let models = blocking(move || Ok(cat.models()?)).await?;
    Ok(Json(ModelList { models }))
}

/// One model version: its record.
#[utoipa::path(get, path = "/api/v1/models/{id}", params(("id" = i64, Path)),
    responses((status = 200, description = "the answer", body = ModelInfo), (status = 404, description = "no such id", body = ErrorBody)))]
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
    responses((status = 200, description = "the answer", content_type = "application/toml", body = String), (status = 404, description = "no such id", body = ErrorBody)))]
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

//! `/v1/policies`: list, fetch (with the document), upload.
//!
//! Policy names contain `/` (`paper-6x6/defender/minimax-q`), so one wildcard route
//! `/v1/policies/{*name}` takes them both URL-encoded in one segment (`%2F`, decoded by
//! the extractor) and as a plain tail.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;

use super::detached;
use super::dto::{PolicyList, PolicyReply, UploadPolicyRequest};
use super::error::ApiError;
use super::extract::{Json, Operator, Path};
use crate::app::views::PolicyView;
use crate::app::{App, AppError};

/// Every policy the server can seat.
#[utoipa::path(
    get, path = "/v1/policies", tag = "policies", operation_id = "list_policies",
    responses((status = 200, description = "Policies", body = PolicyList))
)]
pub async fn list(State(app): State<App>) -> axum::Json<PolicyList> {
    axum::Json(PolicyList {
        policies: app.list_policies(),
    })
}

/// A policy by id or name, with its full document.
#[utoipa::path(
    get, path = "/v1/policies/{*name}", tag = "policies", operation_id = "get_policy",
    params(("name" = String, Path, description = "Policy id or name; the `/` of a name may be sent as is or as `%2F`")),
    responses(
        (status = 200, description = "The policy and its document", body = PolicyReply),
    )
)]
pub async fn get(
    State(app): State<App>,
    Path(name): Path<String>,
) -> Result<axum::Json<PolicyReply>, ApiError> {
    let (policy, body) = app.policy_document(&name).await?;
    let document = serde_json::from_str(&body)
        .map_err(|e| AppError::internal(format!("stored policy {} is not JSON: {e}", policy.id)))?;
    Ok(axum::Json(PolicyReply { policy, document }))
}

/// The JSON Schema (draft 2020-12) of a policy document, `territory-policy/v1`: what
/// `POST /v1/policies` takes as `document` and `GET /v1/policies/{name}` returns.
#[utoipa::path(
    get, path = "/v1/schemas/policy.json", tag = "policies", operation_id = "get_policy_schema",
    responses((status = 200, description = "The JSON Schema", content_type = "application/schema+json", body = Object))
)]
pub async fn schema() -> impl IntoResponse {
    static SCHEMA: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    let text = SCHEMA.get_or_init(|| super::contract::standalone("PolicyDocument").to_string());
    (
        [(axum::http::header::CONTENT_TYPE, "application/schema+json")],
        text.as_str(),
    )
}

/// Uploads a policy document under a new name.
#[utoipa::path(
    post, path = "/v1/policies", tag = "policies", operation_id = "upload_policy",
    request_body = UploadPolicyRequest,
    security((), ("admin_token" = [])),
    responses(
        (status = 201, description = "Stored", body = PolicyView),
    )
)]
pub async fn upload(
    State(app): State<App>,
    Operator(admin): Operator,
    body: Json<UploadPolicyRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let (name, document): (String, String) = body.convert()?;
    let view = detached(async move { app.upload_policy(&name, &document, admin.as_deref()).await })
        .await?;
    Ok((StatusCode::CREATED, axum::Json(view)))
}

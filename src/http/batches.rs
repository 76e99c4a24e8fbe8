//! `/v1/batches`: many matches a request, for learners (see [`crate::app::CreateBatch`]).

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;

use super::detached;
use super::dto::{CreateBatchRequest, ResetBatchRequest, StepBatchRequest};
use super::error::ApiError;
use super::extract::{ClientCaller, Json, Path, SeatToken};
use crate::app::views::{BatchObservations, BatchView, CreatedBatch};
use crate::app::{App, CreateBatch};

/// Opens a batch: `num_matches` ordinary matches in which the agent plays `role` against
/// server policies, stepped together. The reply holds the batch's token (returned only
/// here; it is also each match's seat token) and every match's first observation.
#[utoipa::path(
    post, path = "/v1/batches", tag = "batches", operation_id = "create_batch",
    request_body = CreateBatchRequest,
    responses(
        (status = 201, description = "The batch is open", body = CreatedBatch),
    )
)]
pub async fn create(
    State(app): State<App>,
    ClientCaller(caller): ClientCaller,
    body: Json<CreateBatchRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let req: CreateBatch = body.convert()?;
    let created = detached(async move { app.create_batch(req, &caller).await }).await?;
    Ok((StatusCode::CREATED, axum::Json(created)))
}

/// Plays one action index per match. The step after a match's episode ended starts its
/// next episode and ignores its action (entry `reset`, Gymnasium's `NEXT_STEP` autoreset).
/// The wrong number of actions or an index out of range refuses the request: nothing
/// moves. A match no longer open answers `over` in its column, with its reason in
/// `errors`.
#[utoipa::path(
    post, path = "/v1/batches/{id}/step", tag = "batches", operation_id = "step_batch",
    params(("id" = String, Path, description = "Batch id")),
    request_body = StepBatchRequest,
    security(("seat_token" = [])),
    responses(
        (status = 200, description = "Every match's column after the step", body = BatchObservations),
    )
)]
pub async fn step(
    State(app): State<App>,
    Path(id): Path<String>,
    SeatToken(token): SeatToken,
    body: Json<StepBatchRequest>,
) -> Result<axum::Json<BatchObservations>, ApiError> {
    let actions: Vec<u32> = body.convert()?;
    let observations =
        detached(async move { app.step_batch(&id, token.as_deref(), &actions).await }).await?;
    Ok(axum::Json(observations))
}

/// Starts a new episode in every open match (one being played is recorded as abandoned);
/// with `seed`, match i first draws anew from `seed + i`.
#[utoipa::path(
    post, path = "/v1/batches/{id}/reset", tag = "batches", operation_id = "reset_batch",
    params(("id" = String, Path, description = "Batch id")),
    request_body = ResetBatchRequest,
    security(("seat_token" = [])),
    responses(
        (status = 200, description = "Every match's first observation", body = BatchObservations),
    )
)]
pub async fn reset(
    State(app): State<App>,
    Path(id): Path<String>,
    SeatToken(token): SeatToken,
    body: Json<ResetBatchRequest>,
) -> Result<axum::Json<BatchObservations>, ApiError> {
    let seed: Option<u64> = body.convert()?;
    let observations =
        detached(async move { app.reset_batch(&id, token.as_deref(), seed).await }).await?;
    Ok(axum::Json(observations))
}

/// An open batch.
#[utoipa::path(
    get, path = "/v1/batches/{id}", tag = "batches", operation_id = "get_batch",
    params(("id" = String, Path, description = "Batch id")),
    responses(
        (status = 200, description = "The batch", body = BatchView),
    )
)]
pub async fn get(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<axum::Json<BatchView>, ApiError> {
    Ok(axum::Json(app.get_batch(&id).await?))
}

/// Closes every open match of a batch (the batch's token is needed) and forgets the
/// batch; its matches stay in `/v1/matches`.
#[utoipa::path(
    delete, path = "/v1/batches/{id}", tag = "batches", operation_id = "close_batch",
    params(("id" = String, Path, description = "Batch id")),
    security(("seat_token" = [])),
    responses(
        (status = 200, description = "The closed batch", body = BatchView),
    )
)]
pub async fn close(
    State(app): State<App>,
    Path(id): Path<String>,
    SeatToken(token): SeatToken,
) -> Result<axum::Json<BatchView>, ApiError> {
    let view = detached(async move { app.close_batch(&id, token.as_deref()).await }).await?;
    Ok(axum::Json(view))
}

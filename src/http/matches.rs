//! `/v1/matches`: open a match, step a seat, reset, look, replay, close.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;

use super::detached;
use super::dto::{CreateMatchRequest, ListMatchesQuery, MatchList, ResetReply, StepRequest};
use super::error::ApiError;
use super::extract::{ClientCaller, Json, Path, Query, SeatToken};
use crate::app::views::{CreatedMatch, MatchView, ReplayView, StepResult};
use crate::app::{App, CreateMatch};

/// Opens a match. Each remote seat gets a token, returned only here.
#[utoipa::path(
    post, path = "/v1/matches", tag = "matches", operation_id = "create_match",
    request_body = CreateMatchRequest,
    responses(
        (status = 201, description = "The match is open", body = CreatedMatch),
    )
)]
pub async fn create(
    State(app): State<App>,
    ClientCaller(caller): ClientCaller,
    body: Json<CreateMatchRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let req: CreateMatch = body.convert()?;
    let created = detached(async move { app.create_match(req, &caller).await }).await?;
    Ok((StatusCode::CREATED, axum::Json(created)))
}

/// Plays the seat's action for the current move. With a remote opponent the reply comes
/// when both actions are in, or at the deadline (the missing seat plays its default
/// action and is listed in `timeouts`; three in a row forfeit the match).
#[utoipa::path(
    post, path = "/v1/matches/{id}/step", tag = "matches", operation_id = "step",
    params(("id" = String, Path, description = "Match id")),
    request_body = StepRequest,
    security(("seat_token" = [])),
    responses(
        (status = 200, description = "The move is resolved", body = StepResult),
    )
)]
pub async fn step(
    State(app): State<App>,
    Path(id): Path<String>,
    SeatToken(token): SeatToken,
    body: Json<StepRequest>,
) -> Result<axum::Json<StepResult>, ApiError> {
    // Not detached: a move that a dropped request resolves is still committed and
    // published by the use case itself (see `App::step`).
    let (action, expected_step) = body.convert()?;
    let result = app
        .step(&id, token.as_deref(), action, expected_step)
        .await?;
    Ok(axum::Json(result))
}

/// Starts the next episode (an unfinished one is recorded as abandoned).
#[utoipa::path(
    post, path = "/v1/matches/{id}/reset", tag = "matches", operation_id = "reset",
    params(("id" = String, Path, description = "Match id")),
    security(("seat_token" = [])),
    responses(
        (status = 200, description = "The new episode's first observation", body = ResetReply),
    )
)]
pub async fn reset(
    State(app): State<App>,
    Path(id): Path<String>,
    SeatToken(token): SeatToken,
) -> Result<axum::Json<ResetReply>, ApiError> {
    let observation = detached(async move { app.reset(&id, token.as_deref()).await }).await?;
    Ok(axum::Json(ResetReply { observation }))
}

/// Recent matches, open ones first.
#[utoipa::path(
    get, path = "/v1/matches", tag = "matches", operation_id = "list_matches",
    params(ListMatchesQuery),
    responses(
        (status = 200, description = "Matches", body = MatchList),
    )
)]
pub async fn list(
    State(app): State<App>,
    Query(q): Query<ListMatchesQuery>,
) -> Result<axum::Json<MatchList>, ApiError> {
    let matches = app.list_matches(q.limit).await?;
    Ok(axum::Json(MatchList { matches }))
}

/// A match, open or over.
#[utoipa::path(
    get, path = "/v1/matches/{id}", tag = "matches", operation_id = "get_match",
    params(("id" = String, Path, description = "Match id")),
    responses(
        (status = 200, description = "The match", body = MatchView),
    )
)]
pub async fn get(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<axum::Json<MatchView>, ApiError> {
    Ok(axum::Json(app.get_match(&id).await?))
}

/// Every episode of a match with its joint moves.
#[utoipa::path(
    get, path = "/v1/matches/{id}/replay", tag = "matches", operation_id = "get_replay",
    params(("id" = String, Path, description = "Match id")),
    responses(
        (status = 200, description = "The replay", body = ReplayView),
    )
)]
pub async fn replay(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<axum::Json<ReplayView>, ApiError> {
    Ok(axum::Json(app.replay(&id).await?))
}

/// Closes a match (a seat's token is needed).
#[utoipa::path(
    delete, path = "/v1/matches/{id}", tag = "matches", operation_id = "close_match",
    params(("id" = String, Path, description = "Match id")),
    security(("seat_token" = [])),
    responses(
        (status = 200, description = "The closed match", body = MatchView),
    )
)]
pub async fn close(
    State(app): State<App>,
    Path(id): Path<String>,
    SeatToken(token): SeatToken,
) -> Result<axum::Json<MatchView>, ApiError> {
    let view = detached(async move { app.close_match(&id, token.as_deref()).await }).await?;
    Ok(axum::Json(view))
}

/// Follows a match: one `match` event (data: the match, `trail`, the positions of the
/// current episode from its start, and `last_move`) now and after every move; the last
/// one when the match is no longer open, then the stream ends.
#[utoipa::path(
    get, path = "/v1/matches/{id}/events", tag = "matches", operation_id = "follow_match",
    params(("id" = String, Path, description = "Match id")),
    responses(
        (status = 200, description = "`text/event-stream` of `match` events whose data is a MatchView with `trail` and `last_move`",
         content_type = "text/event-stream", body = MatchView),
    )
)]
pub async fn events(
    State(app): State<App>,
    Path(id): Path<String>,
    ClientCaller(caller): ClientCaller,
) -> Result<impl IntoResponse, ApiError> {
    let follower = app.follow_match(&id).await?;
    let permit = app.hold_stream(&caller, None)?;
    Ok(super::sse::feed(follower, permit))
}

//! `/v1/tournaments`: create, list, look (with standings), follow as Server-Sent Events,
//! cancel, and the remote entrant's long-poll for its next match.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;

use super::detached;
use super::dto::{CreateTournamentRequest, ListTournamentsQuery, NextMatchQuery, TournamentList};
use super::error::ApiError;
use super::extract::{AdminToken, ClientCaller, Json, Operator, Path, Query, SeatToken};
use crate::app::views::{CreatedTournament, NextMatch, TournamentView};
use crate::app::{App, TournamentRequest};

/// Creates a tournament and starts it: learner entrants train first, then every entrant
/// meets every other one in both roles. Remote entrants get a token, returned only here.
#[utoipa::path(
    post, path = "/v1/tournaments", tag = "tournaments", operation_id = "create_tournament",
    request_body = CreateTournamentRequest,
    security((), ("admin_token" = [])),
    responses(
        (status = 201, description = "Created; it runs in the background", body = CreatedTournament),
    )
)]
pub async fn create(
    State(app): State<App>,
    Operator(admin): Operator,
    ClientCaller(caller): ClientCaller,
    body: Json<CreateTournamentRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let req: TournamentRequest = body.convert()?;
    let created =
        detached(async move { app.create_tournament(req, admin.as_deref(), &caller).await })
            .await?;
    Ok((StatusCode::CREATED, axum::Json(created)))
}

/// Recent tournaments, newest first, with their standings.
#[utoipa::path(
    get, path = "/v1/tournaments", tag = "tournaments", operation_id = "list_tournaments",
    params(ListTournamentsQuery),
    responses(
        (status = 200, description = "Tournaments", body = TournamentList),
    )
)]
pub async fn list(
    State(app): State<App>,
    Query(q): Query<ListTournamentsQuery>,
) -> Result<axum::Json<TournamentList>, ApiError> {
    Ok(axum::Json(TournamentList {
        tournaments: app.list_tournaments(q.limit).await?,
    }))
}

/// A tournament: status, progress, standings per role (mean distance with its 95%
/// interval, outcome rates, timeouts, forfeits, rating, exploitability) and the pairwise
/// matrix.
#[utoipa::path(
    get, path = "/v1/tournaments/{id}", tag = "tournaments", operation_id = "get_tournament",
    params(("id" = String, Path, description = "Tournament id")),
    responses(
        (status = 200, description = "The tournament", body = TournamentView),
    )
)]
pub async fn get(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<axum::Json<TournamentView>, ApiError> {
    Ok(axum::Json(app.get_tournament(&id).await?))
}

/// Cancels a running tournament for its owner (the `owner_token` its creation returned, as
/// `Authorization: Bearer`) or the operator (`x-admin-token`). Answers at once with the
/// tournament as it is then: `cancelling` until its work (training learner entrants, open
/// matches) has stopped, within a second; then `cancelled`. Open matches are closed,
/// stored pairings stay.
#[utoipa::path(
    post, path = "/v1/tournaments/{id}/cancel", tag = "tournaments", operation_id = "cancel_tournament",
    params(("id" = String, Path, description = "Tournament id")),
    security(("seat_token" = []), ("admin_token" = [])),
    responses(
        (status = 200, description = "The tournament, cancelling (or already over)", body = TournamentView),
    )
)]
pub async fn cancel(
    State(app): State<App>,
    AdminToken(admin): AdminToken,
    SeatToken(owner): SeatToken,
    Path(id): Path<String>,
) -> Result<axum::Json<TournamentView>, ApiError> {
    let view = detached(async move {
        app.cancel_tournament(&id, admin.as_deref(), owner.as_deref())
            .await
    })
    .await?;
    Ok(axum::Json(view))
}

/// Follows a tournament: a `tournament` event (data: the tournament) now, after every
/// finished pairing and at the end; `match_started` and `match_finished` events (data: the
/// pairing, its entrants, its match and, when finished, its result) as they happen. The
/// stream ends after the tournament's final state.
#[utoipa::path(
    get, path = "/v1/tournaments/{id}/events", tag = "tournaments", operation_id = "follow_tournament",
    params(("id" = String, Path, description = "Tournament id")),
    responses(
        (status = 200, description = "`text/event-stream` of `tournament`, `match_started` and `match_finished` events",
         content_type = "text/event-stream", body = TournamentView),
    )
)]
pub async fn events(
    State(app): State<App>,
    Path(id): Path<String>,
    ClientCaller(caller): ClientCaller,
) -> Result<impl IntoResponse, ApiError> {
    let follower = app.follow_tournament(&id).await?;
    let permit = app.hold_stream(&caller, None)?;
    Ok(super::sse::feed(follower, permit))
}

/// A remote entrant's next match (the entrant's token as `authorization: Bearer`): the
/// match waiting now, or the first assigned within `wait_ms`; `match` is null when none
/// came or the tournament is over (`status`). Play it with the match endpoints (its own
/// seat token is in the reply); the server starts every episode itself, so after an
/// episode ends a reset just returns the next episode's first observation.
#[utoipa::path(
    get, path = "/v1/tournaments/{id}/next", tag = "tournaments", operation_id = "next_tournament_match",
    params(("id" = String, Path, description = "Tournament id"), NextMatchQuery),
    security(("seat_token" = [])),
    responses(
        (status = 200, description = "The next match, or none yet", body = NextMatch),
    )
)]
pub async fn next(
    State(app): State<App>,
    Path(id): Path<String>,
    SeatToken(token): SeatToken,
    ClientCaller(caller): ClientCaller,
    Query(q): Query<NextMatchQuery>,
) -> Result<axum::Json<NextMatch>, ApiError> {
    Ok(axum::Json(
        app.next_match(
            &id,
            token.as_deref(),
            q.wait_ms,
            q.after.as_deref(),
            &caller,
        )
        .await?,
    ))
}

//! `/v1/trainings`: start a job, list, look, cancel, and follow one as Server-Sent Events.

use std::convert::Infallible;

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::response::sse::{Event, KeepAlive, Sse};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

use super::detached;
use super::dto::{StartTrainingRequest, TrainingList};
use super::error::ApiError;
use super::extract::{AdminToken, ClientCaller, Json, Operator, Path, SeatToken};
use crate::app::views::{CreatedTraining, TrainingView};
use crate::app::{App, TrainingRequest};

/// Queues a training job (a defender and an invader learning against each other). The
/// reply carries the job's `owner_token`, returned only here: it cancels the job.
#[utoipa::path(
    post, path = "/v1/trainings", tag = "trainings", operation_id = "start_training",
    request_body = StartTrainingRequest,
    security((), ("admin_token" = [])),
    responses(
        (status = 202, description = "Queued", body = CreatedTraining),
    )
)]
pub async fn start(
    State(app): State<App>,
    Operator(admin): Operator,
    ClientCaller(caller): ClientCaller,
    body: Json<StartTrainingRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let req: TrainingRequest = body.convert()?;
    let view =
        detached(async move { app.start_training(req, admin.as_deref(), &caller).await }).await?;
    Ok((StatusCode::ACCEPTED, axum::Json(view)))
}

/// Every training job, oldest first.
#[utoipa::path(
    get, path = "/v1/trainings", tag = "trainings", operation_id = "list_trainings",
    responses((status = 200, description = "Jobs", body = TrainingList))
)]
pub async fn list(State(app): State<App>) -> Result<axum::Json<TrainingList>, ApiError> {
    Ok(axum::Json(TrainingList {
        trainings: app.list_trainings().await?,
    }))
}

/// A training job.
#[utoipa::path(
    get, path = "/v1/trainings/{id}", tag = "trainings", operation_id = "get_training",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job", body = TrainingView),
    )
)]
pub async fn get(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<axum::Json<TrainingView>, ApiError> {
    Ok(axum::Json(app.get_training(&id).await?))
}

/// Cancels a queued or running job for its owner (the `owner_token` its creation returned,
/// as `Authorization: Bearer`) or the operator (`x-admin-token`). Answers at once: a running
/// job is `cancelling` until its worker stops (within a second; it stores no policy), then
/// `cancelled`; a queued one is `cancelled`; one already over is returned as it is.
#[utoipa::path(
    post, path = "/v1/trainings/{id}/cancel", tag = "trainings", operation_id = "cancel_training",
    params(("id" = String, Path, description = "Job id")),
    security(("seat_token" = []), ("admin_token" = [])),
    responses(
        (status = 200, description = "The job, cancelling, cancelled, or already over", body = TrainingView),
    )
)]
pub async fn cancel(
    State(app): State<App>,
    AdminToken(admin): AdminToken,
    SeatToken(owner): SeatToken,
    Path(id): Path<String>,
) -> Result<axum::Json<TrainingView>, ApiError> {
    let view = detached(async move {
        app.cancel_training(&id, admin.as_deref(), owner.as_deref())
            .await
    })
    .await?;
    Ok(axum::Json(view))
}

/// Follows a job: one `progress` event (data: the job as JSON) per update, the last one
/// with the final state (`finished`, `failed` or `interrupted`); then the stream ends.
#[utoipa::path(
    get, path = "/v1/trainings/{id}/events", tag = "trainings", operation_id = "follow_training",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "`text/event-stream` of `progress` events whose data is a TrainingView",
         content_type = "text/event-stream", body = TrainingView),
    )
)]
pub async fn events(
    State(app): State<App>,
    Path(id): Path<String>,
    ClientCaller(caller): ClientCaller,
) -> Result<impl IntoResponse, ApiError> {
    let mut jobs = app.watch_training(&id).await?;
    let permit = app.hold_stream(&caller, None)?;
    // A task feeds the stream, so that a client that goes away is noticed (the send
    // fails or the channel closes) and the task ends instead of watching forever.
    let (tx, rx) = mpsc::channel::<Result<Event, Infallible>>(16);
    tokio::spawn(async move {
        let _permit = permit;
        loop {
            let view = jobs.borrow_and_update().clone();
            let last = view.status.is_final();
            let event = match Event::default().event("progress").json_data(&view) {
                Ok(e) => e,
                Err(e) => {
                    tracing::error!(training = %view.id, error = %e, "cannot encode a progress event");
                    return;
                }
            };
            let sent = tx.send(Ok(event)).await.is_ok();
            if last || !sent {
                return;
            }
            tokio::select! {
                changed = jobs.changed() => {
                    // The job's sender is gone without a final state: nothing more will come.
                    if changed.is_err() {
                        return;
                    }
                }
                _ = tx.closed() => return,
            }
        }
    });
    Ok(Sse::new(ReceiverStream::new(rx)).keep_alive(KeepAlive::default()))
}

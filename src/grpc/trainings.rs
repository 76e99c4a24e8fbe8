//! `territory.v1.Trainings`: training jobs, and `WatchTraining`, which follows one job's
//! progress until it finishes.

use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Request, Response, Status};

use crate::app::views::TrainingView;
use crate::app::{App, AppError, TrainingRequest};

use super::error::{admin_token, caller, operator, reply, seat_token, shutting_down, status};
use super::pb::{self, trainings_server::Trainings};
use super::{Stopping, detached};

/// Messages a watcher may fall behind by before the sender waits for it.
const WATCH_BUFFER: usize = 8;

/// The Trainings service over the use cases.
pub(crate) struct TrainingsService {
    /// The use cases.
    app: App,
    /// Ends open watches when the server shuts down.
    stopping: Stopping,
}

impl TrainingsService {
    pub(crate) fn new(app: App, stopping: Stopping) -> Self {
        TrainingsService { app, stopping }
    }
}

#[tonic::async_trait]
impl Trainings for TrainingsService {
    async fn start_training(
        &self,
        request: Request<pb::StartTrainingRequest>,
    ) -> Result<Response<pb::StartTrainingResponse>, Status> {
        let caller = caller(&self.app, &request);
        let result = async {
            let admin = operator(&self.app, request.metadata())?;
            let req = TrainingRequest::try_from(request.into_inner())?;
            let app = self.app.clone();
            let created =
                detached(async move { app.start_training(req, admin.as_deref(), &caller).await })
                    .await?;
            Ok::<_, AppError>(pb::StartTrainingResponse {
                training: Some(created.training.into()),
                owner_token: created.owner_token,
            })
        }
        .await;
        reply(result)
    }

    async fn cancel_training(
        &self,
        request: Request<pb::CancelTrainingRequest>,
    ) -> Result<Response<pb::CancelTrainingResponse>, Status> {
        let result = async {
            let admin = admin_token(request.metadata())?;
            let owner = seat_token(request.metadata())?;
            let id = request.into_inner().id;
            let app = self.app.clone();
            let view = detached(async move {
                app.cancel_training(&id, admin.as_deref(), owner.as_deref())
                    .await
            })
            .await?;
            Ok::<_, AppError>(pb::CancelTrainingResponse {
                training: Some(view.into()),
            })
        }
        .await;
        reply(result)
    }

    async fn get_training(
        &self,
        request: Request<pb::GetTrainingRequest>,
    ) -> Result<Response<pb::GetTrainingResponse>, Status> {
        let result = self
            .app
            .get_training(&request.into_inner().id)
            .await
            .map(|v| pb::GetTrainingResponse {
                training: Some(v.into()),
            });
        reply(result)
    }

    async fn list_trainings(
        &self,
        _request: Request<pb::ListTrainingsRequest>,
    ) -> Result<Response<pb::ListTrainingsResponse>, Status> {
        let result = self
            .app
            .list_trainings()
            .await
            .map(|v| pb::ListTrainingsResponse {
                trainings: v.into_iter().map(Into::into).collect(),
            });
        reply(result)
    }

    type WatchTrainingStream = ReceiverStream<Result<pb::WatchTrainingResponse, Status>>;

    async fn watch_training(
        &self,
        request: Request<pb::WatchTrainingRequest>,
    ) -> Result<Response<Self::WatchTrainingStream>, Status> {
        let caller = caller(&self.app, &request);
        let opened = async {
            let updates = self.app.watch_training(&request.into_inner().id).await?;
            Ok::<_, AppError>((updates, self.app.hold_stream(&caller, None)?))
        };
        let (updates, permit) = match opened.await {
            Ok(rx) => rx,
            Err(e) => return Err(status(&e)),
        };
        let (tx, rx) = mpsc::channel(WATCH_BUFFER);
        let stopping = self.stopping.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let code = follow(updates, tx, stopping).await;
            tracing::debug!(?code, "WatchTraining: the stream ended");
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }
}

/// Sends the job as it is, then every update, until it is over, the client goes away or
/// the server stops. Returns the code the call ended with.
async fn follow(
    mut updates: watch::Receiver<TrainingView>,
    tx: mpsc::Sender<Result<pb::WatchTrainingResponse, Status>>,
    mut stopping: Stopping,
) -> Code {
    loop {
        let view = updates.borrow_and_update().clone();
        let over = view.status.is_final();
        let message = pb::WatchTrainingResponse {
            training: Some(view.into()),
        };
        if tx.send(Ok(message)).await.is_err() {
            return Code::Cancelled;
        }
        if over {
            return Code::Ok;
        }
        tokio::select! {
            changed = updates.changed() => {
                if changed.is_err() {
                    let s = status(&AppError::internal(
                        "a training's progress channel closed before the job ended",
                    ));
                    let code = s.code();
                    let _ = tx.send(Err(s)).await;
                    return code;
                }
            }
            _ = tx.closed() => return Code::Cancelled,
            _ = stopping.wait() => {
                let _ = tx.send(Err(status(&shutting_down()))).await;
                return Code::Unavailable;
            }
        }
    }
}

//! `territory.v1.Matches`: the unary match calls; `Play` is in [`super::play`].

use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use crate::app::{App, AppError, CreateMatch};

use super::convert::{action, limit};
use super::error::{caller, reply, seat_token};
use super::pb::{self, matches_server::Matches};
use super::{Stopping, detached};

/// The Matches service over the use cases.
pub(crate) struct MatchesService {
    /// The use cases.
    app: App,
    /// Ends open Play streams when the server shuts down.
    stopping: Stopping,
}

impl MatchesService {
    pub(crate) fn new(app: App, stopping: Stopping) -> Self {
        MatchesService { app, stopping }
    }
}

#[tonic::async_trait]
impl Matches for MatchesService {
    async fn create_match(
        &self,
        request: Request<pb::CreateMatchRequest>,
    ) -> Result<Response<pb::CreateMatchResponse>, Status> {
        let caller = caller(&self.app, &request);
        let result = async {
            let req = CreateMatch::try_from(request.into_inner())?;
            let app = self.app.clone();
            let created = detached(async move { app.create_match(req, &caller).await }).await?;
            Ok::<_, AppError>(created.into())
        }
        .await;
        reply(result)
    }

    async fn get_match(
        &self,
        request: Request<pb::GetMatchRequest>,
    ) -> Result<Response<pb::GetMatchResponse>, Status> {
        let result =
            self.app
                .get_match(&request.into_inner().id)
                .await
                .map(|m| pb::GetMatchResponse {
                    r#match: Some(m.into()),
                });
        reply(result)
    }

    async fn list_matches(
        &self,
        request: Request<pb::ListMatchesRequest>,
    ) -> Result<Response<pb::ListMatchesResponse>, Status> {
        let result = async {
            let limit = limit(request.into_inner().limit);
            let matches = self.app.list_matches(limit).await?;
            Ok::<_, AppError>(pb::ListMatchesResponse {
                matches: matches.into_iter().map(Into::into).collect(),
            })
        }
        .await;
        reply(result)
    }

    async fn step(
        &self,
        request: Request<pb::StepRequest>,
    ) -> Result<Response<pb::StepResponse>, Status> {
        let result = async {
            let token = seat_token(request.metadata())?;
            let r = request.into_inner();
            let action = action(r.action)?;
            // Not detached: a move that a dropped call resolves is still committed and
            // published by the use case itself (see `App::step`).
            let result = self
                .app
                .step(&r.match_id, token.as_deref(), action, r.expected_step)
                .await?;
            Ok::<_, AppError>(pb::StepResponse {
                result: Some(result.into()),
            })
        }
        .await;
        reply(result)
    }

    async fn reset(
        &self,
        request: Request<pb::ResetRequest>,
    ) -> Result<Response<pb::ResetResponse>, Status> {
        let result = async {
            let token = seat_token(request.metadata())?;
            let id = request.into_inner().match_id;
            let app = self.app.clone();
            let observation =
                detached(async move { app.reset(&id, token.as_deref()).await }).await?;
            Ok::<_, AppError>(pb::ResetResponse {
                observation: Some(observation.into()),
            })
        }
        .await;
        reply(result)
    }

    async fn replay(
        &self,
        request: Request<pb::ReplayRequest>,
    ) -> Result<Response<pb::ReplayResponse>, Status> {
        let result = self
            .app
            .replay(&request.into_inner().id)
            .await
            .map(Into::into);
        reply(result)
    }

    async fn close_match(
        &self,
        request: Request<pb::CloseMatchRequest>,
    ) -> Result<Response<pb::CloseMatchResponse>, Status> {
        let result = async {
            let token = seat_token(request.metadata())?;
            let id = request.into_inner().id;
            let app = self.app.clone();
            let view =
                detached(async move { app.close_match(&id, token.as_deref()).await }).await?;
            Ok::<_, AppError>(pb::CloseMatchResponse {
                r#match: Some(view.into()),
            })
        }
        .await;
        reply(result)
    }

    type PlayStream = ReceiverStream<Result<pb::PlayResponse, Status>>;

    async fn play(
        &self,
        request: Request<Streaming<pb::PlayRequest>>,
    ) -> Result<Response<Self::PlayStream>, Status> {
        super::play::start(self.app.clone(), self.stopping.clone(), request).map(Response::new)
    }
}

//! `territory.v1.Games`: the presets and exact solutions.

use tonic::{Request, Response, Status};

use crate::app::{App, AppError, ErrorCode};

use super::convert::game;
use super::error::{caller, reply};
use super::pb::{self, games_server::Games};

/// The Games service over the use cases.
pub(crate) struct GamesService {
    /// The use cases.
    app: App,
}

impl GamesService {
    pub(crate) fn new(app: App) -> Self {
        GamesService { app }
    }
}

#[tonic::async_trait]
impl Games for GamesService {
    async fn list_presets(
        &self,
        _request: Request<pb::ListPresetsRequest>,
    ) -> Result<Response<pb::ListPresetsResponse>, Status> {
        let presets = self.app.presets().into_iter().map(Into::into).collect();
        reply(Ok(pb::ListPresetsResponse { presets }))
    }

    async fn get_preset(
        &self,
        request: Request<pb::GetPresetRequest>,
    ) -> Result<Response<pb::GetPresetResponse>, Status> {
        let name = request.into_inner().name;
        let result = self
            .app
            .presets()
            .into_iter()
            .find(|p| p.name == name)
            .map(|p| pb::GetPresetResponse {
                preset: Some(p.into()),
            })
            .ok_or_else(|| {
                // NOT_FOUND: the name is the resource asked for (REST answers 404 too).
                let message = crate::game::preset_or_err(&name)
                    .err()
                    .unwrap_or_else(|| format!("unknown preset {name:?}"));
                AppError::not_found(ErrorCode::UnknownPreset, message)
            });
        reply(result)
    }

    async fn get_solution(
        &self,
        request: Request<pb::GetSolutionRequest>,
    ) -> Result<Response<pb::GetSolutionResponse>, Status> {
        let caller = caller(&self.app, &request);
        let result = async {
            let game = game(request.into_inner().game)?;
            let solution = self.app.solution(&game, &caller).await?;
            Ok::<_, AppError>(pb::GetSolutionResponse {
                solution: Some(solution.into()),
            })
        }
        .await;
        reply(result)
    }
}

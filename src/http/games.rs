//! `/v1/presets` and `/v1/solutions`: the preset games and their exact solutions.

use axum::extract::State;
use axum::http::StatusCode;

use super::dto::{PresetList, SolutionRequest};
use super::error::ApiError;
use super::extract::{ClientCaller, Json, Path};
use crate::app::views::{PresetView, SolutionView};
use crate::app::{App, ErrorCode, GameInput};

/// The preset named in a path: 404 when there is none (a path names a resource).
fn preset(app: &App, name: &str) -> Result<PresetView, ApiError> {
    app.presets()
        .into_iter()
        .find(|p| p.name == name)
        .ok_or_else(|| {
            let message = crate::game::preset_or_err(name)
                .err()
                .unwrap_or_else(|| format!("unknown preset {name:?}"));
            ApiError::new(StatusCode::NOT_FOUND, ErrorCode::UnknownPreset, message)
        })
}

/// The presets.
#[utoipa::path(
    get, path = "/v1/presets", tag = "games", operation_id = "list_presets",
    responses((status = 200, description = "The presets", body = PresetList))
)]
pub async fn list(State(app): State<App>) -> axum::Json<PresetList> {
    axum::Json(PresetList {
        presets: app.presets(),
    })
}

/// One preset.
#[utoipa::path(
    get, path = "/v1/presets/{name}", tag = "games", operation_id = "get_preset",
    params(("name" = String, Path, description = "Preset name, e.g. paper-6x6")),
    responses(
        (status = 200, description = "The preset", body = PresetView),
    )
)]
pub async fn get(
    State(app): State<App>,
    Path(name): Path<String>,
) -> Result<axum::Json<PresetView>, ApiError> {
    Ok(axum::Json(preset(&app, &name)?))
}

/// The exact (Shapley) solution of a preset.
#[utoipa::path(
    get, path = "/v1/presets/{name}/solution", tag = "games", operation_id = "get_preset_solution",
    params(("name" = String, Path, description = "Preset name, e.g. paper-6x6")),
    responses(
        (status = 200, description = "The solution", body = SolutionView),
    )
)]
pub async fn preset_solution(
    State(app): State<App>,
    ClientCaller(caller): ClientCaller,
    Path(name): Path<String>,
) -> Result<axum::Json<SolutionView>, ApiError> {
    let preset = preset(&app, &name)?;
    Ok(axum::Json(
        app.solution(&GameInput::Preset(preset.name), &caller)
            .await?,
    ))
}

/// The exact (Shapley) solution of a preset or of any game small enough.
#[utoipa::path(
    post, path = "/v1/solutions", tag = "games", operation_id = "solve_game",
    request_body = SolutionRequest,
    responses(
        (status = 200, description = "The solution", body = SolutionView),
    )
)]
pub async fn solve(
    State(app): State<App>,
    ClientCaller(caller): ClientCaller,
    body: Json<SolutionRequest>,
) -> Result<axum::Json<SolutionView>, ApiError> {
    let game: GameInput = body.convert()?;
    Ok(axum::Json(app.solution(&game, &caller).await?))
}

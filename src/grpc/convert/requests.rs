//! Requests: prost messages into the use cases' types.

use crate::app::{
    AppError, CreateBatch, CreateMatch, EntrantKind, ErrorCode, GameInput, RecordMode, SeatRequest,
    TournamentRequest, TrainingRequest,
};
use crate::game::{Action, GameSpec, Role};
use crate::learn::LearnerSpec;

use super::super::pb;

/// A required message field, or `invalid_request` naming it.
pub(crate) fn required<T>(value: Option<T>, field: &str) -> Result<T, AppError> {
    value.ok_or_else(|| {
        AppError::invalid(ErrorCode::InvalidRequest, format!("`{field}` is required"))
    })
}

impl TryFrom<pb::GameSelector> for GameInput {
    type Error = AppError;
    fn try_from(g: pb::GameSelector) -> Result<Self, AppError> {
        match g.game {
            Some(pb::game_selector::Game::Preset(name)) => Ok(GameInput::Preset(name)),
            Some(pb::game_selector::Game::GameJson(text)) => GameSpec::from_json(&text)
                .map(GameInput::Spec)
                .map_err(|e| {
                    AppError::invalid(ErrorCode::InvalidSpec, format!("`game_json`: {e}"))
                }),
            None => Err(AppError::invalid(
                ErrorCode::InvalidRequest,
                "`game` must name a `preset` or carry a `game_json` spec",
            )),
        }
    }
}

/// The game of a request's `game` field; absent, the default game (as over REST).
pub(crate) fn game(g: Option<pb::GameSelector>) -> Result<GameInput, AppError> {
    match g {
        Some(g) => g.try_into(),
        None => Ok(GameInput::default()),
    }
}

/// A seat of a `CreateMatchRequest` field.
fn seat(s: Option<pb::Seat>, field: &str) -> Result<SeatRequest, AppError> {
    match required(s, field)?.kind {
        Some(pb::seat::Kind::Remote(_)) => Ok(SeatRequest::Remote),
        Some(pb::seat::Kind::Policy(p)) => Ok(SeatRequest::Policy(p)),
        None => Err(AppError::invalid(
            ErrorCode::InvalidRequest,
            format!("`{field}` must be `remote` or name a `policy`"),
        )),
    }
}

impl TryFrom<pb::CreateMatchRequest> for CreateMatch {
    type Error = AppError;
    fn try_from(r: pb::CreateMatchRequest) -> Result<Self, AppError> {
        Ok(CreateMatch {
            game: game(r.game)?,
            invader: seat(r.invader, "invader")?,
            defender: seat(r.defender, "defender")?,
            seed: r.seed,
            reproducible: r.reproducible,
            move_deadline_ms: r.move_deadline_ms,
            paced: None,
        })
    }
}

/// A learner of a `StartTrainingRequest` field.
pub(crate) fn learner(l: Option<pb::Learner>, field: &str) -> Result<LearnerSpec, AppError> {
    let l = required(l, field)?;
    let algorithm = l.algorithm.parse().map_err(|e| {
        AppError::invalid(
            ErrorCode::InvalidLearner,
            format!("`{field}.algorithm`: {e}"),
        )
    })?;
    let params = if l.params_json.trim().is_empty() {
        Default::default()
    } else {
        serde_json::from_str(&l.params_json).map_err(|e| {
            AppError::invalid(
                ErrorCode::InvalidLearner,
                format!("`{field}.params_json` must be a JSON object: {e}"),
            )
        })?
    };
    Ok(LearnerSpec { algorithm, params })
}

impl TryFrom<pb::StartTrainingRequest> for TrainingRequest {
    type Error = AppError;
    fn try_from(r: pb::StartTrainingRequest) -> Result<Self, AppError> {
        Ok(TrainingRequest {
            game: game(r.game)?,
            defender: learner(r.defender, "defender")?,
            invader: learner(r.invader, "invader")?,
            iterations: r.iterations,
            seed: r.seed,
            eval_every: r.eval_every,
            eval_episodes: r.eval_episodes,
        })
    }
}

/// The action of a request's `action` field (an `Action` enum value).
pub(crate) fn action(value: i32) -> Result<Action, AppError> {
    match pb::Action::try_from(value) {
        Ok(pb::Action::Up) => Ok(Action::Up),
        Ok(pb::Action::Down) => Ok(Action::Down),
        Ok(pb::Action::Left) => Ok(Action::Left),
        Ok(pb::Action::Right) => Ok(Action::Right),
        Ok(pb::Action::Stay) => Ok(Action::Stay),
        Ok(pb::Action::Unspecified) => Err(AppError::invalid(
            ErrorCode::UnknownAction,
            "`action` is ACTION_UNSPECIFIED (0): send ACTION_UP (1), ACTION_DOWN (2), ACTION_LEFT (3), \
             ACTION_RIGHT (4) or ACTION_STAY (5); a client library may send 0 for a name it \
             does not know (the actions are up, down, left, right, stay)",
        )),
        Err(_) => Err(AppError::invalid(
            ErrorCode::UnknownAction,
            format!("`action` {value} is not an Action value (1 to 5)"),
        )),
    }
}

/// The `limit` of a list request: 0 is absent.
pub(crate) fn limit(value: u32) -> Option<u32> {
    (value != 0).then_some(value)
}

impl TryFrom<pb::CreateBatchRequest> for CreateBatch {
    type Error = AppError;
    fn try_from(r: pb::CreateBatchRequest) -> Result<Self, AppError> {
        let role = match r.role() {
            pb::Role::Invader => Role::Invader,
            pb::Role::Defender => Role::Defender,
            pb::Role::Unspecified => {
                return Err(AppError::invalid(
                    ErrorCode::InvalidRequest,
                    "`role` is required: the agent's seat in every match (ROLE_INVADER or ROLE_DEFENDER)",
                ));
            }
        };
        let record = match r.record() {
            pb::RecordMode::Unspecified => RecordMode::default(),
            pb::RecordMode::Full => RecordMode::Full,
            pb::RecordMode::Summary => RecordMode::Summary,
            pb::RecordMode::None => RecordMode::None,
        };
        let game = game(r.game)?;
        Ok(CreateBatch {
            game,
            role,
            opponents: r.opponents,
            num_matches: r.num_matches,
            seed: r.seed,
            reproducible: r.reproducible,
            record,
        })
    }
}

impl TryFrom<pb::CreateTournamentRequest> for TournamentRequest {
    type Error = AppError;
    fn try_from(r: pb::CreateTournamentRequest) -> Result<Self, AppError> {
        let entrants = r
            .entrants
            .into_iter()
            .map(|e| {
                let bad = |m: &str| {
                    AppError::invalid(
                        ErrorCode::InvalidEntrant,
                        format!("entrant {:?}: {m}", e.name),
                    )
                };
                let kind = match e.kind {
                    Some(pb::tournament_entrant::Kind::Policy(p)) => EntrantKind::Policies {
                        defender: p.clone(),
                        invader: p,
                    },
                    Some(pb::tournament_entrant::Kind::Policies(p)) => EntrantKind::Policies {
                        defender: p.defender,
                        invader: p.invader,
                    },
                    Some(pb::tournament_entrant::Kind::Learner(l)) => {
                        let learner: LearnerSpec =
                            learner(l.learner, &format!("entrants.{}.learner", e.name))?;
                        EntrantKind::learner(
                            learner,
                            (l.iterations != 0).then_some(l.iterations),
                            l.opponent.map(|o| crate::app::views::PerRole {
                                defender: o.defender,
                                invader: o.invader,
                            }),
                        )
                    }
                    Some(pb::tournament_entrant::Kind::Remote(_)) => EntrantKind::Remote,
                    None => return Err(bad("give one of policy, policies, learner, remote")),
                };
                Ok((e.name, kind))
            })
            .collect::<Result<Vec<_>, AppError>>()?;
        Ok(TournamentRequest {
            game: game(r.game)?,
            episodes: (r.episodes != 0).then_some(r.episodes),
            seed: r.seed,
            move_deadline_ms: r.move_deadline_ms,
            grace_ms: r.grace_ms,
            entrants,
        })
    }
}

//! What each request body's schema violations are called: the error code a fault at a
//! place of the body (a JSON pointer) is answered with.

use super::{
    CreateBatchRequest, CreateMatchRequest, CreateTournamentRequest, ResetBatchRequest,
    SolutionRequest, StartTrainingRequest, StepBatchRequest, StepRequest, UploadPolicyRequest,
};
use crate::app::ErrorCode;
use crate::http::extract::Contract;

/// The code of a fault in a game spec (`/game/...`) or its preset, else `invalid_request`.
fn game_or_request(path: &str) -> ErrorCode {
    if path.starts_with("/game") {
        ErrorCode::InvalidSpec
    } else if path.starts_with("/preset") {
        ErrorCode::UnknownPreset
    } else {
        ErrorCode::InvalidRequest
    }
}

impl Contract for CreateMatchRequest {
    const SCHEMA: &'static str = "CreateMatchRequest";
    fn code_at(path: &str, _keyword: &str) -> ErrorCode {
        if path.starts_with("/move_deadline_ms") {
            ErrorCode::InvalidDeadline
        } else {
            game_or_request(path)
        }
    }
}

impl Contract for CreateBatchRequest {
    const SCHEMA: &'static str = "CreateBatchRequest";
    fn code_at(path: &str, _keyword: &str) -> ErrorCode {
        if path.starts_with("/num_matches") {
            ErrorCode::InvalidBatchSize
        } else if path.starts_with("/opponent") {
            ErrorCode::InvalidOpponents
        } else {
            game_or_request(path)
        }
    }
}

impl Contract for StepBatchRequest {
    const SCHEMA: &'static str = "StepBatchRequest";
    fn code_at(_path: &str, _keyword: &str) -> ErrorCode {
        ErrorCode::InvalidRequest
    }
}

impl Contract for ResetBatchRequest {
    const SCHEMA: &'static str = "ResetBatchRequest";
    fn code_at(_path: &str, _keyword: &str) -> ErrorCode {
        ErrorCode::InvalidRequest
    }
}

impl Contract for StepRequest {
    const SCHEMA: &'static str = "StepRequest";
    fn code_at(path: &str, _keyword: &str) -> ErrorCode {
        if path.starts_with("/action") {
            ErrorCode::UnknownAction
        } else {
            ErrorCode::InvalidRequest
        }
    }
}

impl Contract for SolutionRequest {
    const SCHEMA: &'static str = "SolutionRequest";
    fn code_at(path: &str, _keyword: &str) -> ErrorCode {
        game_or_request(path)
    }
}

impl Contract for UploadPolicyRequest {
    const SCHEMA: &'static str = "UploadPolicyRequest";
    fn code_at(path: &str, _keyword: &str) -> ErrorCode {
        if path.starts_with("/document") {
            ErrorCode::InvalidPolicy
        } else if path.starts_with("/name") {
            ErrorCode::InvalidName
        } else {
            ErrorCode::InvalidRequest
        }
    }
}

impl Contract for StartTrainingRequest {
    const SCHEMA: &'static str = "StartTrainingRequest";
    fn code_at(path: &str, _keyword: &str) -> ErrorCode {
        if path.starts_with("/defender") || path.starts_with("/invader") {
            ErrorCode::InvalidLearner
        } else if path.starts_with("/iterations") {
            ErrorCode::InvalidIterations
        } else if path.starts_with("/eval_every") {
            ErrorCode::InvalidEvalEvery
        } else if path.starts_with("/eval_episodes") {
            ErrorCode::InvalidEvalEpisodes
        } else {
            game_or_request(path)
        }
    }
}

impl Contract for CreateTournamentRequest {
    const SCHEMA: &'static str = "CreateTournamentRequest";
    fn code_at(path: &str, keyword: &str) -> ErrorCode {
        let mut parts = path.split('/').skip(1);
        match (parts.next(), parts.next(), parts.next()) {
            (Some("entrants"), None, None) if keyword == "maxItems" => ErrorCode::TooManyEntrants,
            (Some("entrants"), None, None) if keyword == "minItems" => ErrorCode::TooFewEntrants,
            (Some("entrants"), Some(_), Some("learner")) => {
                if path.ends_with("/iterations") {
                    ErrorCode::InvalidIterations
                } else {
                    ErrorCode::InvalidLearner
                }
            }
            (Some("entrants"), _, _) => ErrorCode::InvalidEntrant,
            (Some("episodes"), _, _) => ErrorCode::InvalidEpisodes,
            (Some("move_deadline_ms"), _, _) => ErrorCode::InvalidDeadline,
            (Some("grace_ms"), _, _) => ErrorCode::InvalidGrace,
            _ => game_or_request(path),
        }
    }
}

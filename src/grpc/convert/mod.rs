//! Prost messages to and from the use cases' types, one module per direction, for every
//! service (batches and tournaments included; dm_env_rpc's tensors, another protocol's
//! wire, the same way in `grpc::dm_env::settings` and `grpc::dm_env::observations`). Requests ([`requests`]) convert with `TryFrom` (or a function
//! returning `Result`) and are refused with an `invalid_argument` that names the field,
//! under the error codes REST uses for the same faults (`invalid_request`, `invalid_spec`,
//! `invalid_learner`); an absent field becomes `None` (or the use case's `Default`), never a
//! default of the front end's own. Answers ([`views`]) convert with `From`, which cannot
//! fail.

mod requests;
mod views;

pub(crate) use requests::{action, game, limit};
pub(crate) use views::{match_status, role, tournament_status};
#[cfg(test)]
use {requests::learner, views::act};

#[cfg(test)]
mod tests {
    use super::super::pb;
    use super::*;
    use crate::app::{EpisodeOutcome, ErrorCode, ErrorKind, GameInput, MatchStatus};
    use crate::app::{TournamentStatus, TrainingStatus};
    use crate::game::{Action, OutcomeKind};

    fn selector(game: pb::game_selector::Game) -> pb::GameSelector {
        pb::GameSelector { game: Some(game) }
    }

    #[test]
    fn a_bad_game_json_names_the_field() {
        let e = GameInput::try_from(selector(pb::game_selector::Game::GameJson(
            r#"{"width":0,"height":3,"territory":[1,1],"invader_start":[0,0],"defender_start":[2,2]}"#
                .into(),
        )))
        .unwrap_err();
        assert_eq!(
            (e.kind, e.code),
            (ErrorKind::InvalidArgument, ErrorCode::InvalidSpec)
        );
        assert!(e.message.contains("width"), "{}", e.message);
        let e = GameInput::try_from(pb::GameSelector { game: None }).unwrap_err();
        assert_eq!(e.code, ErrorCode::InvalidRequest);
    }

    #[test]
    fn actions_round_trip_and_unknown_values_are_refused() {
        for a in Action::ALL {
            assert_eq!(action(act(a)), Ok(a));
        }
        assert_eq!(action(0).unwrap_err().code, ErrorCode::UnknownAction);
        assert_eq!(action(99).unwrap_err().code, ErrorCode::UnknownAction);
    }

    #[test]
    fn every_state_has_its_own_enum_value() {
        let distinct = |values: Vec<i32>| {
            let mut sorted = values.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), values.len(), "{values:?}");
            assert!(!values.contains(&0), "{values:?}");
        };
        distinct(MatchStatus::ALL.iter().map(|&s| match_status(s)).collect());
        distinct(
            TrainingStatus::ALL
                .iter()
                .map(|&s| pb::TrainingStatus::from(s) as i32)
                .collect(),
        );
        distinct(
            TournamentStatus::ALL
                .iter()
                .map(|&s| tournament_status(s))
                .collect(),
        );
        distinct(
            EpisodeOutcome::ALL
                .iter()
                .map(|&o| pb::OutcomeKind::from(o) as i32)
                .collect(),
        );
        for k in [
            OutcomeKind::Capture,
            OutcomeKind::Invasion,
            OutcomeKind::Truncated,
        ] {
            let episode = EpisodeOutcome::of(k).unwrap();
            assert_eq!(pb::OutcomeKind::from(episode), pb::OutcomeKind::from(k));
        }
    }

    #[test]
    fn learner_params_must_be_an_object() {
        let l = |p: &str| {
            learner(
                Some(pb::Learner {
                    algorithm: "minimax-q".into(),
                    params_json: p.into(),
                }),
                "defender",
            )
        };
        assert!(l("").unwrap().params.is_empty());
        assert_eq!(l(r#"{"alpha":0.5}"#).unwrap().params["alpha"], 0.5);
        let e = l("[1]").unwrap_err();
        assert!(e.message.contains("defender.params_json"), "{}", e.message);
        let e = learner(
            Some(pb::Learner {
                algorithm: "nope".into(),
                params_json: String::new(),
            }),
            "invader",
        )
        .unwrap_err();
        assert!(e.message.contains("invader.algorithm"), "{}", e.message);
    }
}

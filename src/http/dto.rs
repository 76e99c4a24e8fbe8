//! REST request bodies and the reply envelopes REST adds around the app's views. Requests
//! are owned here and convert to the use-case types with `TryFrom`, refusing bad input
//! with a 400 that says what to fix; the app's views themselves are the reply bodies.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::{IntoParams, ToSchema};

use super::error::ApiError;
use super::schema;
use crate::app::views::{
    MatchView, Observation, PerRole, PolicyView, PresetView, TournamentView, TrainingView,
};
use crate::app::{
    CreateMatch, EntrantKind, GameInput, SeatRequest, TournamentRequest, TrainingRequest,
};
use crate::game::GameSpec;
use crate::learn::LearnerSpec;

/// The game of a request: `preset` or `game`, exactly one.
fn game_input(preset: Option<String>, game: Option<Value>) -> Result<GameInput, ApiError> {
    match (preset, game) {
        (Some(name), None) => Ok(GameInput::Preset(name)),
        (None, Some(spec)) => serde_json::from_value::<GameSpec>(spec)
            .map(GameInput::Spec)
            .map_err(|e| {
                ApiError::new(
                    axum::http::StatusCode::BAD_REQUEST,
                    "invalid_spec",
                    e.to_string(),
                )
            }),
        (Some(_), Some(_)) => Err(ApiError::invalid_request(
            "give either \"preset\" or \"game\", not both",
        )),
        (None, None) => Err(ApiError::invalid_request(
            "name the game: \"preset\": \"paper-6x6\" or \"game\": {a full game spec}",
        )),
    }
}

/// `POST /v1/matches`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "preset": "paper-6x6", "invader": {"remote": true},
    "defender": {"policy": "paper-6x6/defender/minimax-q"}, "seed": 7, "move_deadline_ms": 5000
}))]
pub struct CreateMatchRequest {
    /// A preset name (`paper-2x2`, `paper-6x6`); or give `game`.
    pub preset: Option<String>,
    /// A full game spec; or give `preset`.
    #[schema(value_type = Option<schema::GameSpec>)]
    pub game: Option<Value>,
    /// The invader's seat.
    pub invader: SeatChoice,
    /// The defender's seat.
    pub defender: SeatChoice,
    /// Seed of the server's draws (random starts, policy seats); drawn when absent.
    pub seed: Option<u64>,
    /// Per-move deadline; the server's default when absent.
    pub move_deadline_ms: Option<u64>,
}

/// A seat: `{"remote": true}` (the reply holds its token) or `{"policy": "<id or name>"}`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SeatChoice {
    /// `true`: a remote agent plays this seat.
    pub remote: Option<bool>,
    /// A server policy plays this seat (id or name, see `GET /v1/policies`).
    pub policy: Option<String>,
}

impl TryFrom<SeatChoice> for SeatRequest {
    type Error = ApiError;

    fn try_from(s: SeatChoice) -> Result<SeatRequest, ApiError> {
        match (s.remote, s.policy) {
            (Some(true), None) => Ok(SeatRequest::Remote),
            (None | Some(false), Some(policy)) => Ok(SeatRequest::Policy(policy)),
            _ => Err(ApiError::invalid_request(
                "a seat is {\"remote\": true} or {\"policy\": \"<id or name>\"}",
            )),
        }
    }
}

impl TryFrom<CreateMatchRequest> for CreateMatch {
    type Error = ApiError;

    fn try_from(r: CreateMatchRequest) -> Result<CreateMatch, ApiError> {
        Ok(CreateMatch {
            game: game_input(r.preset, r.game)?,
            invader: r.invader.try_into()?,
            defender: r.defender.try_into()?,
            seed: r.seed,
            move_deadline_ms: r.move_deadline_ms,
            paced: None,
        })
    }
}

/// `POST /v1/matches/{id}/step`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"action": "right", "step": 0}))]
pub struct StepRequest {
    /// `up`, `down`, `left`, `right` or `stay` (one of the seat's `legal_actions`).
    pub action: String,
    /// The `step` of the observation this action answers; refused as `stale_step` when
    /// the match has moved on without it.
    pub step: Option<u32>,
}

/// `GET /v1/matches` query.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ListMatchesQuery {
    /// At most this many matches (1 to 1000, default 100), open ones first.
    pub limit: Option<u32>,
}

impl ListMatchesQuery {
    /// The largest `limit`.
    pub const MAX: u32 = 1000;
    /// The `limit` when none is given.
    pub const DEFAULT: u32 = 100;

    /// The validated limit.
    pub fn limit(&self) -> Result<u32, ApiError> {
        match self.limit {
            None => Ok(Self::DEFAULT),
            Some(n @ 1..=Self::MAX) => Ok(n),
            Some(n) => Err(ApiError::invalid_request(format!(
                "limit must be between 1 and {}, got {n}",
                Self::MAX
            ))),
        }
    }
}

/// `POST /v1/solutions`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"preset": "paper-2x2"}))]
pub struct SolutionRequest {
    /// A preset name; or give `game`.
    pub preset: Option<String>,
    /// A full game spec; or give `preset`.
    #[schema(value_type = Option<schema::GameSpec>)]
    pub game: Option<Value>,
}

impl TryFrom<SolutionRequest> for GameInput {
    type Error = ApiError;

    fn try_from(r: SolutionRequest) -> Result<GameInput, ApiError> {
        game_input(r.preset, r.game)
    }
}

/// `POST /v1/policies`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UploadPolicyRequest {
    /// The new policy's unique name.
    #[schema(example = "mine/defender/v1")]
    pub name: String,
    /// The policy document (`territory-policy/v1`), as `GET /v1/policies/{name}` returns it.
    #[schema(value_type = Object)]
    pub document: Value,
}

/// `POST /v1/trainings`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "preset": "paper-2x2", "defender": "minimax-q",
    "invader": {"algorithm": "wolf-phc", "params": {}}, "iterations": 20000, "seed": 1
}))]
pub struct StartTrainingRequest {
    /// A preset name; or give `game`.
    pub preset: Option<String>,
    /// A full game spec; or give `preset`.
    #[schema(value_type = Option<schema::GameSpec>)]
    pub game: Option<Value>,
    /// The defender's learner.
    #[schema(value_type = schema::Learner)]
    pub defender: Value,
    /// The invader's learner.
    #[schema(value_type = schema::Learner)]
    pub invader: Value,
    /// Training iterations.
    pub iterations: u64,
    /// Seed of the run.
    pub seed: u64,
    /// Test every this many iterations (default: a tenth of the run).
    pub eval_every: Option<u64>,
    /// Episodes per test (default 200).
    pub eval_episodes: Option<u32>,
}

/// A learner: `"ALGO"`, `"ALGO:key=value,..."` or `{"algorithm": ..., "params": {...}}`.
fn learner(role: &str, v: Value) -> Result<LearnerSpec, ApiError> {
    let bad = |m: String| {
        ApiError::new(
            axum::http::StatusCode::BAD_REQUEST,
            "invalid_learner",
            format!("{role}: {m}"),
        )
    };
    match v {
        Value::String(s) => s.parse().map_err(|e| bad(format!("{e}"))),
        Value::Object(o) => {
            if let Some(k) = o.keys().find(|k| *k != "algorithm" && *k != "params") {
                return Err(bad(format!(
                    "unknown field `{k}` (a learner is {{\"algorithm\": ..., \"params\": {{...}}}})"
                )));
            }
            serde_json::from_value(Value::Object(o)).map_err(|e| bad(e.to_string()))
        }
        other => Err(bad(format!(
            "expected \"ALGO\", \"ALGO:key=value\" or {{\"algorithm\": ..., \"params\": {{...}}}}, got {other}"
        ))),
    }
}

impl TryFrom<StartTrainingRequest> for TrainingRequest {
    type Error = ApiError;

    fn try_from(r: StartTrainingRequest) -> Result<TrainingRequest, ApiError> {
        Ok(TrainingRequest {
            game: game_input(r.preset, r.game)?,
            defender: learner("defender", r.defender)?,
            invader: learner("invader", r.invader)?,
            iterations: r.iterations,
            seed: r.seed,
            eval_every: r.eval_every,
            eval_episodes: r.eval_episodes,
        })
    }
}

/// `GET /v1/matches`.
#[derive(Debug, Serialize, ToSchema)]
pub struct MatchList {
    /// Recent matches, open ones first.
    #[schema(value_type = Vec<schema::MatchView>)]
    pub matches: Vec<MatchView>,
}

/// `POST /v1/matches/{id}/reset`.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResetReply {
    /// The seat's first observation of the new episode.
    #[schema(value_type = schema::Observation)]
    pub observation: Observation,
}

/// `GET /v1/policies`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PolicyList {
    /// Every policy the server can seat, oldest first.
    #[schema(value_type = Vec<schema::PolicyView>)]
    pub policies: Vec<PolicyView>,
}

/// `GET /v1/policies/{name}`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PolicyDocument {
    /// The policy's description.
    #[schema(value_type = schema::PolicyView)]
    pub policy: PolicyView,
    /// The full policy document (`territory-policy/v1`), uploadable as it is.
    #[schema(value_type = Object)]
    pub document: Value,
}

/// `GET /v1/presets`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PresetList {
    /// The presets.
    #[schema(value_type = Vec<schema::PresetView>)]
    pub presets: Vec<PresetView>,
}

/// `GET /v1/trainings`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrainingList {
    /// Every training job, oldest first.
    #[schema(value_type = Vec<schema::TrainingView>)]
    pub trainings: Vec<TrainingView>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn create(body: Value) -> Result<CreateMatch, ApiError> {
        serde_json::from_value::<CreateMatchRequest>(body)
            .expect("the shape parses")
            .try_into()
    }

    #[test]
    fn a_match_names_its_game_once() {
        let seats = json!({"remote": true});
        let both =
            create(json!({"preset": "paper-2x2", "game": {}, "invader": seats, "defender": seats}));
        assert_eq!(both.unwrap_err().code(), "invalid_request");
        let neither = create(json!({"invader": seats, "defender": seats}));
        assert_eq!(neither.unwrap_err().code(), "invalid_request");
        let bad = create(json!({"game": {"width": 0}, "invader": seats, "defender": seats}));
        assert_eq!(bad.unwrap_err().code(), "invalid_spec");
    }

    #[test]
    fn seats_are_remote_or_a_policy() {
        let seat =
            |v: Value| SeatRequest::try_from(serde_json::from_value::<SeatChoice>(v).unwrap());
        assert_eq!(seat(json!({"remote": true})).unwrap(), SeatRequest::Remote);
        assert_eq!(
            seat(json!({"policy": "p"})).unwrap(),
            SeatRequest::Policy("p".into())
        );
        assert!(seat(json!({})).is_err());
        assert!(seat(json!({"remote": false})).is_err());
        assert!(seat(json!({"remote": true, "policy": "p"})).is_err());
    }

    #[test]
    fn learners_parse_from_both_forms() {
        assert_eq!(
            learner("defender", json!("minimax-q")).unwrap(),
            "minimax-q".parse().unwrap()
        );
        let spec = learner(
            "invader",
            json!({"algorithm": "wolf-phc", "params": {"delta_win": 0.1}}),
        )
        .unwrap();
        assert_eq!(spec.params["delta_win"], json!(0.1));
        for bad in [
            json!("jump"),
            json!(3),
            json!({"algorithm": "nash", "extra": 1}),
        ] {
            assert_eq!(
                learner("defender", bad).unwrap_err().code(),
                "invalid_learner"
            );
        }
    }
}

/// `POST /v1/tournaments`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "preset": "paper-6x6", "episodes": 200, "seed": 1,
    "entrants": [
        {"name": "mq", "defender": "paper-6x6/defender/minimax-q", "invader": "paper-6x6/invader/minimax-q"},
        {"name": "nash", "policy": "nash"},
        {"name": "wolf", "learner": {"algorithm": "wolf-phc", "iterations": 200000}},
        {"name": "mine", "remote": true}
    ]
}))]
pub struct CreateTournamentRequest {
    /// A preset name; or give `game`.
    pub preset: Option<String>,
    /// A full game spec; or give `preset`.
    #[schema(value_type = Option<schema::GameSpec>)]
    pub game: Option<Value>,
    /// Episodes per pairing (each entrant meets each other one in both roles).
    #[serde(default = "default_tournament_episodes")]
    pub episodes: u32,
    /// Seed of every pairing's draws; drawn when absent.
    pub seed: Option<u64>,
    /// Per-move deadline of matches with remote entrants; the server's default when absent.
    pub move_deadline_ms: Option<u64>,
    /// How long a remote entrant may be away (no stream, no poll) before it forfeits its
    /// pairings; the server's default (30 s) when absent.
    pub grace_ms: Option<u64>,
    /// Two entrants or more.
    pub entrants: Vec<EntrantRequest>,
}

fn default_tournament_episodes() -> u32 {
    100
}

/// An entrant: exactly one of `policy`, `defender` + `invader`, `learner`, `remote`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EntrantRequest {
    /// Its name: 1 to 64 letters, digits, `-`, `_`, `.`.
    pub name: String,
    /// A reference label for both roles (`nash`, `random`, `minimax-q`, `wolf-phc`,
    /// `q-learning`: the preset's reference policies).
    pub policy: Option<String>,
    /// The defender's policy (id, name or label).
    pub defender: Option<String>,
    /// The invader's policy (id, name or label).
    pub invader: Option<String>,
    /// A learner trained in both roles before play.
    pub learner: Option<LearnerEntrant>,
    /// `true`: an agent plays over the network with the token in the reply.
    pub remote: Option<bool>,
}

/// A learner entrant.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LearnerEntrant {
    /// `ALGO` or `ALGO:key=value,...` (`minimax-q`, `wolf-phc`, `phc`, `q-learning`).
    pub algorithm: String,
    /// Parameters (merged over those in `algorithm`).
    #[schema(value_type = Option<Object>)]
    pub params: Option<serde_json::Map<String, Value>>,
    /// Training iterations (default 200000; per role against an opponent).
    pub iterations: Option<u64>,
    /// `"self"` (the default: self-play), a label or policy name for both roles, or
    /// `{"defender": ..., "invader": ...}`.
    #[schema(value_type = Option<Object>)]
    pub opponent: Option<Value>,
}

impl TryFrom<CreateTournamentRequest> for TournamentRequest {
    type Error = ApiError;

    fn try_from(r: CreateTournamentRequest) -> Result<TournamentRequest, ApiError> {
        let entrants = r
            .entrants
            .into_iter()
            .map(|e| {
                let name = e.name.clone();
                entrant_kind(e).map(|k| (name, k))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(TournamentRequest {
            game: game_input(r.preset, r.game)?,
            episodes: r.episodes,
            seed: r.seed,
            move_deadline_ms: r.move_deadline_ms,
            grace_ms: r.grace_ms,
            entrants,
        })
    }
}

fn entrant_kind(e: EntrantRequest) -> Result<EntrantKind, ApiError> {
    let bad = |m: String| {
        ApiError::new(
            axum::http::StatusCode::BAD_REQUEST,
            "invalid_entrant",
            format!("entrant {:?}: {m}", e.name),
        )
    };
    let one_of = "an entrant has exactly one of \"policy\", \"defender\" with \"invader\", \"learner\", \"remote\": true";
    match (&e.policy, &e.defender, &e.invader, &e.learner, e.remote) {
        (Some(p), None, None, None, None | Some(false)) => Ok(EntrantKind::Policies {
            defender: p.clone(),
            invader: p.clone(),
        }),
        (None, Some(d), Some(i), None, None | Some(false)) => Ok(EntrantKind::Policies {
            defender: d.clone(),
            invader: i.clone(),
        }),
        (None, None, None, Some(l), None | Some(false)) => {
            let mut spec: LearnerSpec = l.algorithm.parse().map_err(|m| {
                ApiError::new(
                    axum::http::StatusCode::BAD_REQUEST,
                    "invalid_learner",
                    format!("entrant {:?}: learner: {m}", e.name),
                )
            })?;
            if let Some(params) = &l.params {
                for (k, v) in params {
                    spec = spec.with(k, v.clone());
                }
            }
            let opponent = match &l.opponent {
                None => None,
                Some(Value::String(s)) if s == "self" => None,
                Some(Value::String(s)) => Some(PerRole {
                    defender: s.clone(),
                    invader: s.clone(),
                }),
                Some(Value::Object(o)) => match (o.get("defender"), o.get("invader"), o.len()) {
                    (Some(Value::String(d)), Some(Value::String(i)), 2) => Some(PerRole {
                        defender: d.clone(),
                        invader: i.clone(),
                    }),
                    _ => {
                        return Err(bad(
                            "opponent is \"self\", a policy, or {\"defender\": ..., \"invader\": ...}".into(),
                        ));
                    }
                },
                Some(_) => {
                    return Err(bad(
                        "opponent is \"self\", a policy, or {\"defender\": ..., \"invader\": ...}"
                            .into(),
                    ));
                }
            };
            Ok(EntrantKind::Learner {
                learner: spec,
                iterations: l.iterations.unwrap_or(200_000),
                opponent,
            })
        }
        (None, None, None, None, Some(true)) => Ok(EntrantKind::Remote),
        _ => Err(bad(one_of.into())),
    }
}

/// `GET /v1/tournaments`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TournamentList {
    /// Newest first.
    #[schema(value_type = Vec<schema::TournamentView>)]
    pub tournaments: Vec<TournamentView>,
}

/// `GET /v1/tournaments`.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct ListTournamentsQuery {
    /// At most this many (default 50, at most 500).
    pub limit: Option<u32>,
}

/// `GET /v1/tournaments/{id}/next`.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct NextMatchQuery {
    /// Wait this long for a match (default 30000, at most 60000).
    pub wait_ms: Option<u64>,
    /// Skip this match (the one just finished) if it is still offered.
    pub after: Option<String>,
}

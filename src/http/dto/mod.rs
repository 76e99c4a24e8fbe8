//! REST request bodies and the reply envelopes REST adds around the app's views. Requests
//! are owned here and convert to the use-case types with `TryFrom`, refusing bad input
//! with a 400 that says what to fix; the app's views themselves are the reply bodies.
//!
//! Each request type derives its OpenAPI schema with its real constraints. What one field
//! cannot say (exactly one of several fields) is stated once per type in
//! [`super::contract`]. Every optional field takes `null` as absent. The numeric limits
//! are those of the server's default configuration (a test holds them together); what an
//! absent field means is written into the document from the use cases' one table
//! (`app::defaults`) by [`super::contract`], never here.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, Schema, Type};
use utoipa::openapi::{Ref, RefOr};
use utoipa::{IntoParams, ToSchema};

use super::error::ApiError;
use crate::app::views::{
    MatchView, Observation, PerRole, PolicyView, PresetView, TournamentView, TrainingView,
};
use crate::app::{
    CreateBatch, CreateMatch, EntrantKind, ErrorCode, GameInput, RecordMode, SeatRequest,
    TournamentRequest, TrainingRequest,
};
use crate::game::{Action, GameSpec, Role};
use crate::learn::LearnerSpec;

mod codes;

/// The game of a request: `preset` or `game`, at most one (neither: the default game).
fn game_input(preset: Option<String>, game: Option<Value>) -> Result<GameInput, ApiError> {
    match (preset, game) {
        (Some(name), None) => Ok(GameInput::Preset(name)),
        (None, Some(spec)) => GameSpec::from_value(spec)
            .map(GameInput::Spec)
            .map_err(ApiError::spec),
        (Some(_), Some(_)) => Err(ApiError::invalid_request(
            "give either \"preset\" or \"game\", not both",
        )),
        (None, None) => Ok(GameInput::default()),
    }
}

/// `POST /v1/matches`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `CreateMatchRequest` schema of /openapi.json")]
#[schema(example = json!({
    "preset": "paper-6x6", "invader": {"remote": true},
    "defender": {"policy": "paper-6x6/defender/minimax-q"}, "seed": 7, "move_deadline_ms": 5000
}))]
pub struct CreateMatchRequest {
    /// A preset (the default when neither `preset` nor `game` is given).
    #[schema(value_type = Option<Preset>)]
    pub preset: Option<String>,
    /// A full game spec instead of a preset.
    #[schema(value_type = Option<GameSpec>)]
    pub game: Option<Value>,
    /// The invader's seat.
    pub invader: SeatChoice,
    /// The defender's seat.
    pub defender: SeatChoice,
    /// Seed of the episodes' starts; drawn when absent. It reproduces the policy seat's
    /// moves only with `reproducible`: otherwise they draw from a secret key, shown as
    /// `draw_secret` once the match is over.
    pub seed: Option<u64>,
    /// `true`: the policy seat's moves draw from the seed too (an opponent a learner can
    /// reproduce while it plays). Such a match is never rated nor part of a tournament.
    /// Default false.
    pub reproducible: Option<bool>,
    /// Per-move deadline; the server's default when absent.
    #[schema(minimum = 1, maximum = 600000)]
    pub move_deadline_ms: Option<u64>,
}

/// A preset's name.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper's 2x2 grid.
    #[serde(rename = "paper-2x2")]
    Paper2x2,
    /// The paper's 6x6 grid.
    #[serde(rename = "paper-6x6")]
    Paper6x6,
}

/// A seat: `{"remote": true}` (the reply holds its token) or `{"policy": "<id or name>"}`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a seat: {\"policy\": \"<id, name or label>\"} or {\"remote\": true}")]
pub struct SeatChoice {
    /// `true`: a remote agent plays this seat.
    pub remote: Option<bool>,
    /// A server policy plays this seat (id, name or a label such as `minimax-q`; see
    /// `GET /v1/policies`).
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
            reproducible: r.reproducible.unwrap_or(false),
            move_deadline_ms: r.move_deadline_ms,
            paced: None,
        })
    }
}

/// `POST /v1/batches`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `CreateBatchRequest` schema of /openapi.json")]
#[schema(example = json!({
    "preset": "paper-6x6", "role": "invader", "opponent": "minimax-q", "num_matches": 64,
    "seed": 7, "record": "summary"
}))]
pub struct CreateBatchRequest {
    /// A preset (the default when neither `preset` nor `game` is given).
    #[schema(value_type = Option<Preset>)]
    pub preset: Option<String>,
    /// A full game spec instead of a preset.
    #[schema(value_type = Option<GameSpec>)]
    pub game: Option<Value>,
    /// The agent's seat in every match.
    pub role: Role,
    /// The server policy in the other seat of every match (id, name or a label such as
    /// `minimax-q`). Give this or `opponents`.
    pub opponent: Option<String>,
    /// One server policy per match, in column order. Give this or `opponent`.
    #[schema(min_items = 1, max_items = 1024)]
    pub opponents: Option<Vec<String>>,
    /// How many matches.
    #[schema(minimum = 1, maximum = 1024)]
    pub num_matches: u32,
    /// Match i's starts draw from seed `seed + i`; drawn when absent. The opponents' moves
    /// draw from it only with `reproducible` (otherwise from a secret key a match, shown
    /// once the match is over).
    pub seed: Option<u64>,
    /// `true`: match i's opponent moves draw from seed `seed + i` too, and a `reset`
    /// with a seed reproduces them as well. Default false.
    pub reproducible: Option<bool>,
    /// What is kept of each finished episode (`summary` when absent).
    pub record: Option<RecordMode>,
}

impl TryFrom<CreateBatchRequest> for CreateBatch {
    type Error = ApiError;

    fn try_from(r: CreateBatchRequest) -> Result<CreateBatch, ApiError> {
        let opponents = match (r.opponent, r.opponents) {
            (Some(one), None) => vec![one],
            (None, Some(each)) => each,
            _ => {
                return Err(ApiError::invalid_request(
                    "give either \"opponent\" (one policy for every match) or \"opponents\" (one per match)",
                ));
            }
        };
        Ok(CreateBatch {
            game: game_input(r.preset, r.game)?,
            role: r.role,
            opponents,
            num_matches: r.num_matches,
            seed: r.seed,
            reproducible: r.reproducible.unwrap_or(false),
            record: r.record.unwrap_or_default(),
        })
    }
}

/// `POST /v1/batches/{id}/step`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `StepBatchRequest` schema of /openapi.json")]
#[schema(example = json!({"actions": [0, 3, 4, 1]}))]
pub struct StepBatchRequest {
    /// One action index per match, in column order: index k is the batch's `actions[k]`.
    #[schema(max_items = 1024)]
    pub actions: Vec<u32>,
}

/// `POST /v1/batches/{id}/reset`.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `ResetBatchRequest` schema of /openapi.json")]
#[schema(example = json!({"seed": 7}))]
pub struct ResetBatchRequest {
    /// When given, match i's starts (and, in a reproducible batch, its opponent's moves)
    /// first draw anew from seed `seed + i`.
    pub seed: Option<u64>,
}

/// `POST /v1/matches/{id}/step`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `StepRequest` schema of /openapi.json")]
#[schema(example = json!({"action": "right", "step": 0}))]
pub struct StepRequest {
    /// One of the seat's `legal_actions`.
    #[schema(value_type = Action)]
    #[serde(deserialize_with = "action_name")]
    pub action: String,
    /// The `step` of the observation this action answers; refused as `stale_step` when
    /// the match has moved on without it.
    pub step: Option<u32>,
}

/// A match step's action is a name; an integer is an action index only in a batch step,
/// where the batch lists its actions. Every client says the same of a non-name.
fn action_name<'de, D: serde::Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    use serde::de::Error;
    match Value::deserialize(d)? {
        Value::String(s) => Ok(s),
        other => Err(D::Error::custom(format!(
            "unknown action {other}: an action is one of up, down, left, right or stay \
             (integers are action indices in a batch only)"
        ))),
    }
}

/// A step: the action and the step it answers.
impl TryFrom<StepRequest> for (Action, Option<u32>) {
    type Error = ApiError;

    fn try_from(r: StepRequest) -> Result<(Action, Option<u32>), ApiError> {
        let action = r.action.parse().map_err(|m: String| {
            ApiError::new(
                axum::http::StatusCode::BAD_REQUEST,
                ErrorCode::UnknownAction,
                m,
            )
        })?;
        Ok((action, r.step))
    }
}

/// `GET /v1/matches` query.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "query parameters: see the operation in /openapi.json")]
#[into_params(parameter_in = Query)]
pub struct ListMatchesQuery {
    /// At most this many matches, open ones first.
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<u32>,
}

/// `POST /v1/solutions`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `SolutionRequest` schema of /openapi.json")]
#[schema(example = json!({"preset": "paper-2x2"}))]
pub struct SolutionRequest {
    /// A preset (the default when neither `preset` nor `game` is given).
    #[schema(value_type = Option<Preset>)]
    pub preset: Option<String>,
    /// A full game spec instead of a preset.
    #[schema(value_type = Option<GameSpec>)]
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
#[serde(expecting = "a JSON object: the `UploadPolicyRequest` schema of /openapi.json")]
pub struct UploadPolicyRequest {
    /// The new policy's unique name: 1 to 200 characters, no control characters, not
    /// blank (leading and trailing spaces are dropped).
    #[schema(
        example = "mine/defender/v1",
        min_length = 1,
        max_length = 200,
        pattern = r"^[^\x00-\x1f\x7f-\x9f]*[^\s\x00-\x1f\x7f-\x9f][^\x00-\x1f\x7f-\x9f]*$"
    )]
    pub name: String,
    /// The policy document, as `GET /v1/policies/{name}` returns it.
    #[schema(value_type = crate::policy::PolicyFile)]
    pub document: Value,
}

/// An upload: the name and the document's text.
impl TryFrom<UploadPolicyRequest> for (String, String) {
    type Error = ApiError;

    fn try_from(r: UploadPolicyRequest) -> Result<(String, String), ApiError> {
        Ok((r.name, r.document.to_string()))
    }
}

/// `POST /v1/trainings`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `StartTrainingRequest` schema of /openapi.json")]
#[schema(example = json!({
    "preset": "paper-2x2", "defender": "minimax-q",
    "invader": {"algorithm": "wolf-phc", "params": {}}, "iterations": 20000, "seed": 1
}))]
pub struct StartTrainingRequest {
    /// A preset (the default when neither `preset` nor `game` is given).
    #[schema(value_type = Option<Preset>)]
    pub preset: Option<String>,
    /// A full game spec instead of a preset.
    #[schema(value_type = Option<GameSpec>)]
    pub game: Option<Value>,
    /// The defender's learner.
    #[schema(schema_with = learner_schema)]
    pub defender: Value,
    /// The invader's learner.
    #[schema(schema_with = learner_schema)]
    pub invader: Value,
    /// Training iterations.
    #[schema(minimum = 1, maximum = 1000000000)]
    pub iterations: u64,
    /// Seed of the run; drawn when absent (the job's view shows it).
    pub seed: Option<u64>,
    /// Test every this many iterations (absent: about ten tests in the run); at most 10000
    /// tests.
    #[schema(minimum = 1)]
    pub eval_every: Option<u64>,
    /// Episodes per test.
    #[schema(minimum = 1, maximum = 100000)]
    pub eval_episodes: Option<u32>,
}

/// The schema of a learner in a request: `"ALGO"`, `"ALGO:key=value,..."` or the object
/// form. The algorithms are the learner registry's.
pub fn learner_schema() -> Schema {
    let names: Vec<String> = crate::learn::ALGORITHMS
        .iter()
        .map(|(_, n)| regex_escape(n))
        .collect();
    let pattern = format!(
        "^({})(:[A-Za-z0-9_]+=[^,=]+(,[A-Za-z0-9_]+=[^,=]+)*)?$",
        names.join("|")
    );
    Schema::OneOf(
        OneOfBuilder::new()
            .item(
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .pattern(Some(pattern))
                    .examples(["minimax-q", "wolf-phc:exploration=0.05"]),
            )
            .item(RefOr::Ref(Ref::from_schema_name("LearnerSpec")))
            .description(Some(
                "A learner: `\"ALGO\"`, `\"ALGO:key=value,...\"` or `{\"algorithm\": ..., \
                 \"params\": {...}}`. A parameter the algorithm does not take is answered \
                 422 `invalid_learner`.",
            ))
            .build(),
    )
}

fn regex_escape(s: &str) -> String {
    s.chars()
        .flat_map(|c| {
            let special = ".+*?()[]{}|^$\\".contains(c);
            special.then_some('\\').into_iter().chain([c])
        })
        .collect()
}

/// A learner: `"ALGO"`, `"ALGO:key=value,..."` or `{"algorithm": ..., "params": {...}}`.
fn learner(role: &str, v: Value) -> Result<LearnerSpec, ApiError> {
    let bad = |m: String| {
        ApiError::new(
            axum::http::StatusCode::BAD_REQUEST,
            ErrorCode::InvalidLearner,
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
    pub matches: Vec<MatchView>,
}

/// `POST /v1/matches/{id}/reset`.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResetReply {
    /// The seat's first observation of the new episode.
    pub observation: Observation,
}

/// `GET /v1/policies`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PolicyList {
    /// Every policy the server can seat, oldest first.
    pub policies: Vec<PolicyView>,
}

/// `GET /v1/policies/{name}`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PolicyReply {
    /// The policy's description.
    pub policy: PolicyView,
    /// The full policy document, uploadable as it is.
    #[schema(value_type = crate::policy::PolicyFile)]
    pub document: Value,
}

/// `GET /v1/presets`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PresetList {
    /// The presets.
    pub presets: Vec<PresetView>,
}

/// `GET /v1/trainings`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrainingList {
    /// Every training job, oldest first.
    pub trainings: Vec<TrainingView>,
}

/// `POST /v1/tournaments`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "a JSON object: the `CreateTournamentRequest` schema of /openapi.json")]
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
    /// A preset (the default when neither `preset` nor `game` is given).
    #[schema(value_type = Option<Preset>)]
    pub preset: Option<String>,
    /// A full game spec instead of a preset.
    #[schema(value_type = Option<GameSpec>)]
    pub game: Option<Value>,
    /// Episodes per pairing (each entrant meets each other one in both roles).
    #[schema(minimum = 1, maximum = 100000)]
    pub episodes: Option<u32>,
    /// Seed of every pairing's draws; drawn when absent.
    pub seed: Option<u64>,
    /// Per-move deadline of matches with remote entrants; the server's default when absent.
    #[schema(minimum = 1, maximum = 600000)]
    pub move_deadline_ms: Option<u64>,
    /// How long a remote entrant may be away (no stream, no poll) before it forfeits its
    /// pairings; the server's default when absent.
    #[schema(maximum = 3600000)]
    pub grace_ms: Option<u64>,
    /// Two entrants or more, with distinct names.
    #[schema(min_items = 2, max_items = 128)]
    pub entrants: Vec<EntrantRequest>,
}

/// An entrant: exactly one of `policy`, `defender` with `invader`, `learner`, or
/// `"remote": true`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[serde(
    expecting = "an entrant: {\"name\": ..., and one of \"policy\": LABEL, \"defender\" with \"invader\", \"learner\": {\"algorithm\": ...}, \"remote\": true}"
)]
pub struct EntrantRequest {
    /// Its name: 1 to 64 letters, digits, `-`, `_`, `.`.
    #[schema(pattern = "^[A-Za-z0-9._-]{1,64}$")]
    pub name: String,
    /// A policy for both roles: a reference label (`nash`, `random`, `minimax-q`,
    /// `wolf-phc`, `q-learning`: the preset's reference policies) or, where one policy
    /// plays both roles, its name.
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
#[serde(
    expecting = "a learner: {\"algorithm\": \"minimax-q\"} (with optional \"params\", \"iterations\", \"opponent\")"
)]
pub struct LearnerEntrant {
    /// `ALGO` or `ALGO:key=value,...` (see `learner` of `POST /v1/trainings`).
    #[schema(schema_with = learner_schema)]
    pub algorithm: Value,
    /// Parameters (merged over those in `algorithm`).
    #[schema(value_type = Option<Object>)]
    pub params: Option<serde_json::Map<String, Value>>,
    /// Training iterations (per role against an opponent).
    #[schema(minimum = 1, maximum = 50000000)]
    pub iterations: Option<u64>,
    /// `"self"` (the default: self-play), a label or policy name for both roles, or
    /// `{"defender": ..., "invader": ...}`.
    #[schema(schema_with = opponent_schema)]
    pub opponent: Option<Value>,
}

/// The schema of a learner entrant's opponent.
pub fn opponent_schema() -> Schema {
    Schema::OneOf(
        OneOfBuilder::new()
            .item(ObjectBuilder::new().schema_type(Type::String))
            .item(
                ObjectBuilder::new()
                    .schema_type(Type::Object)
                    .property("defender", ObjectBuilder::new().schema_type(Type::String))
                    .required("defender")
                    .property("invader", ObjectBuilder::new().schema_type(Type::String))
                    .required("invader")
                    .additional_properties(Some(
                        utoipa::openapi::schema::AdditionalProperties::FreeForm(false),
                    )),
            )
            .item(ObjectBuilder::new().schema_type(Type::Null))
            .description(Some(
                "`\"self\"` (self-play), a policy for both roles, or one per role; null: self-play.",
            ))
            .build(),
    )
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
    let bad = |m: &str| {
        ApiError::new(
            axum::http::StatusCode::BAD_REQUEST,
            ErrorCode::InvalidEntrant,
            format!("entrant {:?}: {m}", e.name),
        )
    };
    let one_of = "an entrant has exactly one of \"policy\", \"defender\" with \"invader\", \"learner\", \"remote\": true";
    let remote = e.remote.unwrap_or(false);
    match (&e.policy, &e.defender, &e.invader, &e.learner, remote) {
        (Some(p), None, None, None, false) => Ok(EntrantKind::Policies {
            defender: p.clone(),
            invader: p.clone(),
        }),
        (None, Some(d), Some(i), None, false) => Ok(EntrantKind::Policies {
            defender: d.clone(),
            invader: i.clone(),
        }),
        (None, None, None, Some(l), false) => {
            let mut spec = learner(
                &format!("entrant {:?}: learner", e.name),
                l.algorithm.clone(),
            )?;
            if let Some(params) = &l.params {
                for (k, v) in params {
                    spec = spec.with(k, v.clone());
                }
            }
            let opponent = match &l.opponent {
                None | Some(Value::Null) => None,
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
                            "opponent is \"self\", a policy, or {\"defender\": ..., \"invader\": ...}",
                        ));
                    }
                },
                Some(_) => {
                    return Err(bad(
                        "opponent is \"self\", a policy, or {\"defender\": ..., \"invader\": ...}",
                    ));
                }
            };
            Ok(EntrantKind::learner(spec, l.iterations, opponent))
        }
        (None, None, None, None, true) => Ok(EntrantKind::Remote),
        _ => Err(bad(one_of)),
    }
}

/// `GET /v1/tournaments`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TournamentList {
    /// Newest first.
    pub tournaments: Vec<TournamentView>,
}

/// `GET /v1/tournaments` query.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "query parameters: see the operation in /openapi.json")]
#[into_params(parameter_in = Query)]
pub struct ListTournamentsQuery {
    /// At most this many, newest first.
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
}

/// `GET /v1/tournaments/{id}/next` query.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[serde(expecting = "query parameters: see the operation in /openapi.json")]
#[into_params(parameter_in = Query)]
pub struct NextMatchQuery {
    /// Wait this long for a match.
    #[param(maximum = 60000)]
    pub wait_ms: Option<u64>,
    /// Skip this match (the one just finished) if it is still offered.
    pub after: Option<String>,
}

impl TryFrom<StepBatchRequest> for Vec<u32> {
    type Error = ApiError;

    fn try_from(r: StepBatchRequest) -> Result<Vec<u32>, ApiError> {
        Ok(r.actions)
    }
}

impl TryFrom<ResetBatchRequest> for Option<u64> {
    type Error = ApiError;

    fn try_from(r: ResetBatchRequest) -> Result<Option<u64>, ApiError> {
        Ok(r.seed)
    }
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
    fn a_match_names_its_game_at_most_once_and_null_is_absent() {
        let seats = json!({"remote": true});
        let both =
            create(json!({"preset": "paper-2x2", "game": {}, "invader": seats, "defender": seats}));
        assert_eq!(both.unwrap_err().code(), ErrorCode::InvalidRequest);
        let neither = create(json!({"invader": seats, "defender": seats})).unwrap();
        assert!(matches!(neither.game, GameInput::Preset(p) if p == crate::app::defaults::PRESET));
        let null =
            create(json!({"preset": null, "game": null, "invader": seats, "defender": seats}));
        assert!(null.is_ok());
        let bad = create(json!({"game": {"width": 0}, "invader": seats, "defender": seats}));
        assert_eq!(bad.unwrap_err().code(), ErrorCode::InvalidSpec);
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
                ErrorCode::InvalidLearner
            );
        }
    }

    #[test]
    fn the_learner_pattern_matches_what_the_parser_takes() {
        let Schema::OneOf(one_of) = learner_schema() else {
            panic!("a oneOf")
        };
        let RefOr::T(Schema::Object(string)) = &one_of.items[0] else {
            panic!("the string form first")
        };
        let pattern = string.pattern.clone().unwrap();
        for (_, name) in crate::learn::ALGORITHMS {
            assert!(pattern.contains(&regex_escape(name)), "{pattern}");
            assert!(name.parse::<LearnerSpec>().is_ok(), "{name}");
        }
    }
}

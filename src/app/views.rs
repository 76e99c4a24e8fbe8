//! What the use cases return: plain data that both front ends render (REST serialises it
//! as JSON as it is; gRPC converts it to its messages).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::game::{Action, Cell, GameSpec, OutcomeKind, Role};
use crate::learn::{CurvePoint, LearnerSpec};
use crate::states::{
    BatchEntry, EntrantKindName, EpisodeOutcome, MatchStatus, RecordMode, SeatKind,
    TournamentStatus, TrainingStatus,
};

/// What one seat sees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Observation {
    /// The seat's role.
    pub role: Role,
    /// Episode number, from 1.
    pub episode: u32,
    /// Moves played in this episode.
    pub step: u32,
    /// The invader's cell.
    pub invader: Cell,
    /// The defender's cell.
    pub defender: Cell,
    /// The territory.
    pub territory: Cell,
    /// Dense id of the position (see the game core).
    pub state_id: u32,
    /// The actions this seat may send.
    pub legal_actions: Vec<Action>,
    /// Whether the episode is over (send reset for the next one).
    pub done: bool,
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OutcomeView {
    /// capture, invasion or truncated.
    pub kind: OutcomeKind,
    /// Manhattan distance from the invader to the territory at the end.
    pub distance: u32,
}

/// Both actions of a joint move.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JointActions {
    /// The invader's action.
    pub invader: Action,
    /// The defender's action.
    pub defender: Action,
}

/// The result of one seat's step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StepResult {
    /// The seat's observation after the move.
    pub observation: Observation,
    /// The seat's reward for the move.
    pub reward: f64,
    /// Whether the move ended the episode.
    pub done: bool,
    /// How the episode ended, when it did.
    pub outcome: Option<OutcomeView>,
    /// Both actions of the move.
    pub actions: JointActions,
    /// Seats whose action was missing at the deadline and replaced by the default action.
    pub timeouts: Vec<Role>,
    /// The match status after the move (`open`, or `forfeited` when a seat lost by
    /// timeouts, `finished` after a tournament match's last episode).
    pub match_status: MatchStatus,
}

/// A remote seat's credentials, returned once at creation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SeatToken {
    /// Send as `Authorization: Bearer <token>` (REST) or `authorization` metadata (gRPC).
    pub token: String,
}

/// A new match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CreatedMatch {
    /// The match id.
    pub id: String,
    /// One token per remote seat.
    pub seats: BTreeMap<Role, SeatToken>,
    /// The first observation of the first remote seat (the invader's when both are remote).
    pub observation: Observation,
    /// The first observation of every remote seat.
    pub observations: BTreeMap<Role, Observation>,
}

/// A batch of matches as anyone may see it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BatchView {
    /// The batch id.
    pub id: String,
    /// The agent's seat in every match.
    pub role: Role,
    /// The preset name, or `custom`.
    pub game_name: String,
    /// The game spec in full.
    #[schema(value_type = GameSpec)]
    pub game: serde_json::Value,
    /// Its matches, in column order.
    pub match_ids: Vec<String>,
    /// The opponent's policy id in each match.
    pub opponents: Vec<String>,
    /// What is kept of each finished episode.
    pub record: RecordMode,
    /// The seed of match 0 (match i's starts draw from `seed + i`).
    pub seed: u64,
    /// Whether the opponents' moves draw from the seeds too (see `MatchView`).
    #[serde(default)]
    pub reproducible: bool,
    /// The agent's actions: action index k in a step means `actions[k]`.
    pub actions: Vec<Action>,
    /// The opponent's actions, which `opponent_action` indexes.
    pub opponent_actions: Vec<Action>,
    /// Matches still open.
    pub open_matches: u32,
    /// Steps played (messages, not match steps).
    pub steps: u64,
    /// Unix milliseconds.
    pub created_at_ms: i64,
}

/// Why one match of a batch did not move.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BatchMatchError {
    /// Its column.
    pub index: u32,
    /// The stable error code, e.g. `match_over`.
    pub code: String,
    /// What happened.
    pub message: String,
}

/// One batch reply's columns: entry i of every list is match i.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BatchObservations {
    /// What happened to each match.
    pub entry: Vec<BatchEntry>,
    /// Dense id of the position: invader_cell * cells + defender_cell, a cell being
    /// y * width + x.
    pub state_id: Vec<u32>,
    /// Episode number, from 1.
    pub episode: Vec<u32>,
    /// Moves played in the episode.
    pub step: Vec<u32>,
    /// The agent's reward for the move (0 unless `moved`).
    pub reward: Vec<f64>,
    /// The move ended the episode by capture or invasion.
    pub terminated: Vec<bool>,
    /// The move ended the episode at the game's `max_steps`.
    pub truncated: Vec<bool>,
    /// How the episode ended (null unless terminated or truncated).
    pub outcome: Vec<Option<OutcomeKind>>,
    /// The invader's distance to the territory at the end (0 unless terminated or
    /// truncated).
    pub distance: Vec<u32>,
    /// The opponent's action index for the move (0 unless `moved`).
    pub opponent_action: Vec<u32>,
    /// The invader's cell.
    pub invader: Vec<Cell>,
    /// The defender's cell.
    pub defender: Vec<Cell>,
    /// Why the `over` entries did not move.
    pub errors: Vec<BatchMatchError>,
}

/// A new batch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CreatedBatch {
    /// The batch.
    pub batch: BatchView,
    /// The batch's token, returned only here: send it as `Authorization: Bearer <token>`.
    /// It is also the seat token of each of its matches.
    pub token: String,
    /// Every match's first observation.
    pub observations: BatchObservations,
}

/// A seat as others see it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SeatView {
    /// Who sits in the seat.
    pub kind: SeatKind,
    /// The policy's name, for a policy seat.
    pub policy: Option<String>,
    /// The policy's id, for a policy seat.
    pub policy_id: Option<String>,
    /// Moves this seat missed (default action played).
    pub timeouts: u32,
    /// Moves missed in a row now.
    pub consecutive_timeouts: u32,
    /// Whether this seat lost the match by timeouts.
    pub forfeited: bool,
}

/// The running score of a match.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Score {
    /// Finished episodes (capture, invasion, truncated).
    pub episodes: u32,
    /// Captures.
    pub captures: u32,
    /// Invasions.
    pub invasions: u32,
    /// Truncations.
    pub truncations: u32,
    /// Episodes left unfinished (reset, close, expiry).
    pub abandoned: u32,
    /// Sum of the terminal distances of the finished episodes.
    pub total_distance: u64,
    /// Mean terminal distance of the finished episodes (null before the first).
    pub mean_distance: Option<f64>,
}

/// A match as anyone may see it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MatchView {
    /// The match id.
    pub id: String,
    /// Where the match stands.
    pub status: MatchStatus,
    /// The preset name, or `custom`.
    pub game_name: String,
    /// The game spec in full.
    #[schema(value_type = GameSpec)]
    pub game: serde_json::Value,
    /// The seats.
    pub seats: BTreeMap<Role, SeatView>,
    /// The public seed: it fixes every episode's start (the `Pcg64Mcg` stream of this
    /// seed, one start drawn an episode). It reproduces the server seats' moves only when
    /// `reproducible`.
    pub seed: u64,
    /// Whether the server seats' moves draw from the seed (`reproducible: true` at
    /// creation: such a match is never rated nor part of a tournament). Otherwise they
    /// draw from ChaCha20 keyed by a secret of 256 bits that nobody outside the server
    /// knows while the match is open.
    #[serde(default)]
    pub reproducible: bool,
    /// The hex key of the server seats' ChaCha20 draws (one `u64` a draw, from word 0):
    /// shown once the match is over, so that it can be reproduced exactly (or always,
    /// for a reproducible match, whose key derives from its seed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub draw_secret: Option<String>,
    /// Per-move deadline.
    pub move_deadline_ms: u64,
    /// Current episode number.
    pub episode: u32,
    /// Moves in the current episode.
    pub step: u32,
    /// Positions now.
    pub invader: Cell,
    /// Positions now.
    pub defender: Cell,
    /// Whether the current episode is over.
    pub done: bool,
    /// The score so far.
    pub score: Score,
    /// The seat that forfeited, if any.
    pub forfeited_by: Option<Role>,
    /// Unix milliseconds.
    pub created_at_ms: i64,
    /// Unix milliseconds.
    pub updated_at_ms: i64,
}

/// Both positions at one moment of an episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TrailPoint {
    /// The invader's cell.
    pub invader: Cell,
    /// The defender's cell.
    pub defender: Cell,
}

/// A match as a watcher sees it after each move: the match, the positions of the current
/// (or just finished) episode from its start, and the last joint move.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LiveMatchView {
    /// The match.
    #[serde(flatten)]
    pub info: MatchView,
    /// Positions of the current episode: the start, then one per move.
    pub trail: Vec<TrailPoint>,
    /// The last joint move of the episode, if any.
    pub last_move: Option<MoveView>,
}

/// One joint move in a replay.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MoveView {
    /// The invader's action.
    pub invader: Action,
    /// The defender's action.
    pub defender: Action,
    /// Seats whose default action was played because they missed the deadline.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub timeouts: Vec<Role>,
}

/// One episode in a replay.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EpisodeView {
    /// Episode number, from 1.
    pub number: u32,
    /// Where it started: invader cell.
    pub invader_start: Cell,
    /// Where it started: defender cell.
    pub defender_start: Cell,
    /// The joint moves in order.
    pub moves: Vec<MoveView>,
    /// How it ended; null while it is being played.
    pub outcome: Option<EpisodeOutcome>,
    /// Terminal distance (for finished episodes).
    pub distance: Option<u32>,
}

/// Everything needed to replay a match exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReplayView {
    /// The match id.
    pub id: String,
    /// The game spec.
    #[schema(value_type = GameSpec)]
    pub game: serde_json::Value,
    /// Every episode, finished ones first, the current one last when it has moves.
    pub episodes: Vec<EpisodeView>,
}

/// A stored policy's description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PolicyView {
    /// Stable id.
    pub id: String,
    /// Unique name, e.g. `paper-6x6/defender/minimax-q`.
    pub name: String,
    /// The preset it plays, or `custom`.
    pub game: String,
    /// Its role.
    pub role: Role,
    /// The algorithm that made it.
    pub algorithm: String,
    /// Whether the server built it at first start.
    pub reference: bool,
    /// How much a best responder gains against it over the game value (exact).
    pub exploitability: Option<f64>,
    /// How much a best responder gains against it over the game value, averaged over
    /// every valid start of the grid, each equally likely (exact; absent when the game is
    /// too large to solve).
    pub exploitability_all_starts: Option<f64>,
    /// The starts it was trained from: `random` (every valid start) or `game` (the game's
    /// own); absent for policies that were not trained here.
    pub starts: Option<String>,
    /// The version of the reference set it belongs to (references built from version 2
    /// on; older ones were renamed `NAME@vN`).
    pub reference_version: Option<u32>,
    /// Why a reference stops short of its targets, with the figure.
    pub note: Option<String>,
    /// Content hash.
    pub hash: String,
    /// Training iterations.
    pub iterations: u64,
    /// Training seed.
    pub seed: u64,
    /// Learner parameters.
    pub parameters: serde_json::Value,
    /// Unix milliseconds.
    pub created_at_ms: i64,
}

/// A training job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TrainingView {
    /// Job id.
    pub id: String,
    /// Where the job stands.
    pub status: TrainingStatus,
    /// The preset or `custom`.
    pub game: String,
    /// The defender's learner.
    pub defender: LearnerSpec,
    /// The invader's learner.
    pub invader: LearnerSpec,
    /// Iterations asked for.
    pub iterations: u64,
    /// Seed.
    pub seed: u64,
    /// Iterations done.
    pub done: u64,
    /// The learning curve so far (complete when finished).
    pub curve: Vec<CurvePoint>,
    /// The trained defender policy's id (when finished).
    pub defender_policy: Option<String>,
    /// The trained invader policy's id (when finished).
    pub invader_policy: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
    /// Unix milliseconds.
    pub created_at_ms: i64,
    /// Unix milliseconds.
    pub updated_at_ms: i64,
}

/// A training job as its creation returns it: the job and its owner's token.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CreatedTraining {
    /// The job.
    #[serde(flatten)]
    pub training: TrainingView,
    /// The owner's token, returned only here: it cancels the job (`Authorization:
    /// Bearer`). The server keeps only its SHA-256.
    pub owner_token: String,
}

/// The exact solution of a game.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SolutionView {
    /// The preset or `custom`.
    pub game_name: String,
    /// The spec.
    #[schema(value_type = GameSpec)]
    pub game: serde_json::Value,
    /// The defender's value at the start (discounted).
    pub value: f64,
    /// The invader's value (the negation).
    pub invader_value: f64,
    /// The defender's Nash policy at the start (null for random starts).
    pub defender_policy: Option<BTreeMap<String, f64>>,
    /// The invader's Nash policy at the start.
    pub invader_policy: Option<BTreeMap<String, f64>>,
    /// Live states.
    pub states: usize,
    /// Shapley sweeps.
    pub sweeps: usize,
    /// The guaranteed error bound on every value.
    pub tolerance: f64,
}

/// A preset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PresetView {
    /// Its name.
    pub name: String,
    /// Its spec.
    #[schema(value_type = GameSpec)]
    pub game: serde_json::Value,
}

/// A value for each role.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PerRole<T> {
    /// As defender.
    pub defender: T,
    /// As invader.
    pub invader: T,
}

/// Pairings played so far and in all.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Progress {
    /// Pairings stored.
    pub done: u32,
    /// Pairings in the schedule.
    pub total: u32,
    /// Pairings stored as failed (a fault of the server; they count for no one).
    pub failed: u32,
}

/// A tournament entrant as anyone sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EntrantView {
    /// Its name.
    pub name: String,
    /// What the entrant is.
    pub kind: EntrantKindName,
    /// The policy it defends with (id), once known.
    pub defender: Option<String>,
    /// The policy it invades with (id), once known.
    pub invader: Option<String>,
    /// For a learner: its algorithm and parameters.
    pub learner: Option<LearnerSpec>,
    /// For a remote entrant: whether an agent is connected now.
    pub connected: Option<bool>,
    /// Its exploitability in each role (the exact computation), for server-side entrants.
    pub exploitability: PerRole<Option<f64>>,
}

/// A tournament with its standings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TournamentView {
    /// Its id.
    pub id: String,
    /// Where the tournament stands (`pending` while learners train and exploitability is
    /// computed).
    pub status: TournamentStatus,
    /// The preset name, or `custom`.
    pub game_name: String,
    /// The game spec in full.
    #[schema(value_type = GameSpec)]
    pub game: serde_json::Value,
    /// Episodes per pairing.
    pub episodes: u32,
    /// The seed every pairing's draws derive from.
    pub seed: u64,
    /// Per-move deadline of matches with remote entrants.
    pub move_deadline_ms: u64,
    /// How long a remote entrant may be away before its pairings are forfeited.
    pub grace_ms: u64,
    /// Pairings done and in all.
    pub progress: Progress,
    /// The mean terminal distance of exact Nash play from the start: the line a
    /// defender's episode must pass to count as a win in the ratings.
    pub nash_distance: Option<f64>,
    /// The entrants, in entry order.
    pub entrants: Vec<EntrantView>,
    /// Standings per role.
    pub standings: PerRole<Vec<crate::tournament::Standing>>,
    /// Mean distance of every pairing played (row defends, column invades).
    pub pairwise: crate::tournament::Pairwise,
    /// Why it failed, for a failed tournament.
    pub error: Option<String>,
    /// Unix milliseconds.
    pub created_at_ms: i64,
    /// Unix milliseconds.
    pub updated_at_ms: i64,
}

/// An entrant as its creator sees it: with the token of a remote entrant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CreatedEntrant {
    /// Its name.
    pub name: String,
    /// What the entrant is.
    pub kind: EntrantKindName,
    /// A remote entrant's token (send as `authorization: Bearer <token>`); given only here.
    pub token: Option<String>,
}

/// A tournament just created.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CreatedTournament {
    /// Its id.
    pub id: String,
    /// Its status (pending).
    pub status: TournamentStatus,
    /// The entrants, with the tokens of remote ones.
    pub entrants: Vec<CreatedEntrant>,
    /// The owner's token, returned only here: it cancels the tournament
    /// (`Authorization: Bearer`). The server keeps only its SHA-256.
    pub owner_token: String,
}

/// A match a remote entrant is to play.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Assignment {
    /// The tournament.
    pub tournament_id: String,
    /// The match (play it with the match endpoints or the Play stream).
    pub match_id: String,
    /// The seat's token in that match.
    pub token: String,
    /// The entrant's role in the match.
    pub role: Role,
    /// The other entrant.
    pub opponent: String,
    /// Episodes the match lasts.
    pub episodes: u32,
    /// Per-move deadline.
    pub move_deadline_ms: u64,
    /// The pairing's number in the schedule.
    pub pairing: u32,
}

/// The answer to a remote entrant asking for its next match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct NextMatch {
    /// The tournament's status; when it is finished, cancelled or failed, no match comes.
    pub status: TournamentStatus,
    /// The entrant asking.
    pub entrant: String,
    /// The match to play now, if one is waiting.
    #[serde(rename = "match")]
    pub assignment: Option<Assignment>,
}

/// A pairing that started or finished, as tournament events carry it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PairingEvent {
    /// The tournament.
    pub tournament_id: String,
    /// The pairing's number in the schedule.
    pub pairing: u32,
    /// The defending entrant.
    pub defender: String,
    /// The invading entrant.
    pub invader: String,
    /// The match that plays it (none for pairings played in process or forfeited unplayed).
    pub match_id: Option<String>,
    /// For a finished pairing: what it produced.
    pub result: Option<crate::tournament::PairingResult>,
}

//! Documentation-only mirrors of the JSON bodies that REST sends as they come from the use
//! cases (`crate::app::views`) and of the game and learner specs. They are never built:
//! they exist so that `/openapi.json` describes the real shapes. The view types stay free
//! of OpenAPI derives on purpose (the use-case layer knows no transport); the tests in
//! `tests/http.rs` check every mirrored view against the bodies the server really sends,
//! so a field added to a view and not here fails a test.

use std::collections::BTreeMap;

use utoipa::ToSchema;

/// A player's role.
#[derive(ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Wants to reach the territory.
    Invader,
    /// Guards the territory.
    Defender,
}

/// A move. Moving off the grid leaves the player where it is.
#[derive(ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// `y - 1`.
    Up,
    /// `y + 1`.
    Down,
    /// `x - 1`.
    Left,
    /// `x + 1`.
    Right,
    /// No move.
    Stay,
}

/// How a move left the episode.
#[derive(ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum OutcomeKind {
    /// The game goes on.
    Ongoing,
    /// The defender caught the invader.
    Capture,
    /// The invader reached the territory.
    Invasion,
    /// The step cap was reached.
    Truncated,
}

/// A grid cell `[x, y]`: `x` is the column (0 = left), `y` the row (0 = top).
#[derive(ToSchema)]
#[schema(value_type = Vec<u8>, min_items = 2, max_items = 2, example = json!([0, 5]))]
pub struct Cell(pub Vec<u8>);

/// A start: a fixed cell `[x, y]` or `"random"`.
#[derive(ToSchema)]
#[serde(untagged)]
pub enum Start {
    /// Always this cell.
    Fixed(Cell),
    /// Drawn uniformly among the valid starts.
    Random(RandomStart),
}

/// The word `random`.
#[derive(ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum RandomStart {
    /// Drawn at random.
    Random,
}

/// Where the defender captures from.
#[derive(ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Capture {
    /// The 3x3 block around the defender.
    Neighbourhood,
    /// The defender's own cell.
    SameCell,
}

/// A game specification (GAME.md). Unknown fields are refused; a bad value is a 400
/// `invalid_spec` whose message names the field.
#[derive(ToSchema)]
#[schema(example = json!({
    "width": 6, "height": 6, "territory": [4, 4],
    "invader_start": [0, 0], "defender_start": [0, 5]
}))]
pub struct GameSpec {
    /// Grid width, 1 to 64.
    pub width: u32,
    /// Grid height, 1 to 64.
    pub height: u32,
    /// The territory's cell.
    pub territory: Cell,
    /// The invader's start.
    pub invader_start: Start,
    /// The defender's start.
    pub defender_start: Start,
    /// Capture region (default `neighbourhood`).
    pub capture: Option<Capture>,
    /// The invader's actions (default the four moves).
    pub invader_actions: Option<Vec<Action>>,
    /// The defender's actions (default the four moves).
    pub defender_actions: Option<Vec<Action>>,
    /// Reward of an invasion (default 10).
    pub invasion_reward: Option<f64>,
    /// Discount (default 0.9).
    pub discount: Option<f64>,
    /// Step cap of an episode (default 200).
    pub max_steps: Option<u32>,
}

/// A learning or fixed algorithm.
#[derive(ToSchema)]
pub enum Algorithm {
    /// Minimax-Q.
    #[serde(rename = "minimax-q")]
    MinimaxQ,
    /// WoLF-PHC.
    #[serde(rename = "wolf-phc")]
    WolfPhc,
    /// Policy hill-climbing.
    #[serde(rename = "phc")]
    Phc,
    /// Independent Q-learning.
    #[serde(rename = "q-learning")]
    QLearning,
    /// Uniform random.
    #[serde(rename = "random")]
    Random,
    /// The exact Nash policy.
    #[serde(rename = "nash")]
    Nash,
    /// The paper's fixed invader.
    #[serde(rename = "fixed-0.8-right")]
    FixedRight08,
}

/// An algorithm and the parameters that differ from its defaults.
#[derive(ToSchema)]
pub struct LearnerSpec {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Parameters (omitted ones take the algorithm's defaults).
    #[schema(value_type = Object)]
    pub params: Option<serde_json::Value>,
}

/// A learner in a request: `"ALGO"`, `"ALGO:key=value,..."` or a [`LearnerSpec`].
#[derive(ToSchema)]
#[serde(untagged)]
pub enum Learner {
    /// `minimax-q`, `wolf-phc:delta_win=0.1`, ...
    #[schema(example = "minimax-q")]
    Name(String),
    /// The object form.
    Spec(LearnerSpec),
}

/// What one seat sees.
#[derive(ToSchema)]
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
    /// Dense id of the position.
    pub state_id: u32,
    /// The actions this seat may send.
    pub legal_actions: Vec<Action>,
    /// Whether the episode is over (reset for the next one).
    pub done: bool,
}

/// How an episode ended.
#[derive(ToSchema)]
pub struct OutcomeView {
    /// capture, invasion or truncated.
    pub kind: OutcomeKind,
    /// Manhattan distance from the invader to the territory at the end.
    pub distance: u32,
}

/// Both actions of a joint move.
#[derive(ToSchema)]
pub struct JointActions {
    /// The invader's action.
    pub invader: Action,
    /// The defender's action.
    pub defender: Action,
}

/// The result of one seat's step.
#[derive(ToSchema)]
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
    /// Seats whose action was missing at the deadline (their default action was played).
    pub timeouts: Vec<Role>,
    /// `open`, or `forfeited` when a seat lost by timeouts.
    pub match_status: String,
}

/// A remote seat's credentials, returned once.
#[derive(ToSchema)]
pub struct SeatToken {
    /// Send as `Authorization: Bearer <token>`.
    pub token: String,
}

/// One token per remote seat.
#[derive(ToSchema)]
pub struct SeatTokens {
    /// Present when the invader is remote.
    pub invader: Option<SeatToken>,
    /// Present when the defender is remote.
    pub defender: Option<SeatToken>,
}

/// The first observation of each remote seat.
#[derive(ToSchema)]
pub struct SeatObservations {
    /// Present when the invader is remote.
    pub invader: Option<Observation>,
    /// Present when the defender is remote.
    pub defender: Option<Observation>,
}

/// A new match.
#[derive(ToSchema)]
pub struct CreatedMatch {
    /// The match id.
    pub id: String,
    /// One token per remote seat.
    pub seats: SeatTokens,
    /// The first observation of the first remote seat (the invader's when both are remote).
    pub observation: Observation,
    /// The first observation of every remote seat.
    pub observations: SeatObservations,
}

/// A seat as anyone sees it.
#[derive(ToSchema)]
pub struct SeatView {
    /// `remote` or `policy`.
    pub kind: String,
    /// The policy's name, for a policy seat.
    pub policy: Option<String>,
    /// The policy's id, for a policy seat.
    pub policy_id: Option<String>,
    /// Moves this seat missed.
    pub timeouts: u32,
    /// Moves missed in a row now.
    pub consecutive_timeouts: u32,
    /// Whether this seat lost the match by timeouts.
    pub forfeited: bool,
}

/// Both seats.
#[derive(ToSchema)]
pub struct MatchSeats {
    /// The invader's seat.
    pub invader: SeatView,
    /// The defender's seat.
    pub defender: SeatView,
}

/// The running score of a match.
#[derive(ToSchema)]
pub struct Score {
    /// Finished episodes.
    pub episodes: u32,
    /// Captures.
    pub captures: u32,
    /// Invasions.
    pub invasions: u32,
    /// Truncations.
    pub truncations: u32,
    /// Episodes left unfinished.
    pub abandoned: u32,
    /// Sum of the terminal distances.
    pub total_distance: u64,
    /// Mean terminal distance (null before the first finished episode).
    pub mean_distance: Option<f64>,
}

/// A match.
#[derive(ToSchema)]
pub struct MatchView {
    /// The match id.
    pub id: String,
    /// open, finished, closed, abandoned, interrupted or forfeited.
    pub status: String,
    /// The preset name, or `custom`.
    pub game_name: String,
    /// The game spec in full.
    pub game: GameSpec,
    /// The seats.
    pub seats: MatchSeats,
    /// The seed of the server's draws.
    pub seed: u64,
    /// Per-move deadline.
    pub move_deadline_ms: u64,
    /// Current episode number.
    pub episode: u32,
    /// Moves in the current episode.
    pub step: u32,
    /// The invader's cell now.
    pub invader: Cell,
    /// The defender's cell now.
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

/// One joint move of a replay.
#[derive(ToSchema)]
pub struct MoveView {
    /// The invader's action.
    pub invader: Action,
    /// The defender's action.
    pub defender: Action,
    /// Seats whose default action was played (absent when none).
    pub timeouts: Option<Vec<Role>>,
}

/// One episode of a replay.
#[derive(ToSchema)]
pub struct EpisodeView {
    /// Episode number, from 1.
    pub number: u32,
    /// The invader's start.
    pub invader_start: Cell,
    /// The defender's start.
    pub defender_start: Cell,
    /// The joint moves in order.
    pub moves: Vec<MoveView>,
    /// capture, invasion, truncated or abandoned; null while being played.
    pub outcome: Option<String>,
    /// Terminal distance of a finished episode.
    pub distance: Option<u32>,
}

/// Everything needed to replay a match exactly.
#[derive(ToSchema)]
pub struct ReplayView {
    /// The match id.
    pub id: String,
    /// The game spec.
    pub game: GameSpec,
    /// Every episode, finished ones first, the current one last when it has moves.
    pub episodes: Vec<EpisodeView>,
}

/// A stored policy.
#[derive(ToSchema)]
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
    /// How much a best responder gains against it over the game value.
    pub exploitability: Option<f64>,
    /// Content hash.
    pub hash: String,
    /// Training iterations.
    pub iterations: u64,
    /// Training seed.
    pub seed: u64,
    /// Learner parameters.
    #[schema(value_type = Object)]
    pub parameters: serde_json::Value,
    /// Unix milliseconds.
    pub created_at_ms: i64,
}

/// One test during learning.
#[derive(ToSchema)]
pub struct CurvePoint {
    /// Iterations done when the test ran.
    pub iteration: u64,
    /// Mean terminal distance over the test episodes.
    pub mean_distance: f64,
    /// Fraction ending in a capture.
    pub capture_rate: f64,
    /// Fraction ending in an invasion.
    pub invasion_rate: f64,
    /// Fraction reaching the step cap.
    pub truncation_rate: f64,
    /// The defender's policy at the start state.
    pub defender_start: Vec<f64>,
    /// The invader's policy at the start state.
    pub invader_start: Vec<f64>,
}

/// A training job.
#[derive(ToSchema)]
pub struct TrainingView {
    /// Job id.
    pub id: String,
    /// queued, running, finished, failed or interrupted.
    pub status: String,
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
    /// The learning curve so far.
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

/// The exact solution of a game.
#[derive(ToSchema)]
pub struct SolutionView {
    /// The preset or `custom`.
    pub game_name: String,
    /// The spec.
    pub game: GameSpec,
    /// The defender's value at the start (discounted).
    pub value: f64,
    /// The invader's value.
    pub invader_value: f64,
    /// The defender's Nash policy at the start, by action (null for random starts).
    pub defender_policy: Option<BTreeMap<String, f64>>,
    /// The invader's Nash policy at the start, by action.
    pub invader_policy: Option<BTreeMap<String, f64>>,
    /// Live states.
    pub states: usize,
    /// Shapley sweeps.
    pub sweeps: usize,
    /// The guaranteed error bound on every value.
    pub tolerance: f64,
}

/// A preset.
#[derive(ToSchema)]
pub struct PresetView {
    /// Its name.
    pub name: String,
    /// Its spec.
    pub game: GameSpec,
}

/// A value per role.
#[derive(ToSchema)]
pub struct PerRoleNumber {
    /// As defender.
    pub defender: Option<f64>,
    /// As invader.
    pub invader: Option<f64>,
}

/// Pairings done and in all.
#[derive(ToSchema)]
pub struct Progress {
    /// Pairings stored.
    pub done: u32,
    /// Pairings in the schedule.
    pub total: u32,
}

/// A tournament entrant.
#[derive(ToSchema)]
pub struct EntrantView {
    /// Its name.
    pub name: String,
    /// policy, learner or remote.
    pub kind: String,
    /// The policy it defends with (id), once known.
    pub defender: Option<String>,
    /// The policy it invades with (id), once known.
    pub invader: Option<String>,
    /// A learner's algorithm and parameters.
    pub learner: Option<LearnerSpec>,
    /// A remote entrant: whether an agent is connected now.
    pub connected: Option<bool>,
    /// Exploitability in each role (exact), for server-side entrants.
    pub exploitability: PerRoleNumber,
}

/// One row of a role's standings.
#[derive(ToSchema)]
pub struct Standing {
    /// The entrant.
    pub name: String,
    /// Episodes played in this role.
    pub episodes: u32,
    /// Mean terminal distance.
    pub mean_distance: Option<f64>,
    /// 95% confidence interval of the mean (normal approximation), `[low, high]`.
    pub ci95: Option<Vec<f64>>,
    /// Share of episodes ended by a capture.
    pub capture_rate: Option<f64>,
    /// Share ended by an invasion.
    pub invasion_rate: Option<f64>,
    /// Share ended by the step cap.
    pub truncation_rate: Option<f64>,
    /// Moves missed in this role.
    pub timeouts: u32,
    /// Pairings forfeited in this role.
    pub forfeits: u32,
    /// Bradley-Terry rating in this role (logits; all ratings sum to zero).
    pub rating: Option<f64>,
    /// Its standard error.
    pub rating_se: Option<f64>,
    /// Exploitability in this role, when the server knows the policy.
    pub exploitability: Option<f64>,
}

/// Standings per role.
#[derive(ToSchema)]
pub struct StandingsPerRole {
    /// Defenders, best (highest mean distance) first.
    pub defender: Vec<Standing>,
    /// Invaders, best (lowest mean distance) first.
    pub invader: Vec<Standing>,
}

/// Mean distance of every pairing: row = the defending entrant, column = the invader.
#[derive(ToSchema)]
pub struct Pairwise {
    /// Entrant names (rows and columns).
    pub entrants: Vec<String>,
    /// `mean_distance[d][i]`, null when not played.
    pub mean_distance: Vec<Vec<Option<f64>>>,
}

/// A tournament with its standings.
#[derive(ToSchema)]
pub struct TournamentView {
    /// Its id.
    pub id: String,
    /// pending, running, finished, cancelled or failed.
    pub status: String,
    /// The preset or `custom`.
    pub game_name: String,
    /// The game.
    pub game: GameSpec,
    /// Episodes per pairing.
    pub episodes: u32,
    /// The seed.
    pub seed: u64,
    /// Per-move deadline of matches with remote entrants.
    pub move_deadline_ms: u64,
    /// How long a remote entrant may be away before it forfeits.
    pub grace_ms: u64,
    /// Pairings done and in all.
    pub progress: Progress,
    /// Mean terminal distance of exact Nash play: the line a defender must pass to win an episode in the ratings.
    pub nash_distance: Option<f64>,
    /// The entrants.
    pub entrants: Vec<EntrantView>,
    /// Standings per role.
    pub standings: StandingsPerRole,
    /// The pairwise matrix.
    pub pairwise: Pairwise,
    /// Why it failed.
    pub error: Option<String>,
    /// Unix milliseconds.
    pub created_at_ms: i64,
    /// Unix milliseconds.
    pub updated_at_ms: i64,
}

/// An entrant just created, with a remote entrant's token.
#[derive(ToSchema)]
pub struct CreatedEntrant {
    /// Its name.
    pub name: String,
    /// policy, learner or remote.
    pub kind: String,
    /// A remote entrant's token, given only here.
    pub token: Option<String>,
}

/// A tournament just created.
#[derive(ToSchema)]
pub struct CreatedTournament {
    /// Its id.
    pub id: String,
    /// pending.
    pub status: String,
    /// The entrants, with the tokens of remote ones.
    pub entrants: Vec<CreatedEntrant>,
}

/// A match a remote entrant is to play.
#[derive(ToSchema)]
pub struct Assignment {
    /// The tournament.
    pub tournament_id: String,
    /// The match: play it with `/v1/matches/{id}/step` and `/reset`.
    pub match_id: String,
    /// The seat's token in that match.
    pub token: String,
    /// The entrant's role.
    pub role: Role,
    /// The other entrant.
    pub opponent: String,
    /// Episodes the match lasts.
    pub episodes: u32,
    /// Per-move deadline.
    pub move_deadline_ms: u64,
    /// The pairing's number.
    pub pairing: u32,
}

/// The next match of a remote entrant.
#[derive(ToSchema)]
pub struct NextMatch {
    /// The tournament's status; once final, no match comes.
    pub status: String,
    /// The entrant asking.
    pub entrant: String,
    /// The match to play now, or null when none came within the wait.
    #[serde(rename = "match")]
    pub assignment: Option<Assignment>,
}

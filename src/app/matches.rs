//! Matches: create, step (simultaneous moves, deadlines, timeouts, forfeits), reset, get,
//! replay, close, expiry.
//!
//! Each open match is one `std::sync::Mutex<MatchState>`: every critical section is a
//! few table look-ups, never an `.await`. A seat whose opponent is remote waits for the
//! move on a `watch` channel that carries the number of the last *committed* move, so no
//! one sees a move that ends an episode before the episode is in the database.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Duration;

use serde::Deserialize;
use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::Instant;

use super::error::{AppError, ErrorKind};
use super::views::{
    CreatedMatch, EpisodeView, JointActions, LiveMatchView, MatchView, MoveView, Observation,
    OutcomeView, ReplayView, Score, SeatToken, SeatView, StepResult, TrailPoint,
};
use super::{App, GameInput, StoredPolicy, game_name, now_ms, random_hex};
use crate::game::{Action, Game, OutcomeKind, Role, StateId};
use crate::rng::{TerritoryRng, sample, seeded};
use crate::store::{EpisodeRecord, MatchRecord, Store};

/// Consecutive missed deadlines that forfeit a match.
pub const FORFEIT_AFTER: u32 = 3;

/// How often a finished episode also rewrites the match's summary record.
const RECORD_EVERY: Duration = Duration::from_secs(1);

/// Resolved moves kept for seats that read their result late.
const RECENT_MOVES: usize = 8;

/// Who sits in a seat.
#[derive(Clone, Debug, PartialEq)]
pub enum SeatRequest {
    /// A remote agent, which gets a token.
    Remote,
    /// A server policy, by id or name.
    Policy(String),
}

/// A request to open a match.
#[derive(Clone, Debug)]
pub struct CreateMatch {
    /// The game.
    pub game: GameInput,
    /// The invader's seat.
    pub invader: SeatRequest,
    /// The defender's seat.
    pub defender: SeatRequest,
    /// Seed of the server's draws (random starts, server policies); drawn when absent.
    pub seed: Option<u64>,
    /// Per-move deadline in milliseconds (the server's default when absent).
    pub move_deadline_ms: Option<u64>,
    /// A match the server paces (tournament matches); `None`: the seats pace it.
    pub paced: Option<Paced>,
}

/// How the server paces a match: it enforces the move deadline on every seat (a seat
/// whose action is missing plays its default action and the timeout is recorded, also
/// when no other seat waits), starts each next episode itself (a reset then only returns
/// the new episode's observation), and finishes the match after `episodes` episodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Paced {
    /// Episodes to play.
    pub episodes: u32,
}

fn slot(role: Role) -> usize {
    match role {
        Role::Invader => 0,
        Role::Defender => 1,
    }
}

const ROLES: [Role; 2] = [Role::Invader, Role::Defender];

#[derive(Debug)]
enum SeatKind {
    Remote { token: String },
    Policy(Arc<StoredPolicy>),
}

#[derive(Debug)]
struct Seat {
    kind: SeatKind,
    timeouts: u32,
    consecutive: u32,
}

/// One joint move as recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
struct MoveRec {
    /// Action indices, invader then defender.
    a: [u8; 2],
    /// Which seats timed out.
    t: [bool; 2],
}

#[derive(Clone, Debug)]
struct Resolved {
    seq: u64,
    actions: [usize; 2],
    timeouts: [bool; 2],
    kind: OutcomeKind,
    distance: u32,
    defender_reward: f64,
    episode: u32,
    step: u32,
    state: StateId,
    status: &'static str,
}

#[derive(Debug)]
struct MatchState {
    id: String,
    game: Arc<Game>,
    game_name: String,
    seats: [Seat; 2],
    seed: u64,
    deadline: Duration,
    rng: TerritoryRng,
    status: &'static str,
    forfeited_by: Option<Role>,
    episode: u32,
    step: u32,
    state: StateId,
    start: StateId,
    done: bool,
    moves: Vec<MoveRec>,
    pending: [Option<usize>; 2],
    /// Moves resolved so far in the match.
    seq: u64,
    /// When the next move opened.
    opened: Instant,
    recent: VecDeque<Resolved>,
    score: Score,
    last_activity: Instant,
    created_at_ms: i64,
    /// When the match record (status and score) was last written.
    recorded_at: Instant,
    paced: Option<Paced>,
}

/// A watcher of one match (see [`App::follow_match`]).
pub struct MatchFollower {
    live: Option<(Arc<Entry>, watch::Receiver<u64>)>,
    first: bool,
    stored: Option<LiveMatchView>,
}

impl MatchFollower {
    /// The next view: immediately the first time, then after each resolved move; `None`
    /// once the match is over and its last view was given.
    pub async fn next(&mut self) -> Option<LiveMatchView> {
        let Some((entry, rx)) = &mut self.live else {
            return self.stored.take();
        };
        if self.first {
            self.first = false;
            rx.borrow_and_update();
        } else {
            if *rx.borrow() == u64::MAX && !rx.has_changed().unwrap_or(false) {
                self.live = None;
                return None;
            }
            if rx.changed().await.is_err() {
                self.live = None;
                return None;
            }
            rx.borrow_and_update();
        }
        let view = entry.state.lock().expect("lock").live_view();
        if view.info.status != "open" {
            // The last view: the next call ends the stream.
            self.live = None;
            self.stored = None;
        }
        Some(view)
    }
}

/// One match's lock and its move channel.
struct Entry {
    state: Mutex<MatchState>,
    committed: watch::Sender<u64>,
}

/// Work for the episode writer: records to commit in one transaction, then a reply.
struct Commit {
    matches: Vec<MatchRecord>,
    episodes: Vec<EpisodeRecord>,
    done: oneshot::Sender<Result<(), AppError>>,
}

/// The open matches and the writer that commits their episodes in groups.
pub(crate) struct Matches {
    map: RwLock<HashMap<String, Arc<Entry>>>,
    writer: mpsc::Sender<Commit>,
}

impl Matches {
    pub(crate) fn new(store: Arc<dyn Store>) -> Matches {
        let (tx, rx) = mpsc::channel(4096);
        tokio::spawn(write_loop(store, rx));
        Matches {
            map: RwLock::new(HashMap::new()),
            writer: tx,
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.map.read().expect("lock").len()
    }

    fn get(&self, id: &str) -> Option<Arc<Entry>> {
        self.map.read().expect("lock").get(id).cloned()
    }

    fn remove(&self, id: &str) {
        self.map.write().expect("lock").remove(id);
    }

    /// Commits records in one transaction (grouped with whatever else is waiting).
    async fn commit(
        &self,
        matches: Vec<MatchRecord>,
        episodes: Vec<EpisodeRecord>,
    ) -> Result<(), AppError> {
        let (done, wait) = oneshot::channel();
        self.writer
            .send(Commit {
                matches,
                episodes,
                done,
            })
            .await
            .map_err(|_| {
                AppError::new(
                    ErrorKind::Unavailable,
                    "shutting_down",
                    "the server is stopping",
                )
            })?;
        wait.await
            .map_err(|_| AppError::internal("the episode writer stopped"))?
    }

    /// Marks every open match interrupted (shutdown).
    pub(crate) async fn interrupt_all(&self) -> usize {
        let entries: Vec<Arc<Entry>> = self
            .map
            .write()
            .expect("lock")
            .drain()
            .map(|(_, e)| e)
            .collect();
        let mut records = Vec::new();
        let mut episodes = Vec::new();
        for e in &entries {
            let mut st = e.state.lock().expect("lock");
            if let Some(ep) = st.abandon_episode() {
                episodes.push(ep);
            }
            st.status = "interrupted";
            records.push(st.record());
        }
        let n = records.len();
        if let Err(e) = self.commit(records, episodes).await {
            tracing::error!(error = %e, "could not record interrupted matches");
        }
        n
    }
}

/// Commits what arrives, grouping everything waiting into one transaction.
async fn write_loop(store: Arc<dyn Store>, mut rx: mpsc::Receiver<Commit>) {
    while let Some(first) = rx.recv().await {
        let mut batch = vec![first];
        while batch.len() < 512 {
            match rx.try_recv() {
                Ok(c) => batch.push(c),
                Err(_) => break,
            }
        }
        let matches: Vec<MatchRecord> = batch
            .iter()
            .flat_map(|c| c.matches.iter().cloned())
            .collect();
        let episodes: Vec<EpisodeRecord> = batch
            .iter()
            .flat_map(|c| c.episodes.iter().cloned())
            .collect();
        let result = store
            .commit(&matches, &episodes)
            .await
            .map_err(AppError::from);
        if let Err(e) = &result {
            tracing::error!(error = %e, "episode commit failed");
        }
        for c in batch {
            let _ = c.done.send(result.clone());
        }
    }
}

impl MatchState {
    fn authenticate(&self, token: Option<&str>) -> Result<Role, AppError> {
        let Some(token) = token.filter(|t| !t.is_empty()) else {
            return Err(AppError::new(
                ErrorKind::Unauthenticated,
                "missing_token",
                "send the seat token: Authorization: Bearer <token> (REST) or authorization metadata (gRPC)",
            ));
        };
        for (k, seat) in self.seats.iter().enumerate() {
            if let SeatKind::Remote { token: t } = &seat.kind
                && bool::from(subtle::ConstantTimeEq::ct_eq(
                    t.as_bytes(),
                    token.as_bytes(),
                ))
            {
                return Ok(ROLES[k]);
            }
        }
        Err(AppError::new(
            ErrorKind::PermissionDenied,
            "wrong_token",
            "this token does not hold a seat in this match",
        ))
    }

    fn check_open(&self) -> Result<(), AppError> {
        if self.status == "open" {
            Ok(())
        } else {
            Err(AppError::precondition(
                "match_over",
                format!("the match is {}; open a new one", self.status),
            ))
        }
    }

    fn observation(&self, role: Role) -> Observation {
        let (invader, defender) = self.game.position(self.state);
        Observation {
            role,
            episode: self.episode,
            step: self.step,
            invader,
            defender,
            territory: self.game.spec().territory(),
            state_id: self.state,
            legal_actions: self.game.legal_actions(role).to_vec(),
            done: self.done,
        }
    }

    /// The default action of a seat that missed the deadline: stay where legal, else its first action.
    fn default_action(&self, role: Role) -> usize {
        self.game.action_index(role, Action::Stay).unwrap_or(0)
    }

    /// Plays the joint move of the pending actions.
    fn resolve(&mut self, timeouts: [bool; 2]) -> (Resolved, Option<EpisodeRecord>) {
        let a = [
            self.pending[0].take().expect("both pending"),
            self.pending[1].take().expect("both pending"),
        ];
        let step = self.game.step_capped(self.state, a[0], a[1], self.step + 1);
        self.step += 1;
        self.state = step.state;
        self.moves.push(MoveRec {
            a: [a[0] as u8, a[1] as u8],
            t: timeouts,
        });
        self.seq += 1;
        self.opened = Instant::now();
        for (seat, &missed) in self.seats.iter_mut().zip(&timeouts) {
            if missed {
                seat.timeouts += 1;
                seat.consecutive += 1;
            } else {
                seat.consecutive = 0;
            }
        }
        let mut episode = None;
        if step.outcome.kind.is_done() {
            self.done = true;
            let o = &mut self.score;
            o.episodes += 1;
            match step.outcome.kind {
                OutcomeKind::Capture => o.captures += 1,
                OutcomeKind::Invasion => o.invasions += 1,
                _ => o.truncations += 1,
            }
            o.total_distance += step.outcome.distance as u64;
            o.mean_distance = Some(o.total_distance as f64 / o.episodes as f64);
            episode = Some(self.episode_record(step.outcome.kind.name(), step.outcome.distance));
        }
        if let Some(k) = (0..2).find(|&k| self.seats[k].consecutive >= FORFEIT_AFTER) {
            self.status = "forfeited";
            self.forfeited_by = Some(ROLES[k]);
        }
        if let Some(p) = self.paced
            && episode.is_some()
            && self.status == "open"
            && self.score.episodes >= p.episodes
        {
            self.status = "finished";
        }
        let r = Resolved {
            seq: self.seq,
            actions: a,
            timeouts,
            kind: step.outcome.kind,
            distance: step.outcome.distance,
            defender_reward: step.outcome.defender_reward,
            episode: self.episode,
            step: self.step,
            state: self.state,
            status: self.status,
        };
        self.recent.push_back(r.clone());
        if self.recent.len() > RECENT_MOVES {
            self.recent.pop_front();
        }
        if self.paced.is_some() && episode.is_some() && self.status == "open" {
            self.begin_episode();
        }
        (r, episode)
    }

    fn episode_record(&self, outcome: &str, distance: u32) -> EpisodeRecord {
        let (i, d) = self.game.position(self.start);
        let moves = serde_json::json!({ "invader_start": i, "defender_start": d, "moves": compact_moves::encode(&self.moves) });
        EpisodeRecord {
            match_id: self.id.clone(),
            number: self.episode,
            outcome: outcome.into(),
            distance,
            steps: self.step,
            moves: moves.to_string(),
            created_at_ms: now_ms(),
        }
    }

    /// Records the current episode as abandoned when it has moves and is not over.
    fn abandon_episode(&mut self) -> Option<EpisodeRecord> {
        if self.done || self.moves.is_empty() {
            return None;
        }
        let (inv, _) = self.game.position(self.state);
        self.score.abandoned += 1;
        self.done = true;
        Some(self.episode_record("abandoned", inv.manhattan(self.game.spec().territory())))
    }

    fn begin_episode(&mut self) {
        self.episode += 1;
        self.step = 0;
        self.state = self.game.sample_start(&mut self.rng);
        self.start = self.state;
        self.done = false;
        self.moves.clear();
        self.pending = [None, None];
        self.opened = Instant::now();
    }

    fn view(&self) -> MatchView {
        let seats = ROLES
            .iter()
            .map(|&r| {
                let s = &self.seats[slot(r)];
                let (kind, policy, policy_id) = match &s.kind {
                    SeatKind::Remote { .. } => ("remote", None, None),
                    SeatKind::Policy(p) => {
                        ("policy", Some(p.view.name.clone()), Some(p.view.id.clone()))
                    }
                };
                let view = SeatView {
                    kind: kind.into(),
                    policy,
                    policy_id,
                    timeouts: s.timeouts,
                    consecutive_timeouts: s.consecutive,
                    forfeited: self.forfeited_by == Some(r),
                };
                (r, view)
            })
            .collect();
        let (invader, defender) = self.game.position(self.state);
        MatchView {
            id: self.id.clone(),
            status: self.status.into(),
            game_name: self.game_name.clone(),
            game: self.game.spec().to_json(),
            seats,
            seed: self.seed,
            move_deadline_ms: self.deadline.as_millis() as u64,
            episode: self.episode,
            step: self.step,
            invader,
            defender,
            done: self.done,
            score: self.score.clone(),
            forfeited_by: self.forfeited_by,
            created_at_ms: self.created_at_ms,
            updated_at_ms: now_ms(),
        }
    }

    fn live_view(&self) -> LiveMatchView {
        let spec = self.game.spec();
        let mut state = self.start;
        let point = |s: StateId| {
            let (invader, defender) = self.game.position(s);
            TrailPoint { invader, defender }
        };
        let mut trail = Vec::with_capacity(self.moves.len() + 1);
        trail.push(point(state));
        for (k, m) in self.moves.iter().enumerate() {
            state = self
                .game
                .step_capped(state, m.a[0] as usize, m.a[1] as usize, k as u32 + 1)
                .state;
            trail.push(point(state));
        }
        let last_move = self.moves.last().map(|m| MoveView {
            invader: spec.actions(Role::Invader)[m.a[0] as usize],
            defender: spec.actions(Role::Defender)[m.a[1] as usize],
            timeouts: ROLES.iter().filter(|&&x| m.t[slot(x)]).copied().collect(),
        });
        LiveMatchView {
            info: self.view(),
            trail,
            last_move,
        }
    }

    fn record(&self) -> MatchRecord {
        let view = self.view();
        MatchRecord {
            id: self.id.clone(),
            status: self.status.into(),
            spec: serde_json::json!({ "game": view.game, "seed": self.seed, "move_deadline_ms": view.move_deadline_ms }).to_string(),
            summary: serde_json::to_string(&view).expect("a view serialises"),
            created_at_ms: self.created_at_ms,
            updated_at_ms: view.updated_at_ms,
        }
    }

    /// The match record to write with a resolved move: always when the match ended, and
    /// with a finished episode at most once a second (the episodes are the durable
    /// truth; the record's score is a summary).
    fn record_due(&mut self, episode_ended: bool, status: &str) -> Option<MatchRecord> {
        let due = status != "open" || (episode_ended && self.recorded_at.elapsed() >= RECORD_EVERY);
        due.then(|| {
            self.recorded_at = Instant::now();
            self.record()
        })
    }

    fn step_result(&self, r: &Resolved, role: Role) -> StepResult {
        let (invader, defender) = self.game.position(r.state);
        let done = r.kind.is_done();
        let reward = match role {
            Role::Defender => r.defender_reward,
            // `+ 0.0` turns the negation of a zero into +0 (JSON would carry `-0.0`).
            Role::Invader => -r.defender_reward + 0.0,
        };
        StepResult {
            observation: Observation {
                role,
                episode: r.episode,
                step: r.step,
                invader,
                defender,
                territory: self.game.spec().territory(),
                state_id: r.state,
                legal_actions: self.game.legal_actions(role).to_vec(),
                done,
            },
            reward,
            done,
            outcome: done.then_some(OutcomeView {
                kind: r.kind,
                distance: r.distance,
            }),
            actions: JointActions {
                invader: self.game.action(Role::Invader, r.actions[0]),
                defender: self.game.action(Role::Defender, r.actions[1]),
            },
            timeouts: ROLES
                .iter()
                .filter(|&&x| r.timeouts[slot(x)])
                .copied()
                .collect(),
            match_status: r.status.into(),
        }
    }
}

/// What a step must do after the lock is released.
enum Plan {
    /// The move is resolved: commit (if it ended an episode), publish, reply.
    Done(Box<(Resolved, Option<EpisodeRecord>, Option<MatchRecord>)>),
    /// Wait for the other seat until the deadline.
    Wait { target: u64, deadline: Instant },
}

impl App {
    /// An open match; for one that is over, an error that says how it ended.
    async fn entry(&self, id: &str) -> Result<Arc<Entry>, AppError> {
        if let Some(e) = self.inner.matches.get(id) {
            return Ok(e);
        }
        match self.inner.store.get_match(id).await {
            Ok(rec) => Err(AppError::precondition(
                "match_over",
                format!("match {id:?} is {}; open a new one", rec.status),
            )),
            Err(crate::store::StoreError::NotFound(_)) => Err(AppError::not_found(
                "match_not_found",
                format!("no match {id:?}"),
            )),
            Err(e) => Err(e.into()),
        }
    }

    /// Follows a match for watchers (the web page, SSE): the first [`MatchFollower::next`]
    /// is the match now, then one view per resolved move, the last one when the match
    /// is no longer open. A match that is already over gives its stored view once.
    pub async fn follow_match(&self, id: &str) -> Result<MatchFollower, AppError> {
        if let Some(entry) = self.inner.matches.get(id) {
            let rx = entry.committed.subscribe();
            return Ok(MatchFollower {
                live: Some((entry, rx)),
                first: true,
                stored: None,
            });
        }
        let info = self.get_match(id).await?;
        Ok(MatchFollower {
            live: None,
            first: true,
            stored: Some(LiveMatchView {
                info,
                trail: Vec::new(),
                last_move: None,
            }),
        })
    }

    /// Opens a match.
    pub async fn create_match(&self, req: CreateMatch) -> Result<CreatedMatch, AppError> {
        if !self.is_ready() {
            return Err(AppError::new(
                ErrorKind::Unavailable,
                "not_ready",
                "the server is starting or stopping",
            ));
        }
        let spec = req.game.resolve()?;
        let game = Game::new(spec.clone());
        if game.num_states() > self.inner.config.max_policy_states {
            return Err(AppError::new(
                ErrorKind::TooLarge,
                "game_too_large",
                format!(
                    "the grid has {} positions; this server plays at most {}",
                    game.num_states(),
                    self.inner.config.max_policy_states
                ),
            ));
        }
        let open = self.inner.matches.len();
        if open >= self.inner.config.max_open_matches {
            return Err(AppError::new(
                ErrorKind::ResourceExhausted,
                "too_many_matches",
                format!(
                    "{open} matches are open, the limit of this server; close one or retry later"
                ),
            ));
        }
        let deadline = match req.move_deadline_ms {
            None => self.inner.config.default_move_deadline,
            Some(ms)
                if ms == 0 || Duration::from_millis(ms) > self.inner.config.max_move_deadline =>
            {
                return Err(AppError::invalid(
                    "invalid_deadline",
                    format!(
                        "move_deadline_ms must be between 1 and {}, got {ms}",
                        self.inner.config.max_move_deadline.as_millis()
                    ),
                ));
            }
            Some(ms) => Duration::from_millis(ms),
        };
        let mut tokens = BTreeMap::new();
        let mut seat = |role: Role, r: &SeatRequest| -> Result<Seat, AppError> {
            let kind = match r {
                SeatRequest::Remote => {
                    let token = random_hex(16);
                    tokens.insert(
                        role,
                        SeatToken {
                            token: token.clone(),
                        },
                    );
                    SeatKind::Remote { token }
                }
                SeatRequest::Policy(name) => SeatKind::Policy(self.seat_policy(name, &spec, role)?),
            };
            Ok(Seat {
                kind,
                timeouts: 0,
                consecutive: 0,
            })
        };
        let seats = [
            seat(Role::Invader, &req.invader)?,
            seat(Role::Defender, &req.defender)?,
        ];
        if tokens.is_empty() {
            return Err(AppError::invalid(
                "no_remote_seat",
                "at least one seat must be remote ({\"remote\": true}); policy-against-policy play is a tournament",
            ));
        }
        // A drawn seed stays below 2^53, so that clients holding JSON numbers as doubles
        // read it exactly.
        let seed = req.seed.unwrap_or_else(|| {
            u64::from_str_radix(&random_hex(8), 16).unwrap_or(0) & ((1 << 53) - 1)
        });
        let id = format!("m_{}", random_hex(8));
        let now = Instant::now();
        let mut st = MatchState {
            id: id.clone(),
            game_name: game_name(&spec),
            game: Arc::new(game),
            seats,
            seed,
            deadline,
            rng: seeded(seed),
            status: "open",
            forfeited_by: None,
            episode: 0,
            step: 0,
            state: 0,
            start: 0,
            done: false,
            moves: Vec::new(),
            pending: [None, None],
            seq: 0,
            opened: now,
            recent: VecDeque::new(),
            score: Score::default(),
            last_activity: now,
            created_at_ms: now_ms(),
            recorded_at: now,
            paced: req.paced,
        };
        st.begin_episode();
        let observations: BTreeMap<Role, Observation> =
            tokens.keys().map(|&r| (r, st.observation(r))).collect();
        let observation = observations
            .values()
            .next()
            .expect("one remote seat")
            .clone();
        self.inner.store.upsert_match(&st.record()).await?;
        let (committed, _) = watch::channel(0);
        let entry = Arc::new(Entry {
            state: Mutex::new(st),
            committed,
        });
        self.inner
            .matches
            .map
            .write()
            .expect("lock")
            .insert(id.clone(), entry.clone());
        if req.paced.is_some() {
            self.spawn_pacer(entry);
        }
        tracing::debug!(match_id = %id, "match opened");
        Ok(CreatedMatch {
            id,
            seats: tokens,
            observation,
            observations,
        })
    }

    /// A seat's observation now (e.g. when an agent joins a stream).
    pub async fn observe(&self, id: &str, token: Option<&str>) -> Result<Observation, AppError> {
        let entry = self.entry(id).await?;
        let st = entry.state.lock().expect("lock");
        let role = st.authenticate(token)?;
        Ok(st.observation(role))
    }

    /// Plays one seat's action. With a remote opponent, waits for its action or the
    /// deadline (then the opponent plays its default action and the timeout is recorded).
    /// `expected_step`, when given, must be the step of the observation the action answers.
    pub async fn step(
        &self,
        id: &str,
        token: Option<&str>,
        action: &str,
        expected_step: Option<u32>,
    ) -> Result<StepResult, AppError> {
        let started = std::time::Instant::now();
        let result = self.step_inner(id, token, action, expected_step).await;
        if result.is_ok() {
            self.inner.metrics.record_step(started.elapsed());
        }
        result
    }

    async fn step_inner(
        &self,
        id: &str,
        token: Option<&str>,
        action: &str,
        expected_step: Option<u32>,
    ) -> Result<StepResult, AppError> {
        let entry = self.entry(id).await?;
        let action: Action = action
            .parse()
            .map_err(|m: String| AppError::invalid("unknown_action", m))?;
        let mut rx = entry.committed.subscribe();
        let (role, plan) = {
            let mut st = entry.state.lock().expect("lock");
            let role = st.authenticate(token)?;
            st.check_open()?;
            st.last_activity = Instant::now();
            if st.done {
                return Err(AppError::precondition(
                    "episode_over",
                    "the episode is over; reset to start the next one",
                ));
            }
            if let Some(want) = expected_step
                && want != st.step
            {
                return Err(AppError::precondition(
                    "stale_step",
                    format!(
                        "the action answers step {want} but the episode is at step {} (a move was resolved without it)",
                        st.step
                    ),
                ));
            }
            let k = st.game.action_index(role, action).ok_or_else(|| {
                AppError::invalid(
                    "illegal_action",
                    format!(
                        "the {role} cannot play {action} in this game; its actions are {}",
                        st.game
                            .legal_actions(role)
                            .iter()
                            .map(|a| a.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
            let (me, other) = (slot(role), 1 - slot(role));
            if st.pending[me].is_some() {
                return Err(AppError::precondition(
                    "action_pending",
                    "this seat's action for the current move is already in; wait for its result",
                ));
            }
            st.pending[me] = Some(k);
            if let SeatKind::Policy(p) = &st.seats[other].kind {
                let p = p.clone();
                let s = st.state;
                let a = sample(&mut st.rng, p.policy.table.probs(s));
                st.pending[other] = Some(a);
            }
            let plan = if st.pending[other].is_some() {
                let (r, ep) = st.resolve([false, false]);
                let rec = st.record_due(ep.is_some(), r.status);
                Plan::Done(Box::new((r, ep, rec)))
            } else {
                Plan::Wait {
                    target: st.seq + 1,
                    deadline: st.opened + st.deadline,
                }
            };
            (role, plan)
        };
        match plan {
            Plan::Done(done) => {
                let (r, ep, rec) = *done;
                self.publish(&entry, r, ep, rec, role).await
            }
            Plan::Wait { target, deadline } => {
                let mut deadline = Some(deadline);
                loop {
                    tokio::select! {
                        changed = async { rx.wait_for(|v| *v >= target).await.map(|_| ()) } => {
                            if changed.is_err() {
                                return Err(AppError::new(ErrorKind::Unavailable, "match_closed", "the match was closed while this step waited"));
                            }
                            break;
                        }
                        _ = tokio::time::sleep_until(deadline.unwrap_or_else(Instant::now)), if deadline.is_some() => {
                            deadline = None;
                            let plan = {
                                let mut st = entry.state.lock().expect("lock");
                                let other = 1 - slot(role);
                                if st.status != "open" && st.seq < target {
                                    return Err(AppError::precondition("match_over", format!("the match is {}", st.status)));
                                }
                                if st.seq < target && st.pending[other].is_none() {
                                    let d = st.default_action(ROLES[other]);
                                    st.pending[other] = Some(d);
                                    let mut t = [false, false];
                                    t[other] = true;
                                    let (r, ep) = st.resolve(t);
                                    let rec = st.record_due(ep.is_some(), r.status);
                                    Some((r, ep, rec))
                                } else {
                                    None
                                }
                            };
                            if let Some((r, ep, rec)) = plan {
                                self.inner.metrics.record_timeout();
                                return self.publish(&entry, r, ep, rec, role).await;
                            }
                        }
                    }
                }
                let st = entry.state.lock().expect("lock");
                match st.recent.iter().find(|r| r.seq == target) {
                    Some(r) => Ok(st.step_result(r, role)),
                    None if st.status != "open" => Err(AppError::precondition(
                        "match_over",
                        format!("the match is {}", st.status),
                    )),
                    None => Err(AppError::internal(
                        "resolved move fell out of the recent window",
                    )),
                }
            }
        }
    }

    /// Commits what a resolved move produced, then tells waiting seats, then replies.
    async fn publish(
        &self,
        entry: &Arc<Entry>,
        r: Resolved,
        ep: Option<EpisodeRecord>,
        rec: Option<MatchRecord>,
        role: Role,
    ) -> Result<StepResult, AppError> {
        self.commit_move(entry, r.seq, ep, rec).await?;
        let st = entry.state.lock().expect("lock");
        Ok(st.step_result(&r, role))
    }

    /// Commits what move `seq` produced (when there is something to write), then tells
    /// waiting seats and watchers.
    async fn commit_move(
        &self,
        entry: &Arc<Entry>,
        seq: u64,
        ep: Option<EpisodeRecord>,
        rec: Option<MatchRecord>,
    ) -> Result<(), AppError> {
        let notify = move |entry: &Entry| {
            entry.committed.send_if_modified(|v| {
                if seq > *v {
                    *v = seq;
                    true
                } else {
                    false
                }
            });
        };
        if ep.is_some() || rec.is_some() {
            // Commit and wake the other seat on a task of its own, so that a caller that
            // goes away mid-commit (a client disconnect) cannot leave the other seat waiting.
            let (app, entry2, ended) = (self.clone(), entry.clone(), ep.is_some());
            let committed = tokio::spawn(async move {
                let result = app
                    .inner
                    .matches
                    .commit(rec.into_iter().collect(), ep.into_iter().collect())
                    .await;
                if ended && result.is_ok() {
                    app.inner.metrics.record_episode();
                }
                notify(&entry2);
                result
            });
            committed
                .await
                .map_err(|e| AppError::internal(format!("commit task failed: {e}")))??;
        } else {
            notify(entry);
        }
        Ok(())
    }

    /// The deadline keeper of a paced match: whenever a move stays unresolved for the
    /// deadline, every missing seat plays its default action (recorded as a timeout; a
    /// policy seat draws its action), as if a seat had waited. Ends with the match.
    fn spawn_pacer(&self, entry: Arc<Entry>) {
        let app = self.clone();
        tokio::spawn(async move {
            let mut rx = entry.committed.subscribe();
            loop {
                let (armed, due) = {
                    let st = entry.state.lock().expect("lock");
                    if st.status != "open" {
                        return;
                    }
                    (st.seq, st.opened + st.deadline)
                };
                tokio::select! {
                    _ = tokio::time::sleep_until(due) => {}
                    changed = rx.wait_for(|v| *v > armed) => {
                        if changed.is_err() { return; }
                        continue;
                    }
                }
                let plan = {
                    let mut st = entry.state.lock().expect("lock");
                    if st.status != "open" {
                        return;
                    }
                    if st.seq != armed || Instant::now() < st.opened + st.deadline {
                        None
                    } else {
                        let mut t = [false, false];
                        for k in 0..2 {
                            if st.pending[k].is_some() {
                                continue;
                            }
                            let a = match &st.seats[k].kind {
                                SeatKind::Policy(p) => {
                                    let p = p.clone();
                                    let s = st.state;
                                    sample(&mut st.rng, p.policy.table.probs(s))
                                }
                                SeatKind::Remote { .. } => {
                                    t[k] = true;
                                    st.default_action(ROLES[k])
                                }
                            };
                            st.pending[k] = Some(a);
                        }
                        let (r, ep) = st.resolve(t);
                        let rec = st.record_due(ep.is_some(), r.status);
                        Some((r.seq, ep, rec))
                    }
                };
                if let Some((seq, ep, rec)) = plan {
                    app.inner.metrics.record_timeout();
                    if let Err(e) = app.commit_move(&entry, seq, ep, rec).await {
                        tracing::error!(error = %e, "could not commit a move played at its deadline");
                    }
                }
            }
        });
    }

    /// Waits until the match is no longer open, drops it from memory and returns its final
    /// view (for whoever runs the match, e.g. a tournament).
    pub(crate) async fn match_over(&self, id: &str) -> Result<MatchView, AppError> {
        let Some(entry) = self.inner.matches.get(id) else {
            return self.get_match(id).await;
        };
        let mut rx = entry.committed.subscribe();
        loop {
            let status = entry.state.lock().expect("lock").status;
            if status != "open" {
                break;
            }
            if rx.changed().await.is_err() {
                break;
            }
        }
        self.finish(id, &entry, "closed").await
    }

    /// Closes an open match on the server's behalf (e.g. its tournament was cancelled).
    pub(crate) async fn close_by_server(&self, id: &str) -> Result<(), AppError> {
        if let Some(entry) = self.inner.matches.get(id) {
            self.finish(id, &entry, "closed").await?;
        }
        Ok(())
    }

    /// Starts the next episode. A reset during an episode records it as abandoned; a reset
    /// of an episode with no moves yet changes nothing (so both seats may send one).
    pub async fn reset(&self, id: &str, token: Option<&str>) -> Result<Observation, AppError> {
        let entry = self.entry(id).await?;
        let (obs, ep, rec) = {
            let mut st = entry.state.lock().expect("lock");
            let role = st.authenticate(token)?;
            st.check_open()?;
            st.last_activity = Instant::now();
            if st.paced.is_some() {
                // A paced match starts its episodes itself: a reset only reads the
                // episode being played (it never abandons it, nor waits for a move).
                return Ok(st.observation(role));
            }
            if st.pending.iter().any(Option::is_some) {
                return Err(AppError::precondition(
                    "move_pending",
                    "a seat's action is waiting for this move; step instead, or wait for the move",
                ));
            }
            if !st.done && st.moves.is_empty() {
                (st.observation(role), None, None)
            } else {
                let ep = st.abandon_episode();
                st.begin_episode();
                let rec = ep.as_ref().map(|_| st.record());
                (st.observation(role), ep, rec)
            }
        };
        if ep.is_some() {
            self.inner
                .matches
                .commit(rec.into_iter().collect(), ep.into_iter().collect())
                .await?;
        }
        Ok(obs)
    }

    /// A match: open ones from memory, others from the store.
    pub async fn get_match(&self, id: &str) -> Result<MatchView, AppError> {
        if let Some(e) = self.inner.matches.get(id) {
            return Ok(e.state.lock().expect("lock").view());
        }
        match self.inner.store.get_match(id).await {
            Ok(rec) => {
                let mut view: MatchView = serde_json::from_str(&rec.summary).map_err(|e| {
                    AppError::internal(format!("stored match {id} unreadable: {e}"))
                })?;
                // The status column is updated on its own (e.g. interrupted after a crash).
                view.status = rec.status;
                Ok(view)
            }
            Err(crate::store::StoreError::NotFound(_)) => Err(AppError::not_found(
                "match_not_found",
                format!("no match {id:?}"),
            )),
            Err(e) => Err(e.into()),
        }
    }

    /// Recent matches, open ones first.
    pub async fn list_matches(&self, limit: u32) -> Result<Vec<MatchView>, AppError> {
        let entries: Vec<Arc<Entry>> = self
            .inner
            .matches
            .map
            .read()
            .expect("lock")
            .values()
            .cloned()
            .collect();
        let mut out: Vec<MatchView> = entries
            .iter()
            .map(|e| e.state.lock().expect("lock").view())
            .collect();
        out.sort_by(|a, b| b.created_at_ms.cmp(&a.created_at_ms).then(b.id.cmp(&a.id)));
        out.truncate(limit as usize);
        for rec in self.inner.store.list_matches(limit).await? {
            if out.len() >= limit as usize {
                break;
            }
            if rec.status != "open"
                && let Ok(mut v) = serde_json::from_str::<MatchView>(&rec.summary)
            {
                v.status = rec.status;
                out.push(v);
            }
        }
        Ok(out)
    }

    /// Every episode of a match, with its joint moves: enough to replay it exactly.
    pub async fn replay(&self, id: &str) -> Result<ReplayView, AppError> {
        let game_json;
        let mut current = None;
        if let Some(e) = self.inner.matches.get(id) {
            let st = e.state.lock().expect("lock");
            game_json = st.game.spec().to_json();
            if !st.done && !st.moves.is_empty() {
                current = Some(st.episode_record("", 0));
            }
        } else {
            let rec = self.inner.store.get_match(id).await.map_err(|e| match e {
                crate::store::StoreError::NotFound(_) => {
                    AppError::not_found("match_not_found", format!("no match {id:?}"))
                }
                e => e.into(),
            })?;
            let spec: serde_json::Value =
                serde_json::from_str(&rec.spec).map_err(|e| AppError::internal(e.to_string()))?;
            game_json = spec["game"].clone();
        }
        let spec: crate::game::GameSpec = serde_json::from_value(game_json.clone())
            .map_err(|e| AppError::internal(e.to_string()))?;
        let mut records = self.inner.store.list_episodes(id).await?;
        records.extend(current);
        let episodes = records
            .iter()
            .map(|r| episode_view(&spec, r))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ReplayView {
            id: id.into(),
            game: game_json,
            episodes,
        })
    }

    /// Closes a match (a seat's token is needed); an unfinished episode is recorded as abandoned.
    pub async fn close_match(&self, id: &str, token: Option<&str>) -> Result<MatchView, AppError> {
        let entry = self.entry(id).await?;
        {
            entry.state.lock().expect("lock").authenticate(token)?;
        }
        self.finish(id, &entry, "closed").await
    }

    async fn finish(
        &self,
        id: &str,
        entry: &Entry,
        status: &'static str,
    ) -> Result<MatchView, AppError> {
        let (view, rec, ep) = {
            let mut st = entry.state.lock().expect("lock");
            let ep = st.abandon_episode();
            if st.status == "open" {
                st.status = status;
            }
            (st.view(), st.record(), ep)
        };
        // Stored first, then dropped from memory: a read in between sees the entry (already
        // over), never an older stored record.
        let stored = self
            .inner
            .matches
            .commit(vec![rec], ep.into_iter().collect())
            .await;
        self.inner.matches.remove(id);
        // Wake seats waiting on a move that will not come.
        entry.committed.send_replace(u64::MAX);
        stored?;
        Ok(view)
    }

    /// Closes idle matches as abandoned, and drops finished (forfeited) ones from memory.
    pub(crate) fn spawn_expiry(&self) {
        let app = self.clone();
        let ttl = self.inner.config.match_ttl;
        let every = (ttl / 10).clamp(Duration::from_millis(50), Duration::from_secs(10));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(every);
            loop {
                tick.tick().await;
                let now = Instant::now();
                let expired: Vec<(String, Arc<Entry>)> = app
                    .inner
                    .matches
                    .map
                    .read()
                    .expect("lock")
                    .iter()
                    .filter(|(_, e)| {
                        let st = e.state.lock().expect("lock");
                        st.status != "open" || now.duration_since(st.last_activity) >= ttl
                    })
                    .map(|(k, e)| (k.clone(), e.clone()))
                    .collect();
                for (id, e) in expired {
                    if let Err(err) = app.finish(&id, &e, "abandoned").await {
                        tracing::error!(match_id = %id, error = %err, "could not expire match");
                    } else {
                        tracing::debug!(match_id = %id, "match expired");
                    }
                }
            }
        });
    }
}

#[derive(Deserialize)]
struct StoredMoves {
    invader_start: crate::game::Cell,
    defender_start: crate::game::Cell,
    #[serde(deserialize_with = "compact_moves::deserialize")]
    moves: Vec<MoveRec>,
}

/// Stored moves as one string, two characters a move (invader, defender): the action
/// index as a digit, or as a letter (`a` = 0, ...) when that seat timed out. A 6x6 episode
/// takes a few bytes instead of a JSON array of objects.
mod compact_moves {
    use super::MoveRec;
    use serde::{Deserialize, Deserializer};

    pub fn encode(moves: &[MoveRec]) -> String {
        let mut out = String::with_capacity(moves.len() * 2);
        for m in moves {
            for k in 0..2 {
                let base = if m.t[k] { b'a' } else { b'0' };
                out.push((base + m.a[k]) as char);
            }
        }
        out
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<MoveRec>, D::Error> {
        let text = String::deserialize(d)?;
        let bytes = text.as_bytes();
        if bytes.len() % 2 != 0 {
            return Err(serde::de::Error::custom("moves must come in pairs"));
        }
        let one = |b: u8| match b {
            b'0'..=b'9' => Ok((b - b'0', false)),
            b'a'..=b'j' => Ok((b - b'a', true)),
            _ => Err(serde::de::Error::custom(format!(
                "bad move character {:?}",
                b as char
            ))),
        };
        bytes
            .chunks(2)
            .map(|p| {
                let (i, ti) = one(p[0])?;
                let (d, td) = one(p[1])?;
                Ok(MoveRec {
                    a: [i, d],
                    t: [ti, td],
                })
            })
            .collect()
    }
}

fn episode_view(spec: &crate::game::GameSpec, r: &EpisodeRecord) -> Result<EpisodeView, AppError> {
    let m: StoredMoves = serde_json::from_str(&r.moves)
        .map_err(|e| AppError::internal(format!("stored episode unreadable: {e}")))?;
    let act = |role: Role, k: u8| {
        spec.actions(role)
            .get(k as usize)
            .copied()
            .ok_or_else(|| AppError::internal("stored action out of range"))
    };
    let moves = m
        .moves
        .iter()
        .map(|mv| {
            Ok(MoveView {
                invader: act(Role::Invader, mv.a[0])?,
                defender: act(Role::Defender, mv.a[1])?,
                timeouts: ROLES.iter().filter(|&&x| mv.t[slot(x)]).copied().collect(),
            })
        })
        .collect::<Result<Vec<_>, AppError>>()?;
    let finished = !r.outcome.is_empty();
    Ok(EpisodeView {
        number: r.number,
        invader_start: m.invader_start,
        defender_start: m.defender_start,
        moves,
        outcome: finished.then(|| r.outcome.clone()),
        distance: finished.then_some(r.distance),
    })
}

/// The records of a match played in process between two server policies (a tournament
/// pairing): the match, finished, and its episodes, in the form live matches store them.
pub(crate) fn played_match_records(
    id: &str,
    game: &Game,
    seed: u64,
    seats: [&StoredPolicy; 2],
    result: &crate::tournament::PairingResult,
    logs: &[crate::tournament::EpisodeLog],
) -> (MatchRecord, Vec<EpisodeRecord>) {
    let now = now_ms();
    let spec = game.spec();
    let seat_views = ROLES
        .iter()
        .map(|&r| {
            let p = seats[slot(r)];
            let view = SeatView {
                kind: "policy".into(),
                policy: Some(p.view.name.clone()),
                policy_id: Some(p.view.id.clone()),
                timeouts: 0,
                consecutive_timeouts: 0,
                forfeited: false,
            };
            (r, view)
        })
        .collect();
    let total_distance: u64 = result
        .distances
        .iter()
        .enumerate()
        .map(|(d, n)| d as u64 * n)
        .sum();
    let (invader, defender) = logs
        .last()
        .map(|l| game.position(l.start))
        .unwrap_or_else(|| game.position(game.start_states()[0]));
    let view = MatchView {
        id: id.into(),
        status: "finished".into(),
        game_name: game_name(spec),
        game: spec.to_json(),
        seats: seat_views,
        seed,
        move_deadline_ms: 0,
        episode: result.episodes,
        step: 0,
        invader,
        defender,
        done: true,
        score: Score {
            episodes: result.episodes,
            captures: result.captures,
            invasions: result.invasions,
            truncations: result.truncations,
            abandoned: 0,
            total_distance,
            mean_distance: result.mean_distance(),
        },
        forfeited_by: None,
        created_at_ms: now,
        updated_at_ms: now,
    };
    let record = MatchRecord {
        id: id.into(),
        status: "finished".into(),
        spec: serde_json::json!({ "game": view.game, "seed": seed, "move_deadline_ms": 0 })
            .to_string(),
        summary: serde_json::to_string(&view).expect("a view serialises"),
        created_at_ms: now,
        updated_at_ms: now,
    };
    let episodes = logs
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let (i, d) = game.position(l.start);
            let moves: Vec<MoveRec> = l
                .moves
                .iter()
                .map(|m| MoveRec {
                    a: *m,
                    t: [false, false],
                })
                .collect();
            EpisodeRecord {
                match_id: id.into(),
                number: k as u32 + 1,
                outcome: l.kind.name().into(),
                distance: l.distance,
                steps: l.moves.len() as u32,
                moves: serde_json::json!({ "invader_start": i, "defender_start": d, "moves": compact_moves::encode(&moves) }).to_string(),
                created_at_ms: now,
            }
        })
        .collect();
    (record, episodes)
}

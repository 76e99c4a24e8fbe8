//! One match as a plain state machine: seats, the pending actions of the current move,
//! its resolution, deadlines, timeouts and forfeits, pacing, episodes and the score. It
//! does no I/O and reads no clock: every call that depends on time takes the time, so the
//! rules of a match are unit-tested without a runtime. The async shell around it
//! ([`super`]) holds it under a mutex for a few table look-ups at a time, commits what it
//! produces and wakes whoever waits.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::records::{MoveRec, episode_record};
use crate::app::error::{AppError, ErrorCode};
use crate::app::tokens::{self, Refused};
use crate::app::views::{MatchView, Observation, Score};
use crate::app::{Now, StoredPolicy};
use crate::game::{Action, Game, OutcomeKind, Role, StateId};
use crate::rng::{DrawRng, DrawSecret, TerritoryRng, draws, sample, seed_secret, seeded};
use crate::states::{BatchEntry, EpisodeOutcome, MatchStatus, RecordMode};
use crate::store::{EpisodeRecord, MatchRecord};

/// Consecutive missed deadlines that forfeit a match.
pub const FORFEIT_AFTER: u32 = 3;

/// How often a finished episode also rewrites the match's summary record.
const RECORD_EVERY: Duration = Duration::from_secs(1);

/// Resolved moves kept for seats that read their result late.
const RECENT_MOVES: usize = 8;

/// Both roles, invader first: the order of every per-seat array.
pub(super) const ROLES: [Role; 2] = [Role::Invader, Role::Defender];

/// The index of a role in per-seat arrays.
pub(super) fn slot(role: Role) -> usize {
    match role {
        Role::Invader => 0,
        Role::Defender => 1,
    }
}

/// How the server paces a match: it enforces the move deadline on every seat (a seat
/// whose action is missing plays its default action and the timeout is recorded, also
/// when no other seat waits), starts each next episode itself (a reset then only returns
/// the new episode's observation), and finishes the match after `episodes` episodes. A
/// seat that closes a paced match forfeits it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Paced {
    /// Episodes to play.
    pub episodes: u32,
}

/// Who sits in a seat.
#[derive(Debug)]
pub(super) enum SeatKind {
    /// A remote agent, known by the hash of its token.
    Remote { token_hash: tokens::TokenHash },
    /// A server policy.
    Policy(Arc<StoredPolicy>),
}

/// A seat and its timeouts.
#[derive(Debug)]
pub(super) struct Seat {
    pub kind: SeatKind,
    timeouts: u32,
    consecutive: u32,
}

impl Seat {
    pub fn new(kind: SeatKind) -> Seat {
        Seat {
            kind,
            timeouts: 0,
            consecutive: 0,
        }
    }
}

/// One resolved joint move, as the seats read it.
#[derive(Clone, Debug)]
pub(super) struct Resolved {
    /// Moves resolved in the match so far, this one included.
    pub seq: u64,
    actions: [usize; 2],
    timeouts: [bool; 2],
    kind: OutcomeKind,
    distance: u32,
    defender_reward: f64,
    episode: u32,
    step: u32,
    state: StateId,
    status: MatchStatus,
}

impl Resolved {
    /// How the move left the episode.
    pub fn kind(&self) -> OutcomeKind {
        self.kind
    }

    /// The move's reward for `role` (zero-sum: the invader's is the defender's negated).
    fn reward(&self, role: Role) -> f64 {
        match role {
            Role::Defender => self.defender_reward,
            // `+ 0.0` turns the negation of a zero into +0 (JSON would carry `-0.0`).
            Role::Invader => -self.defender_reward + 0.0,
        }
    }
}

/// What a resolved move leaves to do: commit the episode it ended and the match record
/// (when due), then wake the waiting seats.
#[derive(Debug)]
pub(super) struct Moved {
    pub resolved: Resolved,
    pub episode: Option<EpisodeRecord>,
    pub record: Option<MatchRecord>,
}

/// The answer to a seat's action.
#[derive(Debug)]
pub(super) enum Submitted {
    /// The move is resolved (the other seat had acted, or is a policy).
    Moved(Box<Moved>),
    /// The other seat has not acted: wait for move `target` until `deadline`.
    Wait { target: u64, deadline: Instant },
}

/// What the pacer of a paced match does now.
#[derive(Debug)]
pub(super) enum Pace {
    /// The match is over: the pacer ends.
    Over,
    /// Not due yet, or the move was resolved meanwhile: look again.
    NotDue,
    /// The deadline passed: the missing seats played.
    Moved(Box<Moved>),
}

/// Where a match's server seats draw their moves from: ChaCha20 keyed by a secret that
/// nobody outside the server knows while the match is open (revealed in its record once
/// it is over), or, for a reproducible match, keyed by a secret derived from the public
/// seed. The public seed fixes only the episodes' starts.
#[derive(Debug)]
pub(crate) struct Draws {
    secret: DrawSecret,
    reproducible: bool,
    rng: DrawRng,
}

impl Draws {
    /// Draws keyed by `secret` (256 bits from the operating system).
    pub fn secret(secret: DrawSecret) -> Draws {
        Draws {
            secret,
            reproducible: false,
            rng: draws(&secret),
        }
    }

    /// Draws keyed by [`seed_secret`] of the public `seed`: anyone with the seed can
    /// compute them.
    pub fn of_seed(seed: u64) -> Draws {
        let secret = seed_secret(seed);
        Draws {
            secret,
            reproducible: true,
            rng: draws(&secret),
        }
    }

    /// Whether the key derives from the public seed.
    pub fn reproducible(&self) -> bool {
        self.reproducible
    }
}

/// What a match is made of when it opens.
pub(super) struct MatchInit {
    pub id: String,
    pub game: Arc<Game>,
    pub game_name: String,
    pub seats: [Seat; 2],
    /// The public seed: the episodes' starts draw from it.
    pub seed: u64,
    pub deadline: Duration,
    /// The server seats' draws.
    pub draws: Draws,
    pub paced: Option<Paced>,
    /// A match of a batch, and what the batch keeps of its episodes; `None`: an ordinary
    /// match (every move kept, the record rewritten as it goes).
    pub batch: Option<RecordMode>,
}

/// One match.
#[derive(Debug)]
pub(super) struct MatchState {
    id: String,
    game: Arc<Game>,
    game_name: String,
    seats: [Seat; 2],
    seed: u64,
    deadline: Duration,
    /// The episodes' starts, from the public seed.
    starts: TerritoryRng,
    /// The server seats' moves.
    draws: Draws,
    status: MatchStatus,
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
    /// When the current move opened (its deadline counts from here).
    opened: Instant,
    recent: VecDeque<Resolved>,
    score: Score,
    last_activity: Instant,
    created_at_ms: i64,
    /// When the match record (status and score) was last written.
    recorded_at: Instant,
    paced: Option<Paced>,
    batch: Option<RecordMode>,
    /// The episode its end recorded as abandoned: readers see it here until it is
    /// stored and the entry dropped.
    ended_episode: Option<EpisodeRecord>,
}

impl MatchState {
    /// A match at the start of its first episode.
    pub fn new(init: MatchInit, now: Now) -> MatchState {
        let mut st = MatchState {
            id: init.id,
            game: init.game,
            game_name: init.game_name,
            seats: init.seats,
            seed: init.seed,
            deadline: init.deadline,
            starts: seeded(init.seed),
            draws: init.draws,
            status: MatchStatus::Open,
            forfeited_by: None,
            episode: 0,
            step: 0,
            state: 0,
            start: 0,
            done: false,
            moves: Vec::new(),
            ended_episode: None,
            pending: [None, None],
            seq: 0,
            opened: now.at,
            recent: VecDeque::new(),
            score: Score::default(),
            last_activity: now.at,
            created_at_ms: now.unix_ms,
            recorded_at: now.at,
            paced: init.paced,
            batch: init.batch,
        };
        st.begin_episode(now.at);
        st
    }

    /// The match id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Its status.
    pub fn status(&self) -> MatchStatus {
        self.status
    }

    /// The game it plays.
    pub fn game(&self) -> &Arc<Game> {
        &self.game
    }

    /// The seat a token holds.
    pub fn authenticate(&self, token: Option<&str>) -> Result<Role, Refused> {
        let Some(token) = token.filter(|t| !t.is_empty()) else {
            return Err(Refused::Missing);
        };
        let hash = tokens::hash(token);
        for (k, seat) in self.seats.iter().enumerate() {
            if let SeatKind::Remote { token_hash } = &seat.kind
                && tokens::same(token_hash, &hash)
            {
                return Ok(ROLES[k]);
            }
        }
        Err(Refused::NotHere(hash))
    }

    /// `match_over` unless the match is open.
    pub fn check_open(&self) -> Result<(), AppError> {
        if self.status.is_open() {
            Ok(())
        } else {
            Err(AppError::precondition(
                ErrorCode::MatchOver,
                format!("the match is {}; open a new one", self.status),
            ))
        }
    }

    /// Notes a request of a seat (the match does not expire while it gets some).
    pub fn touch(&mut self, now: Instant) {
        self.last_activity = now;
    }

    /// Whether the match should leave memory: it is over, or idle for `ttl`.
    pub fn expired(&self, now: Instant, ttl: Duration) -> bool {
        !self.status.is_open() || now.saturating_duration_since(self.last_activity) >= ttl
    }

    /// What a seat sees now.
    pub fn observation(&self, role: Role) -> Observation {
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

    /// A policy seat's draw for the current position.
    fn draw(&mut self, k: usize) -> Option<usize> {
        match &self.seats[k].kind {
            SeatKind::Policy(p) => {
                let p = p.clone();
                Some(sample(
                    &mut self.draws.rng,
                    p.policy.table.probs(self.state),
                ))
            }
            SeatKind::Remote { .. } => None,
        }
    }

    /// A remote seat's action for the current move. With a policy opponent the move is
    /// resolved at once; with a remote one the seat waits for it until the deadline.
    /// `expected_step`, when given, must be the step of the observation the action answers.
    pub fn act(
        &mut self,
        role: Role,
        action: Action,
        expected_step: Option<u32>,
        now: Now,
    ) -> Result<Submitted, AppError> {
        self.check_open()?;
        self.touch(now.at);
        if self.done {
            return Err(AppError::precondition(
                ErrorCode::EpisodeOver,
                "the episode is over; reset to start the next one",
            ));
        }
        if let Some(want) = expected_step
            && want != self.step
        {
            return Err(AppError::precondition(
                ErrorCode::StaleStep,
                format!(
                    "the action answers step {want} but the episode is at step {} (a move was resolved without it)",
                    self.step
                ),
            ));
        }
        let k = self.game.action_index(role, action).ok_or_else(|| {
            AppError::unprocessable(
                ErrorCode::IllegalAction,
                format!(
                    "the {role} cannot play {action} in this game; its actions are {}",
                    self.game
                        .legal_actions(role)
                        .iter()
                        .map(|a| a.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
        })?;
        let (me, other) = (slot(role), 1 - slot(role));
        if self.pending[me].is_some() {
            return Err(AppError::precondition(
                ErrorCode::ActionPending,
                "this seat's action for the current move is already in; wait for its result",
            ));
        }
        self.pending[me] = Some(k);
        if self.pending[other].is_none() {
            self.pending[other] = self.draw(other);
        }
        Ok(if self.pending[other].is_some() {
            Submitted::Moved(Box::new(self.resolve([false, false], now)))
        } else {
            Submitted::Wait {
                target: self.seq + 1,
                deadline: self.opened + self.deadline,
            }
        })
    }

    /// The deadline of move `target` passed while `role` waited for the other seat: the
    /// other seat plays its default action (a timeout), unless the move was resolved
    /// meanwhile (`None`: read it from the recent moves).
    pub fn deadline_passed(
        &mut self,
        role: Role,
        target: u64,
        now: Now,
    ) -> Result<Option<Box<Moved>>, AppError> {
        let other = 1 - slot(role);
        if !self.status.is_open() && self.seq < target {
            return Err(AppError::precondition(
                ErrorCode::MatchOver,
                format!("the match is {}", self.status),
            ));
        }
        if self.seq >= target || self.pending[other].is_some() {
            return Ok(None);
        }
        self.pending[other] = Some(self.default_action(ROLES[other]));
        let mut timeouts = [false, false];
        timeouts[other] = true;
        Ok(Some(Box::new(self.resolve(timeouts, now))))
    }

    /// The pacer's turn, after it last saw move `armed` resolved: at the deadline every
    /// missing seat plays (a remote one its default action, recorded as a timeout; a
    /// policy its draw).
    pub fn pace(&mut self, armed: u64, now: Now) -> Pace {
        if !self.status.is_open() {
            return Pace::Over;
        }
        let due = self.opened + self.deadline;
        if self.seq != armed || now.at < due {
            return Pace::NotDue;
        }
        let mut timeouts = [false, false];
        for k in 0..2 {
            if self.pending[k].is_some() {
                continue;
            }
            let a = match self.draw(k) {
                Some(a) => a,
                None => {
                    timeouts[k] = true;
                    self.default_action(ROLES[k])
                }
            };
            self.pending[k] = Some(a);
        }
        Pace::Moved(Box::new(self.resolve(timeouts, now)))
    }

    /// The waiting pacer's next look: the last move it saw and when the current move is due.
    pub fn pacer_wake(&self) -> Option<(u64, Instant)> {
        self.status
            .is_open()
            .then(|| (self.seq, self.opened + self.deadline))
    }

    /// Plays the joint move of the pending actions.
    fn resolve(&mut self, timeouts: [bool; 2], now: Now) -> Moved {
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
        self.opened = now.at;
        for (seat, &missed) in self.seats.iter_mut().zip(&timeouts) {
            if missed {
                seat.timeouts += 1;
                seat.consecutive += 1;
            } else {
                seat.consecutive = 0;
            }
        }
        let mut episode = None;
        let ended = step.outcome.kind.is_done();
        if let Some(outcome) = EpisodeOutcome::of(step.outcome.kind) {
            self.done = true;
            let o = &mut self.score;
            o.episodes += 1;
            match outcome {
                EpisodeOutcome::Capture => o.captures += 1,
                EpisodeOutcome::Invasion => o.invasions += 1,
                _ => o.truncations += 1,
            }
            o.total_distance += u64::from(step.outcome.distance);
            o.mean_distance = Some(o.total_distance as f64 / f64::from(o.episodes));
            episode = self.kept_episode(outcome, step.outcome.distance, now.unix_ms);
        }
        if let Some(k) = (0..2).find(|&k| self.seats[k].consecutive >= FORFEIT_AFTER) {
            self.status = MatchStatus::Forfeited;
            self.forfeited_by = Some(ROLES[k]);
        }
        if let Some(p) = self.paced
            && ended
            && self.status.is_open()
            && self.score.episodes >= p.episodes
        {
            self.status = MatchStatus::Finished;
        }
        let resolved = Resolved {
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
        self.recent.push_back(resolved.clone());
        if self.recent.len() > RECENT_MOVES {
            self.recent.pop_front();
        }
        if self.paced.is_some() && ended && self.status.is_open() {
            self.begin_episode(now.at);
        }
        let record = self.record_due(ended, now);
        Moved {
            resolved,
            episode,
            record,
        }
    }

    /// The record of an episode that ended, as far as the match keeps it.
    fn kept_episode(
        &self,
        outcome: EpisodeOutcome,
        distance: u32,
        unix_ms: i64,
    ) -> Option<EpisodeRecord> {
        let moves: &[MoveRec] = match self.batch {
            None | Some(RecordMode::Full) => &self.moves,
            Some(RecordMode::Summary) => &[],
            Some(RecordMode::None) => return None,
        };
        let (invader, defender) = self.game.position(self.start);
        let mut rec = episode_record(
            &self.id,
            self.episode,
            Some(outcome),
            distance,
            [invader, defender],
            moves,
            unix_ms,
        );
        // The length of the episode played, whether its moves are kept or not.
        rec.steps = self.moves.len() as u32;
        Some(rec)
    }

    /// The current episode as far as it went, when it has moves and is not over (a replay
    /// shows it last); once the match ended, the episode its end recorded, if any (on its
    /// way to the store).
    pub fn current_episode(&self) -> Option<EpisodeRecord> {
        if self.done || self.moves.is_empty() {
            return self.ended_episode.clone();
        }
        let (invader, defender) = self.game.position(self.start);
        Some(episode_record(
            &self.id,
            self.episode,
            None,
            0,
            [invader, defender],
            &self.moves,
            0,
        ))
    }

    /// Records the current episode as abandoned when it has moves and is not over.
    fn abandon_episode(&mut self, unix_ms: i64) -> Option<EpisodeRecord> {
        if self.done || self.moves.is_empty() {
            return None;
        }
        let (inv, _) = self.game.position(self.state);
        self.score.abandoned += 1;
        self.done = true;
        let distance = inv.manhattan(self.game.spec().territory());
        self.kept_episode(EpisodeOutcome::Abandoned, distance, unix_ms)
    }

    fn begin_episode(&mut self, now: Instant) {
        self.episode += 1;
        self.step = 0;
        self.state = self.game.sample_start(&mut self.starts);
        self.start = self.state;
        self.done = false;
        self.moves.clear();
        self.pending = [None, None];
        self.opened = now;
    }

    /// A seat's reset: the next episode starts (one with moves and not over is recorded as
    /// abandoned; one without moves yet is kept, so both seats may send a reset). In a
    /// paced match it only reads the episode being played. Returns the observation and
    /// what to commit.
    pub fn reset(
        &mut self,
        role: Role,
        now: Now,
    ) -> Result<(Observation, Option<(EpisodeRecord, MatchRecord)>), AppError> {
        self.check_open()?;
        self.touch(now.at);
        if self.paced.is_some() {
            return Ok((self.observation(role), None));
        }
        if self.pending.iter().any(Option::is_some) {
            return Err(AppError::precondition(
                ErrorCode::MovePending,
                "a seat's action is waiting for this move; step instead, or wait for the move",
            ));
        }
        if !self.done && self.moves.is_empty() {
            return Ok((self.observation(role), None));
        }
        let abandoned = self.abandon_episode(now.unix_ms);
        self.begin_episode(now.at);
        let commit = abandoned.map(|ep| (ep, self.record(now.unix_ms)));
        Ok((self.observation(role), commit))
    }

    /// Ends the match: an unfinished episode is recorded as abandoned, and the status
    /// becomes `status` unless the match was over already. A seat that closes a paced
    /// match (`by`) forfeits it. Returns the final view, the record and the episode to
    /// commit.
    pub fn end(
        &mut self,
        status: MatchStatus,
        by: Option<Role>,
        unix_ms: i64,
    ) -> (MatchView, MatchRecord, Option<EpisodeRecord>) {
        let episode = self.abandon_episode(unix_ms);
        self.ended_episode.clone_from(&episode);
        if self.status.is_open() {
            match by {
                Some(role) if self.paced.is_some() => {
                    self.status = MatchStatus::Forfeited;
                    self.forfeited_by = Some(role);
                }
                _ => self.status = status,
            }
        }
        (self.view(unix_ms), self.record(unix_ms), episode)
    }

    /// Whether the current episode is over (a batch starts the next one on its next step).
    pub fn done(&self) -> bool {
        self.done
    }

    /// A batch's reset with a seed: the match's starts draw anew from `seed` (as those of
    /// a match created with it would; so do its server seats' moves when the match is
    /// reproducible), and its next episode starts. An episode with no move is started
    /// again under its own number (the replay skips no number). Returns the abandoned
    /// episode, if the match keeps it.
    pub fn reseed(&mut self, seed: u64, now: Now) -> Result<Option<EpisodeRecord>, AppError> {
        self.check_open()?;
        self.touch(now.at);
        let unplayed = !self.done && self.moves.is_empty();
        let abandoned = self.abandon_episode(now.unix_ms);
        self.seed = seed;
        self.starts = seeded(seed);
        if self.draws.reproducible {
            self.draws = Draws::of_seed(seed);
        }
        if unplayed {
            self.episode -= 1;
        }
        self.begin_episode(now.at);
        Ok(abandoned)
    }

    /// The key of the server seats' draws, as the match shows it: once the match is over,
    /// or always for a reproducible match (whose key anyone can derive from its seed).
    pub fn shown_secret(&self) -> Option<String> {
        (self.draws.reproducible || !self.status.is_open()).then(|| hex::encode(self.draws.secret))
    }

    /// The key of the server seats' draws, for the store (the views show it only as
    /// [`shown_secret`](Self::shown_secret) says).
    pub fn stored_secret(&self) -> String {
        hex::encode(self.draws.secret)
    }

    /// One match's column of a batch reply for a move it just played.
    pub fn column_moved(&self, r: &Resolved, role: Role) -> Column {
        Column {
            entry: BatchEntry::Moved,
            state_id: r.state,
            episode: r.episode,
            step: r.step,
            reward: r.reward(role),
            outcome: r.kind,
            distance: if r.kind.is_done() { r.distance } else { 0 },
            opponent_action: r.actions[1 - slot(role)] as u32,
        }
    }

    /// One match's column of a batch reply that shows it as it stands (`entry` says why
    /// it did not move).
    pub fn column_now(&self, entry: BatchEntry) -> Column {
        Column {
            entry,
            state_id: self.state,
            episode: self.episode,
            step: self.step,
            reward: 0.0,
            outcome: OutcomeKind::Ongoing,
            distance: 0,
            opponent_action: 0,
        }
    }

    /// The match record to write with a resolved move: always when the match ended, and
    /// with a finished episode at most once a second (the episodes are the durable
    /// truth; the record's score is a summary). A batch's match writes its record only
    /// when it opens and ends (its steps come too fast for a record a second each).
    fn record_due(&mut self, episode_ended: bool, now: Now) -> Option<MatchRecord> {
        let due = !self.status.is_open()
            || (self.batch.is_none()
                && episode_ended
                && now.at.saturating_duration_since(self.recorded_at) >= RECORD_EVERY);
        due.then(|| {
            self.recorded_at = now.at;
            self.record(now.unix_ms)
        })
    }
}

/// One match's entry in every column of a batch reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Column {
    pub entry: BatchEntry,
    pub state_id: StateId,
    pub episode: u32,
    pub step: u32,
    pub reward: f64,
    /// `Ongoing` unless the move ended the episode.
    pub outcome: OutcomeKind,
    pub distance: u32,
    pub opponent_action: u32,
}

/// The roles whose flag is set, invader first.
pub(super) fn timed_out(flags: [bool; 2]) -> Vec<Role> {
    ROLES.iter().filter(|&&r| flags[slot(r)]).copied().collect()
}

mod views;

#[cfg(test)]
mod tests;

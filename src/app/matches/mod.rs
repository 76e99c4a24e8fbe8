//! Matches: create, step (simultaneous moves, deadlines, timeouts, forfeits), reset, get,
//! replay, close, expiry. The rules of a match are the plain state machine of
//! [`state`]; this module is its async shell: the registry of open matches, waiting for
//! the other seat or the deadline, the pacer of tournament matches, and the writer that
//! commits finished episodes in groups.
//!
//! Each open match is one `std::sync::Mutex<MatchState>` (no other lock is ever taken
//! while it is held): every critical section is a few table look-ups, never an `.await`.
//! A seat whose opponent is remote waits for the move on a `watch` channel that carries
//! the number of the last *committed* move, so no one sees a move that ends an episode
//! before the episode is in the database.

mod batch;
mod records;
mod registry;
mod state;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::watch;

pub use batch::{CreateBatch, MAX_BATCH};
pub(crate) use records::played_match_records;
use registry::Entry;
pub(crate) use registry::Matches;
use state::{Draws, MatchInit, MatchState, Moved, Pace, Seat, SeatKind, Submitted};
pub use state::{FORFEIT_AFTER, Paced};

use super::error::{AppError, ErrorCode, ErrorKind};
use super::limits::{Caller, Held, Permit};
use super::views::{
    CreatedMatch, LiveMatchView, MatchView, Observation, ReplayView, SeatToken, StepResult,
};
use super::{App, GameInput, Now, defaults, game_name, random_seed, tokens};
use crate::game::{Action, Game, Role};
use crate::states::MatchStatus;
use crate::store::{MatchRecord, StoreError};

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
    /// Seed of the episodes' starts (and of the server seats' moves when `reproducible`);
    /// drawn when absent.
    pub seed: Option<u64>,
    /// Whether the server seats' moves draw from the seed too (a learner's reproducible
    /// opponent), instead of from a secret key revealed when the match is over.
    pub reproducible: bool,
    /// Per-move deadline in milliseconds (the server's default when absent).
    pub move_deadline_ms: Option<u64>,
    /// A match the server paces (tournament matches); `None`: the seats pace it.
    pub paced: Option<Paced>,
}

/// The draws of a match's server seats: from `seed` when `reproducible`, else keyed by a
/// fresh secret of 256 bits from the operating system.
pub(crate) fn draws_for(reproducible: bool, seed: u64) -> Draws {
    if reproducible {
        Draws::of_seed(seed)
    } else {
        let mut secret = [0u8; 32];
        getrandom::fill(&mut secret).expect("the operating system's random source works");
        Draws::secret(secret)
    }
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
        let view = entry.lock().live_view(Now::read().unix_ms);
        if !view.info.status.is_open() {
            // The last view: the next call ends the stream.
            self.live = None;
            self.stored = None;
        }
        Some(view)
    }
}

impl App {
    /// An open match; for one that is over, an error that says how it ended.
    ///
    /// The seat's `token` comes first for a match that is over: no token, or one this
    /// server never issued, is refused as it would be for an open match (401); an issued
    /// token learns that the match is over (409).
    async fn entry(&self, id: &str, token: Option<&str>) -> Result<Arc<Entry>, AppError> {
        if let Some(e) = self.inner.matches.get(id) {
            return Ok(e);
        }
        match self.inner.store.get_match(id).await {
            Ok(rec) => {
                if let Some(owner) = self.match_owner(&rec).await? {
                    return Err(AppError::elsewhere(&format!("match {id:?}"), owner));
                }
                let refused = match token {
                    None => Some(tokens::Refused::Missing),
                    Some(t) => {
                        let hash = tokens::hash(t);
                        let known = self.inner.store.token_known(&hex::encode(hash)).await?;
                        (!known).then_some(tokens::Refused::NotHere(hash))
                    }
                };
                if let Some(r) = refused {
                    return Err(self.refused(r, "this match").await);
                }
                Err(AppError::precondition(
                    ErrorCode::MatchOver,
                    format!("match {id:?} is {}; open a new one", rec.status),
                ))
            }
            Err(StoreError::NotFound(_)) => Err(match_not_found(id)),
            Err(e) => Err(e.into()),
        }
    }

    /// The other live replica that holds an open match in memory, if any.
    async fn match_owner(&self, rec: &MatchRecord) -> Result<Option<crate::app::Owner>, AppError> {
        match (&rec.owner, rec.status == MatchStatus::Open.name()) {
            (Some(owner), true) => self.live_owner(owner).await,
            _ => Ok(None),
        }
    }

    /// The seat `token` holds in an open match.
    async fn seat_of(&self, entry: &Entry, token: Option<&str>) -> Result<Role, AppError> {
        let refused = entry.lock().authenticate(token);
        match refused {
            Ok(role) => Ok(role),
            Err(r) => Err(self.refused(r, "this match").await),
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
        if let Ok(rec) = self.inner.store.get_match(id).await
            && let Some(owner) = self.match_owner(&rec).await?
        {
            return Err(AppError::elsewhere(&format!("match {id:?}"), owner));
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

    /// `n` open-match permits for `caller`: counted against its address's limit and the
    /// server's, all at once or none.
    pub(crate) fn match_permits(&self, caller: &Caller, n: usize) -> Result<Vec<Permit>, AppError> {
        let cfg = &self.inner.config;
        self.inner.limiter.acquire_many(
            Held::Match,
            caller,
            cfg.limits.matches_per_address,
            Some(cfg.max_open_matches),
            None,
            n,
        )
    }

    /// Opens a match for `caller` (whose open matches count against its address's limit).
    pub async fn create_match(
        &self,
        req: CreateMatch,
        caller: &Caller,
    ) -> Result<CreatedMatch, AppError> {
        if !self.is_ready() {
            return Err(AppError::not_ready());
        }
        let cfg = &self.inner.config;
        let spec = req.game.resolve()?;
        let game = Game::new(spec.clone());
        self.check_playable(&game)?;
        let deadline = match req.move_deadline_ms {
            None => cfg.default_move_deadline,
            Some(ms) if ms == 0 || Duration::from_millis(ms) > cfg.max_move_deadline => {
                return Err(AppError::invalid(
                    ErrorCode::InvalidDeadline,
                    format!(
                        "move_deadline_ms must be between 1 and {}, got {ms}",
                        cfg.max_move_deadline.as_millis()
                    ),
                ));
            }
            Some(ms) => Duration::from_millis(ms),
        };
        let labels = [
            (Role::Invader, &req.invader),
            (Role::Defender, &req.defender),
        ]
        .into_iter()
        .filter_map(|(role, seat)| match seat {
            SeatRequest::Policy(name) => Some((name.as_str(), role)),
            SeatRequest::Remote => None,
        })
        .collect::<Vec<_>>();
        self.make_references(&labels, &spec, caller).await?;
        let mut tokens = BTreeMap::new();
        let mut hashes = Vec::new();
        let mut seat = |role: Role, r: &SeatRequest| -> Result<Seat, AppError> {
            let kind = match r {
                SeatRequest::Remote => {
                    let (token, token_hash) = tokens::issue();
                    tokens.insert(role, SeatToken { token });
                    hashes.push(token_hash);
                    SeatKind::Remote { token_hash }
                }
                SeatRequest::Policy(name) => SeatKind::Policy(self.seat_policy(name, &spec, role)?),
            };
            Ok(Seat::new(kind))
        };
        let seats = [
            seat(Role::Invader, &req.invader)?,
            seat(Role::Defender, &req.defender)?,
        ];
        if tokens.is_empty() {
            return Err(AppError::unprocessable(
                ErrorCode::NoRemoteSeat,
                "at least one seat must be remote ({\"remote\": true}); policy-against-policy play is a tournament",
            ));
        }
        let permit = self.match_permits(caller, 1)?.pop().expect("one permit");
        let seed = req.seed.unwrap_or_else(random_seed);
        let id = format!("m_{}", super::random_hex(8));
        let now = Now::read();
        let st = MatchState::new(
            MatchInit {
                id: id.clone(),
                game_name: game_name(&spec),
                game: Arc::new(game),
                seats,
                seed,
                deadline,
                draws: draws_for(req.reproducible, seed),
                paced: req.paced,
                batch: None,
            },
            now,
        );
        let observations: BTreeMap<Role, Observation> =
            tokens.keys().map(|&r| (r, st.observation(r))).collect();
        let observation = observations
            .values()
            .next()
            .expect("one remote seat")
            .clone();
        let issued: Vec<_> = hashes
            .iter()
            .map(|h| tokens::record(h, &id, now.unix_ms))
            .collect();
        self.inner.store.insert_tokens(&issued).await?;
        self.inner
            .store
            .upsert_match(&self.inner.matches.owned(st.record(now.unix_ms)))
            .await?;
        let entry = Arc::new(Entry {
            state: Mutex::new(st),
            committed: watch::channel(0).0,
            permit: Mutex::new(Some(permit)),
        });
        self.inner.matches.insert(id.clone(), entry.clone());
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

    /// `game_too_large` for a game larger than this server plays.
    fn check_playable(&self, game: &Game) -> Result<(), AppError> {
        let max = self.inner.config.max_policy_states;
        if game.num_states() > max {
            return Err(AppError::new(
                ErrorKind::TooLarge,
                ErrorCode::GameTooLarge,
                format!(
                    "the grid has {} positions; this server plays at most {max}",
                    game.num_states(),
                ),
            ));
        }
        Ok(())
    }

    /// A seat's observation now (e.g. when an agent joins a stream).
    pub async fn observe(&self, id: &str, token: Option<&str>) -> Result<Observation, AppError> {
        let entry = self.entry(id, token).await?;
        let role = self.seat_of(&entry, token).await?;
        Ok(entry.lock().observation(role))
    }

    /// Plays one seat's action. With a remote opponent, waits for its action or the
    /// deadline (then the opponent plays its default action and the timeout is recorded).
    /// `expected_step`, when given, must be the step of the observation the action answers.
    pub async fn step(
        &self,
        id: &str,
        token: Option<&str>,
        action: Action,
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
        action: Action,
        expected_step: Option<u32>,
    ) -> Result<StepResult, AppError> {
        let entry = self.entry(id, token).await?;
        let role = self.seat_of(&entry, token).await?;
        let mut rx = entry.committed.subscribe();
        let submitted = entry.lock().act(role, action, expected_step, Now::read())?;
        let (target, deadline) = match submitted {
            Submitted::Moved(moved) => return self.publish(&entry, *moved, role).await,
            Submitted::Wait { target, deadline } => (target, deadline),
        };
        let mut deadline = Some(tokio::time::Instant::from_std(deadline));
        loop {
            tokio::select! {
                changed = async { rx.wait_for(|v| *v >= target).await.map(|_| ()) } => {
                    if changed.is_err() {
                        return Err(AppError::new(
                            ErrorKind::Unavailable,
                            ErrorCode::MatchClosed,
                            "the match was closed while this step waited",
                        ));
                    }
                    break;
                }
                _ = tokio::time::sleep_until(deadline.unwrap_or_else(tokio::time::Instant::now)), if deadline.is_some() => {
                    deadline = None;
                    let moved = entry.lock().deadline_passed(role, target, Now::read())?;
                    if let Some(moved) = moved {
                        self.inner.metrics.record_timeout();
                        return self.publish(&entry, *moved, role).await;
                    }
                }
            }
        }
        entry.lock().result_of(target, role)
    }

    /// Commits what a resolved move produced, then tells waiting seats, then replies.
    async fn publish(
        &self,
        entry: &Arc<Entry>,
        moved: Moved,
        role: Role,
    ) -> Result<StepResult, AppError> {
        let result = entry.lock().result_for(&moved, role);
        self.commit_move(entry, moved).await?;
        Ok(result)
    }

    /// Commits what a move produced (when there is something to write), then tells
    /// waiting seats and watchers.
    async fn commit_move(&self, entry: &Arc<Entry>, moved: Moved) -> Result<(), AppError> {
        let seq = moved.resolved.seq;
        if moved.episode.is_none() && moved.record.is_none() {
            entry.notify(seq);
            return Ok(());
        }
        // Commit and wake the other seat on a task of its own, so that a caller that goes
        // away mid-commit (a client disconnect) cannot leave the other seat waiting.
        let (app, entry, ended) = (self.clone(), entry.clone(), moved.episode.is_some());
        tokio::spawn(async move {
            let result = app
                .inner
                .matches
                .commit(
                    moved.record.into_iter().collect(),
                    moved.episode.into_iter().collect(),
                )
                .await;
            if ended && result.is_ok() {
                app.inner.metrics.record_episode();
            }
            entry.notify(seq);
            result
        })
        .await
        .map_err(|e| AppError::internal(format!("commit task failed: {e}")))?
    }

    /// The deadline keeper of a paced match: whenever a move stays unresolved for the
    /// deadline, every missing seat plays (see [`MatchState::pace`]). Ends with the match.
    fn spawn_pacer(&self, entry: Arc<Entry>) {
        let app = self.clone();
        tokio::spawn(async move {
            let mut rx = entry.committed.subscribe();
            loop {
                let Some((armed, due)) = entry.lock().pacer_wake() else {
                    return;
                };
                tokio::select! {
                    _ = tokio::time::sleep_until(tokio::time::Instant::from_std(due)) => {}
                    changed = async { rx.wait_for(|v| *v > armed).await.map(|_| ()) } => {
                        if changed.is_err() { return; }
                        continue;
                    }
                }
                let pace = entry.lock().pace(armed, Now::read());
                match pace {
                    Pace::Over => return,
                    Pace::NotDue => {}
                    Pace::Moved(moved) => {
                        app.inner.metrics.record_timeout();
                        if let Err(e) = app.commit_move(&entry, *moved).await {
                            tracing::error!(error = %e, "could not commit a move played at its deadline");
                        }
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
        while entry.lock().status().is_open() {
            if rx.changed().await.is_err() {
                break;
            }
        }
        self.finish(&entry, MatchStatus::Closed, None).await
    }

    /// Closes an open match on the server's behalf (e.g. its tournament was cancelled).
    pub(crate) async fn close_by_server(&self, id: &str) -> Result<(), AppError> {
        if let Some(entry) = self.inner.matches.get(id) {
            self.finish(&entry, MatchStatus::Closed, None).await?;
        }
        Ok(())
    }

    /// Starts the next episode. A reset during an episode records it as abandoned; a reset
    /// of an episode with no moves yet changes nothing (so both seats may send one).
    pub async fn reset(&self, id: &str, token: Option<&str>) -> Result<Observation, AppError> {
        let entry = self.entry(id, token).await?;
        let role = self.seat_of(&entry, token).await?;
        let (obs, commit) = entry.lock().reset(role, Now::read())?;
        if let Some((episode, record)) = commit {
            self.inner
                .matches
                .commit(vec![record], vec![episode])
                .await?;
        }
        Ok(obs)
    }

    /// A match: open ones from memory, others from the store.
    pub async fn get_match(&self, id: &str) -> Result<MatchView, AppError> {
        if let Some(e) = self.inner.matches.get(id) {
            return Ok(e.lock().view(Now::read().unix_ms));
        }
        match self.inner.store.get_match(id).await {
            Ok(rec) => {
                // Open on another replica: its stored view is behind; the owner's is not.
                if let Some(owner) = self.match_owner(&rec).await? {
                    return Err(AppError::elsewhere(&format!("match {id:?}"), owner));
                }
                records::stored_view(&rec)
            }
            Err(StoreError::NotFound(_)) => Err(match_not_found(id)),
            Err(e) => Err(e.into()),
        }
    }

    /// Recent matches, open ones first (`limit` absent: [`defaults::MATCH_LIST`]'s
    /// default).
    pub async fn list_matches(&self, limit: Option<u32>) -> Result<Vec<MatchView>, AppError> {
        let limit = defaults::MATCH_LIST.take(limit)?;
        let unix_ms = Now::read().unix_ms;
        let mut out: Vec<MatchView> = self
            .inner
            .matches
            .entries()
            .iter()
            .map(|e| e.lock().view(unix_ms))
            .collect();
        out.sort_by(|a, b| b.created_at_ms.cmp(&a.created_at_ms).then(b.id.cmp(&a.id)));
        out.truncate(limit as usize);
        for rec in self.inner.store.list_matches(limit).await? {
            if out.len() >= limit as usize {
                break;
            }
            if rec.status != MatchStatus::Open.name()
                && let Ok(v) = records::stored_view(&rec)
            {
                out.push(v);
            }
        }
        Ok(out)
    }

    /// Every episode of a match, with its joint moves: enough to replay it exactly.
    pub async fn replay(&self, id: &str) -> Result<ReplayView, AppError> {
        let (spec, current) = match self.inner.matches.get(id) {
            Some(e) => {
                let st = e.lock();
                (st.game().spec().clone(), st.current_episode())
            }
            None => {
                let rec = self.inner.store.get_match(id).await.map_err(|e| match e {
                    StoreError::NotFound(_) => match_not_found(id),
                    e => e.into(),
                })?;
                let stored: serde_json::Value = serde_json::from_str(&rec.spec)
                    .map_err(|e| AppError::internal(e.to_string()))?;
                let spec = serde_json::from_value(stored["game"].clone())
                    .map_err(|e| AppError::internal(format!("stored match {id}: {e}")))?;
                (spec, None)
            }
        };
        let mut stored = self.inner.store.list_episodes(id).await?;
        // An ended match's last episode may have been stored since it was read above.
        stored.extend(current.filter(|c| stored.iter().all(|s| s.number != c.number)));
        let episodes = stored
            .iter()
            .map(|r| records::episode_view(&spec, r))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ReplayView {
            id: id.into(),
            game: spec.to_json(),
            episodes,
        })
    }

    /// Closes a match (a seat's token is needed); an unfinished episode is recorded as
    /// abandoned. A seat that closes a tournament's match forfeits it.
    pub async fn close_match(&self, id: &str, token: Option<&str>) -> Result<MatchView, AppError> {
        let entry = self.entry(id, token).await?;
        let role = self.seat_of(&entry, token).await?;
        self.finish(&entry, MatchStatus::Closed, Some(role)).await
    }

    async fn finish(
        &self,
        entry: &Arc<Entry>,
        status: MatchStatus,
        by: Option<Role>,
    ) -> Result<MatchView, AppError> {
        let (view, rec, ep) = entry.lock().end(status, by, Now::read().unix_ms);
        // Stored first, then dropped from memory: a read in between sees the entry (already
        // over), never an older stored record.
        let stored = self
            .inner
            .matches
            .commit(vec![rec], ep.into_iter().collect())
            .await;
        self.inner.matches.remove(&view.id);
        entry.release();
        // Wake seats waiting on a move that will not come.
        entry.committed.send_replace(u64::MAX);
        stored?;
        Ok(view)
    }

    /// Ends here, as interrupted, the open matches whose stored record says interrupted:
    /// another replica marked them so while this one's lease had expired (a pause longer
    /// than the lease). How many.
    pub(crate) async fn end_matches_interrupted_elsewhere(&self) -> Result<usize, AppError> {
        let mut n = 0;
        for entry in self.inner.matches.entries() {
            let id = entry.lock().id().to_string();
            let stored = match self.inner.store.get_match(&id).await {
                Ok(rec) => rec,
                Err(crate::store::StoreError::NotFound(_)) => continue,
                Err(e) => return Err(e.into()),
            };
            if stored.status == MatchStatus::Interrupted.name() {
                self.finish(&entry, MatchStatus::Interrupted, None).await?;
                n += 1;
            }
        }
        Ok(n)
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
                let now = Now::read().at;
                let expired: Vec<Arc<Entry>> = app
                    .inner
                    .matches
                    .entries()
                    .into_iter()
                    .filter(|e| e.lock().expired(now, ttl))
                    .collect();
                for e in expired {
                    let id = e.lock().id().to_string();
                    if let Err(err) = app.finish(&e, MatchStatus::Abandoned, None).await {
                        tracing::error!(match_id = %id, error = %err, "could not expire match");
                    } else {
                        tracing::debug!(match_id = %id, "match expired");
                    }
                }
                app.sweep_batches().await;
            }
        });
    }
}

fn match_not_found(id: &str) -> AppError {
    AppError::not_found(ErrorCode::MatchNotFound, format!("no match {id:?}"))
}

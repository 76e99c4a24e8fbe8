//! Batches: N ordinary matches in which one agent plays the same seat against server
//! policies, stepped together by one request. Each match is an entry of the registry like
//! any other (listed, replayable, counted against the open-match limits, closable one by
//! one with the batch's token, which is every match's seat token); the batch only holds
//! them in column order and steps them one after the other under each match's own lock.
//!
//! A step is all or nothing at the level of the request: the wrong number of actions or
//! an action out of range refuses it before any match moves. A match that is no longer
//! open (closed elsewhere, expired) answers `over` in its column, with its reason, and the
//! others play on.
//!
//! Finished episodes reset in Gymnasium's `NEXT_STEP` manner: the step after an episode
//! ended starts the next one and ignores that match's action. Match i of a batch created
//! with seed `s` draws its starts from `s + i`, exactly as a single match created with
//! that seed; its opponent's moves draw from a secret key of its own, or, in a batch
//! created `reproducible`, from `s + i` too.
//!
//! Storage fits the rate: the kept episodes of a batch are buffered and handed to the
//! episode writer in groups ([`FLUSH_EPISODES`] episodes or [`FLUSH_EVERY`], whichever
//! comes first, checked at each request and, for an idle batch, at the expiry tick: at
//! most 10 s), at most one group in flight per batch; a reply does not wait for its
//! episodes to be committed, and a replay shows them once they are. A batch whose matches
//! have all ended (closed one by one, expired) is forgotten at the expiry tick: then its
//! requests answer `batch_not_found`. A failed group refuses the batch's next request (before
//! anything moves). A batch's matches write their record when they open and when they end.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex as StdMutex};
use std::time::{Duration, Instant};

use tokio::sync::{Mutex, oneshot, watch};

use super::registry::Entry;
use super::state::{Column, MatchInit, MatchState, Seat, SeatKind, Submitted};
use crate::app::error::{AppError, ErrorCode, ErrorKind};
use crate::app::limits::Caller;
use crate::app::tokens::{self, Refused, TokenHash};
use crate::app::views::{BatchMatchError, BatchObservations, BatchView, CreatedBatch};
use crate::app::{App, GameInput, Now, game_name, random_hex, random_seed};
use crate::game::{Game, OutcomeKind, Role};
use crate::states::{BatchEntry, MatchStatus, RecordMode};
use crate::store::{EpisodeRecord, LeaseKind};

/// The most matches in one batch.
pub const MAX_BATCH: u32 = 1024;

/// Kept episodes a batch buffers before it hands them to the writer. Large groups are
/// what makes the rate: the episodes of one match sit together in the store's key order,
/// so a group with many episodes a match writes each page once for all of them.
const FLUSH_EPISODES: usize = 4096;

/// The longest a kept episode waits in a batch's buffer (checked at each request).
const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// A request to open a batch.
#[derive(Clone, Debug)]
pub struct CreateBatch {
    /// The game of every match.
    pub game: GameInput,
    /// The agent's seat in every match.
    pub role: Role,
    /// The server policies in the other seat: one for every match, or one per match.
    pub opponents: Vec<String>,
    /// How many matches (1 to [`MAX_BATCH`]).
    pub num_matches: u32,
    /// Match i's starts draw from `seed + i`; drawn when absent.
    pub seed: Option<u64>,
    /// Whether match i's opponent moves draw from `seed + i` too (see [`CreateMatch`]).
    pub reproducible: bool,
    /// What is kept of each finished episode.
    pub record: RecordMode,
}

/// An open batch.
pub(crate) struct Batch {
    id: String,
    token_hash: TokenHash,
    role: Role,
    record: RecordMode,
    game: Arc<Game>,
    game_name: String,
    seed: u64,
    reproducible: bool,
    entries: Vec<Arc<Entry>>,
    match_ids: Vec<String>,
    opponents: Vec<String>,
    created_at_ms: i64,
    steps: AtomicU64,
    /// One request at a time, and the kept episodes waiting to be written.
    run: Mutex<Run>,
}

/// What a batch's requests share: the buffer of kept episodes and the group in flight.
struct Run {
    episodes: Vec<EpisodeRecord>,
    flushed_at: Instant,
    in_flight: Option<oneshot::Receiver<Result<(), AppError>>>,
}

impl Batch {
    /// The batch as anyone may see it.
    fn view(&self) -> BatchView {
        let open = self
            .entries
            .iter()
            .filter(|e| e.lock().status().is_open())
            .count();
        BatchView {
            id: self.id.clone(),
            role: self.role,
            game_name: self.game_name.clone(),
            game: self.game.spec().to_json(),
            match_ids: self.match_ids.clone(),
            opponents: self.opponents.clone(),
            record: self.record,
            seed: self.seed,
            reproducible: self.reproducible,
            actions: self.game.legal_actions(self.role).to_vec(),
            opponent_actions: self.game.legal_actions(self.role.other()).to_vec(),
            open_matches: open as u32,
            steps: self.steps.load(Ordering::Relaxed),
            created_at_ms: self.created_at_ms,
        }
    }

    /// Whether every match has left memory (closed, expired, interrupted).
    fn over(&self) -> bool {
        self.entries.iter().all(|e| !e.lock().status().is_open())
    }

    fn authenticate(&self, token: Option<&str>) -> Result<(), Refused> {
        let Some(token) = token.filter(|t| !t.is_empty()) else {
            return Err(Refused::Missing);
        };
        let hash = tokens::hash(token);
        if tokens::same(&self.token_hash, &hash) {
            Ok(())
        } else {
            Err(Refused::NotHere(hash))
        }
    }
}

/// The columns of a reply under construction.
struct Columns {
    out: BatchObservations,
}

impl Columns {
    fn with_capacity(n: usize) -> Columns {
        Columns {
            out: BatchObservations {
                entry: Vec::with_capacity(n),
                state_id: Vec::with_capacity(n),
                episode: Vec::with_capacity(n),
                step: Vec::with_capacity(n),
                reward: Vec::with_capacity(n),
                terminated: Vec::with_capacity(n),
                truncated: Vec::with_capacity(n),
                outcome: Vec::with_capacity(n),
                distance: Vec::with_capacity(n),
                opponent_action: Vec::with_capacity(n),
                invader: Vec::with_capacity(n),
                defender: Vec::with_capacity(n),
                errors: Vec::new(),
            },
        }
    }

    fn push(&mut self, game: &Game, c: Column) {
        let o = &mut self.out;
        let (invader, defender) = game.position(c.state_id);
        o.entry.push(c.entry);
        o.state_id.push(c.state_id);
        o.episode.push(c.episode);
        o.step.push(c.step);
        o.reward.push(c.reward);
        o.terminated.push(matches!(
            c.outcome,
            OutcomeKind::Capture | OutcomeKind::Invasion
        ));
        o.truncated.push(c.outcome == OutcomeKind::Truncated);
        o.outcome.push(c.outcome.is_done().then_some(c.outcome));
        o.distance.push(c.distance);
        o.opponent_action.push(c.opponent_action);
        o.invader.push(invader);
        o.defender.push(defender);
    }

    /// A match that did not move: its column as it stands and the reason.
    fn refuse(&mut self, game: &Game, index: usize, st: &MatchState, e: &AppError) {
        self.push(game, st.column_now(BatchEntry::Over));
        self.out.errors.push(BatchMatchError {
            index: index as u32,
            code: e.code.name().into(),
            message: e.message.clone(),
        });
    }
}

fn batch_not_found(id: &str) -> AppError {
    AppError::not_found(
        ErrorCode::BatchNotFound,
        format!(
            "no open batch {id:?} (a closed batch is forgotten; its matches stay in /v1/matches)"
        ),
    )
}

impl App {
    /// Opens a batch for `caller` (each of its matches counts against the open-match
    /// limits). Nothing is opened when any part is refused.
    pub async fn create_batch(
        &self,
        req: CreateBatch,
        caller: &Caller,
    ) -> Result<CreatedBatch, AppError> {
        if !self.is_ready() {
            return Err(AppError::not_ready());
        }
        let cfg = &self.inner.config;
        let n = req.num_matches;
        if !(1..=MAX_BATCH).contains(&n) {
            return Err(AppError::invalid(
                ErrorCode::InvalidBatchSize,
                format!("num_matches must be between 1 and {MAX_BATCH}, got {n}"),
            ));
        }
        let n = n as usize;
        if req.opponents.len() != 1 && req.opponents.len() != n {
            return Err(AppError::unprocessable(
                ErrorCode::InvalidOpponents,
                format!(
                    "name one opponent for every match, or one per match ({n}); got {}",
                    req.opponents.len()
                ),
            ));
        }
        let spec = req.game.resolve()?;
        let game = Arc::new(Game::new(spec.clone()));
        self.check_playable(&game)?;
        let other = req.role.other();
        let labels: Vec<_> = req.opponents.iter().map(|o| (o.as_str(), other)).collect();
        self.make_references(&labels, &spec, caller).await?;
        let mut by_name = HashMap::new();
        let mut policies = Vec::with_capacity(n);
        for i in 0..n {
            let name = &req.opponents[if req.opponents.len() == 1 { 0 } else { i }];
            let p = match by_name.get(name) {
                Some(p) => Arc::clone(p),
                None => {
                    let p = self.seat_policy(name, &spec, other)?;
                    by_name.insert(name.clone(), p.clone());
                    p
                }
            };
            policies.push(p);
        }
        // Every permit or none, under one lock: concurrent batches never pass the limits
        // together.
        let permits = self.match_permits(caller, n)?;
        let (token, token_hash) = tokens::issue();
        let seed = req.seed.unwrap_or_else(random_seed);
        let id = format!("b_{}", random_hex(8));
        let now = Now::read();
        let name = game_name(&spec);
        let mut entries = Vec::with_capacity(n);
        let mut records = Vec::with_capacity(n);
        let mut columns = Columns::with_capacity(n);
        for (i, (policy, permit)) in policies.iter().zip(permits).enumerate() {
            let mut seats = [
                Seat::new(SeatKind::Remote { token_hash }),
                Seat::new(SeatKind::Policy(policy.clone())),
            ];
            if req.role == Role::Defender {
                seats.swap(0, 1);
            }
            let match_seed = seed.wrapping_add(i as u64);
            let st = MatchState::new(
                MatchInit {
                    id: format!("m_{}", random_hex(8)),
                    game_name: name.clone(),
                    game: game.clone(),
                    seats,
                    seed: match_seed,
                    deadline: cfg.default_move_deadline,
                    draws: super::draws_for(req.reproducible, match_seed),
                    paced: None,
                    batch: Some(req.record),
                },
                now,
            );
            records.push(st.record(now.unix_ms));
            columns.push(&game, st.column_now(BatchEntry::Reset));
            entries.push(Arc::new(Entry {
                state: StdMutex::new(st),
                committed: watch::channel(0).0,
                permit: StdMutex::new(Some(permit)),
            }));
        }
        self.inner
            .store
            .insert_tokens(&[tokens::record(&token_hash, &id, now.unix_ms)])
            .await?;
        self.inner.matches.commit(records, Vec::new()).await?;
        let match_ids: Vec<String> = entries.iter().map(|e| e.lock().id().to_string()).collect();
        for (mid, e) in match_ids.iter().zip(&entries) {
            self.inner.matches.insert(mid.clone(), e.clone());
        }
        let batch = Arc::new(Batch {
            id: id.clone(),
            token_hash,
            role: req.role,
            record: req.record,
            game,
            game_name: name,
            seed,
            reproducible: req.reproducible,
            entries,
            match_ids,
            opponents: policies.iter().map(|p| p.view.id.clone()).collect(),
            created_at_ms: now.unix_ms,
            steps: AtomicU64::new(0),
            run: Mutex::new(Run {
                episodes: Vec::new(),
                flushed_at: now.at,
                in_flight: None,
            }),
        });
        if self.inner.store.shared() {
            // Other replicas send its requests here while this replica lives.
            self.take_lease(LeaseKind::Batch, &id).await?;
        }
        self.inner.matches.insert_batch(id.clone(), batch.clone());
        tracing::debug!(batch_id = %id, matches = n, "batch opened");
        Ok(CreatedBatch {
            batch: batch.view(),
            token,
            observations: columns.out,
        })
    }

    /// An open batch that `token` holds.
    async fn held_batch(&self, id: &str, token: Option<&str>) -> Result<Arc<Batch>, AppError> {
        let Some(batch) = self.inner.matches.get_batch(id) else {
            return Err(self.batch_not_here(id).await);
        };
        match batch.authenticate(token) {
            Ok(()) => Ok(batch),
            Err(r) => Err(self.refused(r, "this batch").await),
        }
    }

    /// A batch as anyone may see it.
    pub async fn get_batch(&self, id: &str) -> Result<BatchView, AppError> {
        match self.inner.matches.get_batch(id) {
            Some(b) => Ok(b.view()),
            None => Err(self.batch_not_here(id).await),
        }
    }

    /// `elsewhere` for a batch another live replica holds, `batch_not_found` otherwise.
    async fn batch_not_here(&self, id: &str) -> AppError {
        match self.holder(LeaseKind::Batch, id).await {
            Ok(Some(owner)) => AppError::elsewhere(&format!("batch {id:?}"), owner),
            Ok(None) => batch_not_found(id),
            Err(e) => e,
        }
    }

    /// Plays one action index per match, in column order (see [`BatchView::actions`]).
    pub async fn step_batch(
        &self,
        id: &str,
        token: Option<&str>,
        actions: &[u32],
    ) -> Result<BatchObservations, AppError> {
        let batch = self.held_batch(id, token).await?;
        let n = batch.entries.len();
        if actions.len() != n {
            return Err(AppError::unprocessable(
                ErrorCode::BatchSizeMismatch,
                format!(
                    "the batch has {n} matches: send {n} actions, one per match in column \
                     order; got {} (nothing moved)",
                    actions.len()
                ),
            ));
        }
        let legal = batch.game.legal_actions(batch.role);
        let bad: Vec<String> = actions
            .iter()
            .enumerate()
            .filter(|(_, a)| **a as usize >= legal.len())
            .take(5)
            .map(|(i, a)| format!("match {i} got {a}"))
            .collect();
        if !bad.is_empty() {
            return Err(AppError::unprocessable(
                ErrorCode::IllegalAction,
                format!(
                    "the {}'s action indices run from 0 to {} ({}); {} (nothing moved)",
                    batch.role,
                    legal.len() - 1,
                    legal
                        .iter()
                        .map(|a| a.name())
                        .collect::<Vec<_>>()
                        .join(", "),
                    bad.join(", ")
                ),
            ));
        }
        let mut run = batch.run.lock().await;
        self.flush_batch(&mut run, false).await?;
        let now = Now::read();
        let role = batch.role;
        let mut columns = Columns::with_capacity(n);
        let mut moved = Vec::with_capacity(n);
        let mut ended = 0u64;
        for (i, entry) in batch.entries.iter().enumerate() {
            let mut st = entry.lock();
            if !st.status().is_open() {
                let e = st.check_open().expect_err("not open");
                columns.refuse(&batch.game, i, &st, &e);
                continue;
            }
            if st.done() {
                match st.reset(role, now) {
                    Ok(_) => columns.push(&batch.game, st.column_now(BatchEntry::Reset)),
                    Err(e) => columns.refuse(&batch.game, i, &st, &e),
                }
                continue;
            }
            match st.act(role, legal[actions[i] as usize], None, now) {
                Ok(Submitted::Moved(m)) => {
                    if m.resolved.kind().is_done() {
                        ended += 1;
                    }
                    run.episodes.extend(m.episode);
                    moved.push((i, m.resolved.seq));
                    let c = st.column_moved(&m.resolved, role);
                    columns.push(&batch.game, c);
                }
                Ok(Submitted::Wait { .. }) => {
                    // Only a remote opponent makes a seat wait; a batch has none.
                    let e = AppError::internal("a batch's match waited for its opponent");
                    columns.refuse(&batch.game, i, &st, &e);
                }
                Err(e) => columns.refuse(&batch.game, i, &st, &e),
            }
        }
        for (i, seq) in moved.iter().copied() {
            batch.entries[i].notify(seq);
        }
        batch.steps.fetch_add(1, Ordering::Relaxed);
        self.inner
            .metrics
            .record_batch_step(moved.len() as u64, ended);
        Ok(columns.out)
    }

    /// Starts a new episode in every open match (one being played is recorded as
    /// abandoned, as far as the batch keeps episodes). With `seed`, match i first draws
    /// anew from `seed + i`.
    pub async fn reset_batch(
        &self,
        id: &str,
        token: Option<&str>,
        seed: Option<u64>,
    ) -> Result<BatchObservations, AppError> {
        let batch = self.held_batch(id, token).await?;
        let mut run = batch.run.lock().await;
        self.flush_batch(&mut run, false).await?;
        let now = Now::read();
        let mut columns = Columns::with_capacity(batch.entries.len());
        for (i, entry) in batch.entries.iter().enumerate() {
            let mut st = entry.lock();
            let reset = match seed {
                Some(s) => st.reseed(s.wrapping_add(i as u64), now),
                None => st.reset(batch.role, now).map(|(_, c)| c.map(|(ep, _)| ep)),
            };
            match reset {
                Ok(abandoned) => {
                    run.episodes.extend(abandoned);
                    columns.push(&batch.game, st.column_now(BatchEntry::Reset));
                }
                Err(e) => columns.refuse(&batch.game, i, &st, &e),
            }
        }
        Ok(columns.out)
    }

    /// Takes a batch over from another connection (a `PlayBatch` join): the batch and
    /// where every match stands. A match whose episode ended starts its next one now, so
    /// every open column is an episode to play (entry `reset`).
    pub async fn join_batch(
        &self,
        id: &str,
        token: Option<&str>,
    ) -> Result<(BatchView, BatchObservations), AppError> {
        let batch = self.held_batch(id, token).await?;
        let _run = batch.run.lock().await;
        let now = Now::read();
        let mut columns = Columns::with_capacity(batch.entries.len());
        for (i, entry) in batch.entries.iter().enumerate() {
            let mut st = entry.lock();
            let ready = if st.status().is_open() && st.done() {
                st.reset(batch.role, now).map(|_| ())
            } else {
                st.check_open()
            };
            match ready {
                Ok(()) => columns.push(&batch.game, st.column_now(BatchEntry::Reset)),
                Err(e) => columns.refuse(&batch.game, i, &st, &e),
            }
        }
        Ok((batch.view(), columns.out))
    }

    /// Closes every open match of a batch (an unfinished episode is recorded as
    /// abandoned) and forgets the batch.
    pub async fn close_batch(&self, id: &str, token: Option<&str>) -> Result<BatchView, AppError> {
        let batch = self.held_batch(id, token).await?;
        self.end_batch(&batch, MatchStatus::Closed).await?;
        Ok(batch.view())
    }

    /// Ends a batch: its kept episodes are written, its open matches end with `status`
    /// (in one transaction, or in the writer's chunks when they are many), and the batch
    /// leaves memory.
    async fn end_batch(&self, batch: &Arc<Batch>, status: MatchStatus) -> Result<(), AppError> {
        let mut run = batch.run.lock().await;
        let unix_ms = Now::read().unix_ms;
        let mut records = Vec::new();
        let mut episodes = std::mem::take(&mut run.episodes);
        let mut ended = Vec::new();
        for e in &batch.entries {
            let mut st = e.lock();
            if st.status().is_open() {
                let (_, rec, ep) = st.end(status, None, unix_ms);
                records.push(rec);
                episodes.extend(ep);
                ended.push(e.clone());
            }
        }
        if let Some(prev) = run.in_flight.take() {
            // Its failure was logged by the writer; the matches' end is still written.
            let _ = prev.await;
        }
        let stored = self.inner.matches.commit(records, episodes).await;
        for e in &ended {
            // The id first: the registry's lock is never taken while a match is locked.
            let id = e.lock().id().to_string();
            self.inner.matches.remove(&id);
            e.release();
            e.committed.send_replace(u64::MAX);
        }
        self.inner.matches.remove_batch(&batch.id);
        if self.inner.store.shared() {
            self.release_lease(LeaseKind::Batch, &batch.id).await;
        }
        tracing::debug!(batch_id = %batch.id, "batch ended");
        stored
    }

    /// Hands a batch's kept episodes to the writer when a group is due (or `now`); the
    /// group before must have been written first. Errors: the group before failed.
    async fn flush_batch(&self, run: &mut Run, now: bool) -> Result<(), AppError> {
        let due = now
            || run.episodes.len() >= FLUSH_EPISODES
            || (!run.episodes.is_empty() && run.flushed_at.elapsed() >= FLUSH_EVERY);
        if !due {
            return Ok(());
        }
        if let Some(prev) = run.in_flight.take() {
            let stored = prev.await.map_err(|_| writer_stopped())?;
            if let Err(e) = stored {
                // The writer logged what failed. A final write (`now`: close, expiry,
                // shutdown) still writes what is buffered; a request is refused first.
                tracing::error!(error = %e, "a batch's group of episodes was not stored");
                if !now {
                    return Err(AppError::internal(
                        "the batch's last group of episodes could not be stored; this request \
                         was not played, retry it",
                    ));
                }
            }
        }
        let mut episodes = std::mem::take(&mut run.episodes);
        run.flushed_at = Instant::now();
        if episodes.is_empty() {
            return Ok(());
        }
        // In key order: the store's pages fill one after the other.
        episodes.sort_unstable_by(|a, b| (&a.match_id, a.number).cmp(&(&b.match_id, b.number)));
        let rx = self
            .inner
            .matches
            .commit_later(Vec::new(), episodes)
            .await?;
        if now {
            rx.await.map_err(|_| writer_stopped())??;
        } else {
            run.in_flight = Some(rx);
        }
        Ok(())
    }

    /// The expiry tick's work on batches: drops those whose matches have all ended
    /// (expired, closed one by one), writing what they still buffer, and writes the
    /// buffer of an idle batch whose group is due (a playing batch writes its own).
    pub(crate) async fn sweep_batches(&self) {
        for b in self.inner.matches.batches() {
            if b.over() {
                let mut run = b.run.lock().await;
                if let Err(e) = self.flush_batch(&mut run, true).await {
                    tracing::error!(batch_id = %b.id, error = %e, "could not store a batch's last episodes");
                }
                self.inner.matches.remove_batch(&b.id);
            } else if let Ok(mut run) = b.run.try_lock()
                && !run.episodes.is_empty()
                && run.flushed_at.elapsed() >= FLUSH_EVERY
                && let Err(e) = self.flush_batch(&mut run, true).await
            {
                tracing::error!(batch_id = %b.id, error = %e, "could not store an idle batch's episodes");
            }
        }
    }

    /// Writes what every batch buffers (shutdown, before the open matches are marked
    /// interrupted).
    pub(crate) async fn flush_batches(&self) {
        for b in self.inner.matches.batches() {
            let mut run = b.run.lock().await;
            if let Err(e) = self.flush_batch(&mut run, true).await {
                tracing::error!(batch_id = %b.id, error = %e, "could not store a batch's episodes");
            }
        }
    }

    /// Closes a batch at the end of the stream that created it.
    pub(crate) async fn drop_batch(&self, id: &str) {
        if let Some(b) = self.inner.matches.get_batch(id)
            && let Err(e) = self.end_batch(&b, MatchStatus::Closed).await
        {
            tracing::error!(batch_id = %id, error = %e, "could not close a batch");
        }
    }
}

fn writer_stopped() -> AppError {
    AppError::new(
        ErrorKind::Unavailable,
        ErrorCode::ShuttingDown,
        "the server is stopping",
    )
}

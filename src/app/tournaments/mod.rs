//! Hosted tournaments: validated on creation ([`create`]), stored, prepared (learner
//! entrants trained, exploitability computed: [`crate::tournament::prepare`]), then played
//! as a round robin in both roles until every pairing is stored ([`play`]); resumed after
//! a restart from the pairings already stored.
//!
//! What to play when is the plain state of [`schedule`]; remote entrants take part
//! through an [`EntrantSession`] ([`compete`]): a REST long-poll or a gRPC `Compete`
//! stream. A fault of one entrant is that entrant's: closing its own match forfeits that
//! pairing, and a pairing whose task fails is stored as failed; the tournament goes on.
//!
//! Each live tournament has one lock, [`Live::state`], and no other lock is taken while it
//! is held: the watch and broadcast channels that carry its views and events are fed after
//! it is released.

mod compete;
mod create;
mod play;
mod schedule;
mod stored;
mod work;

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex, MutexGuard, RwLock};
use std::time::{Duration, Instant};

use tokio::sync::{Notify, broadcast, watch};

pub use compete::{Agent, AgentMessage, CompeteEvent, EntrantSession, Stop, Turn};
pub use stored::EntrantKind;

use schedule::Presence;
use stored::{Prepared, Spec, Stored, ViewParts, build_view};

use super::error::{AppError, ErrorCode, ErrorKind};
use super::limits::Permit;
use super::tokens::TokenHash;
use super::views::{Assignment, PairingEvent, TournamentView};
use super::{App, GameInput, Now, defaults};
use crate::game::Game;
use crate::states::TournamentStatus;
use crate::store::{LeaseKind, StoreError, TournamentRecord};
use crate::tournament::{Pairing, PairingResult};

/// The longest a long-poll for the next match waits.
pub const MAX_POLL_WAIT: Duration = Duration::from_secs(60);

/// How often standings are recomputed at most while pairings finish.
const STANDINGS_EVERY: Duration = Duration::from_millis(200);

/// A request to run a tournament.
#[derive(Clone, Debug)]
pub struct TournamentRequest {
    /// The game.
    pub game: GameInput,
    /// Episodes per pairing (absent: [`TOURNAMENT_EPISODES`](crate::app::defaults::TOURNAMENT_EPISODES)).
    pub episodes: Option<u32>,
    /// Seed (drawn when absent).
    pub seed: Option<u64>,
    /// Per-move deadline of matches with remote entrants (the server's default when absent).
    pub move_deadline_ms: Option<u64>,
    /// How long a remote entrant may be away before it forfeits (the server's default when absent).
    pub grace_ms: Option<u64>,
    /// The entrants: names and kinds.
    pub entrants: Vec<(String, EntrantKind)>,
}

/// Something that happened in a tournament.
#[derive(Clone, Debug)]
pub enum TournamentEvent {
    /// A pairing's match opened.
    MatchStarted(PairingEvent),
    /// A pairing was stored.
    MatchFinished(PairingEvent),
    /// The tournament changed: new standings, a new status.
    Updated(Box<TournamentView>),
}

/// What a resumed tournament brings from the store: its preparation and its pairings.
type StoredParts = (Option<Prepared>, Vec<(Pairing, PairingResult)>);

/// What changes while a tournament lives.
struct LiveState {
    status: TournamentStatus,
    prepared: Option<Prepared>,
    results: Vec<(Pairing, PairingResult)>,
    error: Option<String>,
    presence: Presence,
    standings_at: Option<Instant>,
    updated_at_ms: i64,
}

/// The view of a live tournament.
fn live_view(
    id: &str,
    spec: &Spec,
    created_at_ms: i64,
    st: &LiveState,
    now: Now,
) -> TournamentView {
    build_view(ViewParts {
        id,
        spec,
        created_at_ms,
        status: st.status,
        prepared: st.prepared.as_ref(),
        results: &st.results,
        error: st.error.as_deref(),
        updated_at_ms: st.updated_at_ms,
        presence: Some((&st.presence, now.at)),
    })
}

/// A tournament being prepared or played in this process.
struct Live {
    id: String,
    spec: Spec,
    game: Arc<Game>,
    created_at_ms: i64,
    /// The one lock of the tournament.
    state: Mutex<LiveState>,
    view: watch::Sender<TournamentView>,
    events: broadcast::Sender<TournamentEvent>,
    /// Per remote entrant: the match it is to play now.
    assignments: Vec<Option<watch::Sender<Option<Assignment>>>>,
    /// Per remote entrant: its token's hash.
    token_hashes: Vec<Option<TokenHash>>,
    cancel: watch::Sender<bool>,
    /// Woken when an entrant connects or disconnects, so the schedule looks again.
    presence_changed: Notify,
    /// Woken when a worker here stored one of its queued pairings.
    results_changed: Notify,
    /// The creator's share of the running-tournament limit.
    _permit: Option<Permit>,
    /// Set when another replica took its lease: it stops here without writing.
    lost: std::sync::atomic::AtomicBool,
}

impl Live {
    fn lock(&self) -> MutexGuard<'_, LiveState> {
        self.state
            .lock()
            .expect("a tournament lock is never poisoned")
    }

    fn view_of(&self, st: &LiveState, now: Now) -> TournamentView {
        live_view(&self.id, &self.spec, self.created_at_ms, st, now)
    }

    /// Publishes the current view (standings recomputed at most every
    /// [`STANDINGS_EVERY`] unless `force`).
    fn publish(&self, force: bool) {
        let now = Now::read();
        let view = {
            let mut st = self.lock();
            if !force
                && st
                    .standings_at
                    .is_some_and(|t| now.at.saturating_duration_since(t) < STANDINGS_EVERY)
            {
                return;
            }
            st.standings_at = Some(now.at);
            st.updated_at_ms = now.unix_ms;
            self.view_of(&st, now)
        };
        let _ = self
            .events
            .send(TournamentEvent::Updated(Box::new(view.clone())));
        self.view.send_replace(view);
    }

    /// The view now, computed afresh (the published one may be up to
    /// [`STANDINGS_EVERY`] old).
    fn current_view(&self) -> TournamentView {
        let st = self.lock();
        self.view_of(&st, Now::read())
    }

    fn record(&self) -> TournamentRecord {
        let st = self.lock();
        TournamentRecord {
            id: self.id.clone(),
            status: st.status.name().into(),
            spec: serde_json::to_string(&self.spec).expect("a spec serialises"),
            state: st
                .prepared
                .as_ref()
                .map(|p| serde_json::to_string(p).expect("a state serialises")),
            error: st.error.clone(),
            created_at_ms: self.created_at_ms,
            updated_at_ms: Now::read().unix_ms,
        }
    }

    fn cancelled(&self) -> bool {
        *self.cancel.borrow()
    }

    fn pairing_event(
        &self,
        p: &Pairing,
        match_id: Option<String>,
        result: Option<PairingResult>,
    ) -> PairingEvent {
        PairingEvent {
            tournament_id: self.id.clone(),
            pairing: p.index,
            defender: self.spec.entrants[p.defender].name.clone(),
            invader: self.spec.entrants[p.invader].name.clone(),
            match_id,
            result,
        }
    }

    /// Tells watchers and entrants that the tournament is over.
    fn close_assignments(&self) {
        for a in self.assignments.iter().flatten() {
            a.send_replace(None);
        }
    }
}

/// The tournaments running in this process.
#[derive(Default)]
pub(crate) struct Tournaments {
    live: RwLock<HashMap<String, Arc<Live>>>,
}

impl Tournaments {
    fn get(&self, id: &str) -> Option<Arc<Live>> {
        self.live.read().expect("lock").get(id).cloned()
    }

    fn insert(&self, live: Arc<Live>) {
        self.live
            .write()
            .expect("lock")
            .insert(live.id.clone(), live);
    }

    fn remove(&self, id: &str) {
        self.live.write().expect("lock").remove(id);
    }

    pub(crate) fn running(&self) -> usize {
        self.live.read().expect("lock").len()
    }

    fn all(&self) -> Vec<Arc<Live>> {
        self.live.read().expect("lock").values().cloned().collect()
    }
}

impl App {
    /// A live tournament from its stored parts.
    fn live_tournament(
        &self,
        id: String,
        spec: Spec,
        created_at_ms: i64,
        stored: Option<StoredParts>,
        permit: Option<Permit>,
    ) -> Result<Arc<Live>, AppError> {
        let game_spec = crate::game::GameSpec::from_json(&spec.game.to_string()).map_err(|e| {
            AppError::internal(format!("tournament {id}: stored game unreadable: {e}"))
        })?;
        let (prepared, results) = stored.unwrap_or_default();
        let token_hashes = spec
            .entrants
            .iter()
            .map(|e| {
                e.token_hash.as_deref().map(|h| {
                    let mut out = [0u8; 32];
                    hex::decode_to_slice(h, &mut out).map_err(|e| {
                        AppError::internal(format!("tournament {id}: stored token hash: {e}"))
                    })?;
                    Ok::<_, AppError>(out)
                })
            })
            .map(Option::transpose)
            .collect::<Result<Vec<_>, _>>()?;
        let st = LiveState {
            status: TournamentStatus::Pending,
            prepared,
            results,
            error: None,
            presence: Presence::new(&spec.remote(), Duration::from_millis(spec.grace_ms)),
            standings_at: None,
            updated_at_ms: created_at_ms,
        };
        let first = live_view(&id, &spec, created_at_ms, &st, Now::read());
        let live = Live {
            assignments: token_hashes
                .iter()
                .map(|h| h.map(|_| watch::channel(None).0))
                .collect(),
            token_hashes,
            id,
            game: Arc::new(Game::new(game_spec)),
            spec,
            created_at_ms,
            view: watch::channel(first).0,
            state: Mutex::new(st),
            events: broadcast::channel(1024).0,
            cancel: watch::channel(false).0,
            presence_changed: Notify::new(),
            results_changed: Notify::new(),
            _permit: permit,
            lost: std::sync::atomic::AtomicBool::new(false),
        };
        Ok(Arc::new(live))
    }

    /// Starts playing a live tournament on a task of its own, to its end.
    fn launch(&self, live: Arc<Live>) {
        self.inner.tournaments.insert(live.clone());
        let app = self.clone();
        tokio::spawn(async move {
            let outcome = app.run_tournament(&live).await;
            if live.lost.load(std::sync::atomic::Ordering::SeqCst) {
                tracing::warn!(tournament = %live.id, "another replica coordinates this tournament now; stopped here");
                live.close_assignments();
                app.inner.tournaments.remove(&live.id);
                return;
            }
            let status = match outcome {
                Ok(status) => status,
                Err(e) if !app.is_ready() => {
                    tracing::info!(tournament = %live.id, error = %e, "tournament stopped by shutdown; it resumes at the next start");
                    app.inner.tournaments.remove(&live.id);
                    return;
                }
                Err(e) => {
                    tracing::error!(tournament = %live.id, error = %e, "tournament failed");
                    live.lock().error = Some(e.public_message());
                    TournamentStatus::Failed
                }
            };
            live.lock().status = status;
            let me = app.replica_id().to_string();
            match app
                .inner
                .store
                .upsert_tournament_leased(&live.record(), &me)
                .await
            {
                Ok(true) => {
                    // Queued pairings of an ended tournament are played by no one.
                    if let Err(e) = app.inner.store.withdraw_pairing_work(&live.id).await {
                        tracing::warn!(tournament = %live.id, error = %e, "could not withdraw the queued pairings of an ended tournament");
                    }
                }
                Ok(false) => {
                    tracing::warn!(tournament = %live.id, "another replica coordinates this tournament now; its end is that one's to store")
                }
                Err(e) => {
                    tracing::error!(tournament = %live.id, error = %e, "could not store a tournament's final state")
                }
            }
            live.close_assignments();
            live.publish(true);
            app.inner.tournaments.remove(&live.id);
            app.release_lease(LeaseKind::Tournament, &live.id).await;
            app.inner.replica.wake.notify_one();
            tracing::info!(tournament = %live.id, %status, "tournament over");
        });
    }

    /// Resumes a tournament this replica has claimed (left pending or running by a
    /// previous process or a replica that died) from its stored pairings.
    pub(crate) async fn resume_tournament(&self, id: &str) -> Result<(), AppError> {
        if self.inner.tournaments.get(id).is_some() {
            return Ok(());
        }
        let rec = self.inner.store.get_tournament(id).await?;
        let stored = self.read_stored(&rec).await?;
        if stored.status.is_final() {
            self.release_lease(LeaseKind::Tournament, id).await;
            return Ok(());
        }
        tracing::info!(tournament = %rec.id, done = stored.results.len(), "resuming a tournament");
        let cancelling = stored.status == TournamentStatus::Cancelling;
        let live = self.live_tournament(
            rec.id,
            stored.spec,
            rec.created_at_ms,
            Some((stored.prepared, stored.results)),
            None,
        )?;
        // Cancelled while its coordinator stopped: it ends cancelled here.
        if cancelling {
            live.cancel.send_replace(true);
        }
        self.launch(live);
        Ok(())
    }

    /// The tournaments live here now.
    pub(crate) fn live_tournament_ids(&self) -> HashSet<String> {
        self.inner
            .tournaments
            .all()
            .iter()
            .map(|l| l.id.clone())
            .collect()
    }

    /// Stops, without writing, the tournaments whose lease this replica no longer holds.
    pub(crate) fn drop_lost_tournaments(&self, holds: impl Fn(&str) -> bool) {
        for live in self.inner.tournaments.all() {
            if !holds(&live.id) {
                live.lost.store(true, std::sync::atomic::Ordering::SeqCst);
                live.cancel.send_replace(true);
            }
        }
    }

    /// A stored tournament with its stored pairings.
    async fn read_stored(&self, rec: &TournamentRecord) -> Result<Stored, AppError> {
        let pairings = self.inner.store.list_pairings(&rec.id).await?;
        Stored::read(rec, &pairings)
    }

    /// A tournament: live, or from the store.
    pub async fn get_tournament(&self, id: &str) -> Result<TournamentView, AppError> {
        if let Some(live) = self.inner.tournaments.get(id) {
            return Ok(live.view.borrow().clone());
        }
        let rec = self
            .inner
            .store
            .get_tournament(id)
            .await
            .map_err(|e| match e {
                StoreError::NotFound(_) => tournament_not_found(id),
                e => e.into(),
            })?;
        Ok(self.read_stored(&rec).await?.view(&rec))
    }

    /// Recent tournaments, newest first (`limit` absent: [`defaults::TOURNAMENT_LIST`]'s
    /// default).
    pub async fn list_tournaments(
        &self,
        limit: Option<u32>,
    ) -> Result<Vec<TournamentView>, AppError> {
        let limit = defaults::TOURNAMENT_LIST.take(limit)?;
        let mut out = Vec::new();
        for rec in self.inner.store.list_tournaments(limit).await? {
            match self.inner.tournaments.get(&rec.id) {
                Some(live) => out.push(live.view.borrow().clone()),
                None => out.push(self.read_stored(&rec).await?.view(&rec)),
            }
        }
        Ok(out)
    }

    /// `tournament_over` for a tournament that is not live (`tournament_not_found` for
    /// one that never was).
    async fn not_live(&self, id: &str) -> AppError {
        match self.holder(LeaseKind::Tournament, id).await {
            Ok(Some(owner)) => return AppError::elsewhere(&format!("tournament {id:?}"), owner),
            Ok(None) => {}
            Err(e) => return e,
        }
        match self.get_tournament(id).await {
            Ok(view) if !view.status.is_final() => AppError {
                retry_after: Some(Duration::from_secs(1)),
                ..AppError::new(
                    ErrorKind::Unavailable,
                    ErrorCode::TournamentResuming,
                    format!(
                        "tournament {id:?} is {} but nobody coordinates it this moment (its \
                         replica stopped); another takes it over within a lease: retry",
                        view.status
                    ),
                )
            },
            Ok(view) => AppError::precondition(
                ErrorCode::TournamentOver,
                format!("tournament {id:?} is {}", view.status),
            ),
            Err(e) => e,
        }
    }

    /// Cancels a running tournament for its owner (the owner token its creation returned)
    /// or the operator (the admin token). Answers at once with the tournament as it is
    /// then: `cancelling` until its work (a learner entrant's training, its open matches)
    /// has stopped, within a second; then it is `cancelled`.
    pub async fn cancel_tournament(
        &self,
        id: &str,
        admin: Option<&str>,
        owner: Option<&str>,
    ) -> Result<TournamentView, AppError> {
        let what = format!("tournament {id:?}");
        let Some(live) = self.inner.tournaments.get(id) else {
            // Authorised first, so that a stranger learns nothing more than the list shows.
            if let Ok(rec) = self.inner.store.get_tournament(id).await {
                let spec: Spec = serde_json::from_str(&rec.spec)
                    .map_err(|e| AppError::internal(format!("stored tournament {id}: {e}")))?;
                self.check_owner(spec.owner_token_hash.as_deref(), admin, owner, &what)
                    .await?;
            }
            return Err(self.not_live(id).await);
        };
        self.check_owner(live.spec.owner_token_hash.as_deref(), admin, owner, &what)
            .await?;
        {
            let mut st = live.lock();
            // Over, but not yet out of the live set: over all the same.
            if st.status.is_final() {
                return Err(AppError::precondition(
                    ErrorCode::TournamentOver,
                    format!("tournament {id:?} is {}", st.status),
                ));
            }
            st.status = TournamentStatus::Cancelling;
        }
        live.cancel.send_replace(true);
        live.publish(true);
        Ok(live.current_view())
    }

    /// Follows a tournament: its view now, then every event, until it is over.
    pub async fn follow_tournament(&self, id: &str) -> Result<TournamentFollower, AppError> {
        match self.inner.tournaments.get(id) {
            Some(live) => {
                // Subscribed first, then the view: every pairing stored from now on comes
                // as an event, every one stored before is in the view.
                let events = live.events.subscribe();
                let first = live.current_view();
                Ok(TournamentFollower {
                    first: Some(first),
                    events: Some(events),
                    live: Some(live),
                    remote: None,
                })
            }
            None => {
                // Coordinated by another replica (or over): what the store hears of it.
                let changes = self.inner.store.tournament_changes();
                let rec = self
                    .inner
                    .store
                    .get_tournament(id)
                    .await
                    .map_err(|e| match e {
                        StoreError::NotFound(_) => tournament_not_found(id),
                        e => e.into(),
                    })?;
                let stored = self.read_stored(&rec).await?;
                let first = stored.view(&rec);
                let remote = (!first.status.is_final()).then(|| Remote {
                    app: self.clone(),
                    id: id.to_string(),
                    changes,
                    seen: stored.results.iter().map(|(p, _)| p.index).collect(),
                    pending: Default::default(),
                });
                Ok(TournamentFollower {
                    first: Some(first),
                    events: None,
                    live: None,
                    remote,
                })
            }
        }
    }
}

fn tournament_not_found(id: &str) -> AppError {
    AppError::not_found(
        ErrorCode::TournamentNotFound,
        format!("no tournament {id:?}"),
    )
}

/// A watcher of one tournament (see [`App::follow_tournament`]).
pub struct TournamentFollower {
    first: Option<TournamentView>,
    events: Option<broadcast::Receiver<TournamentEvent>>,
    live: Option<Arc<Live>>,
    /// For a tournament another replica coordinates: its stored state, read again on each
    /// change the store announces (`LISTEN`) and at least every [`REMOTE_POLL`].
    remote: Option<Remote>,
}

/// How often a follower of a tournament coordinated elsewhere reads it without being told.
const REMOTE_POLL: Duration = Duration::from_secs(2);

struct Remote {
    app: App,
    id: String,
    changes: broadcast::Receiver<String>,
    /// Pairings already told.
    seen: std::collections::HashSet<u32>,
    pending: std::collections::VecDeque<TournamentEvent>,
}

impl Remote {
    /// The next event: stored pairings not told yet, then the tournament's view.
    async fn next(&mut self) -> Option<TournamentEvent> {
        loop {
            if let Some(e) = self.pending.pop_front() {
                return Some(e);
            }
            let told = tokio::time::timeout(REMOTE_POLL, async {
                loop {
                    match self.changes.recv().await {
                        Ok(id) if id == self.id => return true,
                        Ok(_) => continue,
                        Err(broadcast::error::RecvError::Lagged(_)) => return true,
                        Err(broadcast::error::RecvError::Closed) => {
                            std::future::pending::<()>().await;
                        }
                    }
                }
            })
            .await
            .is_ok();
            let rec = match self.app.inner.store.get_tournament(&self.id).await {
                Ok(rec) => rec,
                Err(e) => {
                    tracing::warn!(tournament = %self.id, error = %e, "cannot read a followed tournament");
                    continue;
                }
            };
            let Ok(stored) = self.app.read_stored(&rec).await else {
                continue;
            };
            let view = stored.view(&rec);
            let fresh: Vec<_> = stored
                .results
                .iter()
                .filter(|(p, _)| !self.seen.contains(&p.index))
                .cloned()
                .collect();
            if fresh.is_empty() && !told && !view.status.is_final() {
                continue;
            }
            for (p, r) in fresh {
                self.seen.insert(p.index);
                self.pending
                    .push_back(TournamentEvent::MatchFinished(PairingEvent {
                        tournament_id: self.id.clone(),
                        pairing: p.index,
                        defender: stored.spec.entrants[p.defender].name.clone(),
                        invader: stored.spec.entrants[p.invader].name.clone(),
                        match_id: r.match_id.clone(),
                        result: Some(r),
                    }));
            }
            self.pending
                .push_back(TournamentEvent::Updated(Box::new(view)));
        }
    }
}

impl TournamentFollower {
    /// The next event: the tournament now, then what happens, the last one a view whose
    /// status is final; `None` after that.
    pub async fn next(&mut self) -> Option<TournamentEvent> {
        if let Some(v) = self.first.take() {
            if v.status.is_final() {
                self.events = None;
                self.remote = None;
            }
            return Some(TournamentEvent::Updated(Box::new(v)));
        }
        if let Some(remote) = self.remote.as_mut() {
            let e = remote.next().await;
            if let Some(TournamentEvent::Updated(v)) = &e
                && v.status.is_final()
            {
                self.remote = None;
            }
            return e;
        }
        let events = self.events.as_mut()?;
        match events.recv().await {
            Ok(TournamentEvent::Updated(v)) => {
                if v.status.is_final() {
                    self.events = None;
                }
                Some(TournamentEvent::Updated(v))
            }
            Ok(e) => Some(e),
            Err(broadcast::error::RecvError::Lagged(_)) => {
                // Too slow to see every event: give the state now instead.
                let v = self.live.as_ref()?.view.borrow().clone();
                Some(TournamentEvent::Updated(Box::new(v)))
            }
            Err(broadcast::error::RecvError::Closed) => {
                self.events = None;
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::tokens;

    /// A live tournament of a policy entrant and a remote entrant that never connected.
    fn live() -> Live {
        let spec = crate::game::preset("paper-2x2").unwrap();
        let entrants = vec![
            stored::StoredEntrant {
                name: "nash".into(),
                kind: EntrantKind::Policies {
                    defender: "d".into(),
                    invader: "i".into(),
                },
                token_hash: None,
            },
            stored::StoredEntrant {
                name: "away".into(),
                kind: EntrantKind::Remote,
                token_hash: Some(hex::encode(tokens::hash("t"))),
            },
        ];
        let stored = Spec {
            game: spec.to_json(),
            game_name: "paper-2x2".into(),
            episodes: 1,
            seed: 1,
            move_deadline_ms: 100,
            grace_ms: 60_000,
            entrants,
            owner_token_hash: None,
        };
        let mut presence = Presence::new(&stored.remote(), Duration::from_secs(60));
        presence.start_play(Instant::now());
        let st = LiveState {
            status: TournamentStatus::Running,
            prepared: None,
            results: Vec::new(),
            error: None,
            presence,
            standings_at: None,
            updated_at_ms: 0,
        };
        let first = live_view("tr_x", &stored, 0, &st, Now::read());
        Live {
            id: "tr_x".into(),
            game: Arc::new(Game::new(spec)),
            spec: stored,
            created_at_ms: 0,
            state: Mutex::new(st),
            view: watch::channel(first).0,
            events: broadcast::channel(16).0,
            assignments: vec![None, Some(watch::channel(None).0)],
            token_hashes: vec![None, Some(tokens::hash("t"))],
            cancel: watch::channel(false).0,
            presence_changed: Notify::new(),
            results_changed: Notify::new(),
            _permit: None,
            lost: std::sync::atomic::AtomicBool::new(false),
        }
    }

    /// The scheduler checks the presence of an entrant that never connected while a
    /// pairing publishes the standings and the entrant connects and disconnects: all
    /// finish (the one lock of a tournament is never held with another).
    #[test]
    fn presence_publish_and_connections_at_once_finish() {
        let live = Arc::new(live());
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        for k in 0..3 {
            let (live, done) = (live.clone(), done_tx.clone());
            std::thread::spawn(move || {
                let end = Instant::now() + Duration::from_secs(2);
                while Instant::now() < end {
                    match k {
                        0 => {
                            let _ = live.lock().presence.readiness(1, Instant::now());
                        }
                        1 => live.publish(true),
                        _ => {
                            live.lock().presence.connect(1);
                            live.lock().presence.disconnect(1, Instant::now());
                        }
                    }
                }
                let _ = done.send(());
            });
        }
        for _ in 0..3 {
            done_rx
                .recv_timeout(Duration::from_secs(30))
                .expect("presence, publish and connections deadlocked");
        }
    }
}

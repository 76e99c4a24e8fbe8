//! Hosted tournaments: validated on creation, stored, prepared (learner entrants trained,
//! exploitability computed), then played as a round robin in both roles
//! ([`crate::tournament`]) until every pairing is stored; resumed after a restart from the
//! pairings already stored.
//!
//! A pairing of two server-side entrants is played in process on the blocking pool and
//! stored with its match and episodes in one transaction. A pairing with a remote entrant
//! is a paced match ([`super::Paced`]): the server enforces every deadline, starts each
//! episode, and ends the match after the tournament's episodes; the entrant learns of it by
//! long-polling [`App::next_match`] (REST) or from its `Compete` stream (gRPC). Each remote
//! entrant plays one match at a time. One that is away (no stream, no poll) for longer than
//! the grace period forfeits the pairings it is scheduled for, unplayed; the tournament goes
//! on.

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use tokio::sync::{broadcast, watch};
use tokio::task::JoinSet;
use tokio::time::Instant;

use super::error::{AppError, ErrorKind};
use super::matches::{CreateMatch, Paced, SeatRequest, played_match_records};
use super::views::{
    Assignment, CreatedEntrant, CreatedTournament, EntrantView, NextMatch, PairingEvent, PerRole,
    Progress, TournamentView,
};
use super::{App, GameInput, StoredPolicy, game_name, now_ms, random_hex};
use crate::game::{Game, GameSpec, Role};
use crate::learn::LearnerSpec;
use crate::solve::evaluate_exact;
use crate::store::{PairingRecord, TournamentRecord};
use crate::tournament::{
    EntrantInfo, Pairing, PairingResult, pairing_seed, play_pairing, round_robin, standings,
    train_entrant,
};

/// Statuses after which a tournament does not change.
pub const FINAL_STATUSES: [&str; 3] = ["finished", "cancelled", "failed"];

/// The longest a long-poll for the next match waits.
pub const MAX_POLL_WAIT: Duration = Duration::from_secs(60);

/// How often standings are recomputed at most while pairings finish.
const STANDINGS_EVERY: Duration = Duration::from_millis(200);

/// Episodes of in-process pairings played per task on the blocking pool.
const BATCH_EPISODES: u64 = 20_000;

/// Who an entrant is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EntrantKind {
    /// A stored policy for each role (names or ids; a bare label such as `nash` means the
    /// preset's reference policy `{preset}/{role}/nash`).
    Policies {
        /// The defender's policy.
        defender: String,
        /// The invader's policy.
        invader: String,
    },
    /// A learner trained in both roles before play: in self-play, or each role against a
    /// fixed opponent policy of the other role.
    Learner {
        /// Algorithm and parameters.
        learner: LearnerSpec,
        /// Training iterations (per role when it trains against an opponent).
        iterations: u64,
        /// Opponent policies (names, ids or labels); `None`: self-play.
        opponent: Option<PerRole<String>>,
    },
    /// An agent that plays over the network with a token.
    Remote,
}

impl EntrantKind {
    fn name(&self) -> &'static str {
        match self {
            EntrantKind::Policies { .. } => "policy",
            EntrantKind::Learner { .. } => "learner",
            EntrantKind::Remote => "remote",
        }
    }
}

/// A request to run a tournament.
#[derive(Clone, Debug)]
pub struct TournamentRequest {
    /// The game.
    pub game: GameInput,
    /// Episodes per pairing.
    pub episodes: u32,
    /// Seed (drawn when absent).
    pub seed: Option<u64>,
    /// Per-move deadline of matches with remote entrants (the server's default when absent).
    pub move_deadline_ms: Option<u64>,
    /// How long a remote entrant may be away before it forfeits (the server's default when absent).
    pub grace_ms: Option<u64>,
    /// The entrants: names and kinds.
    pub entrants: Vec<(String, EntrantKind)>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct StoredEntrant {
    name: String,
    #[serde(flatten)]
    kind: EntrantKind,
    /// SHA-256 of a remote entrant's token (the token itself is never stored).
    token_hash: Option<String>,
}

/// The stored form of a tournament's request.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Spec {
    game: serde_json::Value,
    game_name: String,
    episodes: u32,
    seed: u64,
    move_deadline_ms: u64,
    grace_ms: u64,
    entrants: Vec<StoredEntrant>,
}

/// What preparation produced (stored, so a resumed tournament does not redo it).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Prepared {
    /// Policy ids per server-side entrant.
    policies: Vec<Option<PerRole<String>>>,
    exploitability: Vec<PerRole<Option<f64>>>,
    nash_distance: f64,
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

struct Remote {
    name: String,
    token_hash: String,
    assignment: watch::Sender<Option<Assignment>>,
    /// Compete streams and long-polls open now.
    connections: AtomicUsize,
    /// When the last connection ended.
    last_seen: Mutex<Option<Instant>>,
}

struct LiveState {
    status: String,
    prepared: Option<Prepared>,
    results: Vec<(Pairing, PairingResult)>,
    error: Option<String>,
    /// When play began in this process (the grace period of entrants never seen counts from here).
    play_started: Option<Instant>,
    standings_at: Option<Instant>,
    updated_at_ms: i64,
}

struct Live {
    id: String,
    spec: Spec,
    game: Arc<Game>,
    created_at_ms: i64,
    state: Mutex<LiveState>,
    view: watch::Sender<TournamentView>,
    events: broadcast::Sender<TournamentEvent>,
    remotes: Vec<Option<Arc<Remote>>>,
    cancel: watch::Sender<bool>,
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

    pub(crate) fn running(&self) -> usize {
        self.live.read().expect("lock").len()
    }
}

fn hash_token(token: &str) -> String {
    hex::encode(Sha256::digest(token.as_bytes()))
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

/// Builds a view from a tournament's parts.
fn build_view(
    id: &str,
    spec: &Spec,
    created_at_ms: i64,
    st: &LiveState,
    connected: &dyn Fn(usize) -> Option<bool>,
) -> TournamentView {
    let n = spec.entrants.len();
    let infos: Vec<EntrantInfo> = spec
        .entrants
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let ex = st
                .prepared
                .as_ref()
                .map(|p| p.exploitability[k])
                .unwrap_or_default();
            EntrantInfo {
                name: e.name.clone(),
                exploitability: [ex.defender, ex.invader],
            }
        })
        .collect();
    let threshold = st.prepared.as_ref().map(|p| p.nash_distance);
    let table = standings(&infos, &st.results, threshold.unwrap_or(0.0));
    let entrants = spec
        .entrants
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let ids = st.prepared.as_ref().and_then(|p| p.policies[k].clone());
            EntrantView {
                name: e.name.clone(),
                kind: e.kind.name().into(),
                defender: ids.as_ref().map(|p| p.defender.clone()),
                invader: ids.as_ref().map(|p| p.invader.clone()),
                learner: match &e.kind {
                    EntrantKind::Learner { learner, .. } => Some(learner.clone()),
                    _ => None,
                },
                connected: connected(k),
                exploitability: PerRole {
                    defender: infos[k].exploitability[0],
                    invader: infos[k].exploitability[1],
                },
            }
        })
        .collect();
    TournamentView {
        id: id.into(),
        status: st.status.clone(),
        game_name: spec.game_name.clone(),
        game: spec.game.clone(),
        episodes: spec.episodes,
        seed: spec.seed,
        move_deadline_ms: spec.move_deadline_ms,
        grace_ms: spec.grace_ms,
        progress: Progress {
            done: st.results.len() as u32,
            total: (n * n.saturating_sub(1)) as u32,
        },
        nash_distance: threshold,
        entrants,
        standings: PerRole {
            defender: table.defender,
            invader: table.invader,
        },
        pairwise: table.pairwise,
        error: st.error.clone(),
        created_at_ms,
        updated_at_ms: st.updated_at_ms,
    }
}

impl Live {
    fn connected(&self, k: usize) -> Option<bool> {
        self.remotes[k].as_ref().map(|r| {
            r.connections.load(Ordering::SeqCst) > 0
                || r.last_seen
                    .lock()
                    .expect("lock")
                    .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        })
    }

    /// Publishes the current view (standings recomputed at most every
    /// [`STANDINGS_EVERY`] unless `force`).
    fn publish(&self, force: bool) {
        let view = {
            let mut st = self.state.lock().expect("lock");
            if !force
                && st
                    .standings_at
                    .is_some_and(|t| t.elapsed() < STANDINGS_EVERY)
            {
                return;
            }
            st.standings_at = Some(Instant::now());
            st.updated_at_ms = now_ms();
            build_view(&self.id, &self.spec, self.created_at_ms, &st, &|k| {
                self.connected(k)
            })
        };
        let _ = self
            .events
            .send(TournamentEvent::Updated(Box::new(view.clone())));
        self.view.send_replace(view);
    }

    /// The view now, computed afresh (the published one may be up to
    /// [`STANDINGS_EVERY`] old).
    fn current_view(&self) -> TournamentView {
        let st = self.state.lock().expect("lock");
        build_view(&self.id, &self.spec, self.created_at_ms, &st, &|k| {
            self.connected(k)
        })
    }

    fn record(&self) -> TournamentRecord {
        let st = self.state.lock().expect("lock");
        TournamentRecord {
            id: self.id.clone(),
            status: st.status.clone(),
            spec: serde_json::to_string(&self.spec).expect("a spec serialises"),
            state: st
                .prepared
                .as_ref()
                .map(|p| serde_json::to_string(p).expect("a state serialises")),
            error: st.error.clone(),
            created_at_ms: self.created_at_ms,
            updated_at_ms: now_ms(),
        }
    }

    /// Whether a remote entrant can be given a match now: it is connected, or was within
    /// the grace period (a REST agent between two polls); `Wait` while one that has never
    /// connected is still within the grace period from the start of play; `Absent` after.
    fn presence(&self, k: usize) -> Presence {
        let Some(r) = &self.remotes[k] else {
            return Presence::Ready;
        };
        if r.connections.load(Ordering::SeqCst) > 0 {
            return Presence::Ready;
        }
        let grace = Duration::from_millis(self.spec.grace_ms);
        match *r.last_seen.lock().expect("lock") {
            Some(t) if t.elapsed() < grace => Presence::Ready,
            Some(_) => Presence::Absent,
            None => {
                let started = self.state.lock().expect("lock").play_started;
                if started.is_none_or(|t| t.elapsed() < grace) {
                    Presence::Wait
                } else {
                    Presence::Absent
                }
            }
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
}

/// Whether a remote entrant can play now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Presence {
    /// Connected, or seen within the grace period.
    Ready,
    /// Never connected yet, within the grace period: its pairings wait.
    Wait,
    /// Away for longer than the grace period: its pairings are forfeited.
    Absent,
}

/// A remote entrant's connection (a Compete stream or a long-poll) while it lasts.
pub struct EntrantSession {
    live: Arc<Live>,
    remote: Arc<Remote>,
}

impl Drop for EntrantSession {
    fn drop(&mut self) {
        self.remote.connections.fetch_sub(1, Ordering::SeqCst);
        *self.remote.last_seen.lock().expect("lock") = Some(Instant::now());
    }
}

impl EntrantSession {
    /// The entrant's name.
    pub fn entrant(&self) -> &str {
        &self.remote.name
    }

    /// The tournament's id.
    pub fn tournament_id(&self) -> &str {
        &self.live.id
    }

    /// The next match to play: the one waiting now, else the first assigned within
    /// `wait`. `assignment` is `None` when the wait ran out or the tournament is over
    /// (see `status`). A match is offered until it is over, so asking again after a
    /// disconnect gives the same match; `after` skips the match of that id (the one the
    /// entrant just finished).
    pub async fn next(&self, wait: Duration, after: Option<&str>) -> NextMatch {
        let mut rx = self.remote.assignment.subscribe();
        let mut status_rx = self.live.view.subscribe();
        let deadline = Instant::now() + wait.min(MAX_POLL_WAIT);
        loop {
            let status = status_rx.borrow_and_update().status.clone();
            let current = rx.borrow_and_update().clone();
            if let Some(a) = current
                && Some(a.match_id.as_str()) != after
            {
                return self.answer(status, Some(a));
            }
            if FINAL_STATUSES.contains(&status.as_str()) {
                return self.answer(status, None);
            }
            tokio::select! {
                _ = rx.changed() => {}
                _ = status_rx.changed() => {}
                _ = tokio::time::sleep_until(deadline) => return self.answer(status, None),
            }
        }
    }

    fn answer(&self, status: String, assignment: Option<Assignment>) -> NextMatch {
        NextMatch {
            status,
            entrant: self.remote.name.clone(),
            assignment,
        }
    }
}

impl App {
    /// Validates, stores and starts a tournament.
    pub async fn create_tournament(
        &self,
        req: TournamentRequest,
        admin: Option<&str>,
    ) -> Result<CreatedTournament, AppError> {
        self.check_admin(admin)?;
        if !self.is_ready() {
            return Err(AppError::new(
                ErrorKind::Unavailable,
                "not_ready",
                "the server is starting or stopping",
            ));
        }
        let cfg = &self.inner.config;
        let spec = req.game.resolve()?;
        let game = Game::new(spec.clone());
        let gname = game_name(&spec);
        let n = req.entrants.len();
        if n < 2 {
            return Err(AppError::invalid(
                "too_few_entrants",
                format!("a tournament needs at least two entrants, got {n}"),
            ));
        }
        if n > cfg.max_tournament_entrants {
            return Err(AppError::invalid(
                "too_many_entrants",
                format!(
                    "this server runs tournaments of at most {} entrants, got {n}",
                    cfg.max_tournament_entrants
                ),
            ));
        }
        if req.episodes == 0 || req.episodes > cfg.max_tournament_episodes {
            return Err(AppError::invalid(
                "invalid_episodes",
                format!(
                    "episodes must be between 1 and {} per pairing, got {}",
                    cfg.max_tournament_episodes, req.episodes
                ),
            ));
        }
        let pairings = (n * (n - 1)) as u64;
        if pairings * u64::from(req.episodes) > cfg.max_tournament_total_episodes {
            return Err(AppError::invalid(
                "tournament_too_large",
                format!(
                    "{pairings} pairings of {} episodes exceed this server's {} episodes a tournament",
                    req.episodes, cfg.max_tournament_total_episodes
                ),
            ));
        }
        if game.num_states() > cfg.max_policy_states {
            return Err(AppError::new(
                ErrorKind::TooLarge,
                "game_too_large",
                format!(
                    "the grid has {} positions; this server plays at most {}",
                    game.num_states(),
                    cfg.max_policy_states
                ),
            ));
        }
        let deadline = req
            .move_deadline_ms
            .unwrap_or(cfg.default_move_deadline.as_millis() as u64);
        if deadline == 0 || Duration::from_millis(deadline) > cfg.max_move_deadline {
            return Err(AppError::invalid(
                "invalid_deadline",
                format!(
                    "move_deadline_ms must be between 1 and {}, got {deadline}",
                    cfg.max_move_deadline.as_millis()
                ),
            ));
        }
        let grace = req
            .grace_ms
            .unwrap_or(cfg.tournament_grace.as_millis() as u64);
        if grace > 3_600_000 {
            return Err(AppError::invalid(
                "invalid_grace",
                format!("grace_ms must be at most 3600000 (an hour), got {grace}"),
            ));
        }
        let running = self.inner.tournaments.running();
        if running >= cfg.max_running_tournaments {
            return Err(AppError::new(
                ErrorKind::ResourceExhausted,
                "too_many_tournaments",
                format!("{running} tournaments are running, the limit of this server; retry later"),
            ));
        }
        let mut names = HashSet::new();
        let mut entrants = Vec::with_capacity(n);
        let mut created = Vec::with_capacity(n);
        let need_nash = req.entrants.iter().any(|(_, k)| {
            matches!(k, EntrantKind::Learner { learner, .. } if learner.algorithm == crate::learn::Algorithm::Nash)
        });
        let nash = if need_nash {
            Some(self.nash(&spec).await?)
        } else {
            None
        };
        for (name, kind) in req.entrants {
            if !valid_name(&name) {
                return Err(AppError::invalid(
                    "invalid_entrant",
                    format!("entrant name {name:?}: 1 to 64 letters, digits, '-', '_' or '.'"),
                ));
            }
            if !names.insert(name.clone()) {
                return Err(AppError::invalid(
                    "duplicate_entrant",
                    format!("two entrants are named {name:?}"),
                ));
            }
            let policy = |p: &str, role: Role| -> Result<String, AppError> {
                self.seat_policy(p, &spec, role)
                    .map(|sp| sp.view.id.clone())
                    .map_err(|e| {
                        AppError::new(e.kind, e.code, format!("entrant {name:?}: {}", e.message))
                    })
            };
            let kind = match kind {
                EntrantKind::Policies { defender, invader } => EntrantKind::Policies {
                    defender: policy(&defender, Role::Defender)?,
                    invader: policy(&invader, Role::Invader)?,
                },
                EntrantKind::Learner {
                    learner,
                    iterations,
                    opponent,
                } => {
                    if !learner.algorithm.learns() {
                        return Err(AppError::invalid(
                            "invalid_learner",
                            format!(
                                "entrant {name:?}: {} does not learn; enter it as a policy",
                                learner.algorithm.name()
                            ),
                        ));
                    }
                    if iterations == 0 || iterations > cfg.max_tournament_training_iterations {
                        return Err(AppError::invalid(
                            "invalid_iterations",
                            format!(
                                "entrant {name:?}: iterations must be between 1 and {}, got {iterations}",
                                cfg.max_tournament_training_iterations
                            ),
                        ));
                    }
                    for role in Role::BOTH {
                        crate::learn::build_learner(&game, role, &learner, nash.as_deref())
                            .map_err(|e| {
                                AppError::invalid(
                                    "invalid_learner",
                                    format!("entrant {name:?}: {e}"),
                                )
                            })?;
                    }
                    let opponent = match opponent {
                        None => None,
                        Some(o) => Some(PerRole {
                            defender: policy(&o.defender, Role::Defender)?,
                            invader: policy(&o.invader, Role::Invader)?,
                        }),
                    };
                    EntrantKind::Learner {
                        learner,
                        iterations,
                        opponent,
                    }
                }
                EntrantKind::Remote => EntrantKind::Remote,
            };
            let token = matches!(kind, EntrantKind::Remote).then(|| random_hex(16));
            created.push(CreatedEntrant {
                name: name.clone(),
                kind: kind.name().into(),
                token: token.clone(),
            });
            entrants.push(StoredEntrant {
                name,
                kind,
                token_hash: token.as_deref().map(hash_token),
            });
        }
        let seed = req.seed.unwrap_or_else(|| {
            u64::from_str_radix(&random_hex(8), 16).unwrap_or(0) & ((1 << 53) - 1)
        });
        let id = format!("tr_{}", random_hex(8));
        let stored = Spec {
            game: spec.to_json(),
            game_name: gname,
            episodes: req.episodes,
            seed,
            move_deadline_ms: deadline,
            grace_ms: grace,
            entrants,
        };
        let live = self.live_tournament(id.clone(), stored, now_ms(), None, Vec::new())?;
        self.inner.store.upsert_tournament(&live.record()).await?;
        self.launch(live);
        Ok(CreatedTournament {
            id,
            status: "pending".into(),
            entrants: created,
        })
    }

    fn live_tournament(
        &self,
        id: String,
        spec: Spec,
        created_at_ms: i64,
        prepared: Option<Prepared>,
        results: Vec<(Pairing, PairingResult)>,
    ) -> Result<Arc<Live>, AppError> {
        let game_spec = GameSpec::from_json(&spec.game.to_string()).map_err(|e| {
            AppError::internal(format!("tournament {id}: stored game unreadable: {e}"))
        })?;
        let remotes = spec
            .entrants
            .iter()
            .map(|e| {
                e.token_hash.as_ref().map(|h| {
                    Arc::new(Remote {
                        name: e.name.clone(),
                        token_hash: h.clone(),
                        assignment: watch::channel(None).0,
                        connections: AtomicUsize::new(0),
                        last_seen: Mutex::new(None),
                    })
                })
            })
            .collect();
        let st = LiveState {
            status: "pending".into(),
            prepared,
            results,
            error: None,
            play_started: None,
            standings_at: None,
            updated_at_ms: created_at_ms,
        };
        let view = build_view(&id, &spec, created_at_ms, &st, &|_| None);
        Ok(Arc::new(Live {
            id,
            game: Arc::new(Game::new(game_spec)),
            spec,
            created_at_ms,
            state: Mutex::new(st),
            view: watch::channel(view).0,
            events: broadcast::channel(1024).0,
            remotes,
            cancel: watch::channel(false).0,
        }))
    }

    fn launch(&self, live: Arc<Live>) {
        self.inner
            .tournaments
            .live
            .write()
            .expect("lock")
            .insert(live.id.clone(), live.clone());
        let app = self.clone();
        tokio::spawn(async move {
            let outcome = app.run_tournament(&live).await;
            let status = match outcome {
                Ok(status) => status,
                Err(e) if !app.is_ready() => {
                    tracing::info!(tournament = %live.id, error = %e, "tournament stopped by shutdown; it resumes at the next start");
                    app.inner
                        .tournaments
                        .live
                        .write()
                        .expect("lock")
                        .remove(&live.id);
                    return;
                }
                Err(e) => {
                    tracing::error!(tournament = %live.id, error = %e, "tournament failed");
                    live.state.lock().expect("lock").error = Some(e.public_message());
                    "failed"
                }
            };
            live.state.lock().expect("lock").status = status.into();
            if let Err(e) = app.inner.store.upsert_tournament(&live.record()).await {
                tracing::error!(tournament = %live.id, error = %e, "could not store a tournament's final state");
            }
            for r in live.remotes.iter().flatten() {
                r.assignment.send_replace(None);
            }
            live.publish(true);
            app.inner
                .tournaments
                .live
                .write()
                .expect("lock")
                .remove(&live.id);
            tracing::info!(tournament = %live.id, status, "tournament over");
        });
    }

    /// Resumes the tournaments a previous process left pending or running.
    pub(crate) async fn resume_tournaments(&self) -> Result<usize, AppError> {
        let records = self
            .inner
            .store
            .tournaments_with_status(&["pending", "running"])
            .await?;
        let n = records.len();
        for rec in records {
            let (spec, prepared, results) = self.read_stored(&rec).await?;
            tracing::info!(tournament = %rec.id, done = results.len(), "resuming a tournament");
            let live = self.live_tournament(rec.id, spec, rec.created_at_ms, prepared, results)?;
            self.launch(live);
        }
        Ok(n)
    }

    /// A stored tournament's request, prepared state and stored pairings.
    async fn read_stored(
        &self,
        rec: &TournamentRecord,
    ) -> Result<(Spec, Option<Prepared>, Vec<(Pairing, PairingResult)>), AppError> {
        let unreadable = |e: serde_json::Error| {
            AppError::internal(format!("stored tournament {} unreadable: {e}", rec.id))
        };
        let spec: Spec = serde_json::from_str(&rec.spec).map_err(unreadable)?;
        let prepared: Option<Prepared> = rec
            .state
            .as_deref()
            .map(serde_json::from_str)
            .transpose()
            .map_err(unreadable)?;
        let results = self.stored_results(&rec.id, &spec).await?;
        Ok((spec, prepared, results))
    }

    async fn stored_results(
        &self,
        id: &str,
        spec: &Spec,
    ) -> Result<Vec<(Pairing, PairingResult)>, AppError> {
        let schedule = round_robin(spec.entrants.len());
        let mut out = Vec::new();
        for rec in self.inner.store.list_pairings(id).await? {
            let p = schedule.get(rec.number as usize).copied().ok_or_else(|| {
                AppError::internal(format!(
                    "tournament {id}: stored pairing {} is not in its schedule",
                    rec.number
                ))
            })?;
            let r: PairingResult = serde_json::from_str(&rec.result).map_err(|e| {
                AppError::internal(format!(
                    "tournament {id}: stored pairing {} unreadable: {e}",
                    rec.number
                ))
            })?;
            out.push((p, r));
        }
        Ok(out)
    }

    /// Prepares (once) and plays a tournament to its end; returns its final status.
    async fn run_tournament(&self, live: &Arc<Live>) -> Result<&'static str, AppError> {
        if live.state.lock().expect("lock").prepared.is_none() {
            let prepared = self.prepare(live).await?;
            live.state.lock().expect("lock").prepared = Some(prepared);
        }
        if live.cancelled() {
            return Ok("cancelled");
        }
        {
            let mut st = live.state.lock().expect("lock");
            st.status = "running".into();
            st.play_started = Some(Instant::now());
        }
        self.inner.store.upsert_tournament(&live.record()).await?;
        live.publish(true);
        self.play(live).await
    }

    /// Trains learner entrants, finds every policy, computes exploitability and the Nash
    /// threshold.
    async fn prepare(&self, live: &Arc<Live>) -> Result<Prepared, AppError> {
        let spec = live.game.spec().clone();
        let nash = self.nash(&spec).await?;
        let mut policies = Vec::new();
        let mut exploitability = Vec::new();
        for (k, e) in live.spec.entrants.iter().enumerate() {
            if live.cancelled() {
                return Err(AppError::precondition(
                    "cancelled",
                    "the tournament was cancelled",
                ));
            }
            let ids = match &e.kind {
                EntrantKind::Remote => None,
                EntrantKind::Policies { defender, invader } => Some(PerRole {
                    defender: defender.clone(),
                    invader: invader.clone(),
                }),
                EntrantKind::Learner {
                    learner,
                    iterations,
                    opponent,
                } => {
                    let named = |role: Role| format!("tournaments/{}/{}/{role}", live.id, e.name);
                    // Trained before a restart: the policies are stored already.
                    if let (Ok(d), Ok(i)) = (
                        self.policy(&named(Role::Defender)),
                        self.policy(&named(Role::Invader)),
                    ) {
                        Some(PerRole {
                            defender: d.view.id.clone(),
                            invader: i.view.id.clone(),
                        })
                    } else {
                        let opp = match opponent {
                            None => None,
                            Some(o) => Some([self.policy(&o.defender)?, self.policy(&o.invader)?]),
                        };
                        let (game, learner, iterations, nash2) = (
                            live.game.clone(),
                            learner.clone(),
                            *iterations,
                            nash.clone(),
                        );
                        let seed = pairing_seed(live.spec.seed, u32::MAX - k as u32);
                        // Training shares the training jobs' workers.
                        let _permit = self.inner.trainings.permit().await;
                        let trained = tokio::task::spawn_blocking(move || {
                            let tables = opp
                                .as_ref()
                                .map(|[d, i]| [&d.policy.table, &i.policy.table]);
                            train_entrant(&game, &learner, iterations, seed, tables, Some(&nash2))
                        })
                        .await
                        .map_err(|e| AppError::internal(format!("training panicked: {e}")))?
                        .map_err(|m| {
                            AppError::invalid(
                                "invalid_learner",
                                format!("entrant {:?}: {m}", e.name),
                            )
                        })?;
                        let [dp, ip] = trained;
                        let d = self.store_policy(named(Role::Defender), dp, false).await?;
                        let i = self.store_policy(named(Role::Invader), ip, false).await?;
                        Some(PerRole {
                            defender: d.id,
                            invader: i.id,
                        })
                    }
                }
            };
            let ex = match &ids {
                None => PerRole::default(),
                Some(ids) => PerRole {
                    defender: self.policy(&ids.defender)?.view.exploitability,
                    invader: self.policy(&ids.invader)?.view.exploitability,
                },
            };
            policies.push(ids);
            exploitability.push(ex);
        }
        let (game, nash2) = (live.game.clone(), nash.clone());
        let nash_distance = tokio::task::spawn_blocking(move || {
            evaluate_exact(
                &game,
                nash2.policy(Role::Defender),
                nash2.policy(Role::Invader),
            )
            .mean_distance
        })
        .await
        .map_err(|e| AppError::internal(format!("evaluation panicked: {e}")))?;
        Ok(Prepared {
            policies,
            exploitability,
            nash_distance,
        })
    }

    /// Plays every pairing not stored yet.
    async fn play(&self, live: &Arc<Live>) -> Result<&'static str, AppError> {
        let prepared = live
            .state
            .lock()
            .expect("lock")
            .prepared
            .clone()
            .expect("prepared");
        let done: HashSet<u32> = live
            .state
            .lock()
            .expect("lock")
            .results
            .iter()
            .map(|(p, _)| p.index)
            .collect();
        let mut server_side = VecDeque::new();
        let mut remote = Vec::new();
        for p in round_robin(live.spec.entrants.len()) {
            if done.contains(&p.index) {
                continue;
            }
            if live.remotes[p.defender].is_none() && live.remotes[p.invader].is_none() {
                server_side.push_back(p);
            } else {
                remote.push(p);
            }
        }
        let policy_of = |k: usize, role: Role| -> Result<Arc<StoredPolicy>, AppError> {
            let ids = prepared.policies[k]
                .as_ref()
                .expect("a server-side entrant");
            self.policy(match role {
                Role::Defender => &ids.defender,
                Role::Invader => &ids.invader,
            })
        };
        let mut busy: HashSet<usize> = HashSet::new();
        let mut in_flight: HashMap<u32, String> = HashMap::new();
        let mut tasks: JoinSet<Result<Vec<(Pairing, PairingResult)>, AppError>> = JoinSet::new();
        let mut batch_running = false;
        let mut cancel = live.cancel.subscribe();
        let (started_tx, mut started_rx) = tokio::sync::mpsc::unbounded_channel::<(u32, String)>();
        loop {
            if live.cancelled() {
                for id in in_flight.values() {
                    let _ = self.close_by_server(id).await;
                }
                tasks.abort_all();
                return Ok("cancelled");
            }
            if !batch_running && !server_side.is_empty() {
                let mut batch = Vec::new();
                let mut episodes = 0u64;
                while let Some(p) = server_side.front().copied() {
                    if !batch.is_empty()
                        && episodes + u64::from(live.spec.episodes) > BATCH_EPISODES
                    {
                        break;
                    }
                    server_side.pop_front();
                    episodes += u64::from(live.spec.episodes);
                    batch.push((
                        p,
                        policy_of(p.defender, Role::Defender)?,
                        policy_of(p.invader, Role::Invader)?,
                    ));
                }
                batch_running = true;
                let (app, live2) = (self.clone(), live.clone());
                tasks.spawn(async move { app.play_in_process(&live2, batch).await });
            }
            // Remote pairings whose entrants are free.
            let mut k = 0;
            while k < remote.len() {
                let p = remote[k];
                let remotes: Vec<usize> = [p.defender, p.invader]
                    .into_iter()
                    .filter(|&e| live.remotes[e].is_some())
                    .collect();
                // An entrant in a match is present; its other pairings wait for it.
                if remotes.iter().any(|e| busy.contains(e)) {
                    k += 1;
                    continue;
                }
                let presence: Vec<Presence> = remotes.iter().map(|&e| live.presence(e)).collect();
                let absent: Vec<usize> = remotes
                    .iter()
                    .zip(&presence)
                    .filter(|(_, p)| **p == Presence::Absent)
                    .map(|(&e, _)| e)
                    .collect();
                if absent.is_empty() && presence.contains(&Presence::Wait) {
                    k += 1;
                    continue;
                }
                remote.remove(k);
                if !absent.is_empty() {
                    let role = if absent.contains(&p.defender) {
                        Role::Defender
                    } else {
                        Role::Invader
                    };
                    let result = PairingResult {
                        forfeited_by: Some(role),
                        unplayed: live.spec.episodes,
                        ..PairingResult::default()
                    };
                    self.store_pairings(live, vec![(p, result)], Vec::new(), Vec::new())
                        .await?;
                    continue;
                }
                busy.extend(remotes.iter().copied());
                let seats = [
                    seat_of(&prepared, p.invader, Role::Invader),
                    seat_of(&prepared, p.defender, Role::Defender),
                ];
                let (app, live2, started) = (self.clone(), live.clone(), started_tx.clone());
                tasks.spawn(async move {
                    app.play_remote(&live2, p, seats, started)
                        .await
                        .map(|r| vec![(p, r)])
                });
            }
            if tasks.is_empty() && remote.is_empty() && server_side.is_empty() {
                return Ok("finished");
            }
            // What remains waits for a task to end, or for entrants to connect.
            tokio::select! {
                joined = tasks.join_next(), if !tasks.is_empty() => {
                    let Some(joined) = joined else { continue };
                    let done = joined.map_err(|e| AppError::internal(format!("pairing task failed: {e}")))??;
                    for (p, _) in &done {
                        in_flight.remove(&p.index);
                        if live.remotes[p.defender].is_none() && live.remotes[p.invader].is_none() {
                            batch_running = false;
                        }
                        busy.remove(&p.defender);
                        busy.remove(&p.invader);
                    }
                }
                Some((index, match_id)) = started_rx.recv() => {
                    in_flight.insert(index, match_id);
                }
                _ = cancel.changed() => {}
                // Re-check presence now and then: an absent entrant's pairings forfeit.
                _ = tokio::time::sleep(Duration::from_millis(100)), if !remote.is_empty() => {}
            }
        }
    }

    /// Plays in-process pairings on the blocking pool and stores them.
    async fn play_in_process(
        &self,
        live: &Arc<Live>,
        batch: Vec<(Pairing, Arc<StoredPolicy>, Arc<StoredPolicy>)>,
    ) -> Result<Vec<(Pairing, PairingResult)>, AppError> {
        let (game, episodes, seed) = (live.game.clone(), live.spec.episodes, live.spec.seed);
        let played = tokio::task::spawn_blocking(move || {
            let mut out = Vec::with_capacity(batch.len());
            let (mut matches, mut eps) = (Vec::new(), Vec::new());
            for (p, d, i) in batch {
                let mut logs = Vec::with_capacity(episodes as usize);
                let s = pairing_seed(seed, p.index);
                let mut r = play_pairing(
                    &game,
                    &d.policy.table,
                    &i.policy.table,
                    episodes,
                    s,
                    Some(&mut |l| logs.push(l)),
                );
                let match_id = format!("m_{}", random_hex(8));
                let (m, e) = played_match_records(&match_id, &game, s, [&i, &d], &r, &logs);
                r.match_id = Some(match_id);
                matches.push(m);
                eps.extend(e);
                out.push((p, r));
            }
            (out, matches, eps)
        })
        .await
        .map_err(|e| AppError::internal(format!("pairing play panicked: {e}")))?;
        let (results, matches, episodes) = played;
        self.store_pairings(live, results.clone(), matches, episodes)
            .await?;
        Ok(results)
    }

    /// Stores finished pairings (with the matches and episodes they produced, when played
    /// in process) and publishes them.
    async fn store_pairings(
        &self,
        live: &Arc<Live>,
        results: Vec<(Pairing, PairingResult)>,
        matches: Vec<crate::store::MatchRecord>,
        episodes: Vec<crate::store::EpisodeRecord>,
    ) -> Result<(), AppError> {
        let now = now_ms();
        let records: Vec<PairingRecord> = results
            .iter()
            .map(|(p, r)| PairingRecord {
                tournament_id: live.id.clone(),
                number: p.index,
                defender: live.spec.entrants[p.defender].name.clone(),
                invader: live.spec.entrants[p.invader].name.clone(),
                match_id: r.match_id.clone(),
                result: serde_json::to_string(r).expect("a result serialises"),
                created_at_ms: now,
            })
            .collect();
        self.inner
            .store
            .commit_pairings(&records, &matches, &episodes)
            .await?;
        let last = {
            let mut st = live.state.lock().expect("lock");
            st.results.extend(results.iter().cloned());
            st.results.len() == live.spec.entrants.len() * (live.spec.entrants.len() - 1)
        };
        for (p, r) in results {
            let _ = live
                .events
                .send(TournamentEvent::MatchFinished(live.pairing_event(
                    &p,
                    r.match_id.clone(),
                    Some(r),
                )));
        }
        live.publish(last);
        Ok(())
    }

    /// Plays a pairing with a remote entrant as a paced match and stores it.
    async fn play_remote(
        &self,
        live: &Arc<Live>,
        p: Pairing,
        seats: [SeatRequest; 2],
        started: tokio::sync::mpsc::UnboundedSender<(u32, String)>,
    ) -> Result<PairingResult, AppError> {
        let [invader, defender] = seats;
        let created = self
            .create_match(CreateMatch {
                game: GameInput::Spec(live.game.spec().clone()),
                invader,
                defender,
                seed: Some(pairing_seed(live.spec.seed, p.index)),
                move_deadline_ms: Some(live.spec.move_deadline_ms),
                paced: Some(Paced {
                    episodes: live.spec.episodes,
                }),
            })
            .await?;
        let _ = started.send((p.index, created.id.clone()));
        let _ = live
            .events
            .send(TournamentEvent::MatchStarted(live.pairing_event(
                &p,
                Some(created.id.clone()),
                None,
            )));
        for (role, token) in &created.seats {
            let (me, other) = match role {
                Role::Defender => (p.defender, p.invader),
                Role::Invader => (p.invader, p.defender),
            };
            if let Some(r) = &live.remotes[me] {
                r.assignment.send_replace(Some(Assignment {
                    tournament_id: live.id.clone(),
                    match_id: created.id.clone(),
                    token: token.token.clone(),
                    role: *role,
                    opponent: live.spec.entrants[other].name.clone(),
                    episodes: live.spec.episodes,
                    move_deadline_ms: live.spec.move_deadline_ms,
                    pairing: p.index,
                }));
            }
        }
        let view = self.match_over(&created.id).await?;
        for (k, role) in [(p.defender, Role::Defender), (p.invader, Role::Invader)] {
            if let Some(r) = &live.remotes[k] {
                // Playing a match to its end is being present (a REST agent polls only
                // between matches); one that forfeited it was not.
                if view.forfeited_by != Some(role) {
                    *r.last_seen.lock().expect("lock") = Some(Instant::now());
                }
                r.assignment.send_if_modified(|a| {
                    if a.as_ref().is_some_and(|a| a.match_id == created.id) {
                        *a = None;
                        true
                    } else {
                        false
                    }
                });
            }
        }
        if view.status == "interrupted" || !self.is_ready() {
            return Err(AppError::new(
                ErrorKind::Unavailable,
                "interrupted",
                "the server is stopping",
            ));
        }
        let mut result = PairingResult::default();
        for e in self.inner.store.list_episodes(&created.id).await? {
            let kind = match e.outcome.as_str() {
                "capture" => crate::game::OutcomeKind::Capture,
                "invasion" => crate::game::OutcomeKind::Invasion,
                "truncated" => crate::game::OutcomeKind::Truncated,
                _ => continue,
            };
            result.add(kind, e.distance);
        }
        result.defender_timeouts = view.seats.get(&Role::Defender).map_or(0, |s| s.timeouts);
        result.invader_timeouts = view.seats.get(&Role::Invader).map_or(0, |s| s.timeouts);
        if view.status == "forfeited" {
            result.forfeited_by = view.forfeited_by;
            result.unplayed = live.spec.episodes.saturating_sub(result.episodes);
        } else if result.episodes < live.spec.episodes {
            // Closed before its end (cancel): not a result.
            return Err(AppError::precondition(
                "cancelled",
                "the match was closed before its end",
            ));
        }
        result.match_id = Some(created.id.clone());
        self.store_pairings(live, vec![(p, result.clone())], Vec::new(), Vec::new())
            .await?;
        Ok(result)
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
                crate::store::StoreError::NotFound(_) => {
                    AppError::not_found("tournament_not_found", format!("no tournament {id:?}"))
                }
                e => e.into(),
            })?;
        self.stored_view(rec).await
    }

    async fn stored_view(&self, rec: TournamentRecord) -> Result<TournamentView, AppError> {
        let (spec, prepared, results) = self.read_stored(&rec).await?;
        let st = LiveState {
            status: rec.status,
            prepared,
            results,
            error: rec.error,
            play_started: None,
            standings_at: None,
            updated_at_ms: rec.updated_at_ms,
        };
        Ok(build_view(&rec.id, &spec, rec.created_at_ms, &st, &|k| {
            spec.entrants[k].token_hash.as_ref().map(|_| false)
        }))
    }

    /// Recent tournaments, newest first.
    pub async fn list_tournaments(&self, limit: u32) -> Result<Vec<TournamentView>, AppError> {
        let mut out = Vec::new();
        for rec in self.inner.store.list_tournaments(limit).await? {
            match self.inner.tournaments.get(&rec.id) {
                Some(live) => out.push(live.view.borrow().clone()),
                None => out.push(self.stored_view(rec).await?),
            }
        }
        Ok(out)
    }

    /// Cancels a running tournament (the admin token is needed when the server has one).
    pub async fn cancel_tournament(
        &self,
        id: &str,
        admin: Option<&str>,
    ) -> Result<TournamentView, AppError> {
        self.check_admin(admin)?;
        let Some(live) = self.inner.tournaments.get(id) else {
            let view = self.get_tournament(id).await?;
            return Err(AppError::precondition(
                "tournament_over",
                format!("tournament {id:?} is {}", view.status),
            ));
        };
        live.cancel.send_replace(true);
        let mut rx = live.view.subscribe();
        let view = rx
            .wait_for(|v| FINAL_STATUSES.contains(&v.status.as_str()))
            .await
            .map(|v| v.clone());
        match view {
            Ok(v) => Ok(v),
            Err(_) => self.get_tournament(id).await,
        }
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
                })
            }
            None => Ok(TournamentFollower {
                first: Some(self.get_tournament(id).await?),
                events: None,
                live: None,
            }),
        }
    }

    /// Opens a remote entrant's session: the token names the entrant.
    pub async fn join_tournament(
        &self,
        id: &str,
        token: Option<&str>,
    ) -> Result<EntrantSession, AppError> {
        let Some(token) = token.filter(|t| !t.is_empty()) else {
            return Err(AppError::new(
                ErrorKind::Unauthenticated,
                "missing_token",
                "send the entrant's token as `authorization: Bearer <token>`",
            ));
        };
        let Some(live) = self.inner.tournaments.get(id) else {
            let view = self.get_tournament(id).await?;
            return Err(AppError::precondition(
                "tournament_over",
                format!("tournament {id:?} is {}", view.status),
            ));
        };
        let hash = hash_token(token);
        let remote = live
            .remotes
            .iter()
            .flatten()
            .find(|r| {
                bool::from(subtle::ConstantTimeEq::ct_eq(
                    r.token_hash.as_bytes(),
                    hash.as_bytes(),
                ))
            })
            .cloned()
            .ok_or_else(|| {
                AppError::new(
                    ErrorKind::PermissionDenied,
                    "wrong_token",
                    "this token belongs to no remote entrant of this tournament",
                )
            })?;
        remote.connections.fetch_add(1, Ordering::SeqCst);
        Ok(EntrantSession { live, remote })
    }

    /// Long-poll for a remote entrant's next match.
    pub async fn next_match(
        &self,
        id: &str,
        token: Option<&str>,
        wait: Duration,
        after: Option<&str>,
    ) -> Result<NextMatch, AppError> {
        let session = self.join_tournament(id, token).await?;
        Ok(session.next(wait, after).await)
    }
}

fn seat_of(prepared: &Prepared, k: usize, role: Role) -> SeatRequest {
    match &prepared.policies[k] {
        None => SeatRequest::Remote,
        Some(ids) => SeatRequest::Policy(match role {
            Role::Defender => ids.defender.clone(),
            Role::Invader => ids.invader.clone(),
        }),
    }
}

/// A watcher of one tournament (see [`App::follow_tournament`]).
pub struct TournamentFollower {
    first: Option<TournamentView>,
    events: Option<broadcast::Receiver<TournamentEvent>>,
    live: Option<Arc<Live>>,
}

impl TournamentFollower {
    /// The next event: the tournament now, then what happens, the last one a view whose
    /// status is final; `None` after that.
    pub async fn next(&mut self) -> Option<TournamentEvent> {
        if let Some(v) = self.first.take() {
            if FINAL_STATUSES.contains(&v.status.as_str()) {
                self.events = None;
            }
            return Some(TournamentEvent::Updated(Box::new(v)));
        }
        let events = self.events.as_mut()?;
        match events.recv().await {
            Ok(TournamentEvent::Updated(v)) => {
                if FINAL_STATUSES.contains(&v.status.as_str()) {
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

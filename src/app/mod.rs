//! The use-case layer: everything the server does, whatever the transport. REST and gRPC
//! handlers convert their wire types, call one of these functions and convert back; no
//! game logic lives in a handler.
//!
//! State is one cheap-to-clone [`App`] of `Arc`s. Locks are `std::sync` ones held for a
//! few microseconds and never across an `.await`; CPU-heavy work (training, exact solves,
//! reference policies) runs on the blocking pool.

pub mod connections;
pub mod defaults;
mod error;
mod limits;
mod matches;
mod metrics;
mod policies;
mod replicas;
mod solutions;
mod tokens;
mod tournaments;
mod trainings;
pub mod views;
mod worlds;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

pub use crate::states::{
    BatchEntry, EntrantKindName, EpisodeOutcome, MatchStatus, RecordMode, SeatKind,
    TournamentStatus, TrainingStatus,
};
pub use connections::{
    Admission, ConnectionLimits, Connections, HEALTH_ONLY, Slot, is_health_check,
    too_many_connections,
};
pub use error::{AppError, ErrorCode, ErrorKind, Owner};
pub use limits::{Caller, Limits, Permit};
pub use matches::{
    CreateBatch, CreateMatch, FORFEIT_AFTER, MAX_BATCH, MatchFollower, Paced, SeatRequest,
};
pub use metrics::{CONTENT_TYPE as METRICS_CONTENT_TYPE, Metrics};
pub use policies::{REFERENCE_SEED, StoredPolicy, policy_id, reference_budget, reference_policies};
pub use replicas::ReplicaConfig;
pub use tournaments::{
    Agent, AgentMessage, CompeteEvent, EntrantKind, EntrantSession, MAX_POLL_WAIT, Stop,
    TournamentEvent, TournamentFollower, TournamentRequest, Turn,
};
pub use trainings::TrainingRequest;
use views::{PresetView, SolutionView};
pub use worlds::{ConnectionId, CreateWorld, JoinedWorld, Opponent};

use crate::game::{Game, GameSpec, PRESET_NAMES, preset};
use crate::solve::NashSolution;
use crate::store::Store;

/// Limits and defaults of the server.
#[derive(Clone, Debug)]
pub struct AppConfig {
    /// Open matches at most; more are refused with `too_many_matches`.
    pub max_open_matches: usize,
    /// A match with no request for this long is closed as abandoned.
    pub match_ttl: Duration,
    /// Per-move deadline when a match does not set one.
    pub default_move_deadline: Duration,
    /// The longest per-move deadline a match may ask for.
    pub max_move_deadline: Duration,
    /// Training jobs that run at once.
    pub training_workers: usize,
    /// Training jobs that may wait for a worker.
    pub training_queue: usize,
    /// The largest training budget.
    pub max_training_iterations: u64,
    /// The largest game (in live states) the server solves exactly on request.
    pub max_solve_states: usize,
    /// The largest game (in positions) of a match, a training or an uploaded policy.
    pub max_policy_states: usize,
    /// When set, uploads, trainings and tournaments need this token (`x-admin-token`).
    pub admin_token: Option<String>,
    /// Entrants of a tournament at most.
    pub max_tournament_entrants: usize,
    /// Episodes per pairing at most.
    pub max_tournament_episodes: u32,
    /// Episodes of a whole tournament at most (pairings times episodes).
    pub max_tournament_total_episodes: u64,
    /// Training iterations of a learner entrant at most.
    pub max_tournament_training_iterations: u64,
    /// Tournaments that run at once.
    pub max_running_tournaments: usize,
    /// Queued tournament pairings this server plays at once (each on a blocking thread).
    pub pairing_workers: usize,
    /// How long a remote entrant may be away before it forfeits, when a tournament does
    /// not say.
    pub tournament_grace: Duration,
    /// Capacity per client address and per token.
    pub limits: Limits,
    /// Connections on both ports together (the per-address share is in `limits`).
    pub connections: ConnectionLimits,
    /// Proxies whose `X-Forwarded-For` names the client (none: the peer is the client).
    pub trusted_proxies: Vec<std::net::IpAddr>,
    /// Leases and advertised addresses, for several servers on one database.
    pub replica: ReplicaConfig,
}

impl Default for AppConfig {
    fn default() -> Self {
        AppConfig {
            max_open_matches: 10_000,
            match_ttl: Duration::from_secs(600),
            default_move_deadline: Duration::from_secs(5),
            max_move_deadline: Duration::from_secs(600),
            training_workers: 1,
            training_queue: 8,
            max_training_iterations: 1_000_000_000,
            max_solve_states: 50_000,
            max_policy_states: 1_000_000,
            admin_token: None,
            max_tournament_entrants: 128,
            max_tournament_episodes: 100_000,
            max_tournament_total_episodes: 20_000_000,
            max_tournament_training_iterations: 50_000_000,
            max_running_tournaments: 8,
            pairing_workers: std::thread::available_parallelism().map_or(1, |n| n.get()),
            tournament_grace: Duration::from_secs(30),
            limits: Limits::default(),
            connections: ConnectionLimits::default(),
            trusted_proxies: Vec::new(),
            replica: ReplicaConfig::default(),
        }
    }
}

/// The server's state: cheap to clone, shared by every handler.
#[derive(Clone)]
pub struct App {
    inner: Arc<Inner>,
}

struct Inner {
    config: AppConfig,
    store: Arc<dyn Store>,
    policies: policies::Registry,
    /// Exact solutions by the spec's JSON text (bounded), and solves per address.
    solutions: solutions::Solutions,
    matches: matches::Matches,
    trainings: trainings::Trainings,
    tournaments: tournaments::Tournaments,
    /// Free pairing workers: queued tournament pairings claimed here run under these.
    pairing_workers: Arc<tokio::sync::Semaphore>,
    /// dm_env_rpc worlds: which match each is, and who sits in it.
    worlds: worlds::Worlds,
    limiter: limits::Limiter,
    connections: Arc<Connections>,
    metrics: Metrics,
    ready: AtomicBool,
    /// This process among the servers of the database.
    replica: replicas::Replica,
    /// Set when the server starts to stop: the replica loop ends.
    stopping: AtomicBool,
}

/// The advisory lock key of the reference build ("territory" in ASCII, as a number): the
/// first start of a fresh database builds and stores the reference policies once, however
/// many replicas start together; the others wait, then find them stored.
const REFERENCES_LOCK: i64 = 0x7465_7272_6974_6f72;

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// The time, read once by the async shells and handed to the plain state machines (which
/// read no clock): a monotonic instant for deadlines, and wall-clock milliseconds for
/// records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Now {
    /// For deadlines and durations.
    pub at: std::time::Instant,
    /// Milliseconds since the Unix epoch, for records.
    pub unix_ms: i64,
}

impl Now {
    /// The time now.
    pub fn read() -> Now {
        Now {
            at: std::time::Instant::now(),
            unix_ms: now_ms(),
        }
    }
}

/// A seed drawn for a request that gave none: below 2^53, so that clients holding JSON
/// numbers as doubles read it exactly.
pub(crate) fn random_seed() -> u64 {
    u64::from_str_radix(&random_hex(8), 16).unwrap_or(0) & ((1 << 53) - 1)
}

/// The preset a spec is, if it is one.
fn preset_of(spec: &GameSpec) -> Option<&'static str> {
    PRESET_NAMES
        .iter()
        .copied()
        .find(|n| preset(n).as_ref() == Some(spec))
}

/// The preset a spec is, or `custom`.
pub fn game_name(spec: &GameSpec) -> String {
    preset_of(spec).unwrap_or("custom").to_string()
}

/// Whether `spec` is no preset: its references are made on first use, and its solves are
/// held to the solver's limit and counted per caller.
pub(crate) fn is_custom(spec: &GameSpec) -> bool {
    preset_of(spec).is_none()
}

/// `n` random bytes from the operating system, hex-encoded.
pub(crate) fn random_hex(bytes: usize) -> String {
    let mut buf = vec![0u8; bytes];
    getrandom::fill(&mut buf).expect("the operating system's random source works");
    hex::encode(buf)
}

/// Runs a use case that changes state on a task of its own, so that it runs to its end
/// (its commit included) even when the request is cancelled and its handler dropped. Both
/// front ends wrap their state-changing calls in it.
pub async fn detached<T: Send + 'static>(
    work: impl std::future::Future<Output = Result<T, AppError>> + Send + 'static,
) -> Result<T, AppError> {
    tokio::spawn(work)
        .await
        .unwrap_or_else(|e| Err(AppError::internal(format!("request task failed: {e}"))))
}

/// A game named by a request: a preset, or a full spec.
#[derive(Clone, Debug)]
pub enum GameInput {
    /// A preset name.
    Preset(String),
    /// A spec (already validated).
    Spec(GameSpec),
}

/// The game of a request that names none: [`defaults::PRESET`].
impl Default for GameInput {
    fn default() -> Self {
        GameInput::Preset(defaults::PRESET.into())
    }
}

impl GameInput {
    /// The spec.
    pub fn resolve(&self) -> Result<GameSpec, AppError> {
        match self {
            GameInput::Preset(name) => crate::game::preset_or_err(name)
                .map_err(|m| AppError::invalid(ErrorCode::UnknownPreset, m)),
            GameInput::Spec(s) => Ok(s.clone()),
        }
    }
}

impl App {
    /// Starts the use cases over `store`: loads the policies (building the reference ones
    /// on first start), marks what a previous process left open as interrupted, and starts
    /// the background tasks (match expiry, the episode writer). Needs a tokio runtime.
    pub async fn start(config: AppConfig, store: Arc<dyn Store>) -> Result<App, AppError> {
        let replica = replicas::Replica::new(&config.replica);
        let solutions =
            solutions::Solutions::new(solutions::SOLUTION_CACHE, config.limits.solves_per_address);
        let app = App {
            inner: Arc::new(Inner {
                matches: matches::Matches::new(store.clone(), replica.id.clone()),
                trainings: trainings::Trainings::new(&config),
                tournaments: Default::default(),
                pairing_workers: Arc::new(tokio::sync::Semaphore::new(
                    config.pairing_workers.max(1),
                )),
                worlds: Default::default(),
                limiter: Default::default(),
                connections: Connections::new(
                    config.connections.clone(),
                    config.limits.connections_per_address,
                    config.trusted_proxies.clone(),
                ),
                config,
                store,
                policies: Default::default(),
                solutions,
                metrics: Metrics::default(),
                ready: AtomicBool::new(false),
                replica,
                stopping: AtomicBool::new(false),
            }),
        };
        let store = &app.inner.store;
        store.claim().await?;
        app.register_replica().await?;
        let now = now_ms();
        // Alone on the database, every open match is a previous process's; shared, only
        // those of replicas whose lease has expired are.
        let stale = if store.shared() {
            store
                .interrupt_orphaned_matches(app.replica_id(), MatchStatus::Interrupted.name(), now)
                .await?
        } else {
            store
                .close_open_matches(MatchStatus::Interrupted.name(), now)
                .await?
        };
        if stale > 0 {
            tracing::warn!(
                matches = stale,
                "marked matches left open by a previous run as interrupted"
            );
        }
        {
            let _alone = store.exclusive(REFERENCES_LOCK).await?;
            app.load_policies().await?;
        }
        app.spawn_expiry();
        app.inner.ready.store(true, Ordering::SeqCst);
        tracing::info!(replica = %app.replica_id(), shared = store.shared(), "replica registered");
        // Its first round claims at once the trainings and tournaments left unfinished.
        app.start_replica_loop().await;
        Ok(app)
    }

    /// Whether the reference policies are loaded and the server takes requests.
    pub fn is_ready(&self) -> bool {
        self.inner.ready.load(Ordering::SeqCst)
    }

    /// Checks that the database answers.
    pub async fn check_database(&self) -> Result<(), AppError> {
        Ok(self.inner.store.ping().await?)
    }

    /// The server's limits.
    pub fn config(&self) -> &AppConfig {
        &self.inner.config
    }

    /// The connections both front ends hold.
    pub fn connections(&self) -> &Arc<Connections> {
        &self.inner.connections
    }

    /// Counters for `/metrics`.
    pub fn metrics(&self) -> &Metrics {
        &self.inner.metrics
    }

    /// Open matches now.
    pub fn open_matches(&self) -> usize {
        self.inner.matches.len()
    }

    /// Policies the server can seat.
    pub fn policy_count(&self) -> usize {
        self.inner.policies.len()
    }

    /// Training jobs queued or running now.
    pub fn active_trainings(&self) -> usize {
        self.inner.trainings.active()
    }

    /// Whether the server is stopping: long work (a training, a learner entrant's
    /// preparation) ends at its next look.
    pub(crate) fn is_stopping(&self) -> bool {
        self.inner.stopping.load(Ordering::SeqCst)
    }

    /// The admin token, where the server has one: 401 `admin_token_required` without it,
    /// 403 `bad_admin_token` for a wrong one. Each transport checks it before it reads the
    /// rest of a guarded request, so that a stranger's request gets the same answer on both.
    pub(crate) fn check_admin(&self, given: Option<&str>) -> Result<(), AppError> {
        let Some(want) = &self.inner.config.admin_token else {
            return Ok(());
        };
        match given {
            None => Err(AppError::new(
                ErrorKind::Unauthenticated,
                ErrorCode::AdminTokenRequired,
                "this server requires an admin token (x-admin-token) for this",
            )),
            Some(g) if bool::from(subtle::ConstantTimeEq::ct_eq(g.as_bytes(), want.as_bytes())) => {
                Ok(())
            }
            Some(_) => Err(AppError::new(
                ErrorKind::PermissionDenied,
                ErrorCode::BadAdminToken,
                "the admin token is wrong",
            )),
        }
    }

    /// The presets.
    pub fn presets(&self) -> Vec<PresetView> {
        PRESET_NAMES
            .iter()
            .map(|n| PresetView {
                name: n.to_string(),
                game: preset(n).expect("preset").to_json(),
            })
            .collect()
    }

    /// The exact solution of `spec` (cached), solved on the blocking pool, for the
    /// server's own work (uncounted).
    pub(crate) async fn nash(&self, spec: &GameSpec) -> Result<Arc<NashSolution>, AppError> {
        self.nash_for(spec, &Caller::default()).await
    }

    /// The exact solution of `spec` for `caller`: from the cache, or solved anew, which
    /// counts against the caller's solves a minute ([`Limits::solves_per_address`]).
    pub(crate) async fn nash_for(
        &self,
        spec: &GameSpec,
        caller: &Caller,
    ) -> Result<Arc<NashSolution>, AppError> {
        let key = spec.to_json().to_string();
        if let Some(s) = self.inner.solutions.get(&key) {
            return Ok(s);
        }
        // The presets are solved at start whatever their size, and a fixed few: only a
        // custom game is held to the solver's limit and counts as the caller's solve.
        let custom = is_custom(spec);
        let game = Game::new(spec.clone());
        let live = game.live_states().count();
        if custom && live > self.inner.config.max_solve_states {
            return Err(AppError::new(
                ErrorKind::TooLarge,
                ErrorCode::GameTooLarge,
                format!(
                    "the game has {live} live states; the solver's limit on this server is {} \
                     (a smaller grid or fewer actions fits)",
                    self.inner.config.max_solve_states
                ),
            ));
        }
        if custom {
            self.inner
                .solutions
                .admit(caller, std::time::Instant::now())?;
        }
        let solved = tokio::task::spawn_blocking(move || {
            crate::solve::shapley(
                &game,
                crate::solve::SHAPLEY_TOLERANCE,
                crate::solve::SHAPLEY_MAX_SWEEPS,
            )
        })
        .await
        .map_err(|e| AppError::internal(format!("solver panicked: {e}")))?;
        let solved = Arc::new(solved);
        self.inner.solutions.insert(key, solved.clone());
        Ok(solved)
    }

    /// The exact solution of a preset or a spec.
    pub async fn solution(
        &self,
        game: &GameInput,
        caller: &Caller,
    ) -> Result<SolutionView, AppError> {
        let spec = game.resolve()?;
        let nash = self.nash_for(&spec, caller).await?;
        let g = Game::new(spec.clone());
        let at_start = |role| {
            g.start_state().map(|s| {
                spec.actions(role)
                    .iter()
                    .zip(nash.policy(role).probs(s))
                    .map(|(a, p)| (a.name().to_string(), *p))
                    .collect::<BTreeMap<_, _>>()
            })
        };
        let value = nash.start_value(&g);
        Ok(SolutionView {
            game_name: game_name(&spec),
            game: spec.to_json(),
            value,
            invader_value: -value,
            defender_policy: at_start(crate::game::Role::Defender),
            invader_policy: at_start(crate::game::Role::Invader),
            states: nash.model.len(),
            sweeps: nash.sweeps,
            tolerance: nash.tolerance,
        })
    }

    /// Graceful stop: refuse new work, mark open matches interrupted, close the store.
    pub async fn shutdown(&self) {
        self.inner.ready.store(false, Ordering::SeqCst);
        self.inner.stopping.store(true, Ordering::SeqCst);
        self.flush_batches().await;
        let n = self.inner.matches.interrupt_all().await;
        tracing::info!(matches = n, "open matches marked interrupted");
        self.leave().await;
        self.inner.store.close().await;
    }
}

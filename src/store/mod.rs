//! Durable storage of policies, trainings, matches and episodes, behind one trait.
//!
//! The store knows nothing about game rules: it keeps records. JSON fields (`body`,
//! `request`, `curve`, `spec`, `summary`, `moves`) are stored verbatim as text and never
//! parsed here; status fields are plain strings whose vocabulary belongs to the caller.
//!
//! [`open`] picks the back end from the URL: [`SqliteStore`] (the embedded default) or
//! [`PgStore`]. Both are one implementation ([`SqlStore`], `database.rs`), generic over
//! the driver, of the statements of one description of the tables (`sql.rs`); what
//! differs is each back end's [`Dialect`](database::Dialect) (`sqlite.rs`, `postgres.rs`).
//! Each has its migrations (`migrations/`, `migrations-postgres/`), and one conformance
//! suite (`tests.rs`) runs against both.

mod database;
mod postgres;
mod sql;
mod sqlite;

#[cfg(test)]
mod tests;

use std::sync::Arc;

pub use database::SqlStore;
pub use postgres::{PgDatabase, PgStore};
pub use sqlite::{SqliteFile, SqliteStore};

pub type StoreResult<T> = Result<T, StoreError>;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("not found: {0}")]
    NotFound(String),
    #[error("already exists: {0}")]
    Conflict(String),
    #[error("database error: {0}")]
    Database(String),
    /// The database is claimed by another server process.
    #[error("{0}")]
    Busy(String),
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, sqlx::FromRow)]
pub struct PolicyRecord {
    pub id: String,
    pub name: String,
    /// Game key: preset name or "custom".
    pub game: String,
    /// "invader" | "defender".
    pub role: String,
    pub algorithm: String,
    /// Built by the server at first start.
    pub reference: bool,
    pub exploitability: Option<f64>,
    pub hash: String,
    /// The full policy JSON document (territory-policy/v1), stored verbatim.
    pub body: String,
    pub created_at_ms: i64,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, sqlx::FromRow)]
pub struct TrainingRecord {
    pub id: String,
    /// "queued" | "running" | "finished" | "failed" | "interrupted".
    pub status: String,
    /// JSON of the request.
    pub request: String,
    #[sqlx(try_from = "i64")]
    pub done: u64,
    #[sqlx(try_from = "i64")]
    pub total: u64,
    /// JSON.
    pub curve: Option<String>,
    /// Policy id.
    pub defender_policy: Option<String>,
    /// Policy id.
    pub invader_policy: Option<String>,
    pub error: Option<String>,
    pub created_at_ms: i64,
    pub updated_at_ms: i64,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, sqlx::FromRow)]
pub struct MatchRecord {
    pub id: String,
    /// "open" | "finished" | "closed" | "abandoned" | "interrupted" | "forfeited".
    pub status: String,
    /// JSON: game spec, seats, seed, deadline (opaque to the store).
    pub spec: String,
    /// JSON: score so far etc. (opaque).
    pub summary: String,
    pub created_at_ms: i64,
    pub updated_at_ms: i64,
    /// The replica that wrote it: for an open match, the one that holds it in memory.
    pub owner: Option<String>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, sqlx::FromRow)]
pub struct EpisodeRecord {
    pub match_id: String,
    #[sqlx(try_from = "i64")]
    pub number: u32,
    /// "capture" | "invasion" | "truncated" | "abandoned".
    pub outcome: String,
    #[sqlx(try_from = "i64")]
    pub distance: u32,
    #[sqlx(try_from = "i64")]
    pub steps: u32,
    /// JSON array of joint moves (opaque).
    pub moves: String,
    pub created_at_ms: i64,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, sqlx::FromRow)]
pub struct TournamentRecord {
    pub id: String,
    /// "pending" | "running" | "finished" | "cancelled" | "failed".
    pub status: String,
    /// JSON of the request (opaque).
    pub spec: String,
    /// JSON of the prepared state (opaque).
    pub state: Option<String>,
    pub error: Option<String>,
    pub created_at_ms: i64,
    pub updated_at_ms: i64,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, sqlx::FromRow)]
pub struct PairingRecord {
    pub tournament_id: String,
    /// Position in the tournament's schedule.
    #[sqlx(try_from = "i64")]
    pub number: u32,
    pub defender: String,
    pub invader: String,
    pub match_id: Option<String>,
    /// JSON of the result (opaque).
    pub result: String,
    pub created_at_ms: i64,
}

/// A pairing of two server-side entrants queued for any replica to play.
#[derive(Clone, Debug, PartialEq, sqlx::FromRow)]
pub struct PairingWorkRecord {
    /// `<tournament id>/<number, 5 digits>`: see [`PairingWorkRecord::id_of`].
    pub id: String,
    pub tournament_id: String,
    #[sqlx(try_from = "i64")]
    pub number: u32,
    /// Entrant indexes.
    #[sqlx(try_from = "i64")]
    pub defender: u32,
    #[sqlx(try_from = "i64")]
    pub invader: u32,
    /// The policy ids they play.
    pub defender_policy: String,
    pub invader_policy: String,
    pub created_at_ms: i64,
}

impl PairingWorkRecord {
    /// The work id of pairing `number` of a tournament (ordered by number within it).
    pub fn id_of(tournament_id: &str, number: u32) -> String {
        format!("{tournament_id}/{number:05}")
    }
}

/// A credential the server issued, by hash (the token itself is never stored).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TokenRecord {
    /// Hex SHA-256 of the token.
    pub hash: String,
    /// The match or tournament it was issued for.
    pub owner: String,
    pub created_at_ms: i64,
}

/// One server process on the database, as it advertises itself to the others.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, sqlx::FromRow)]
pub struct ReplicaRecord {
    pub id: String,
    /// Its REST base URL (`http://host:port`), when it advertises one.
    pub http: Option<String>,
    /// Its gRPC address (`host:port`), when it advertises one.
    pub grpc: Option<String>,
    pub started_at_ms: i64,
}

/// What a lease holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LeaseKind {
    /// A replica's own liveness.
    Replica,
    /// A training it runs.
    Training,
    /// A tournament it coordinates.
    Tournament,
    /// A batch it keeps in memory.
    Batch,
    /// A tournament pairing it plays.
    Pairing,
    /// A dm_env_rpc world it keeps in memory (by a hash of its name: the name is a
    /// credential).
    World,
}

impl LeaseKind {
    pub fn name(self) -> &'static str {
        match self {
            LeaseKind::Replica => "replica",
            LeaseKind::Training => "training",
            LeaseKind::Tournament => "tournament",
            LeaseKind::Batch => "batch",
            LeaseKind::Pairing => "pairing",
            LeaseKind::World => "world",
        }
    }

    pub fn parse(name: &str) -> Option<LeaseKind> {
        [
            LeaseKind::Replica,
            LeaseKind::Training,
            LeaseKind::Tournament,
            LeaseKind::Batch,
            LeaseKind::Pairing,
            LeaseKind::World,
        ]
        .into_iter()
        .find(|k| k.name() == name)
    }
}

/// Work that any replica may claim: the rows of a table that still need a runner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Work {
    /// Trainings that are not final (`TrainingStatus::CLAIMABLE`).
    Training,
    /// Tournaments that are not final (`TournamentStatus::CLAIMABLE`).
    Tournament,
    /// Queued pairings of server-side entrants ([`PairingWorkRecord`]).
    Pairing,
}

impl Work {
    pub fn lease(self) -> LeaseKind {
        match self {
            Work::Training => LeaseKind::Training,
            Work::Tournament => LeaseKind::Tournament,
            Work::Pairing => LeaseKind::Pairing,
        }
    }
}

/// One process's hold on one thing until `until_ms`.
#[derive(Clone, Debug, PartialEq, Eq, sqlx::FromRow)]
pub struct Lease {
    pub kind: String,
    pub id: String,
    pub owner: String,
    pub until_ms: i64,
}

/// Held while a section runs alone across every server on the database (see
/// [`Store::exclusive`]); dropping it ends the section.
pub struct Exclusive(#[allow(dead_code)] Option<Box<dyn Send + Sync>>);

#[async_trait::async_trait]
pub trait Store: Send + Sync + 'static {
    /// Checks that the database answers.
    async fn ping(&self) -> StoreResult<()>;

    /// Conflict on a duplicate id or name.
    async fn insert_policy(&self, p: &PolicyRecord) -> StoreResult<()>;
    /// NotFound when no policy has this id.
    async fn get_policy(&self, id: &str) -> StoreResult<PolicyRecord>;
    /// NotFound when no policy has this name.
    async fn get_policy_by_name(&self, name: &str) -> StoreResult<PolicyRecord>;
    /// Full records, ordered by `created_at_ms`, then name.
    async fn list_policies(&self) -> StoreResult<Vec<PolicyRecord>>;
    /// How many policies are stored.
    async fn count_policies(&self) -> StoreResult<u64>;
    /// Gives the policy `id` the name `name` (its id and content stay). NotFound when no
    /// policy has this id; Conflict when another has the name.
    async fn rename_policy(&self, id: &str, name: &str) -> StoreResult<()>;

    /// Inserts the record, or replaces every field of the one with the same id.
    async fn upsert_training(&self, t: &TrainingRecord) -> StoreResult<()>;
    /// NotFound when no training has this id.
    async fn get_training(&self, id: &str) -> StoreResult<TrainingRecord>;
    /// Ordered by `created_at_ms`, then id.
    async fn list_trainings(&self) -> StoreResult<Vec<TrainingRecord>>;

    /// Inserts the record, or replaces every field of the one with the same id.
    async fn upsert_match(&self, m: &MatchRecord) -> StoreResult<()>;
    /// NotFound when no match has this id.
    async fn get_match(&self, id: &str) -> StoreResult<MatchRecord>;
    /// At most `limit` matches, newest (`created_at_ms`) first, ties by id descending.
    async fn list_matches(&self, limit: u32) -> StoreResult<Vec<MatchRecord>>;
    /// Marks every match still "open" as `status` (used at shutdown and at start-up after a
    /// crash), setting `updated_at_ms = now_ms`; returns how many.
    async fn close_open_matches(&self, status: &str, now_ms: i64) -> StoreResult<u64>;
    /// Marks trainings "queued"/"running" as "interrupted", setting
    /// `updated_at_ms = now_ms`; returns how many.
    async fn interrupt_trainings(&self, now_ms: i64) -> StoreResult<u64>;

    /// Conflict on a duplicate (match_id, number); NotFound when the match record does not
    /// exist (upsert the match first). Committed when it returns.
    /// Upserts `matches` and inserts `episodes` in one transaction (matches first, so
    /// episodes of a new match may come in the same call); durable when it returns.
    async fn commit(&self, matches: &[MatchRecord], episodes: &[EpisodeRecord]) -> StoreResult<()>;
    async fn insert_episode(&self, e: &EpisodeRecord) -> StoreResult<()>;
    /// The match's episodes by number (empty when there are none or no such match).
    async fn list_episodes(&self, match_id: &str) -> StoreResult<Vec<EpisodeRecord>>;

    /// Inserts the record, or replaces every field of the one with the same id.
    async fn upsert_tournament(&self, t: &TournamentRecord) -> StoreResult<()>;
    /// NotFound when no tournament has this id.
    async fn get_tournament(&self, id: &str) -> StoreResult<TournamentRecord>;
    /// At most `limit` tournaments, newest first, ties by id descending.
    async fn list_tournaments(&self, limit: u32) -> StoreResult<Vec<TournamentRecord>>;
    /// Tournaments whose status is one of `statuses`, oldest first.
    async fn tournaments_with_status(
        &self,
        statuses: &[&str],
    ) -> StoreResult<Vec<TournamentRecord>>;
    /// Upserts `matches`, inserts `episodes` and then `pairings` (dropping them from the
    /// queued pairings), in one transaction.
    /// Conflict on a pairing stored twice; NotFound when its tournament does not exist.
    async fn commit_pairings(
        &self,
        pairings: &[PairingRecord],
        matches: &[MatchRecord],
        episodes: &[EpisodeRecord],
    ) -> StoreResult<()>;
    /// A tournament's stored pairings, by number.
    async fn list_pairings(&self, tournament_id: &str) -> StoreResult<Vec<PairingRecord>>;

    /// Records issued tokens (by hash); a hash stored twice is kept once.
    async fn insert_tokens(&self, tokens: &[TokenRecord]) -> StoreResult<()>;
    /// Whether a token of this hash was ever issued.
    async fn token_known(&self, hash: &str) -> StoreResult<bool>;

    /// Claims the database for this process, when the backend allows one server only (a
    /// SQLite file): a second claim, by another process, is refused with one line saying
    /// who holds it. The claim lasts as long as the store.
    async fn claim(&self) -> StoreResult<()>;

    /// Whether several server processes may share this database (PostgreSQL); a SQLite
    /// file has one ([`Store::claim`]).
    fn shared(&self) -> bool;

    /// Runs one section at a time across every server on the database: waits until no
    /// other holds `key`'s section, and holds it until the guard is dropped (or the
    /// process dies). Within one process, sections of one key do not exclude each other.
    async fn exclusive(&self, key: i64) -> StoreResult<Exclusive>;

    /// Records (or updates) a replica and takes its liveness lease until `until_ms`.
    async fn register_replica(&self, r: &ReplicaRecord, until_ms: i64) -> StoreResult<()>;
    /// NotFound when no replica has this id.
    async fn get_replica(&self, id: &str) -> StoreResult<ReplicaRecord>;
    /// Takes the lease on (`kind`, `id`) for `owner` until `until_ms` when nobody holds it,
    /// when its holder's has expired (`until_ms < now_ms`), or when `owner` holds it
    /// already; whether `owner` holds it now.
    async fn take_lease(
        &self,
        kind: LeaseKind,
        id: &str,
        owner: &str,
        now_ms: i64,
        until_ms: i64,
    ) -> StoreResult<bool>;
    /// Extends every lease `owner` holds to `until_ms`; the (kind, id) of each, by kind
    /// then id. A lease another has taken since is not among them.
    async fn renew_leases(&self, owner: &str, until_ms: i64) -> StoreResult<Vec<(String, String)>>;
    /// Gives up `owner`'s lease on (`kind`, `id`); nothing when another holds it.
    async fn release_lease(&self, kind: LeaseKind, id: &str, owner: &str) -> StoreResult<()>;
    /// The lease on (`kind`, `id`), live or expired, if any.
    async fn lease(&self, kind: LeaseKind, id: &str) -> StoreResult<Option<Lease>>;
    /// Claims the oldest item of `work` that nobody holds a live lease on: its lease for
    /// `owner` until `until_ms`, and its id. Two claimers at once never get the same item.
    async fn claim_work(
        &self,
        work: Work,
        owner: &str,
        now_ms: i64,
        until_ms: i64,
    ) -> StoreResult<Option<String>>;
    /// Marks `status` every open match owned by a replica other than `me` whose liveness
    /// lease has expired (or that never had one); returns how many.
    async fn interrupt_orphaned_matches(
        &self,
        me: &str,
        status: &str,
        now_ms: i64,
    ) -> StoreResult<u64>;
    /// Drops every lease (a server that holds the database alone, at its start).
    async fn clear_leases(&self) -> StoreResult<()>;
    /// `upsert_training` that changes an existing record only while `owner` holds its
    /// training lease; whether it wrote.
    async fn upsert_training_leased(&self, t: &TrainingRecord, owner: &str) -> StoreResult<bool>;
    /// `upsert_tournament` that changes an existing record only while `owner` holds its
    /// tournament lease; whether it wrote.
    async fn upsert_tournament_leased(
        &self,
        t: &TournamentRecord,
        owner: &str,
    ) -> StoreResult<bool>;
    /// Queues pairings for any replica to play; one queued already is kept as it is. Heard
    /// as a change of their tournament.
    async fn queue_pairings(&self, work: &[PairingWorkRecord]) -> StoreResult<()>;
    /// A queued pairing; NotFound once it is stored or withdrawn.
    async fn pairing_work(&self, id: &str) -> StoreResult<PairingWorkRecord>;
    /// Stores a queued pairing that `owner` played, in one transaction: the queued row is
    /// deleted (only while `owner` holds its lease), then `pairing`, `matches` and
    /// `episodes` are written. `false`, and nothing of this play written, when the row is
    /// gone, another holds it, or the pairing is stored already (the row is dropped then).
    async fn commit_pairing_work(
        &self,
        id: &str,
        owner: &str,
        pairing: &PairingRecord,
        matches: &[MatchRecord],
        episodes: &[EpisodeRecord],
    ) -> StoreResult<bool>;
    /// Drops every queued pairing of a tournament (it ended); how many.
    async fn withdraw_pairing_work(&self, tournament_id: &str) -> StoreResult<u64>;
    /// The ids of tournaments whose stored state changed (a record or a pairing written),
    /// by any server on the database, from now on.
    fn tournament_changes(&self) -> tokio::sync::broadcast::Receiver<String>;

    /// Closes the pool; waits for checked-out connections to come back.
    async fn close(&self);
}

/// Opens the store named by `url`: `sqlite://PATH` (created if missing, with its parent
/// folder), `sqlite://:memory:` (tests), a bare path without scheme, or
/// `postgres://USER@HOST:PORT/DATABASE` (`postgresql://` too; the database must exist).
/// Runs the embedded migrations of its back end. Any other scheme is refused with a clear
/// [`StoreError::Database`].
pub async fn open(url: &str) -> StoreResult<Arc<dyn Store>> {
    if postgres::is_postgres(url) {
        return Ok(Arc::new(PgStore::open(url).await?));
    }
    Ok(Arc::new(SqliteStore::open(url).await?))
}

//! The SQLite backend of [`Store`]: one file in WAL mode, a small pool, embedded migrations.

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use sqlx::migrate::{MigrateError, Migrator};
use sqlx::query::Query;
use sqlx::sqlite::{
    Sqlite, SqliteArguments, SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions,
    SqliteSynchronous,
};

use super::sql::{Claims, SQL};
use super::{
    EpisodeRecord, Exclusive, Lease, LeaseKind, MatchRecord, PairingRecord, PairingWorkRecord,
    PolicyRecord, ReplicaRecord, Store, StoreError, StoreResult, TokenRecord, TournamentRecord,
    TrainingRecord, Work,
};

/// The migrations under `migrations/`, embedded in the binary at build time.
static MIGRATOR: Migrator = sqlx::migrate!("./migrations");

/// Connections of a file database (SQLite serialises writers anyway; readers run beside
/// them under WAL).
const FILE_POOL_SIZE: u32 = 4;
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

type SqliteQuery<'q> = Query<'q, Sqlite, SqliteArguments>;

// Each record's fields, bound in the order of its table's columns.

fn bind_policy<'q>(q: SqliteQuery<'q>, p: &'q PolicyRecord) -> SqliteQuery<'q> {
    q.bind(&p.id)
        .bind(&p.name)
        .bind(&p.game)
        .bind(&p.role)
        .bind(&p.algorithm)
        .bind(p.reference)
        .bind(p.exploitability)
        .bind(&p.hash)
        .bind(&p.body)
        .bind(p.created_at_ms)
}

fn bind_training<'q>(q: SqliteQuery<'q>, t: &'q TrainingRecord) -> StoreResult<SqliteQuery<'q>> {
    Ok(q.bind(&t.id)
        .bind(&t.status)
        .bind(&t.request)
        .bind(to_i64("done", t.done)?)
        .bind(to_i64("total", t.total)?)
        .bind(&t.curve)
        .bind(&t.defender_policy)
        .bind(&t.invader_policy)
        .bind(&t.error)
        .bind(t.created_at_ms)
        .bind(t.updated_at_ms))
}

fn bind_pairing_work<'q>(q: SqliteQuery<'q>, w: &'q PairingWorkRecord) -> SqliteQuery<'q> {
    q.bind(&w.id)
        .bind(&w.tournament_id)
        .bind(w.number)
        .bind(w.defender)
        .bind(w.invader)
        .bind(&w.defender_policy)
        .bind(&w.invader_policy)
        .bind(w.created_at_ms)
}

fn bind_match<'q>(q: SqliteQuery<'q>, m: &'q MatchRecord) -> SqliteQuery<'q> {
    q.bind(&m.id)
        .bind(&m.status)
        .bind(&m.spec)
        .bind(&m.summary)
        .bind(m.created_at_ms)
        .bind(m.updated_at_ms)
        .bind(&m.owner)
}

fn bind_tournament<'q>(q: SqliteQuery<'q>, t: &'q TournamentRecord) -> SqliteQuery<'q> {
    q.bind(&t.id)
        .bind(&t.status)
        .bind(&t.spec)
        .bind(&t.state)
        .bind(&t.error)
        .bind(t.created_at_ms)
        .bind(t.updated_at_ms)
}

fn bind_pairing<'q>(q: SqliteQuery<'q>, p: &'q PairingRecord) -> SqliteQuery<'q> {
    q.bind(&p.tournament_id)
        .bind(p.number)
        .bind(&p.defender)
        .bind(&p.invader)
        .bind(&p.match_id)
        .bind(&p.result)
        .bind(p.created_at_ms)
}

/// A [`Store`] on one SQLite database.
pub struct SqliteStore {
    pool: sqlx::SqlitePool,
    /// The database file (`None` in memory).
    file: Option<PathBuf>,
    /// The serving process's lock on the file, once claimed.
    claim: std::sync::Mutex<Option<ServerLock>>,
    /// Tournaments written, for [`Store::tournament_changes`] (one process a file: its own
    /// writes are all there are).
    changes: tokio::sync::broadcast::Sender<String>,
}

/// The claim of each kind of work on SQLite (one writer at a time: no row lock).
static CLAIMS: std::sync::LazyLock<Claims> =
    std::sync::LazyLock::new(|| Claims::new("", |s| s.to_string()));

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        match &e {
            sqlx::Error::Database(db) if db.is_unique_violation() => {
                StoreError::Conflict(db.message().to_string())
            }
            _ => StoreError::Database(e.to_string()),
        }
    }
}

impl From<MigrateError> for StoreError {
    fn from(e: MigrateError) -> Self {
        StoreError::Database(format!("migration failed: {e}"))
    }
}

/// What a URL names, once parsed.
struct Target {
    options: SqliteConnectOptions,
    /// `None` for an in-memory database.
    file: Option<PathBuf>,
}

fn unsupported(url: &str) -> StoreError {
    // Name only the scheme: the rest of a server URL may hold a password.
    let scheme = url.split_once(':').map_or(url, |(s, _)| s);
    StoreError::Database(format!(
        "unsupported database URL (scheme {scheme}://): use sqlite://PATH or \
         postgres://USER@HOST:PORT/DATABASE"
    ))
}

/// `scheme://…` with an RFC 3986 scheme of two characters or more (so that a Windows
/// drive letter is not a scheme).
fn has_foreign_scheme(url: &str) -> bool {
    let Some((scheme, rest)) = url.split_once(':') else {
        return false;
    };
    let well_formed = scheme.len() >= 2
        && scheme.starts_with(|c: char| c.is_ascii_alphabetic())
        && scheme
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'));
    let known = matches!(
        scheme.to_ascii_lowercase().as_str(),
        "postgres" | "postgresql" | "mysql" | "mariadb"
    );
    well_formed && (rest.starts_with("//") || known)
}

fn parse_url(url: &str) -> StoreResult<Target> {
    let url = url.trim();
    if url.is_empty() {
        return Err(StoreError::Database("empty database URL".into()));
    }
    let lower = url.to_ascii_lowercase();
    if lower.starts_with("sqlite:") {
        let rest = &url["sqlite:".len()..];
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let (database, params) = rest.split_once('?').unwrap_or((rest, ""));
        let memory = database == ":memory:" || params.split('&').any(|kv| kv == "mode=memory");
        if database.is_empty() && !memory {
            return Err(StoreError::Database(format!(
                "database URL {url:?} names no file (use sqlite://PATH or sqlite://:memory:)"
            )));
        }
        // sqlx parses `sqlite:` and `sqlite://` itself (percent-decoding the path and
        // reading `?mode=…` and the like).
        let options = SqliteConnectOptions::from_str(url)
            .map_err(|e| StoreError::Database(format!("bad database URL {url:?}: {e}")))?;
        let file = (!memory).then(|| options.get_filename().to_path_buf());
        Ok(Target { options, file })
    } else if has_foreign_scheme(url) {
        Err(unsupported(url))
    } else if url == ":memory:" {
        let options = SqliteConnectOptions::from_str(url)
            .map_err(|e| StoreError::Database(format!("bad database URL {url:?}: {e}")))?;
        Ok(Target {
            options,
            file: None,
        })
    } else {
        // A bare path, taken literally (no `?` parameters, no percent-decoding).
        let path = PathBuf::from(url);
        Ok(Target {
            options: SqliteConnectOptions::new().filename(&path),
            file: Some(path),
        })
    }
}

async fn create_parent(file: &Path) -> StoreResult<()> {
    if let Some(parent) = file.parent().filter(|p| !p.as_os_str().is_empty()) {
        tokio::fs::create_dir_all(parent).await.map_err(|e| {
            StoreError::Database(format!("cannot create folder {}: {e}", parent.display()))
        })?;
    }
    Ok(())
}

impl SqliteStore {
    /// Tells this process's listeners that these tournaments were written (once each).
    fn told<'a>(&self, ids: impl IntoIterator<Item = &'a String>) {
        let mut told = std::collections::BTreeSet::new();
        for id in ids {
            if told.insert(id) {
                let _ = self.changes.send(id.clone());
            }
        }
    }

    /// Opens (creating if missing) the database named by `url` and brings its schema up to
    /// date. See [`super::open`] for the accepted URLs.
    pub async fn open(url: &str) -> StoreResult<SqliteStore> {
        let Target { options, file } = parse_url(url)?;
        let options = options
            .create_if_missing(true)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(BUSY_TIMEOUT)
            .foreign_keys(true);
        let pool = match &file {
            Some(file) => {
                create_parent(file).await?;
                SqlitePoolOptions::new()
                    .max_connections(FILE_POOL_SIZE)
                    .connect_with(options.journal_mode(SqliteJournalMode::Wal))
                    .await?
            }
            // An in-memory database lives as long as one connection to it: keep exactly one,
            // forever. (WAL does not apply to memory.)
            None => {
                SqlitePoolOptions::new()
                    .max_connections(1)
                    .min_connections(1)
                    .idle_timeout(None)
                    .max_lifetime(None)
                    .connect_with(options)
                    .await?
            }
        };
        if let Err(e) = MIGRATOR.run(&pool).await {
            pool.close().await;
            return Err(e.into());
        }
        Ok(SqliteStore {
            pool,
            file,
            claim: std::sync::Mutex::new(None),
            changes: tokio::sync::broadcast::channel(256).0,
        })
    }

    /// The connection pool (for diagnostics and tests).
    pub fn pool(&self) -> &sqlx::SqlitePool {
        &self.pool
    }
}

/// `v` as SQLite's INTEGER, or an error naming the field when it does not fit.
fn to_i64(what: &str, v: u64) -> StoreResult<i64> {
    i64::try_from(v).map_err(|_| StoreError::Database(format!("{what} = {v} is out of range")))
}

/// The message of a conflict on `what`, or `e` as it is.
fn conflict_on(e: sqlx::Error, what: impl FnOnce() -> String) -> StoreError {
    match StoreError::from(e) {
        StoreError::Conflict(_) => StoreError::Conflict(what()),
        other => other,
    }
}

fn is_foreign_key_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(db) if db.is_foreign_key_violation())
}

/// One statement inserting every episode of `chunk` (the one binding of an episode's fields).
/// What [`Store::commit_pairings`] writes, in `tx`: `matches` upserted, then `episodes`
/// and `pairings` inserted, each pairing dropped from the queued pairings.
async fn write_pairings(
    tx: &mut sqlx::Transaction<'_, Sqlite>,
    pairings: &[PairingRecord],
    matches: &[MatchRecord],
    episodes: &[EpisodeRecord],
) -> StoreResult<()> {
    for m in matches {
        bind_match(sqlx::query(SQL.upsert_match.as_str()), m)
            .execute(&mut **tx)
            .await?;
    }
    // Many rows a statement: each statement is a round trip to the database thread.
    for chunk in episodes.chunks(256) {
        insert_episodes(chunk)
            .build()
            .execute(&mut **tx)
            .await
            .map_err(|e| {
                conflict_on(e, || {
                    format!(
                        "an episode among {} (first: episode {} of match {:?})",
                        chunk.len(),
                        chunk[0].number,
                        chunk[0].match_id
                    )
                })
            })?;
    }
    for p in pairings {
        // The queued row first, as a worker's commit takes it: one lock order for both.
        sqlx::query(SQL.drop_pairing_work.as_str())
            .bind(&p.tournament_id)
            .bind(p.number)
            .execute(&mut **tx)
            .await?;
        let result = bind_pairing(sqlx::query(SQL.insert_pairing.as_str()), p)
            .execute(&mut **tx)
            .await;
        match result {
            Ok(_) => {}
            Err(e) if is_foreign_key_violation(&e) => {
                return Err(StoreError::NotFound(format!(
                    "tournament {:?} (pairing {})",
                    p.tournament_id, p.number
                )));
            }
            Err(e) => {
                return Err(conflict_on(e, || {
                    format!("pairing {} of tournament {:?}", p.number, p.tournament_id)
                }));
            }
        }
    }
    Ok(())
}

fn insert_episodes(chunk: &[EpisodeRecord]) -> sqlx::QueryBuilder<Sqlite> {
    let mut insert = sqlx::QueryBuilder::<Sqlite>::new(SQL.insert_episodes.as_str());
    insert.push_values(chunk, |mut row, e| {
        row.push_bind(e.match_id.clone())
            .push_bind(e.number)
            .push_bind(e.outcome.clone())
            .push_bind(e.distance)
            .push_bind(e.steps)
            .push_bind(e.moves.clone())
            .push_bind(e.created_at_ms);
    });
    insert
}

#[async_trait::async_trait]
impl Store for SqliteStore {
    async fn ping(&self) -> StoreResult<()> {
        let one: i64 = sqlx::query_scalar("SELECT 1").fetch_one(&self.pool).await?;
        debug_assert_eq!(one, 1);
        Ok(())
    }

    async fn insert_policy(&self, p: &PolicyRecord) -> StoreResult<()> {
        let result = bind_policy(sqlx::query(SQL.insert_policy.as_str()), p)
            .execute(&self.pool)
            .await;
        match result {
            Ok(_) => Ok(()),
            Err(e) => Err(match StoreError::from(e) {
                StoreError::Conflict(msg) if msg.contains("policies.name") => {
                    StoreError::Conflict(format!("policy named {:?}", p.name))
                }
                StoreError::Conflict(_) => StoreError::Conflict(format!("policy {:?}", p.id)),
                other => other,
            }),
        }
    }

    async fn rename_policy(&self, id: &str, name: &str) -> StoreResult<()> {
        let done = sqlx::query("UPDATE policies SET name = ? WHERE id = ?")
            .bind(name)
            .bind(id)
            .execute(&self.pool)
            .await
            .map_err(|e| match StoreError::from(e) {
                StoreError::Conflict(_) => StoreError::Conflict(format!("policy named {name:?}")),
                other => other,
            })?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NotFound(format!("policy {id:?}")));
        }
        Ok(())
    }

    async fn get_policy(&self, id: &str) -> StoreResult<PolicyRecord> {
        sqlx::query_as(SQL.policy_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("policy {id:?}")))
    }

    async fn get_policy_by_name(&self, name: &str) -> StoreResult<PolicyRecord> {
        sqlx::query_as(SQL.policy_by_name.as_str())
            .bind(name)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("policy named {name:?}")))
    }

    async fn count_policies(&self) -> StoreResult<u64> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM policies")
            .fetch_one(&self.pool)
            .await?;
        Ok(n.max(0) as u64)
    }

    async fn list_policies(&self) -> StoreResult<Vec<PolicyRecord>> {
        Ok(sqlx::query_as(SQL.policies.as_str())
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_training(&self, t: &TrainingRecord) -> StoreResult<()> {
        bind_training(sqlx::query(SQL.upsert_training.as_str()), t)?
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn get_training(&self, id: &str) -> StoreResult<TrainingRecord> {
        sqlx::query_as(SQL.training_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("training {id:?}")))
    }

    async fn list_trainings(&self) -> StoreResult<Vec<TrainingRecord>> {
        Ok(sqlx::query_as(SQL.trainings.as_str())
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_match(&self, m: &MatchRecord) -> StoreResult<()> {
        bind_match(sqlx::query(SQL.upsert_match.as_str()), m)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn get_match(&self, id: &str) -> StoreResult<MatchRecord> {
        sqlx::query_as(SQL.match_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("match {id:?}")))
    }

    async fn list_matches(&self, limit: u32) -> StoreResult<Vec<MatchRecord>> {
        Ok(sqlx::query_as(SQL.newest_matches.as_str())
            .bind(limit)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn close_open_matches(&self, status: &str, now_ms: i64) -> StoreResult<u64> {
        let done = sqlx::query(SQL.close_open_matches.as_str())
            .bind(status)
            .bind(now_ms)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected())
    }

    async fn interrupt_trainings(&self, now_ms: i64) -> StoreResult<u64> {
        let done = sqlx::query(SQL.interrupt_trainings.as_str())
            .bind(now_ms)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected())
    }

    async fn commit(&self, matches: &[MatchRecord], episodes: &[EpisodeRecord]) -> StoreResult<()> {
        self.commit_pairings(&[], matches, episodes).await
    }

    async fn commit_pairings(
        &self,
        pairings: &[PairingRecord],
        matches: &[MatchRecord],
        episodes: &[EpisodeRecord],
    ) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        write_pairings(&mut tx, pairings, matches, episodes).await?;
        tx.commit().await?;
        self.told(pairings.iter().map(|p| &p.tournament_id));
        Ok(())
    }

    async fn upsert_tournament(&self, t: &TournamentRecord) -> StoreResult<()> {
        bind_tournament(sqlx::query(SQL.upsert_tournament.as_str()), t)
            .execute(&self.pool)
            .await?;
        let _ = self.changes.send(t.id.clone());
        Ok(())
    }

    async fn get_tournament(&self, id: &str) -> StoreResult<TournamentRecord> {
        sqlx::query_as(SQL.tournament_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("tournament {id:?}")))
    }

    async fn list_tournaments(&self, limit: u32) -> StoreResult<Vec<TournamentRecord>> {
        Ok(sqlx::query_as(SQL.newest_tournaments.as_str())
            .bind(limit)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn tournaments_with_status(
        &self,
        statuses: &[&str],
    ) -> StoreResult<Vec<TournamentRecord>> {
        if statuses.is_empty() {
            return Ok(Vec::new());
        }
        let mut q = sqlx::QueryBuilder::<Sqlite>::new(SQL.tournaments_with_status.as_str());
        let mut list = q.separated(", ");
        for s in statuses {
            list.push_bind(s.to_string());
        }
        q.push(") ORDER BY created_at_ms, id");
        Ok(q.build_query_as().fetch_all(&self.pool).await?)
    }

    async fn list_pairings(&self, tournament_id: &str) -> StoreResult<Vec<PairingRecord>> {
        Ok(sqlx::query_as(SQL.pairings_of_tournament.as_str())
            .bind(tournament_id)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn insert_episode(&self, e: &EpisodeRecord) -> StoreResult<()> {
        // One statement in autocommit mode: committed (in the WAL) when it returns.
        let result = insert_episodes(std::slice::from_ref(e))
            .build()
            .execute(&self.pool)
            .await;
        match result {
            Ok(_) => Ok(()),
            Err(err) if is_foreign_key_violation(&err) => Err(StoreError::NotFound(format!(
                "match {:?} (episode {})",
                e.match_id, e.number
            ))),
            Err(err) => Err(conflict_on(err, || {
                format!("episode {} of match {:?}", e.number, e.match_id)
            })),
        }
    }

    async fn list_episodes(&self, match_id: &str) -> StoreResult<Vec<EpisodeRecord>> {
        Ok(sqlx::query_as(SQL.episodes_of_match.as_str())
            .bind(match_id)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn insert_tokens(&self, tokens: &[TokenRecord]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        for t in tokens {
            sqlx::query(
                "INSERT INTO tokens (hash, owner, created_at_ms) VALUES (?, ?, ?) \
                 ON CONFLICT (hash) DO NOTHING",
            )
            .bind(t.hash.clone())
            .bind(t.owner.clone())
            .bind(t.created_at_ms)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    async fn token_known(&self, hash: &str) -> StoreResult<bool> {
        let row = sqlx::query("SELECT 1 FROM tokens WHERE hash = ?")
            .bind(hash.to_owned())
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.is_some())
    }

    async fn claim(&self) -> StoreResult<()> {
        let Some(file) = &self.file else {
            return Ok(());
        };
        let mut held = self.claim.lock().expect("lock");
        if held.is_some() {
            return Ok(());
        }
        *held = Some(ServerLock::take(file)?);
        Ok(())
    }

    fn shared(&self) -> bool {
        false
    }

    async fn exclusive(&self, _key: i64) -> StoreResult<Exclusive> {
        // One process a file (the claim): there is nobody else to exclude.
        Ok(Exclusive(None))
    }

    async fn register_replica(&self, r: &ReplicaRecord, until_ms: i64) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        sqlx::query(SQL.upsert_replica.as_str())
            .bind(&r.id)
            .bind(&r.http)
            .bind(&r.grpc)
            .bind(r.started_at_ms)
            .execute(&mut *tx)
            .await?;
        sqlx::query(SQL.take_lease.as_str())
            .bind(LeaseKind::Replica.name())
            .bind(&r.id)
            .bind(&r.id)
            .bind(until_ms)
            .bind(i64::MAX)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    async fn get_replica(&self, id: &str) -> StoreResult<ReplicaRecord> {
        sqlx::query_as(SQL.replica_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("replica {id:?}")))
    }

    async fn take_lease(
        &self,
        kind: LeaseKind,
        id: &str,
        owner: &str,
        now_ms: i64,
        until_ms: i64,
    ) -> StoreResult<bool> {
        let done = sqlx::query(SQL.take_lease.as_str())
            .bind(kind.name())
            .bind(id)
            .bind(owner)
            .bind(until_ms)
            .bind(now_ms)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() > 0)
    }

    async fn renew_leases(&self, owner: &str, until_ms: i64) -> StoreResult<Vec<(String, String)>> {
        sqlx::query(SQL.renew_leases.as_str())
            .bind(until_ms)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(sqlx::query_as(SQL.leases_of_owner.as_str())
            .bind(owner)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn release_lease(&self, kind: LeaseKind, id: &str, owner: &str) -> StoreResult<()> {
        sqlx::query(SQL.release_lease.as_str())
            .bind(kind.name())
            .bind(id)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn lease(&self, kind: LeaseKind, id: &str) -> StoreResult<Option<Lease>> {
        Ok(sqlx::query_as(SQL.lease_by_id.as_str())
            .bind(kind.name())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?)
    }

    async fn claim_work(
        &self,
        work: Work,
        owner: &str,
        now_ms: i64,
        until_ms: i64,
    ) -> StoreResult<Option<String>> {
        let sql = CLAIMS.of(work);
        Ok(sqlx::query_scalar(sql)
            .bind(now_ms)
            .bind(owner)
            .bind(until_ms)
            .bind(now_ms)
            .fetch_optional(&self.pool)
            .await?)
    }

    async fn interrupt_orphaned_matches(
        &self,
        me: &str,
        status: &str,
        now_ms: i64,
    ) -> StoreResult<u64> {
        let done = sqlx::query(SQL.interrupt_orphans.as_str())
            .bind(status)
            .bind(now_ms)
            .bind(me)
            .bind(now_ms)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected())
    }

    async fn clear_leases(&self) -> StoreResult<()> {
        sqlx::query("DELETE FROM leases")
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn upsert_training_leased(&self, t: &TrainingRecord, owner: &str) -> StoreResult<bool> {
        let done = bind_training(sqlx::query(SQL.upsert_training_leased.as_str()), t)?
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() > 0)
    }

    async fn upsert_tournament_leased(
        &self,
        t: &TournamentRecord,
        owner: &str,
    ) -> StoreResult<bool> {
        let done = bind_tournament(sqlx::query(SQL.upsert_tournament_leased.as_str()), t)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        if done.rows_affected() > 0 {
            let _ = self.changes.send(t.id.clone());
        }
        Ok(done.rows_affected() > 0)
    }

    async fn queue_pairings(&self, work: &[PairingWorkRecord]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        for w in work {
            bind_pairing_work(sqlx::query(SQL.queue_pairing.as_str()), w)
                .execute(&mut *tx)
                .await
                .map_err(|e| {
                    if is_foreign_key_violation(&e) {
                        StoreError::NotFound(format!("tournament {:?}", w.tournament_id))
                    } else {
                        e.into()
                    }
                })?;
        }
        tx.commit().await?;
        self.told(work.iter().map(|w| &w.tournament_id));
        Ok(())
    }

    async fn pairing_work(&self, id: &str) -> StoreResult<PairingWorkRecord> {
        sqlx::query_as(SQL.pairing_work_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("queued pairing {id:?}")))
    }

    async fn commit_pairing_work(
        &self,
        id: &str,
        owner: &str,
        pairing: &PairingRecord,
        matches: &[MatchRecord],
        episodes: &[EpisodeRecord],
    ) -> StoreResult<bool> {
        let mut tx = self.pool.begin().await?;
        let taken = sqlx::query(SQL.take_pairing_work.as_str())
            .bind(id)
            .bind(owner)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if taken == 0 {
            return Ok(false);
        }
        let inserted = bind_pairing(sqlx::query(SQL.insert_pairing_once.as_str()), pairing)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if inserted == 0 {
            // Stored already: the queued row goes, and nothing of this play is written.
            tx.commit().await?;
            return Ok(false);
        }
        write_pairings(&mut tx, &[], matches, episodes).await?;
        tx.commit().await?;
        self.told([&pairing.tournament_id]);
        Ok(true)
    }

    async fn withdraw_pairing_work(&self, tournament_id: &str) -> StoreResult<u64> {
        Ok(sqlx::query(SQL.withdraw_pairing_work.as_str())
            .bind(tournament_id)
            .execute(&self.pool)
            .await?
            .rows_affected())
    }

    fn tournament_changes(&self) -> tokio::sync::broadcast::Receiver<String> {
        self.changes.subscribe()
    }

    async fn close(&self) {
        self.pool.close().await;
        self.claim.lock().expect("lock").take();
    }
}

/// An exclusive lock on `<database>.lock` beside a SQLite file, held by the serving
/// process: the operating system releases it when the process ends, however it ends.
struct ServerLock {
    _file: std::fs::File,
}

impl ServerLock {
    fn take(db: &Path) -> StoreResult<ServerLock> {
        use std::io::{Read, Seek, Write};
        let mut path = db.as_os_str().to_owned();
        path.push(".lock");
        let path = PathBuf::from(path);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| StoreError::Database(format!("cannot open {}: {e}", path.display())))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let who = if holder.is_empty() {
                    "another process".to_string()
                } else {
                    format!("process {holder}")
                };
                return Err(StoreError::Busy(format!(
                    "{} is served by {who} already; stop that server or give this one another --db",
                    db.display()
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(StoreError::Database(format!(
                    "cannot lock {}: {e}",
                    path.display()
                )));
            }
        }
        let _ = file.set_len(0);
        let _ = file.rewind();
        let _ = write!(file, "{}", std::process::id());
        let _ = file.flush();
        Ok(ServerLock { _file: file })
    }
}

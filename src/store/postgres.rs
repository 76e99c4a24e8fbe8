//! The PostgreSQL back end of [`Store`]: a pool, migrations of its own
//! (`migrations-postgres/`, kept beside SQLite's `migrations/`: the same tables, columns
//! and keys in PostgreSQL's types), the statements of [`super::sql`] with numbered
//! placeholders.
//!
//! It is a second implementation rather than one generic over both drivers: the SQL is
//! shared, but what differs (integer widths, placeholders, error messages, the claim)
//! would take more trait bounds than the few lines of binding it saves.
//!
//! Integers are BIGINT; the records' unsigned fields are bound as `i64` and read back
//! with `#[sqlx(try_from = "i64")]`, which SQLite's INTEGER reads the same way.
//!
//! Several servers share one database, each a replica with leases (see [`Store`]'s
//! coordination methods): work items are claimed with `FOR UPDATE SKIP LOCKED`, sections
//! that must run once (the reference build) take a session advisory lock, and every
//! tournament written is announced with `NOTIFY territory_tournaments`, which each
//! server's `LISTEN` connection hears.

use std::sync::LazyLock;
use std::time::Duration;

use sqlx::migrate::Migrator;
use sqlx::postgres::{PgArguments, PgConnectOptions, PgPoolOptions, Postgres};
use sqlx::query::Query;
use sqlx::{ConnectOptions, PgConnection};

use super::sql::{Claims, SQL, Statements};
use super::{
    EpisodeRecord, Exclusive, Lease, LeaseKind, MatchRecord, PairingRecord, PairingWorkRecord,
    PolicyRecord, ReplicaRecord, Store, StoreError, StoreResult, TokenRecord, TournamentRecord,
    TrainingRecord, Work,
};

/// The migrations under `migrations-postgres/`, embedded in the binary at build time.
static MIGRATOR: Migrator = sqlx::migrate!("./migrations-postgres");

/// The statements in PostgreSQL's form.
static PG: LazyLock<Statements> = LazyLock::new(|| SQL.numbered());

/// The claim of each kind of work: the candidate row locked, and skipped by a concurrent
/// claimer, so that two replicas claiming at once take two different items.
static CLAIMS: LazyLock<Claims> =
    LazyLock::new(|| Claims::new("FOR UPDATE OF w SKIP LOCKED", super::sql::numbered));

/// The channel on which every server of the database hears of a tournament written.
const TOURNAMENTS_CHANNEL: &str = "territory_tournaments";

/// Connections of the pool.
const POOL_SIZE: u32 = 8;
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// Whether `url` names a PostgreSQL database.
pub(super) fn is_postgres(url: &str) -> bool {
    let lower = url.trim().to_ascii_lowercase();
    lower.starts_with("postgres://") || lower.starts_with("postgresql://")
}

type PgQuery<'q> = Query<'q, Postgres, PgArguments>;

fn bind_policy<'q>(q: PgQuery<'q>, p: &'q PolicyRecord) -> PgQuery<'q> {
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

fn bind_training<'q>(q: PgQuery<'q>, t: &'q TrainingRecord) -> StoreResult<PgQuery<'q>> {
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

fn bind_match<'q>(q: PgQuery<'q>, m: &'q MatchRecord) -> PgQuery<'q> {
    q.bind(&m.id)
        .bind(&m.status)
        .bind(&m.spec)
        .bind(&m.summary)
        .bind(m.created_at_ms)
        .bind(m.updated_at_ms)
        .bind(&m.owner)
}

fn bind_tournament<'q>(q: PgQuery<'q>, t: &'q TournamentRecord) -> PgQuery<'q> {
    q.bind(&t.id)
        .bind(&t.status)
        .bind(&t.spec)
        .bind(&t.state)
        .bind(&t.error)
        .bind(t.created_at_ms)
        .bind(t.updated_at_ms)
}

fn bind_pairing_work<'q>(q: PgQuery<'q>, w: &'q PairingWorkRecord) -> PgQuery<'q> {
    q.bind(&w.id)
        .bind(&w.tournament_id)
        .bind(i64::from(w.number))
        .bind(i64::from(w.defender))
        .bind(i64::from(w.invader))
        .bind(&w.defender_policy)
        .bind(&w.invader_policy)
        .bind(w.created_at_ms)
}

fn bind_pairing<'q>(q: PgQuery<'q>, p: &'q PairingRecord) -> PgQuery<'q> {
    q.bind(&p.tournament_id)
        .bind(i64::from(p.number))
        .bind(&p.defender)
        .bind(&p.invader)
        .bind(&p.match_id)
        .bind(&p.result)
        .bind(p.created_at_ms)
}

/// One statement inserting every episode of `chunk`.
fn insert_episodes(chunk: &[EpisodeRecord]) -> sqlx::QueryBuilder<Postgres> {
    let mut insert = sqlx::QueryBuilder::<Postgres>::new(PG.insert_episodes.as_str());
    insert.push_values(chunk, |mut row, e| {
        row.push_bind(e.match_id.clone())
            .push_bind(i64::from(e.number))
            .push_bind(e.outcome.clone())
            .push_bind(i64::from(e.distance))
            .push_bind(i64::from(e.steps))
            .push_bind(e.moves.clone())
            .push_bind(e.created_at_ms);
    });
    insert
}

fn to_i64(what: &str, v: u64) -> StoreResult<i64> {
    i64::try_from(v).map_err(|_| StoreError::Database(format!("{what} = {v} is out of range")))
}

fn conflict_on(e: sqlx::Error, what: impl FnOnce() -> String) -> StoreError {
    match StoreError::from(e) {
        StoreError::Conflict(_) => StoreError::Conflict(what()),
        other => other,
    }
}

fn is_foreign_key_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(db) if db.is_foreign_key_violation())
}

/// The URL without its password, for messages.
fn redacted(options: &PgConnectOptions) -> String {
    format!(
        "postgres://{}@{}:{}/{}",
        options.get_username(),
        options.get_host(),
        options.get_port(),
        options.get_database().unwrap_or("")
    )
}

/// A [`Store`] on one PostgreSQL database.
pub struct PgStore {
    pool: sqlx::PgPool,
    options: PgConnectOptions,
    /// What `LISTEN` hears, for [`Store::tournament_changes`].
    changes: tokio::sync::broadcast::Sender<String>,
    /// The task that listens, started with the first subscriber.
    listener: std::sync::Mutex<Option<tokio::task::JoinHandle<()>>>,
}

/// A connection that holds a session advisory lock: closing it (or the process dying)
/// releases the lock.
struct AdvisoryLock(#[allow(dead_code)] PgConnection);

impl PgStore {
    /// Connects to the database named by `url` (which must exist) and brings its schema
    /// up to date.
    pub async fn open(url: &str) -> StoreResult<PgStore> {
        let options: PgConnectOptions = url.trim().parse().map_err(|e| {
            StoreError::Database(format!(
                "bad PostgreSQL URL (postgres://USER@HOST:PORT/DATABASE): {e}"
            ))
        })?;
        let options = options.disable_statement_logging();
        let pool = PgPoolOptions::new()
            .max_connections(POOL_SIZE)
            .acquire_timeout(CONNECT_TIMEOUT)
            .connect_with(options.clone())
            .await
            .map_err(|e| {
                StoreError::Database(format!(
                    "cannot connect to {}: {e} (is PostgreSQL running, and does the database exist?)",
                    redacted(&options)
                ))
            })?;
        if let Err(e) = MIGRATOR.run(&pool).await {
            pool.close().await;
            return Err(e.into());
        }
        Ok(PgStore {
            pool,
            options,
            changes: tokio::sync::broadcast::channel(256).0,
            listener: std::sync::Mutex::new(None),
        })
    }

    /// The connection pool (for diagnostics and tests).
    pub fn pool(&self) -> &sqlx::PgPool {
        &self.pool
    }
}

#[async_trait::async_trait]
impl Store for PgStore {
    async fn ping(&self) -> StoreResult<()> {
        let one: i32 = sqlx::query_scalar("SELECT 1").fetch_one(&self.pool).await?;
        debug_assert_eq!(one, 1);
        Ok(())
    }

    async fn insert_policy(&self, p: &PolicyRecord) -> StoreResult<()> {
        let result = bind_policy(sqlx::query(PG.insert_policy.as_str()), p)
            .execute(&self.pool)
            .await;
        match result {
            Ok(_) => Ok(()),
            Err(sqlx::Error::Database(db)) if db.is_unique_violation() => {
                Err(if db.constraint() == Some("policies_name") {
                    StoreError::Conflict(format!("policy named {:?}", p.name))
                } else {
                    StoreError::Conflict(format!("policy {:?}", p.id))
                })
            }
            Err(e) => Err(e.into()),
        }
    }

    async fn rename_policy(&self, id: &str, name: &str) -> StoreResult<()> {
        let done = sqlx::query("UPDATE policies SET name = $1 WHERE id = $2")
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
        sqlx::query_as(PG.policy_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("policy {id:?}")))
    }

    async fn get_policy_by_name(&self, name: &str) -> StoreResult<PolicyRecord> {
        sqlx::query_as(PG.policy_by_name.as_str())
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
        Ok(sqlx::query_as(PG.policies.as_str())
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_training(&self, t: &TrainingRecord) -> StoreResult<()> {
        bind_training(sqlx::query(PG.upsert_training.as_str()), t)?
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn get_training(&self, id: &str) -> StoreResult<TrainingRecord> {
        sqlx::query_as(PG.training_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("training {id:?}")))
    }

    async fn list_trainings(&self) -> StoreResult<Vec<TrainingRecord>> {
        Ok(sqlx::query_as(PG.trainings.as_str())
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_match(&self, m: &MatchRecord) -> StoreResult<()> {
        bind_match(sqlx::query(PG.upsert_match.as_str()), m)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn get_match(&self, id: &str) -> StoreResult<MatchRecord> {
        sqlx::query_as(PG.match_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("match {id:?}")))
    }

    async fn list_matches(&self, limit: u32) -> StoreResult<Vec<MatchRecord>> {
        Ok(sqlx::query_as(PG.newest_matches.as_str())
            .bind(i64::from(limit))
            .fetch_all(&self.pool)
            .await?)
    }

    async fn close_open_matches(&self, status: &str, now_ms: i64) -> StoreResult<u64> {
        let done = sqlx::query(PG.close_open_matches.as_str())
            .bind(status)
            .bind(now_ms)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected())
    }

    async fn interrupt_trainings(&self, now_ms: i64) -> StoreResult<u64> {
        let done = sqlx::query(PG.interrupt_trainings.as_str())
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
        Ok(())
    }

    async fn insert_episode(&self, e: &EpisodeRecord) -> StoreResult<()> {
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
        Ok(sqlx::query_as(PG.episodes_of_match.as_str())
            .bind(match_id)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_tournament(&self, t: &TournamentRecord) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        bind_tournament(sqlx::query(PG.upsert_tournament.as_str()), t)
            .execute(&mut *tx)
            .await?;
        notify(&mut tx, &t.id).await?;
        tx.commit().await?;
        Ok(())
    }

    async fn get_tournament(&self, id: &str) -> StoreResult<TournamentRecord> {
        sqlx::query_as(PG.tournament_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("tournament {id:?}")))
    }

    async fn list_tournaments(&self, limit: u32) -> StoreResult<Vec<TournamentRecord>> {
        Ok(sqlx::query_as(PG.newest_tournaments.as_str())
            .bind(i64::from(limit))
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
        let mut q = sqlx::QueryBuilder::<Postgres>::new(PG.tournaments_with_status.as_str());
        let mut list = q.separated(", ");
        for s in statuses {
            list.push_bind(s.to_string());
        }
        q.push(") ORDER BY created_at_ms, id");
        Ok(q.build_query_as().fetch_all(&self.pool).await?)
    }

    async fn list_pairings(&self, tournament_id: &str) -> StoreResult<Vec<PairingRecord>> {
        Ok(sqlx::query_as(PG.pairings_of_tournament.as_str())
            .bind(tournament_id)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn insert_tokens(&self, tokens: &[TokenRecord]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        for t in tokens {
            sqlx::query(
                "INSERT INTO tokens (hash, owner, created_at_ms) VALUES ($1, $2, $3) \
                 ON CONFLICT (hash) DO NOTHING",
            )
            .bind(&t.hash)
            .bind(&t.owner)
            .bind(t.created_at_ms)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    async fn token_known(&self, hash: &str) -> StoreResult<bool> {
        let row = sqlx::query("SELECT 1 FROM tokens WHERE hash = $1")
            .bind(hash)
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.is_some())
    }

    async fn claim(&self) -> StoreResult<()> {
        // Several servers share a PostgreSQL database: each is a replica with a lease.
        Ok(())
    }

    fn shared(&self) -> bool {
        true
    }

    async fn exclusive(&self, key: i64) -> StoreResult<Exclusive> {
        let mut conn = self.options.connect().await?;
        sqlx::query("SELECT pg_advisory_lock($1)")
            .bind(key)
            .execute(&mut conn)
            .await?;
        Ok(Exclusive(Some(Box::new(AdvisoryLock(conn)))))
    }

    async fn register_replica(&self, r: &ReplicaRecord, until_ms: i64) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        sqlx::query(PG.upsert_replica.as_str())
            .bind(&r.id)
            .bind(&r.http)
            .bind(&r.grpc)
            .bind(r.started_at_ms)
            .execute(&mut *tx)
            .await?;
        sqlx::query(PG.take_lease.as_str())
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
        sqlx::query_as(PG.replica_by_id.as_str())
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
        let done = sqlx::query(PG.take_lease.as_str())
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
        sqlx::query(PG.renew_leases.as_str())
            .bind(until_ms)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(sqlx::query_as(PG.leases_of_owner.as_str())
            .bind(owner)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn release_lease(&self, kind: LeaseKind, id: &str, owner: &str) -> StoreResult<()> {
        sqlx::query(PG.release_lease.as_str())
            .bind(kind.name())
            .bind(id)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn lease(&self, kind: LeaseKind, id: &str) -> StoreResult<Option<Lease>> {
        Ok(sqlx::query_as(PG.lease_by_id.as_str())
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
        let done = sqlx::query(PG.interrupt_orphans.as_str())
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
        let done = bind_training(sqlx::query(PG.upsert_training_leased.as_str()), t)?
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
        let mut tx = self.pool.begin().await?;
        let done = bind_tournament(sqlx::query(PG.upsert_tournament_leased.as_str()), t)
            .bind(owner)
            .execute(&mut *tx)
            .await?;
        let wrote = done.rows_affected() > 0;
        if wrote {
            notify(&mut tx, &t.id).await?;
        }
        tx.commit().await?;
        Ok(wrote)
    }

    async fn queue_pairings(&self, work: &[PairingWorkRecord]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        for w in work {
            bind_pairing_work(sqlx::query(PG.queue_pairing.as_str()), w)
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
        let mut told = std::collections::BTreeSet::new();
        for w in work {
            if told.insert(&w.tournament_id) {
                notify(&mut tx, &w.tournament_id).await?;
            }
        }
        tx.commit().await?;
        Ok(())
    }

    async fn pairing_work(&self, id: &str) -> StoreResult<PairingWorkRecord> {
        sqlx::query_as(PG.pairing_work_by_id.as_str())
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
        let taken = sqlx::query(PG.take_pairing_work.as_str())
            .bind(id)
            .bind(owner)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if taken == 0 {
            return Ok(false);
        }
        let inserted = bind_pairing(sqlx::query(PG.insert_pairing_once.as_str()), pairing)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if inserted == 0 {
            // Stored already: the queued row goes, and nothing of this play is written.
            tx.commit().await?;
            return Ok(false);
        }
        write_pairings(&mut tx, &[], matches, episodes).await?;
        notify(&mut tx, &pairing.tournament_id).await?;
        tx.commit().await?;
        Ok(true)
    }

    async fn withdraw_pairing_work(&self, tournament_id: &str) -> StoreResult<u64> {
        Ok(sqlx::query(PG.withdraw_pairing_work.as_str())
            .bind(tournament_id)
            .execute(&self.pool)
            .await?
            .rows_affected())
    }

    fn tournament_changes(&self) -> tokio::sync::broadcast::Receiver<String> {
        let rx = self.changes.subscribe();
        let mut task = self.listener.lock().expect("lock");
        if task.is_none() {
            *task = Some(tokio::spawn(listen(
                self.pool.clone(),
                self.changes.clone(),
            )));
        }
        rx
    }

    async fn close(&self) {
        if let Some(task) = self.listener.lock().expect("lock").take() {
            task.abort();
        }
        self.pool.close().await;
    }
}

/// What [`Store::commit_pairings`] writes, in `tx`: `matches` upserted, then `episodes`
/// and `pairings` inserted, each pairing dropped from the queued pairings; every server
/// listening hears of their tournaments on commit.
async fn write_pairings(
    tx: &mut sqlx::PgTransaction<'_>,
    pairings: &[PairingRecord],
    matches: &[MatchRecord],
    episodes: &[EpisodeRecord],
) -> StoreResult<()> {
    for m in matches {
        bind_match(sqlx::query(PG.upsert_match.as_str()), m)
            .execute(&mut **tx)
            .await?;
    }
    // 7 parameters a row; PostgreSQL takes at most 65535 a statement.
    for chunk in episodes.chunks(1024) {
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
        sqlx::query(PG.drop_pairing_work.as_str())
            .bind(&p.tournament_id)
            .bind(i64::from(p.number))
            .execute(&mut **tx)
            .await?;
        let result = bind_pairing(sqlx::query(PG.insert_pairing.as_str()), p)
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
    let mut told = std::collections::BTreeSet::new();
    for p in pairings {
        if told.insert(&p.tournament_id) {
            notify(tx, &p.tournament_id).await?;
        }
    }
    Ok(())
}

/// Tells every server listening that tournament `id` was written (delivered on commit).
async fn notify(tx: &mut sqlx::PgTransaction<'_>, id: &str) -> StoreResult<()> {
    sqlx::query("SELECT pg_notify($1, $2)")
        .bind(TOURNAMENTS_CHANNEL)
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// Hands every notification of [`TOURNAMENTS_CHANNEL`] to `out`, for the store's life; a
/// lost connection is made again (what was sent meanwhile is missed: followers read the
/// stored state on a timer as well).
async fn listen(pool: sqlx::PgPool, out: tokio::sync::broadcast::Sender<String>) {
    loop {
        let listener = async {
            let mut l = sqlx::postgres::PgListener::connect_with(&pool).await?;
            l.listen(TOURNAMENTS_CHANNEL).await?;
            Ok::<_, sqlx::Error>(l)
        };
        let mut l = match listener.await {
            Ok(l) => l,
            Err(e) => {
                if pool.is_closed() {
                    return;
                }
                tracing::warn!(error = %e, "cannot LISTEN for tournament changes; retrying");
                tokio::time::sleep(Duration::from_secs(1)).await;
                continue;
            }
        };
        loop {
            match l.recv().await {
                Ok(n) => {
                    let _ = out.send(n.payload().to_string());
                }
                Err(e) => {
                    if pool.is_closed() {
                        return;
                    }
                    tracing::warn!(error = %e, "LISTEN connection lost; reconnecting");
                    tokio::time::sleep(Duration::from_millis(200)).await;
                    break;
                }
            }
        }
    }
}

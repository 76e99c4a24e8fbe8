//! The one implementation of [`Store`]: every statement, row mapping and write path,
//! generic over the `sqlx` driver. What differs between the back ends (placeholders, the
//! serving process's claim, sections run alone, how other servers hear of a write) is
//! behind [`Dialect`], which `sqlite.rs` and `postgres.rs` implement.
//!
//! Integers are bound as `i64` (SQLite's INTEGER, PostgreSQL's BIGINT); the records'
//! unsigned fields are read back with `#[sqlx(try_from = "i64")]`.

use std::collections::BTreeSet;

use sqlx::{
    ColumnIndex, Database, Decode, Encode, Executor, IntoArguments, Pool, Transaction, Type,
};

use super::sql::{Claims, Statements};
use super::{
    EpisodeRecord, Exclusive, Lease, LeaseKind, MatchRecord, PairingRecord, PairingWorkRecord,
    PolicyRecord, ReplicaRecord, Store, StoreError, StoreResult, TokenRecord, TournamentRecord,
    TrainingRecord, Work,
};

/// What one back end does its own way; everything else is [`SqlStore`]'s.
#[async_trait::async_trait]
pub trait Dialect: Send + Sync + 'static {
    type Db: Database;
    /// Several servers share the database: they coordinate with leases and hear of one
    /// another's writes through it ([`Dialect::announce`], [`Dialect::listen`]). A database
    /// that is not shared has one serving process, whose own writes are all there are.
    const SHARED: bool;
    /// Episodes a multi-row insert (7 parameters a row, within the driver's limit).
    const EPISODES_A_STATEMENT: usize;
    /// The statements, in this back end's placeholder form.
    fn statements() -> &'static Statements;
    /// The claim statement of each kind of work, in this back end's form.
    fn claims() -> &'static Claims;
    fn rows_affected(done: &<Self::Db as Database>::QueryResult) -> u64;
    /// Tells every server of a shared database, when `conn`'s transaction commits, that
    /// tournament `id` was written.
    async fn announce(conn: &mut <Self::Db as Database>::Connection, id: &str) -> StoreResult<()>;
    /// Hands what [`Dialect::announce`] sends to `out`, from a task of its own (`None`
    /// where there is nothing to hear).
    fn listen(
        &self,
        pool: &Pool<Self::Db>,
        out: tokio::sync::broadcast::Sender<String>,
    ) -> Option<tokio::task::JoinHandle<()>>;
    /// See [`Store::claim`].
    async fn claim(&self) -> StoreResult<()>;
    /// See [`Store::exclusive`].
    async fn exclusive(&self, key: i64) -> StoreResult<Exclusive>;
    /// Lets go of what the back end holds besides its pool, at [`Store::close`].
    fn release(&self);
}

/// A [`Store`] on one database of dialect `D`.
pub struct SqlStore<D: Dialect> {
    pool: Pool<D::Db>,
    dialect: D,
    /// Tournaments written, for [`Store::tournament_changes`].
    changes: tokio::sync::broadcast::Sender<String>,
    /// The task that hears a shared database's announcements, started with the first
    /// subscriber.
    listener: std::sync::Mutex<Option<tokio::task::JoinHandle<()>>>,
}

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

impl From<sqlx::migrate::MigrateError> for StoreError {
    fn from(e: sqlx::migrate::MigrateError) -> Self {
        StoreError::Database(format!("migration failed: {e}"))
    }
}

/// `v` as a signed 64-bit integer, or an error naming the field when it does not fit.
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

/// Whether a unique violation is of the policies' names (PostgreSQL names the
/// constraint, SQLite the column).
fn is_policy_name_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(db) if db.is_unique_violation()
        && (db.constraint() == Some("policies_name") || db.message().contains("policies.name")))
}

type Query<'q, DB> = sqlx::query::Query<'q, DB, <DB as Database>::Arguments>;

impl<D: Dialect> SqlStore<D> {
    pub(super) fn new(pool: Pool<D::Db>, dialect: D) -> SqlStore<D> {
        SqlStore {
            pool,
            dialect,
            changes: tokio::sync::broadcast::channel(256).0,
            listener: std::sync::Mutex::new(None),
        }
    }

    /// The connection pool (for diagnostics and tests).
    pub fn pool(&self) -> &Pool<D::Db> {
        &self.pool
    }
}

// The bounds below say what the store needs of a driver: connections that execute, and
// the column types of the tables. Both back ends' drivers meet them.

impl<DB, D> SqlStore<D>
where
    DB: Database,
    D: Dialect<Db = DB>,
    for<'c> &'c mut DB::Connection: Executor<'c, Database = DB>,
    DB::Arguments: IntoArguments<DB>,
    for<'e> &'e str: Encode<'e, DB> + Type<DB> + ColumnIndex<DB::Row>,
    for<'e> String: Encode<'e, DB> + Decode<'e, DB> + Type<DB>,
    for<'e> Option<String>: Encode<'e, DB>,
    for<'e> i64: Encode<'e, DB> + Decode<'e, DB> + Type<DB>,
    for<'e> bool: Encode<'e, DB> + Decode<'e, DB> + Type<DB>,
    for<'e> f64: Decode<'e, DB> + Type<DB>,
    for<'e> Option<f64>: Encode<'e, DB>,
    usize: ColumnIndex<DB::Row>,
{
    fn sql() -> &'static Statements {
        D::statements()
    }

    /// Commits `tx`, and tells every listener that tournaments `ids` were written: through
    /// the database when it is shared, here after the commit when it is not.
    async fn commit_telling(
        &self,
        mut tx: Transaction<'_, DB>,
        ids: impl IntoIterator<Item = &str>,
    ) -> StoreResult<()> {
        let ids: BTreeSet<&str> = ids.into_iter().collect();
        if D::SHARED {
            for id in &ids {
                D::announce(&mut *tx, id).await?;
            }
        }
        tx.commit().await?;
        if !D::SHARED {
            for id in ids {
                let _ = self.changes.send(id.to_string());
            }
        }
        Ok(())
    }

    // Each record's fields, bound in the order of its table's columns.

    fn bind_policy<'q>(q: Query<'q, DB>, p: &'q PolicyRecord) -> Query<'q, DB> {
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

    fn bind_training<'q>(q: Query<'q, DB>, t: &'q TrainingRecord) -> StoreResult<Query<'q, DB>> {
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

    fn bind_match<'q>(q: Query<'q, DB>, m: &'q MatchRecord) -> Query<'q, DB> {
        q.bind(&m.id)
            .bind(&m.status)
            .bind(&m.spec)
            .bind(&m.summary)
            .bind(m.created_at_ms)
            .bind(m.updated_at_ms)
            .bind(&m.owner)
    }

    fn bind_tournament<'q>(q: Query<'q, DB>, t: &'q TournamentRecord) -> Query<'q, DB> {
        q.bind(&t.id)
            .bind(&t.status)
            .bind(&t.spec)
            .bind(&t.state)
            .bind(&t.error)
            .bind(t.created_at_ms)
            .bind(t.updated_at_ms)
    }

    fn bind_pairing_work<'q>(q: Query<'q, DB>, w: &'q PairingWorkRecord) -> Query<'q, DB> {
        q.bind(&w.id)
            .bind(&w.tournament_id)
            .bind(i64::from(w.number))
            .bind(i64::from(w.defender))
            .bind(i64::from(w.invader))
            .bind(&w.defender_policy)
            .bind(&w.invader_policy)
            .bind(w.created_at_ms)
    }

    fn bind_pairing<'q>(q: Query<'q, DB>, p: &'q PairingRecord) -> Query<'q, DB> {
        q.bind(&p.tournament_id)
            .bind(i64::from(p.number))
            .bind(&p.defender)
            .bind(&p.invader)
            .bind(&p.match_id)
            .bind(&p.result)
            .bind(p.created_at_ms)
    }

    /// One statement inserting every episode of `chunk`.
    fn insert_episodes(chunk: &[EpisodeRecord]) -> sqlx::QueryBuilder<DB> {
        let mut insert = sqlx::QueryBuilder::<DB>::new(Self::sql().insert_episodes.as_str());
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

    /// What [`Store::commit_pairings`] writes, in `tx`: `matches` upserted, then
    /// `episodes` and `pairings` inserted, each pairing dropped from the queued pairings.
    async fn write_pairings(
        tx: &mut Transaction<'_, DB>,
        pairings: &[PairingRecord],
        matches: &[MatchRecord],
        episodes: &[EpisodeRecord],
    ) -> StoreResult<()> {
        let sql = Self::sql();
        for m in matches {
            Self::bind_match(sqlx::query(sql.upsert_match.as_str()), m)
                .execute(&mut **tx)
                .await?;
        }
        // Many rows a statement: each statement is a round trip to the database.
        for chunk in episodes.chunks(D::EPISODES_A_STATEMENT) {
            Self::insert_episodes(chunk)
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
            sqlx::query(sql.drop_pairing_work.as_str())
                .bind(&p.tournament_id)
                .bind(i64::from(p.number))
                .execute(&mut **tx)
                .await?;
            let result = Self::bind_pairing(sqlx::query(sql.insert_pairing.as_str()), p)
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

    /// The rows that `query` changed.
    async fn changed(&self, query: Query<'_, DB>) -> StoreResult<u64> {
        let done = query.execute(&self.pool).await?;
        Ok(D::rows_affected(&done))
    }
}

#[async_trait::async_trait]
impl<DB, D> Store for SqlStore<D>
where
    DB: Database,
    D: Dialect<Db = DB>,
    for<'c> &'c mut DB::Connection: Executor<'c, Database = DB>,
    DB::Arguments: IntoArguments<DB>,
    for<'e> &'e str: Encode<'e, DB> + Type<DB> + ColumnIndex<DB::Row>,
    for<'e> String: Encode<'e, DB> + Decode<'e, DB> + Type<DB>,
    for<'e> Option<String>: Encode<'e, DB>,
    for<'e> i64: Encode<'e, DB> + Decode<'e, DB> + Type<DB>,
    for<'e> bool: Encode<'e, DB> + Decode<'e, DB> + Type<DB>,
    for<'e> f64: Decode<'e, DB> + Type<DB>,
    for<'e> Option<f64>: Encode<'e, DB>,
    usize: ColumnIndex<DB::Row>,
{
    async fn ping(&self) -> StoreResult<()> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    async fn insert_policy(&self, p: &PolicyRecord) -> StoreResult<()> {
        let result = Self::bind_policy(sqlx::query(Self::sql().insert_policy.as_str()), p)
            .execute(&self.pool)
            .await;
        match result {
            Ok(_) => Ok(()),
            Err(e) if is_policy_name_violation(&e) => {
                Err(StoreError::Conflict(format!("policy named {:?}", p.name)))
            }
            Err(e) => Err(conflict_on(e, || format!("policy {:?}", p.id))),
        }
    }

    async fn rename_policy(&self, id: &str, name: &str) -> StoreResult<()> {
        let query = sqlx::query(Self::sql().rename_policy.as_str())
            .bind(name)
            .bind(id);
        let changed = self.changed(query).await.map_err(|e| match e {
            StoreError::Conflict(_) => StoreError::Conflict(format!("policy named {name:?}")),
            other => other,
        })?;
        if changed == 0 {
            return Err(StoreError::NotFound(format!("policy {id:?}")));
        }
        Ok(())
    }

    async fn get_policy(&self, id: &str) -> StoreResult<PolicyRecord> {
        sqlx::query_as(Self::sql().policy_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("policy {id:?}")))
    }

    async fn get_policy_by_name(&self, name: &str) -> StoreResult<PolicyRecord> {
        sqlx::query_as(Self::sql().policy_by_name.as_str())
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
        Ok(sqlx::query_as(Self::sql().policies.as_str())
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_training(&self, t: &TrainingRecord) -> StoreResult<()> {
        Self::bind_training(sqlx::query(Self::sql().upsert_training.as_str()), t)?
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn get_training(&self, id: &str) -> StoreResult<TrainingRecord> {
        sqlx::query_as(Self::sql().training_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("training {id:?}")))
    }

    async fn list_trainings(&self) -> StoreResult<Vec<TrainingRecord>> {
        Ok(sqlx::query_as(Self::sql().trainings.as_str())
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_match(&self, m: &MatchRecord) -> StoreResult<()> {
        Self::bind_match(sqlx::query(Self::sql().upsert_match.as_str()), m)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn get_match(&self, id: &str) -> StoreResult<MatchRecord> {
        sqlx::query_as(Self::sql().match_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("match {id:?}")))
    }

    async fn list_matches(&self, limit: u32) -> StoreResult<Vec<MatchRecord>> {
        Ok(sqlx::query_as(Self::sql().newest_matches.as_str())
            .bind(i64::from(limit))
            .fetch_all(&self.pool)
            .await?)
    }

    async fn close_open_matches(&self, status: &str, now_ms: i64) -> StoreResult<u64> {
        let query = sqlx::query(Self::sql().close_open_matches.as_str())
            .bind(status)
            .bind(now_ms);
        self.changed(query).await
    }

    async fn interrupt_trainings(&self, now_ms: i64) -> StoreResult<u64> {
        let query = sqlx::query(Self::sql().interrupt_trainings.as_str()).bind(now_ms);
        self.changed(query).await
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
        Self::write_pairings(&mut tx, pairings, matches, episodes).await?;
        self.commit_telling(tx, pairings.iter().map(|p| p.tournament_id.as_str()))
            .await
    }

    async fn insert_episode(&self, e: &EpisodeRecord) -> StoreResult<()> {
        // One statement in autocommit mode: committed when it returns.
        let result = Self::insert_episodes(std::slice::from_ref(e))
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
        Ok(sqlx::query_as(Self::sql().episodes_of_match.as_str())
            .bind(match_id)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn upsert_tournament(&self, t: &TournamentRecord) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        Self::bind_tournament(sqlx::query(Self::sql().upsert_tournament.as_str()), t)
            .execute(&mut *tx)
            .await?;
        self.commit_telling(tx, [t.id.as_str()]).await
    }

    async fn get_tournament(&self, id: &str) -> StoreResult<TournamentRecord> {
        sqlx::query_as(Self::sql().tournament_by_id.as_str())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("tournament {id:?}")))
    }

    async fn list_tournaments(&self, limit: u32) -> StoreResult<Vec<TournamentRecord>> {
        Ok(sqlx::query_as(Self::sql().newest_tournaments.as_str())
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
        let mut q = sqlx::QueryBuilder::<DB>::new(Self::sql().tournaments_with_status.as_str());
        let mut list = q.separated(", ");
        for s in statuses {
            list.push_bind(s.to_string());
        }
        q.push(") ORDER BY created_at_ms, id");
        Ok(q.build_query_as().fetch_all(&self.pool).await?)
    }

    async fn list_pairings(&self, tournament_id: &str) -> StoreResult<Vec<PairingRecord>> {
        Ok(sqlx::query_as(Self::sql().pairings_of_tournament.as_str())
            .bind(tournament_id)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn insert_tokens(&self, tokens: &[TokenRecord]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        for t in tokens {
            sqlx::query(Self::sql().insert_token.as_str())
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
        let row = sqlx::query(Self::sql().token_by_hash.as_str())
            .bind(hash)
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.is_some())
    }

    async fn claim(&self) -> StoreResult<()> {
        self.dialect.claim().await
    }

    fn shared(&self) -> bool {
        D::SHARED
    }

    async fn exclusive(&self, key: i64) -> StoreResult<Exclusive> {
        self.dialect.exclusive(key).await
    }

    async fn register_replica(&self, r: &ReplicaRecord, until_ms: i64) -> StoreResult<()> {
        let sql = Self::sql();
        let mut tx = self.pool.begin().await?;
        sqlx::query(sql.upsert_replica.as_str())
            .bind(&r.id)
            .bind(&r.http)
            .bind(&r.grpc)
            .bind(r.started_at_ms)
            .execute(&mut *tx)
            .await?;
        sqlx::query(sql.take_lease.as_str())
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
        sqlx::query_as(Self::sql().replica_by_id.as_str())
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
        let query = sqlx::query(Self::sql().take_lease.as_str())
            .bind(kind.name())
            .bind(id)
            .bind(owner)
            .bind(until_ms)
            .bind(now_ms);
        Ok(self.changed(query).await? > 0)
    }

    async fn renew_leases(&self, owner: &str, until_ms: i64) -> StoreResult<Vec<(String, String)>> {
        let sql = Self::sql();
        sqlx::query(sql.renew_leases.as_str())
            .bind(until_ms)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(sqlx::query_as(sql.leases_of_owner.as_str())
            .bind(owner)
            .fetch_all(&self.pool)
            .await?)
    }

    async fn release_lease(&self, kind: LeaseKind, id: &str, owner: &str) -> StoreResult<()> {
        sqlx::query(Self::sql().release_lease.as_str())
            .bind(kind.name())
            .bind(id)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn lease(&self, kind: LeaseKind, id: &str) -> StoreResult<Option<Lease>> {
        Ok(sqlx::query_as(Self::sql().lease_by_id.as_str())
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
        Ok(sqlx::query_scalar(D::claims().of(work))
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
        let query = sqlx::query(Self::sql().interrupt_orphans.as_str())
            .bind(status)
            .bind(now_ms)
            .bind(me)
            .bind(now_ms);
        self.changed(query).await
    }

    async fn clear_leases(&self) -> StoreResult<()> {
        sqlx::query("DELETE FROM leases")
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn upsert_training_leased(&self, t: &TrainingRecord, owner: &str) -> StoreResult<bool> {
        let query =
            Self::bind_training(sqlx::query(Self::sql().upsert_training_leased.as_str()), t)?
                .bind(owner);
        Ok(self.changed(query).await? > 0)
    }

    async fn upsert_tournament_leased(
        &self,
        t: &TournamentRecord,
        owner: &str,
    ) -> StoreResult<bool> {
        let mut tx = self.pool.begin().await?;
        let done = Self::bind_tournament(
            sqlx::query(Self::sql().upsert_tournament_leased.as_str()),
            t,
        )
        .bind(owner)
        .execute(&mut *tx)
        .await?;
        let wrote = D::rows_affected(&done) > 0;
        let told = wrote.then_some(t.id.as_str());
        self.commit_telling(tx, told).await?;
        Ok(wrote)
    }

    async fn queue_pairings(&self, work: &[PairingWorkRecord]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        for w in work {
            Self::bind_pairing_work(sqlx::query(Self::sql().queue_pairing.as_str()), w)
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
        self.commit_telling(tx, work.iter().map(|w| w.tournament_id.as_str()))
            .await
    }

    async fn pairing_work(&self, id: &str) -> StoreResult<PairingWorkRecord> {
        sqlx::query_as(Self::sql().pairing_work_by_id.as_str())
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
        let sql = Self::sql();
        let mut tx = self.pool.begin().await?;
        let taken = sqlx::query(sql.take_pairing_work.as_str())
            .bind(id)
            .bind(owner)
            .execute(&mut *tx)
            .await?;
        if D::rows_affected(&taken) == 0 {
            return Ok(false);
        }
        let inserted = Self::bind_pairing(sqlx::query(sql.insert_pairing_once.as_str()), pairing)
            .execute(&mut *tx)
            .await?;
        if D::rows_affected(&inserted) == 0 {
            // Stored already: the queued row goes, and nothing of this play is written.
            tx.commit().await?;
            return Ok(false);
        }
        Self::write_pairings(&mut tx, &[], matches, episodes).await?;
        self.commit_telling(tx, [pairing.tournament_id.as_str()])
            .await?;
        Ok(true)
    }

    async fn withdraw_pairing_work(&self, tournament_id: &str) -> StoreResult<u64> {
        let query = sqlx::query(Self::sql().withdraw_pairing_work.as_str()).bind(tournament_id);
        self.changed(query).await
    }

    fn tournament_changes(&self) -> tokio::sync::broadcast::Receiver<String> {
        let rx = self.changes.subscribe();
        let mut task = self.listener.lock().expect("lock");
        if task.is_none() {
            *task = self.dialect.listen(&self.pool, self.changes.clone());
        }
        rx
    }

    async fn close(&self) {
        let listener = self.listener.lock().expect("lock").take();
        if let Some(task) = listener {
            task.abort();
        }
        self.pool.close().await;
        self.dialect.release();
    }
}

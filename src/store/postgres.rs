//! The PostgreSQL back end of [`Store`](super::Store): a pool, migrations of its own
//! (`migrations-postgres/`, kept beside SQLite's `migrations/`: the same tables, columns
//! and keys in PostgreSQL's types), the store's statements ([`super::database`]) with
//! numbered placeholders.
//!
//! Several servers share one database, each a replica with leases (see `Store`'s
//! coordination methods): work items are claimed with `FOR UPDATE SKIP LOCKED`, sections
//! that must run once (the reference build) take a session advisory lock, and every
//! tournament written is announced with `NOTIFY territory_tournaments`, which each
//! server's `LISTEN` connection hears.

use std::sync::LazyLock;
use std::time::Duration;

use sqlx::migrate::Migrator;
use sqlx::postgres::{PgConnectOptions, PgPoolOptions, PgQueryResult, Postgres};
use sqlx::{ConnectOptions, PgConnection};

use super::database::{Dialect, SqlStore};
use super::sql::{Claims, SQL, Statements};
use super::{Exclusive, StoreError, StoreResult};

/// A [`Store`](super::Store) on one PostgreSQL database.
pub type PgStore = SqlStore<PgDatabase>;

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

/// What the PostgreSQL back end holds besides its pool.
pub struct PgDatabase {
    /// For the connections of advisory locks, outside the pool.
    options: PgConnectOptions,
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
        Ok(SqlStore::new(pool, PgDatabase { options }))
    }
}

#[async_trait::async_trait]
impl Dialect for PgDatabase {
    type Db = Postgres;
    const SHARED: bool = true;
    // 7 parameters a row; PostgreSQL takes at most 65535 a statement.
    const EPISODES_A_STATEMENT: usize = 1024;

    fn statements() -> &'static Statements {
        &PG
    }

    fn claims() -> &'static Claims {
        &CLAIMS
    }

    fn rows_affected(done: &PgQueryResult) -> u64 {
        done.rows_affected()
    }

    async fn announce(conn: &mut PgConnection, id: &str) -> StoreResult<()> {
        sqlx::query("SELECT pg_notify($1, $2)")
            .bind(TOURNAMENTS_CHANNEL)
            .bind(id)
            .execute(conn)
            .await?;
        Ok(())
    }

    fn listen(
        &self,
        pool: &sqlx::PgPool,
        out: tokio::sync::broadcast::Sender<String>,
    ) -> Option<tokio::task::JoinHandle<()>> {
        Some(tokio::spawn(listen(pool.clone(), out)))
    }

    async fn claim(&self) -> StoreResult<()> {
        // Several servers share a PostgreSQL database: each is a replica with a lease.
        Ok(())
    }

    async fn exclusive(&self, key: i64) -> StoreResult<Exclusive> {
        let mut conn = self.options.connect().await?;
        sqlx::query("SELECT pg_advisory_lock($1)")
            .bind(key)
            .execute(&mut conn)
            .await?;
        Ok(Exclusive(Some(Box::new(AdvisoryLock(conn)))))
    }

    fn release(&self) {}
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

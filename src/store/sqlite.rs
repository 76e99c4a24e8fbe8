//! The SQLite backend of [`Store`]: one file in WAL mode, a small pool, embedded migrations.

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use sqlx::Row;
use sqlx::migrate::{MigrateError, Migrator};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};

use super::{
    EpisodeRecord, MatchRecord, PairingRecord, PolicyRecord, Store, StoreError, StoreResult,
    TournamentRecord, TrainingRecord,
};

/// The migrations under `migrations/`, embedded in the binary at build time.
static MIGRATOR: Migrator = sqlx::migrate!("./migrations");

/// Connections of a file database (SQLite serialises writers anyway; readers run beside
/// them under WAL).
const FILE_POOL_SIZE: u32 = 4;
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

const UPSERT_MATCH: &str = "INSERT INTO matches (id, status, spec, summary, created_at_ms, updated_at_ms) \
     VALUES (?, ?, ?, ?, ?, ?) \
     ON CONFLICT (id) DO UPDATE SET status = excluded.status, spec = excluded.spec, \
     summary = excluded.summary, created_at_ms = excluded.created_at_ms, \
     updated_at_ms = excluded.updated_at_ms";

const INSERT_EPISODE: &str = "INSERT INTO episodes (match_id, number, outcome, distance, steps, moves, \
     created_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?)";

/// A [`Store`] on one SQLite database.
pub struct SqliteStore {
    pool: sqlx::SqlitePool,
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
        "unsupported database URL (scheme {scheme}://): this build supports sqlite:// \
         (PostgreSQL is planned behind the same Store trait)"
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
        Ok(SqliteStore { pool })
    }

    /// The connection pool (for diagnostics and tests).
    pub fn pool(&self) -> &sqlx::SqlitePool {
        &self.pool
    }
}

fn to_i64(what: &str, v: u64) -> StoreResult<i64> {
    i64::try_from(v).map_err(|_| StoreError::Database(format!("{what} = {v} is out of range")))
}

fn to_u64(what: &str, v: i64) -> StoreResult<u64> {
    u64::try_from(v).map_err(|_| StoreError::Database(format!("stored {what} = {v} is negative")))
}

fn to_u32(what: &str, v: i64) -> StoreResult<u32> {
    u32::try_from(v)
        .map_err(|_| StoreError::Database(format!("stored {what} = {v} is out of range")))
}

/// `SELECT <every policy column> FROM policies`, as a literal for `concat!`.
macro_rules! select_policies {
    () => {
        "SELECT id, name, game, role, algorithm, reference, exploitability, hash, body, \
         created_at_ms FROM policies"
    };
}

fn policy_from_row(r: &SqliteRow) -> StoreResult<PolicyRecord> {
    Ok(PolicyRecord {
        id: r.try_get("id")?,
        name: r.try_get("name")?,
        game: r.try_get("game")?,
        role: r.try_get("role")?,
        algorithm: r.try_get("algorithm")?,
        reference: r.try_get("reference")?,
        exploitability: r.try_get("exploitability")?,
        hash: r.try_get("hash")?,
        body: r.try_get("body")?,
        created_at_ms: r.try_get("created_at_ms")?,
    })
}

fn training_from_row(r: &SqliteRow) -> StoreResult<TrainingRecord> {
    Ok(TrainingRecord {
        id: r.try_get("id")?,
        status: r.try_get("status")?,
        request: r.try_get("request")?,
        done: to_u64("trainings.done", r.try_get("done")?)?,
        total: to_u64("trainings.total", r.try_get("total")?)?,
        curve: r.try_get("curve")?,
        defender_policy: r.try_get("defender_policy")?,
        invader_policy: r.try_get("invader_policy")?,
        error: r.try_get("error")?,
        created_at_ms: r.try_get("created_at_ms")?,
        updated_at_ms: r.try_get("updated_at_ms")?,
    })
}

fn match_from_row(r: &SqliteRow) -> StoreResult<MatchRecord> {
    Ok(MatchRecord {
        id: r.try_get("id")?,
        status: r.try_get("status")?,
        spec: r.try_get("spec")?,
        summary: r.try_get("summary")?,
        created_at_ms: r.try_get("created_at_ms")?,
        updated_at_ms: r.try_get("updated_at_ms")?,
    })
}

const SELECT_TOURNAMENT: &str =
    "SELECT id, status, spec, state, error, created_at_ms, updated_at_ms FROM tournaments";

fn tournament_from_row(r: &SqliteRow) -> StoreResult<TournamentRecord> {
    Ok(TournamentRecord {
        id: r.try_get("id")?,
        status: r.try_get("status")?,
        spec: r.try_get("spec")?,
        state: r.try_get("state")?,
        error: r.try_get("error")?,
        created_at_ms: r.try_get("created_at_ms")?,
        updated_at_ms: r.try_get("updated_at_ms")?,
    })
}

fn episode_from_row(r: &SqliteRow) -> StoreResult<EpisodeRecord> {
    Ok(EpisodeRecord {
        match_id: r.try_get("match_id")?,
        number: to_u32("episodes.number", r.try_get("number")?)?,
        outcome: r.try_get("outcome")?,
        distance: to_u32("episodes.distance", r.try_get("distance")?)?,
        steps: to_u32("episodes.steps", r.try_get("steps")?)?,
        moves: r.try_get("moves")?,
        created_at_ms: r.try_get("created_at_ms")?,
    })
}

impl SqliteStore {
    async fn policy_where(
        &self,
        sql: &'static str,
        key: &str,
    ) -> StoreResult<Option<PolicyRecord>> {
        sqlx::query(sql)
            .bind(key.to_owned())
            .fetch_optional(&self.pool)
            .await?
            .as_ref()
            .map(policy_from_row)
            .transpose()
    }
}

#[async_trait::async_trait]
impl Store for SqliteStore {
    async fn ping(&self) -> StoreResult<()> {
        let one: i64 = sqlx::query_scalar("SELECT 1").fetch_one(&self.pool).await?;
        debug_assert_eq!(one, 1);
        Ok(())
    }

    async fn insert_policy(&self, p: &PolicyRecord) -> StoreResult<()> {
        let result = sqlx::query(
            "INSERT INTO policies (id, name, game, role, algorithm, reference, exploitability, \
             hash, body, created_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(p.id.clone())
        .bind(p.name.clone())
        .bind(p.game.clone())
        .bind(p.role.clone())
        .bind(p.algorithm.clone())
        .bind(p.reference)
        .bind(p.exploitability)
        .bind(p.hash.clone())
        .bind(p.body.clone())
        .bind(p.created_at_ms)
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
        const SQL: &str = concat!(select_policies!(), " WHERE id = ?");
        self.policy_where(SQL, id)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("policy {id:?}")))
    }

    async fn get_policy_by_name(&self, name: &str) -> StoreResult<PolicyRecord> {
        const SQL: &str = concat!(select_policies!(), " WHERE name = ?");
        self.policy_where(SQL, name)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("policy named {name:?}")))
    }

    async fn list_policies(&self) -> StoreResult<Vec<PolicyRecord>> {
        let rows = sqlx::query(concat!(select_policies!(), " ORDER BY created_at_ms, name"))
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(policy_from_row).collect()
    }

    async fn upsert_training(&self, t: &TrainingRecord) -> StoreResult<()> {
        sqlx::query(
            "INSERT INTO trainings (id, status, request, done, total, curve, defender_policy, \
             invader_policy, error, created_at_ms, updated_at_ms) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) \
             ON CONFLICT (id) DO UPDATE SET status = excluded.status, \
             request = excluded.request, done = excluded.done, total = excluded.total, \
             curve = excluded.curve, defender_policy = excluded.defender_policy, \
             invader_policy = excluded.invader_policy, error = excluded.error, \
             created_at_ms = excluded.created_at_ms, updated_at_ms = excluded.updated_at_ms",
        )
        .bind(t.id.clone())
        .bind(t.status.clone())
        .bind(t.request.clone())
        .bind(to_i64("done", t.done)?)
        .bind(to_i64("total", t.total)?)
        .bind(t.curve.clone())
        .bind(t.defender_policy.clone())
        .bind(t.invader_policy.clone())
        .bind(t.error.clone())
        .bind(t.created_at_ms)
        .bind(t.updated_at_ms)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn get_training(&self, id: &str) -> StoreResult<TrainingRecord> {
        sqlx::query(
            "SELECT id, status, request, done, total, curve, defender_policy, invader_policy, \
             error, created_at_ms, updated_at_ms FROM trainings WHERE id = ?",
        )
        .bind(id.to_owned())
        .fetch_optional(&self.pool)
        .await?
        .as_ref()
        .map(training_from_row)
        .transpose()?
        .ok_or_else(|| StoreError::NotFound(format!("training {id:?}")))
    }

    async fn list_trainings(&self) -> StoreResult<Vec<TrainingRecord>> {
        let rows = sqlx::query(
            "SELECT id, status, request, done, total, curve, defender_policy, invader_policy, \
             error, created_at_ms, updated_at_ms FROM trainings ORDER BY created_at_ms, id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(training_from_row).collect()
    }

    async fn upsert_match(&self, m: &MatchRecord) -> StoreResult<()> {
        sqlx::query(UPSERT_MATCH)
            .bind(m.id.clone())
            .bind(m.status.clone())
            .bind(m.spec.clone())
            .bind(m.summary.clone())
            .bind(m.created_at_ms)
            .bind(m.updated_at_ms)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn get_match(&self, id: &str) -> StoreResult<MatchRecord> {
        sqlx::query(
            "SELECT id, status, spec, summary, created_at_ms, updated_at_ms \
             FROM matches WHERE id = ?",
        )
        .bind(id.to_owned())
        .fetch_optional(&self.pool)
        .await?
        .as_ref()
        .map(match_from_row)
        .transpose()?
        .ok_or_else(|| StoreError::NotFound(format!("match {id:?}")))
    }

    async fn list_matches(&self, limit: u32) -> StoreResult<Vec<MatchRecord>> {
        let rows = sqlx::query(
            "SELECT id, status, spec, summary, created_at_ms, updated_at_ms FROM matches \
             ORDER BY created_at_ms DESC, id DESC LIMIT ?",
        )
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(match_from_row).collect()
    }

    async fn close_open_matches(&self, status: &str, now_ms: i64) -> StoreResult<u64> {
        let done =
            sqlx::query("UPDATE matches SET status = ?, updated_at_ms = ? WHERE status = 'open'")
                .bind(status.to_owned())
                .bind(now_ms)
                .execute(&self.pool)
                .await?;
        Ok(done.rows_affected())
    }

    async fn interrupt_trainings(&self, now_ms: i64) -> StoreResult<u64> {
        let done = sqlx::query(
            "UPDATE trainings SET status = 'interrupted', updated_at_ms = ? \
             WHERE status IN ('queued', 'running')",
        )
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
        for m in matches {
            sqlx::query(UPSERT_MATCH)
                .bind(m.id.clone())
                .bind(m.status.clone())
                .bind(m.spec.clone())
                .bind(m.summary.clone())
                .bind(m.created_at_ms)
                .bind(m.updated_at_ms)
                .execute(&mut *tx)
                .await?;
        }
        // Many rows a statement: each statement is a round trip to the database thread.
        for chunk in episodes.chunks(256) {
            let mut insert = sqlx::QueryBuilder::<sqlx::Sqlite>::new(
                "INSERT INTO episodes (match_id, number, outcome, distance, steps, moves, created_at_ms) ",
            );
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
                .build()
                .execute(&mut *tx)
                .await
                .map_err(|err| match StoreError::from(err) {
                    StoreError::Conflict(_) => StoreError::Conflict(format!(
                        "an episode among {} (first: episode {} of match {:?})",
                        chunk.len(),
                        chunk[0].number,
                        chunk[0].match_id
                    )),
                    other => other,
                })?;
        }
        for p in pairings {
            let result = sqlx::query(
                "INSERT INTO tournament_pairings (tournament_id, number, defender, invader, \
                 match_id, result, created_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(p.tournament_id.clone())
            .bind(i64::from(p.number))
            .bind(p.defender.clone())
            .bind(p.invader.clone())
            .bind(p.match_id.clone())
            .bind(p.result.clone())
            .bind(p.created_at_ms)
            .execute(&mut *tx)
            .await;
            match result {
                Ok(_) => {}
                Err(sqlx::Error::Database(db)) if db.is_foreign_key_violation() => {
                    return Err(StoreError::NotFound(format!(
                        "tournament {:?} (pairing {})",
                        p.tournament_id, p.number
                    )));
                }
                Err(e) => {
                    return Err(match StoreError::from(e) {
                        StoreError::Conflict(_) => StoreError::Conflict(format!(
                            "pairing {} of tournament {:?}",
                            p.number, p.tournament_id
                        )),
                        other => other,
                    });
                }
            }
        }
        tx.commit().await?;
        Ok(())
    }

    async fn upsert_tournament(&self, t: &TournamentRecord) -> StoreResult<()> {
        sqlx::query(
            "INSERT INTO tournaments (id, status, spec, state, error, created_at_ms, updated_at_ms) \
             VALUES (?, ?, ?, ?, ?, ?, ?) \
             ON CONFLICT (id) DO UPDATE SET status = excluded.status, spec = excluded.spec, \
             state = excluded.state, error = excluded.error, \
             created_at_ms = excluded.created_at_ms, updated_at_ms = excluded.updated_at_ms",
        )
        .bind(t.id.clone())
        .bind(t.status.clone())
        .bind(t.spec.clone())
        .bind(t.state.clone())
        .bind(t.error.clone())
        .bind(t.created_at_ms)
        .bind(t.updated_at_ms)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn get_tournament(&self, id: &str) -> StoreResult<TournamentRecord> {
        sqlx::query(
            "SELECT id, status, spec, state, error, created_at_ms, updated_at_ms \
             FROM tournaments WHERE id = ?",
        )
        .bind(id.to_owned())
        .fetch_optional(&self.pool)
        .await?
        .as_ref()
        .map(tournament_from_row)
        .transpose()?
        .ok_or_else(|| StoreError::NotFound(format!("tournament {id:?}")))
    }

    async fn list_tournaments(&self, limit: u32) -> StoreResult<Vec<TournamentRecord>> {
        let rows = sqlx::query(
            "SELECT id, status, spec, state, error, created_at_ms, updated_at_ms \
             FROM tournaments ORDER BY created_at_ms DESC, id DESC LIMIT ?",
        )
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(tournament_from_row).collect()
    }

    async fn tournaments_with_status(
        &self,
        statuses: &[&str],
    ) -> StoreResult<Vec<TournamentRecord>> {
        if statuses.is_empty() {
            return Ok(Vec::new());
        }
        let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(format!(
            "{SELECT_TOURNAMENT} WHERE status IN ("
        ));
        let mut list = q.separated(", ");
        for s in statuses {
            list.push_bind(s.to_string());
        }
        q.push(") ORDER BY created_at_ms, id");
        let rows = q.build().fetch_all(&self.pool).await?;
        rows.iter().map(tournament_from_row).collect()
    }

    async fn list_pairings(&self, tournament_id: &str) -> StoreResult<Vec<PairingRecord>> {
        let rows = sqlx::query(
            "SELECT tournament_id, number, defender, invader, match_id, result, created_at_ms \
             FROM tournament_pairings WHERE tournament_id = ? ORDER BY number",
        )
        .bind(tournament_id.to_owned())
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(PairingRecord {
                    tournament_id: r.try_get("tournament_id")?,
                    number: to_u32("tournament_pairings.number", r.try_get("number")?)?,
                    defender: r.try_get("defender")?,
                    invader: r.try_get("invader")?,
                    match_id: r.try_get("match_id")?,
                    result: r.try_get("result")?,
                    created_at_ms: r.try_get("created_at_ms")?,
                })
            })
            .collect()
    }

    async fn insert_episode(&self, e: &EpisodeRecord) -> StoreResult<()> {
        // One statement in autocommit mode: committed (in the WAL) when it returns.
        let result = sqlx::query(INSERT_EPISODE)
            .bind(e.match_id.clone())
            .bind(i64::from(e.number))
            .bind(e.outcome.clone())
            .bind(i64::from(e.distance))
            .bind(i64::from(e.steps))
            .bind(e.moves.clone())
            .bind(e.created_at_ms)
            .execute(&self.pool)
            .await;
        match result {
            Ok(_) => Ok(()),
            Err(sqlx::Error::Database(db)) if db.is_foreign_key_violation() => Err(
                StoreError::NotFound(format!("match {:?} (episode {})", e.match_id, e.number)),
            ),
            Err(err) => Err(match StoreError::from(err) {
                StoreError::Conflict(_) => {
                    StoreError::Conflict(format!("episode {} of match {:?}", e.number, e.match_id))
                }
                other => other,
            }),
        }
    }

    async fn list_episodes(&self, match_id: &str) -> StoreResult<Vec<EpisodeRecord>> {
        let rows = sqlx::query(
            "SELECT match_id, number, outcome, distance, steps, moves, created_at_ms \
             FROM episodes WHERE match_id = ? ORDER BY number",
        )
        .bind(match_id.to_owned())
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(episode_from_row).collect()
    }

    async fn close(&self) {
        self.pool.close().await;
    }
}

//! The SQLite back end of [`Store`](super::Store): one file in WAL mode, a small pool,
//! embedded migrations, and the serving process's lock on the file. Its statements and
//! write paths are the store's own ([`super::database`]).

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::LazyLock;
use std::time::Duration;

use sqlx::migrate::Migrator;
use sqlx::sqlite::{
    Sqlite, SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteQueryResult,
    SqliteSynchronous,
};

use super::database::{Dialect, SqlStore};
use super::sql::{Claims, SQL, Statements};
use super::{Exclusive, StoreError, StoreResult};

/// A [`Store`](super::Store) on one SQLite database.
pub type SqliteStore = SqlStore<SqliteFile>;

/// The migrations under `migrations/`, embedded in the binary at build time.
static MIGRATOR: Migrator = sqlx::migrate!("./migrations");

/// Connections of a file database (SQLite serialises writers anyway; readers run beside
/// them under WAL).
const FILE_POOL_SIZE: u32 = 4;
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// What the SQLite back end holds besides its pool.
pub struct SqliteFile {
    /// The database file (`None` in memory).
    file: Option<PathBuf>,
    /// The serving process's lock on the file, once claimed.
    claim: std::sync::Mutex<Option<ServerLock>>,
}

/// The claim of each kind of work on SQLite (one writer at a time: no row lock).
static CLAIMS: LazyLock<Claims> = LazyLock::new(|| Claims::new("", |s| s.to_string()));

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
        let dialect = SqliteFile {
            file,
            claim: std::sync::Mutex::new(None),
        };
        Ok(SqlStore::new(pool, dialect))
    }
}

#[async_trait::async_trait]
impl Dialect for SqliteFile {
    type Db = Sqlite;
    const SHARED: bool = false;
    const EPISODES_A_STATEMENT: usize = 256;

    fn statements() -> &'static Statements {
        &SQL
    }

    fn claims() -> &'static Claims {
        &CLAIMS
    }

    fn rows_affected(done: &SqliteQueryResult) -> u64 {
        done.rows_affected()
    }

    async fn announce(_conn: &mut sqlx::SqliteConnection, _id: &str) -> StoreResult<()> {
        // One process a file: the store tells its own listeners after the commit.
        Ok(())
    }

    fn listen(
        &self,
        _pool: &sqlx::SqlitePool,
        _out: tokio::sync::broadcast::Sender<String>,
    ) -> Option<tokio::task::JoinHandle<()>> {
        None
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

    async fn exclusive(&self, _key: i64) -> StoreResult<Exclusive> {
        // One process a file (the claim): there is nobody else to exclude.
        Ok(Exclusive(None))
    }

    fn release(&self) {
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

//! A PostgreSQL database of its own for one test, on the server of
//! `TERRITORY_TEST_POSTGRES` (default `postgres://postgres@127.0.0.1:5432/postgres`),
//! dropped with the fixture.
//!
//! Without a server the tests that need one say so in one line and pass, unless
//! `TERRITORY_REQUIRE_POSTGRES` is set (CI), which fails them.
//!
//! One description for every suite: the process tests reach it as `support::pg`, the
//! store's suite (`src/store/tests.rs`, a module of the library) includes this file with
//! `#[path]`, so it names nothing of either crate.
#![allow(dead_code)]

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use sqlx::Connection as _;

/// The PostgreSQL server the tests use: a URL of an administrative database on it.
pub fn admin_url() -> String {
    std::env::var("TERRITORY_TEST_POSTGRES")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".into())
}

/// A database of its own on the test server, dropped (`WITH (FORCE)`) with this.
pub struct PgDb {
    /// The database's URL.
    pub url: String,
    admin: String,
    name: String,
}

impl PgDb {
    /// A new database named `PREFIX_…`; `None` (after one line saying that `suite` was
    /// skipped) when no server answers within 5 s, unless `TERRITORY_REQUIRE_POSTGRES` is
    /// set, which panics.
    pub async fn create(prefix: &str, suite: &str) -> Option<PgDb> {
        let admin = admin_url();
        let connected =
            tokio::time::timeout(Duration::from_secs(5), sqlx::PgConnection::connect(&admin)).await;
        let mut conn = match connected {
            Ok(Ok(c)) => c,
            Ok(Err(e)) => return skip(suite, &admin, &e.to_string()),
            Err(_) => return skip(suite, &admin, "no answer in 5 s"),
        };
        let name = unique_name(prefix);
        sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE \"{name}\"")))
            .execute(&mut conn)
            .await
            .unwrap_or_else(|e| panic!("CREATE DATABASE {name} on {admin}: {e}"));
        let _ = conn.close().await;
        let (base, _) = admin.rsplit_once('/').expect("a database in the URL");
        Some(PgDb {
            url: format!("{base}/{name}"),
            admin,
            name,
        })
    }

    /// A connection to the database.
    pub async fn connect(&self) -> sqlx::PgConnection {
        sqlx::PgConnection::connect(&self.url)
            .await
            .unwrap_or_else(|e| panic!("connect to {}: {e}", self.url))
    }
}

/// `PREFIX_PID_NANOS_N`: apart across the processes and the tests of one run.
fn unique_name(prefix: &str) -> String {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("the clock is past 1970")
        .subsec_nanos();
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    format!("{prefix}_{}_{nanos:08x}_{n}", std::process::id())
}

fn skip(suite: &str, admin: &str, why: &str) -> Option<PgDb> {
    if std::env::var_os("TERRITORY_REQUIRE_POSTGRES").is_some() {
        panic!("PostgreSQL is required (TERRITORY_REQUIRE_POSTGRES) but {admin} failed: {why}");
    }
    // Once per test binary, straight to the terminal: the harness captures the
    // `eprintln!` of a test that passes, and this line is for whoever runs `cargo test`.
    static SAID: std::sync::Once = std::sync::Once::new();
    SAID.call_once(|| {
        use std::io::Write as _;
        let _ = writeln!(
            std::io::stderr(),
            "{suite} skipped: no PostgreSQL at {admin} ({why}); set TERRITORY_TEST_POSTGRES to one"
        );
    });
    None
}

impl Drop for PgDb {
    fn drop(&mut self) {
        let (admin, name) = (self.admin.clone(), self.name.clone());
        // Its own thread and runtime: the test's runtime may be ending.
        let _ = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("a runtime");
            rt.block_on(async {
                if let Ok(mut conn) = sqlx::PgConnection::connect(&admin).await {
                    let _ = sqlx::query(sqlx::AssertSqlSafe(format!(
                        "DROP DATABASE IF EXISTS \"{name}\" WITH (FORCE)"
                    )))
                    .execute(&mut conn)
                    .await;
                    let _ = conn.close().await;
                }
            });
        })
        .join();
    }
}

//! The store against real SQLite files in temporary folders.

use std::path::Path;
use std::sync::Arc;

use tempfile::TempDir;

use super::*;

fn url(dir: &TempDir) -> String {
    format!("sqlite://{}", dir.path().join("territory.db").display())
}

/// The PostgreSQL test-database helper the process tests share.
#[path = "../../tests/support/pg.rs"]
mod pg;

/// A fresh, empty database of one back end, removed with the fixture: a SQLite file in a
/// temporary folder, or a PostgreSQL database of its own (`pg::PgDb`).
struct Db {
    url: String,
    _dir: Option<TempDir>,
    _pg: Option<pg::PgDb>,
}

impl Db {
    fn sqlite() -> Db {
        let dir = TempDir::new().unwrap();
        Db {
            url: url(&dir),
            _dir: Some(dir),
            _pg: None,
        }
    }

    /// A new database on the test server; `None` (after one line saying so) when no
    /// server answers, unless `TERRITORY_REQUIRE_POSTGRES` is set (CI), which fails.
    async fn postgres() -> Option<Db> {
        let db = pg::PgDb::create("territory_test", "store conformance on PostgreSQL").await?;
        Some(Db {
            url: db.url.clone(),
            _dir: None,
            _pg: Some(db),
        })
    }

    async fn open(&self) -> Arc<dyn Store> {
        open(&self.url).await.unwrap()
    }
}

/// Each conformance test, once a back end: `sqlite::NAME` and `postgres::NAME`.
macro_rules! conformance {
    ($($name:ident),* $(,)?) => {
        mod sqlite {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let db = super::Db::sqlite();
                    super::$name(&db).await;
                }
            )*
        }
        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let Some(db) = super::Db::postgres().await else { return };
                    super::$name(&db).await;
                }
            )*
        }
    };
}

conformance!(
    ping_answers,
    policies_round_trip_and_list_in_order,
    renaming_a_policy_keeps_its_id_and_frees_its_name,
    policy_conflicts_on_duplicate_id_or_name,
    missing_records_are_not_found,
    trainings_upsert_round_trip_and_list_in_order,
    matches_upsert_round_trip_and_list_newest_first,
    episodes_round_trip_by_number_and_conflict_on_duplicates,
    close_open_matches_and_interrupt_trainings,
    concurrent_episode_inserts_all_land,
    everything_survives_close_and_reopen,
    tournaments_and_their_pairings_round_trip,
    tokens_are_kept_by_hash_once,
    a_second_server_on_a_sqlite_file_is_refused_and_shares_a_postgres_database,
    leases_are_taken_renewed_released_and_expire,
    work_is_claimed_by_one_claimer_and_again_after_its_lease_expires,
    concurrent_claimers_never_take_one_item_twice,
    open_matches_of_dead_replicas_are_interrupted_and_no_others,
    leased_upserts_write_only_for_the_holder,
    tournament_writes_are_announced_to_every_server,
    exclusive_sections_run_one_at_a_time,
    queued_pairings_are_claimed_once_and_stored_once_by_their_holder,
    concurrent_pairing_workers_store_every_queued_pairing_once,
    queued_pairings_are_announced_and_withdrawn_with_their_tournament,
);

fn policy(id: &str, name: &str, created_at_ms: i64) -> PolicyRecord {
    PolicyRecord {
        id: id.into(),
        name: name.into(),
        game: "paper".into(),
        role: "defender".into(),
        algorithm: "minimax-q".into(),
        reference: false,
        exploitability: Some(0.125),
        hash: format!("sha256:{id}"),
        body: format!(
            r#"{{"format":"territory-policy/v1","id":"{id}","note":"é ✓ \"quoted\"","table":[[0.5,0.5]]}}"#
        ),
        created_at_ms,
    }
}

fn training(id: &str, status: &str, created_at_ms: i64) -> TrainingRecord {
    TrainingRecord {
        id: id.into(),
        status: status.into(),
        request: r#"{"game":"paper","algorithm":"phc","steps":1000}"#.into(),
        done: 0,
        total: 1000,
        curve: None,
        defender_policy: None,
        invader_policy: None,
        error: None,
        created_at_ms,
        updated_at_ms: created_at_ms,
    }
}

fn a_match(id: &str, status: &str, created_at_ms: i64) -> MatchRecord {
    MatchRecord {
        id: id.into(),
        status: status.into(),
        spec: format!(r#"{{"game":"paper","seed":{created_at_ms}}}"#),
        summary: r#"{"episodes":0}"#.into(),
        created_at_ms,
        updated_at_ms: created_at_ms,
        owner: Some("r_test".into()),
    }
}

fn episode(match_id: &str, number: u32) -> EpisodeRecord {
    EpisodeRecord {
        match_id: match_id.into(),
        number,
        outcome: if number.is_multiple_of(2) {
            "capture"
        } else {
            "invasion"
        }
        .into(),
        distance: number % 7,
        steps: number.saturating_add(3),
        moves: format!(r#"[["N","S"],["E","W"],[{number},0]]"#),
        created_at_ms: 1_000 + i64::from(number),
    }
}

async fn ping_answers(db: &Db) {
    let store = db.open().await;
    store.ping().await.unwrap();
    store.close().await;
}

async fn policies_round_trip_and_list_in_order(db: &Db) {
    let store = db.open().await;
    let mut reference = policy("p-ref", "reference-defender", 10);
    reference.reference = true;
    reference.exploitability = None;
    reference.role = "invader".into();
    let b = policy("p-b", "bravo", 20);
    let a = policy("p-a", "alpha", 20); // same instant as bravo: ordered by name
    let early = policy("p-z", "zulu", 5);
    for p in [&reference, &b, &a, &early] {
        store.insert_policy(p).await.unwrap();
    }

    assert_eq!(store.get_policy("p-ref").await.unwrap(), reference);
    assert_eq!(store.get_policy_by_name("bravo").await.unwrap(), b);
    let listed = store.list_policies().await.unwrap();
    assert_eq!(listed, vec![early, reference, a, b]);
    assert_eq!(store.count_policies().await.unwrap(), 4);
    store.close().await;
}

async fn renaming_a_policy_keeps_its_id_and_frees_its_name(db: &Db) {
    let store = db.open().await;
    store.insert_policy(&policy("p1", "one", 1)).await.unwrap();
    store.insert_policy(&policy("p2", "two", 2)).await.unwrap();
    store.rename_policy("p1", "one@v1").await.unwrap();
    assert_eq!(store.get_policy("p1").await.unwrap().name, "one@v1");
    assert!(matches!(
        store.get_policy_by_name("one").await,
        Err(StoreError::NotFound(_))
    ));
    // The old name is free again; a taken one is a conflict; an unknown id is not found.
    store.insert_policy(&policy("p3", "one", 3)).await.unwrap();
    assert!(matches!(
        store.rename_policy("p2", "one").await,
        Err(StoreError::Conflict(_))
    ));
    assert!(matches!(
        store.rename_policy("nope", "x").await,
        Err(StoreError::NotFound(_))
    ));
    store.close().await;
}

async fn policy_conflicts_on_duplicate_id_or_name(db: &Db) {
    let store = db.open().await;
    store.insert_policy(&policy("p1", "one", 1)).await.unwrap();

    let same_name = store.insert_policy(&policy("p2", "one", 2)).await;
    match same_name {
        Err(StoreError::Conflict(msg)) => assert!(msg.contains("one"), "{msg}"),
        other => panic!("expected Conflict, got {other:?}"),
    }
    let same_id = store.insert_policy(&policy("p1", "uno", 3)).await;
    match same_id {
        Err(StoreError::Conflict(msg)) => assert!(msg.contains("p1"), "{msg}"),
        other => panic!("expected Conflict, got {other:?}"),
    }
    // Nothing of the refused inserts landed.
    assert_eq!(store.list_policies().await.unwrap().len(), 1);
    store.close().await;
}

async fn missing_records_are_not_found(db: &Db) {
    let store = db.open().await;
    assert!(matches!(
        store.get_policy("nope").await,
        Err(StoreError::NotFound(_))
    ));
    assert!(matches!(
        store.get_policy_by_name("nope").await,
        Err(StoreError::NotFound(_))
    ));
    assert!(matches!(
        store.get_training("nope").await,
        Err(StoreError::NotFound(_))
    ));
    assert!(matches!(
        store.get_match("nope").await,
        Err(StoreError::NotFound(_))
    ));
    assert_eq!(store.list_episodes("nope").await.unwrap(), vec![]);
    let err = store.get_match("m-404").await.unwrap_err();
    assert_eq!(err.to_string(), r#"not found: match "m-404""#);
    store.close().await;
}

async fn trainings_upsert_round_trip_and_list_in_order(db: &Db) {
    let store = db.open().await;
    let mut t = training("t2", "queued", 200);
    store.upsert_training(&t).await.unwrap();
    assert_eq!(store.get_training("t2").await.unwrap(), t);

    // An upsert replaces every field.
    t.status = "finished".into();
    t.done = i64::MAX as u64;
    t.total = i64::MAX as u64;
    t.curve = Some(r#"[[0,1.0],[1000,0.01]]"#.into());
    t.defender_policy = Some("p-d".into());
    t.invader_policy = Some("p-i".into());
    t.error = Some("none really".into());
    t.updated_at_ms = 900;
    store.upsert_training(&t).await.unwrap();
    assert_eq!(store.get_training("t2").await.unwrap(), t);

    let t1 = training("t1", "running", 100);
    let t3 = training("t3", "failed", 200); // same instant as t2: ordered by id
    store.upsert_training(&t3).await.unwrap();
    store.upsert_training(&t1).await.unwrap();
    assert_eq!(
        store.list_trainings().await.unwrap(),
        vec![t1, t.clone(), t3]
    );

    // A counter SQLite cannot hold is refused, not wrapped.
    let mut huge = training("t4", "queued", 1);
    huge.total = u64::MAX;
    assert!(matches!(
        store.upsert_training(&huge).await,
        Err(StoreError::Database(_))
    ));
    assert!(matches!(
        store.get_training("t4").await,
        Err(StoreError::NotFound(_))
    ));
    store.close().await;
}

async fn matches_upsert_round_trip_and_list_newest_first(db: &Db) {
    let store = db.open().await;
    let mut m = a_match("m1", "open", 10);
    store.upsert_match(&m).await.unwrap();
    assert_eq!(store.get_match("m1").await.unwrap(), m);
    m.status = "finished".into();
    m.summary = r#"{"episodes":3,"score":[2,1]}"#.into();
    m.updated_at_ms = 99;
    store.upsert_match(&m).await.unwrap();
    assert_eq!(store.get_match("m1").await.unwrap(), m);
    // A stale `open` record written late never reopens the final one.
    store
        .upsert_match(&a_match("m1", "open", 100))
        .await
        .unwrap();
    assert_eq!(store.get_match("m1").await.unwrap(), m);

    let m3 = a_match("m3", "open", 30);
    let m2 = a_match("m2", "open", 20);
    let m2b = a_match("m2b", "open", 20);
    for x in [&m3, &m2, &m2b] {
        store.upsert_match(x).await.unwrap();
    }
    assert_eq!(
        store.list_matches(10).await.unwrap(),
        vec![m3.clone(), m2b.clone(), m2.clone(), m.clone()]
    );
    assert_eq!(store.list_matches(2).await.unwrap(), vec![m3, m2b]);
    assert_eq!(store.list_matches(0).await.unwrap(), vec![]);
    store.close().await;
}

async fn episodes_round_trip_by_number_and_conflict_on_duplicates(db: &Db) {
    let store = db.open().await;
    store.upsert_match(&a_match("m1", "open", 1)).await.unwrap();
    store.upsert_match(&a_match("m2", "open", 2)).await.unwrap();
    for n in [2, 0, 10, 1] {
        store.insert_episode(&episode("m1", n)).await.unwrap();
    }
    store.insert_episode(&episode("m2", 0)).await.unwrap();

    let got = store.list_episodes("m1").await.unwrap();
    let want: Vec<_> = [0, 1, 2, 10]
        .into_iter()
        .map(|n| episode("m1", n))
        .collect();
    assert_eq!(got, want);
    assert_eq!(
        store.list_episodes("m2").await.unwrap(),
        vec![episode("m2", 0)]
    );

    let mut dup = episode("m1", 2);
    dup.outcome = "truncated".into();
    match store.insert_episode(&dup).await {
        Err(StoreError::Conflict(msg)) => assert!(msg.contains("episode 2"), "{msg}"),
        other => panic!("expected Conflict, got {other:?}"),
    }
    assert_eq!(
        store.list_episodes("m1").await.unwrap()[2],
        episode("m1", 2)
    );

    // Episodes belong to a stored match.
    match store.insert_episode(&episode("ghost", 0)).await {
        Err(StoreError::NotFound(msg)) => assert!(msg.contains("ghost"), "{msg}"),
        other => panic!("expected NotFound, got {other:?}"),
    }

    // Extreme values survive.
    let mut big = episode("m2", u32::MAX);
    big.distance = u32::MAX;
    big.steps = u32::MAX;
    store.insert_episode(&big).await.unwrap();
    assert_eq!(store.list_episodes("m2").await.unwrap().last(), Some(&big));
    store.close().await;
}

async fn close_open_matches_and_interrupt_trainings(db: &Db) {
    let store = db.open().await;
    for (id, status) in [
        ("a", "open"),
        ("b", "finished"),
        ("c", "open"),
        ("d", "abandoned"),
    ] {
        store.upsert_match(&a_match(id, status, 1)).await.unwrap();
    }
    for (id, status) in [
        ("q", "queued"),
        ("r", "running"),
        ("f", "finished"),
        ("x", "failed"),
        ("i", "interrupted"),
    ] {
        store
            .upsert_training(&training(id, status, 1))
            .await
            .unwrap();
    }

    assert_eq!(
        store.close_open_matches("interrupted", 777).await.unwrap(),
        2
    );
    assert_eq!(
        store.close_open_matches("interrupted", 778).await.unwrap(),
        0
    );
    for (id, status, updated) in [
        ("a", "interrupted", 777),
        ("b", "finished", 1),
        ("c", "interrupted", 777),
        ("d", "abandoned", 1),
    ] {
        let m = store.get_match(id).await.unwrap();
        assert_eq!(
            (m.status.as_str(), m.updated_at_ms),
            (status, updated),
            "match {id}"
        );
    }

    assert_eq!(store.interrupt_trainings(888).await.unwrap(), 2);
    assert_eq!(store.interrupt_trainings(889).await.unwrap(), 0);
    for (id, status, updated) in [
        ("q", "interrupted", 888),
        ("r", "interrupted", 888),
        ("f", "finished", 1),
        ("x", "failed", 1),
        ("i", "interrupted", 1),
    ] {
        let t = store.get_training(id).await.unwrap();
        assert_eq!(
            (t.status.as_str(), t.updated_at_ms),
            (status, updated),
            "training {id}"
        );
    }
    store.close().await;
}

async fn everything_survives_close_and_reopen(db: &Db) {
    let p = policy("p1", "one", 1);
    let t = training("t1", "running", 2);
    let m = a_match("m1", "open", 3);
    let e = episode("m1", 0);
    {
        let store = db.open().await;
        store.insert_policy(&p).await.unwrap();
        store.upsert_training(&t).await.unwrap();
        store.upsert_match(&m).await.unwrap();
        store.insert_episode(&e).await.unwrap();
        store.close().await;
    }
    // Twice: migrations that already ran are recognised, not rerun (a rerun would fail on
    // its CREATE TABLE).
    for _ in 0..2 {
        let store = db.open().await;
        assert_eq!(store.get_policy("p1").await.unwrap(), p);
        assert_eq!(store.get_training("t1").await.unwrap(), t);
        assert_eq!(store.get_match("m1").await.unwrap(), m);
        assert_eq!(store.list_episodes("m1").await.unwrap(), vec![e.clone()]);
        // Constraints still hold after a reopen.
        assert!(matches!(
            store.insert_episode(&e).await,
            Err(StoreError::Conflict(_))
        ));
        store.close().await;
    }
}

#[tokio::test]
async fn every_sqlite_migration_is_applied_once() {
    let dir = TempDir::new().unwrap();
    for _ in 0..2 {
        let store = SqliteStore::open(&url(&dir)).await.unwrap();
        let applied: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations")
            .fetch_one(store.pool())
            .await
            .unwrap();
        let embedded = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/migrations"))
            .unwrap()
            .count() as i64;
        assert_eq!(applied, embedded, "every migration applied once");
        store.close().await;
    }
}

#[tokio::test]
async fn file_database_uses_wal_normal_sync_and_foreign_keys() {
    let dir = TempDir::new().unwrap();
    let store = SqliteStore::open(&url(&dir)).await.unwrap();
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(store.pool())
        .await
        .unwrap();
    assert_eq!(mode.to_lowercase(), "wal");
    let sync: i64 = sqlx::query_scalar("PRAGMA synchronous")
        .fetch_one(store.pool())
        .await
        .unwrap();
    assert_eq!(sync, 1, "synchronous = NORMAL");
    let fk: i64 = sqlx::query_scalar("PRAGMA foreign_keys")
        .fetch_one(store.pool())
        .await
        .unwrap();
    assert_eq!(fk, 1);
    store.close().await;
}

#[tokio::test]
async fn unsupported_urls_are_refused_clearly() {
    for bad in [
        "mysql://root:s3cret@localhost/territory",
        "mariadb://localhost/territory",
    ] {
        let err = match open(bad).await {
            Err(e) => e,
            Ok(_) => panic!("{bad} was accepted"),
        };
        let StoreError::Database(msg) = &err else {
            panic!("{bad}: expected Database, got {err:?}");
        };
        assert!(msg.starts_with("unsupported database URL"), "{msg}");
        assert!(
            msg.contains("sqlite://PATH") && msg.contains("postgres://"),
            "{msg}"
        );
        assert!(
            !msg.contains("s3cret"),
            "the message leaks the password: {msg}"
        );
    }
    // A PostgreSQL server that is not there: one line naming it, without the password.
    let err = match open("postgres://territory:s3cret@127.0.0.1:1/territory").await {
        Err(e) => e,
        Ok(_) => panic!("a closed port was accepted"),
    };
    let msg = err.to_string();
    assert!(
        msg.contains("cannot connect to postgres://territory@127.0.0.1:1/territory"),
        "{msg}"
    );
    assert!(
        !msg.contains("s3cret"),
        "the message leaks the password: {msg}"
    );
    assert!(matches!(open("").await, Err(StoreError::Database(_))));
    assert!(matches!(
        open("sqlite://").await,
        Err(StoreError::Database(_))
    ));
}

#[tokio::test]
async fn bare_paths_and_missing_folders_are_accepted() {
    let dir = TempDir::new().unwrap();
    let nested = dir.path().join("a").join("b").join("bare.db");
    let store = open(nested.to_str().unwrap()).await.unwrap();
    store.insert_policy(&policy("p1", "one", 1)).await.unwrap();
    store.close().await;
    assert!(Path::new(&nested).is_file());

    let with_scheme = format!("sqlite://{}", nested.display());
    let store = open(&with_scheme).await.unwrap();
    assert_eq!(store.list_policies().await.unwrap().len(), 1);
    store.close().await;

    let fresh_folder = format!("sqlite://{}", dir.path().join("c").join("x.db").display());
    let store = open(&fresh_folder).await.unwrap();
    store.ping().await.unwrap();
    store.close().await;
}

#[tokio::test]
async fn in_memory_databases_keep_their_data_and_stay_apart() {
    let one = open("sqlite://:memory:").await.unwrap();
    let two = open("sqlite://:memory:").await.unwrap();
    one.upsert_match(&a_match("m1", "open", 1)).await.unwrap();
    for n in 0..5 {
        one.insert_episode(&episode("m1", n)).await.unwrap();
    }
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    assert_eq!(one.list_episodes("m1").await.unwrap().len(), 5);
    assert!(matches!(
        two.get_match("m1").await,
        Err(StoreError::NotFound(_))
    ));
    one.close().await;
    two.close().await;
}

async fn concurrent_episode_inserts_all_land(db: &Db) {
    let store = db.open().await;
    store.upsert_match(&a_match("m1", "open", 1)).await.unwrap();
    store.upsert_match(&a_match("m2", "open", 2)).await.unwrap();
    const TASKS: u32 = 8;
    const PER_TASK: u32 = 25;
    let mut handles = Vec::new();
    for task in 0..TASKS {
        let store = Arc::clone(&store);
        handles.push(tokio::spawn(async move {
            for i in 0..PER_TASK {
                let number = task * PER_TASK + i; // 0..200, disjoint per task
                let match_id = if number.is_multiple_of(2) { "m1" } else { "m2" };
                store
                    .insert_episode(&episode(match_id, number))
                    .await
                    .unwrap();
                // Readers run beside the writers.
                if i % 5 == 0 {
                    store.list_episodes(match_id).await.unwrap();
                }
            }
        }));
    }
    for h in handles {
        h.await.unwrap();
    }
    let m1 = store.list_episodes("m1").await.unwrap();
    let m2 = store.list_episodes("m2").await.unwrap();
    assert_eq!(m1.len() + m2.len(), (TASKS * PER_TASK) as usize);
    let mut numbers: Vec<u32> = m1.iter().chain(&m2).map(|e| e.number).collect();
    numbers.sort_unstable();
    assert_eq!(numbers, (0..TASKS * PER_TASK).collect::<Vec<_>>());
    assert!(m1.windows(2).all(|w| w[0].number < w[1].number));
    for e in m1.iter().chain(&m2) {
        assert_eq!(*e, episode(&e.match_id, e.number));
    }
    store.close().await;
}

fn tournament(id: &str, status: &str, created_at_ms: i64) -> TournamentRecord {
    TournamentRecord {
        id: id.into(),
        status: status.into(),
        spec: r#"{"game":"paper","episodes":10}"#.into(),
        state: None,
        error: None,
        created_at_ms,
        updated_at_ms: created_at_ms,
    }
}

fn pairing(tournament_id: &str, number: u32, match_id: Option<&str>) -> PairingRecord {
    PairingRecord {
        tournament_id: tournament_id.into(),
        number,
        defender: "a".into(),
        invader: "b".into(),
        match_id: match_id.map(Into::into),
        result: format!(r#"{{"episodes":{number}}}"#),
        created_at_ms: 5,
    }
}

async fn tournaments_and_their_pairings_round_trip(db: &Db) {
    let store = db.open().await;
    let mut t = tournament("t1", "pending", 10);
    store.upsert_tournament(&t).await.unwrap();
    store
        .upsert_tournament(&tournament("t0", "finished", 5))
        .await
        .unwrap();
    t.status = "running".into();
    t.state = Some(r#"{"nash_distance":2.0}"#.into());
    t.updated_at_ms = 20;
    store.upsert_tournament(&t).await.unwrap();
    assert_eq!(store.get_tournament("t1").await.unwrap(), t);
    let listed: Vec<String> = store
        .list_tournaments(10)
        .await
        .unwrap()
        .into_iter()
        .map(|r| r.id)
        .collect();
    assert_eq!(listed, ["t1", "t0"]);
    let live = store
        .tournaments_with_status(&["pending", "running"])
        .await
        .unwrap();
    assert_eq!(live, vec![t.clone()]);
    assert!(matches!(
        store.get_tournament("nope").await,
        Err(StoreError::NotFound(_))
    ));

    // A pairing, its match and its episodes land together.
    let m = a_match("m1", "finished", 11);
    let eps = [episode("m1", 1), episode("m1", 2)];
    store
        .commit_pairings(
            &[pairing("t1", 0, Some("m1"))],
            std::slice::from_ref(&m),
            &eps,
        )
        .await
        .unwrap();
    store
        .commit_pairings(&[pairing("t1", 1, None)], &[], &[])
        .await
        .unwrap();
    // Storing a pairing twice is refused and takes its match and episodes with it.
    let again = store
        .commit_pairings(
            &[pairing("t1", 1, Some("m2"))],
            &[a_match("m2", "finished", 12)],
            &[episode("m2", 1)],
        )
        .await;
    assert!(matches!(again, Err(StoreError::Conflict(_))), "{again:?}");
    assert!(matches!(
        store.get_match("m2").await,
        Err(StoreError::NotFound(_))
    ));
    assert!(store.list_episodes("m2").await.unwrap().is_empty());
    // A pairing of no tournament is refused.
    let orphan = store
        .commit_pairings(&[pairing("t9", 0, None)], &[], &[])
        .await;
    assert!(matches!(orphan, Err(StoreError::NotFound(_))), "{orphan:?}");
    store.close().await;

    // And all of it survives reopening the database.
    let store = db.open().await;
    let stored = store.list_pairings("t1").await.unwrap();
    assert_eq!(
        stored,
        vec![pairing("t1", 0, Some("m1")), pairing("t1", 1, None)]
    );
    assert_eq!(store.list_episodes("m1").await.unwrap().len(), 2);
    assert_eq!(store.get_tournament("t1").await.unwrap(), t);
    store.close().await;
}

async fn tokens_are_kept_by_hash_once(db: &Db) {
    let store = db.open().await;
    let t = |hash: &str, owner: &str| TokenRecord {
        hash: hash.into(),
        owner: owner.into(),
        created_at_ms: 1,
    };
    assert!(!store.token_known("aa").await.unwrap());
    store
        .insert_tokens(&[t("aa", "m1"), t("bb", "m2")])
        .await
        .unwrap();
    // Again, and with another owner: kept once, no error.
    store.insert_tokens(&[t("aa", "m9")]).await.unwrap();
    assert!(store.token_known("aa").await.unwrap());
    assert!(store.token_known("bb").await.unwrap());
    assert!(!store.token_known("cc").await.unwrap());
    store.close().await;
}

async fn a_second_server_on_a_sqlite_file_is_refused_and_shares_a_postgres_database(db: &Db) {
    let one = db.open().await;
    let two = db.open().await;
    one.claim().await.unwrap();
    // Claiming again in the same store is a no-op.
    one.claim().await.unwrap();
    if one.shared() {
        // PostgreSQL: every server is a replica of one deployment.
        two.claim().await.unwrap();
        one.close().await;
        two.close().await;
        return;
    }
    match two.claim().await {
        Err(StoreError::Busy(msg)) => assert!(msg.contains("stop"), "{msg}"),
        other => panic!("a second claim was not refused: {other:?}"),
    }
    // Once the first lets go, the database is free.
    one.close().await;
    two.claim().await.unwrap();
    two.close().await;
}

fn replica(id: &str) -> ReplicaRecord {
    ReplicaRecord {
        id: id.into(),
        http: Some(format!("http://127.0.0.1:1/{id}")),
        grpc: Some("127.0.0.1:2".into()),
        started_at_ms: 5,
    }
}

async fn leases_are_taken_renewed_released_and_expire(db: &Db) {
    let store = db.open().await;
    let t = LeaseKind::Training;
    assert!(store.take_lease(t, "t1", "a", 1000, 2000).await.unwrap());
    // Held: another cannot take it; its holder takes it again (and extends it).
    assert!(!store.take_lease(t, "t1", "b", 1500, 2500).await.unwrap());
    assert!(store.take_lease(t, "t1", "a", 1500, 3000).await.unwrap());
    let held = store.lease(t, "t1").await.unwrap().unwrap();
    assert_eq!((held.owner.as_str(), held.until_ms), ("a", 3000));
    // The same id under another kind is another lease.
    assert!(
        store
            .take_lease(LeaseKind::Tournament, "t1", "b", 1500, 2500)
            .await
            .unwrap()
    );
    // Expired: anyone takes it; its old holder no longer renews it.
    assert!(store.take_lease(t, "t1", "b", 3001, 6000).await.unwrap());
    let a_holds = store.renew_leases("a", 9000).await.unwrap();
    assert!(a_holds.is_empty(), "{a_holds:?}");
    let b_holds = store.renew_leases("b", 9000).await.unwrap();
    assert_eq!(
        b_holds,
        vec![
            ("tournament".to_string(), "t1".to_string()),
            ("training".to_string(), "t1".to_string())
        ]
    );
    assert_eq!(store.lease(t, "t1").await.unwrap().unwrap().until_ms, 9000);
    // Only the holder releases.
    store.release_lease(t, "t1", "a").await.unwrap();
    assert!(store.lease(t, "t1").await.unwrap().is_some());
    store.release_lease(t, "t1", "b").await.unwrap();
    assert!(store.lease(t, "t1").await.unwrap().is_none());
    // A replica's record and liveness lease.
    store.register_replica(&replica("r1"), 4000).await.unwrap();
    assert_eq!(store.get_replica("r1").await.unwrap(), replica("r1"));
    let live = store
        .lease(LeaseKind::Replica, "r1")
        .await
        .unwrap()
        .unwrap();
    assert_eq!((live.owner.as_str(), live.until_ms), ("r1", 4000));
    assert!(matches!(
        store.get_replica("r9").await,
        Err(StoreError::NotFound(_))
    ));
    // A start alone on the database drops them all.
    store.clear_leases().await.unwrap();
    assert!(
        store
            .lease(LeaseKind::Replica, "r1")
            .await
            .unwrap()
            .is_none()
    );
    store.close().await;
}

async fn work_is_claimed_by_one_claimer_and_again_after_its_lease_expires(db: &Db) {
    let store = db.open().await;
    for (id, status, at) in [
        ("t3", "finished", 1),
        ("t1", "queued", 2),
        ("t2", "running", 3),
        ("t4", "interrupted", 4),
    ] {
        store
            .upsert_training(&training(id, status, at))
            .await
            .unwrap();
    }
    let w = Work::Training;
    // Oldest first, each once, never a final one.
    assert_eq!(
        store.claim_work(w, "a", 100, 200).await.unwrap().as_deref(),
        Some("t1")
    );
    assert_eq!(
        store.claim_work(w, "b", 100, 200).await.unwrap().as_deref(),
        Some("t2")
    );
    assert_eq!(store.claim_work(w, "b", 150, 250).await.unwrap(), None);
    // a keeps t1 alive; b's t2 expires and goes to a.
    store.renew_leases("a", 500).await.unwrap();
    assert_eq!(
        store.claim_work(w, "a", 300, 600).await.unwrap().as_deref(),
        Some("t2")
    );
    assert_eq!(
        store
            .lease(LeaseKind::Training, "t2")
            .await
            .unwrap()
            .unwrap()
            .owner,
        "a"
    );
    assert_eq!(store.claim_work(w, "c", 400, 700).await.unwrap(), None);
    // Tournaments: pending and running ones.
    for (id, status, at) in [
        ("u1", "finished", 1),
        ("u2", "pending", 2),
        ("u3", "running", 3),
    ] {
        store
            .upsert_tournament(&tournament(id, status, at))
            .await
            .unwrap();
    }
    let w = Work::Tournament;
    assert_eq!(
        store.claim_work(w, "a", 100, 200).await.unwrap().as_deref(),
        Some("u2")
    );
    assert_eq!(
        store.claim_work(w, "a", 100, 200).await.unwrap().as_deref(),
        Some("u3")
    );
    assert_eq!(store.claim_work(w, "a", 100, 200).await.unwrap(), None);
    // A tournament whose lease was taken before its record was written is not claimable.
    assert!(
        store
            .take_lease(LeaseKind::Tournament, "u4", "b", 100, 1000)
            .await
            .unwrap()
    );
    store
        .upsert_tournament(&tournament("u4", "pending", 4))
        .await
        .unwrap();
    assert_eq!(
        store.claim_work(w, "c", 300, 400).await.unwrap().as_deref(),
        Some("u2")
    );
    assert_eq!(
        store.claim_work(w, "c", 300, 400).await.unwrap().as_deref(),
        Some("u3")
    );
    assert_eq!(store.claim_work(w, "c", 300, 400).await.unwrap(), None);
    store.close().await;
}

async fn concurrent_claimers_never_take_one_item_twice(db: &Db) {
    let store = db.open().await;
    for k in 0..12 {
        store
            .upsert_training(&training(&format!("t{k:02}"), "queued", k))
            .await
            .unwrap();
    }
    let mut tasks = tokio::task::JoinSet::new();
    for c in 0..6 {
        let store = store.clone();
        tasks.spawn(async move {
            let me = format!("c{c}");
            let mut got = Vec::new();
            while let Some(id) = store
                .claim_work(Work::Training, &me, 100, 10_000)
                .await
                .unwrap()
            {
                got.push(id);
            }
            got
        });
    }
    let mut all = Vec::new();
    while let Some(got) = tasks.join_next().await {
        all.extend(got.unwrap());
    }
    all.sort();
    let want: Vec<String> = (0..12).map(|k| format!("t{k:02}")).collect();
    assert_eq!(all, want, "each item claimed exactly once");
    store.close().await;
}

async fn open_matches_of_dead_replicas_are_interrupted_and_no_others(db: &Db) {
    let store = db.open().await;
    store
        .register_replica(&replica("dead"), 1000)
        .await
        .unwrap();
    store
        .register_replica(&replica("alive"), 5000)
        .await
        .unwrap();
    let owned = |id: &str, status: &str, owner: Option<&str>| MatchRecord {
        owner: owner.map(str::to_string),
        ..a_match(id, status, 1)
    };
    for m in [
        owned("m1", "open", Some("dead")),
        owned("m2", "open", Some("alive")),
        owned("m3", "open", Some("me")),
        owned("m4", "finished", Some("dead")),
        owned("m5", "open", Some("never-registered")),
        owned("m6", "open", None),
    ] {
        store.upsert_match(&m).await.unwrap();
    }
    let n = store
        .interrupt_orphaned_matches("me", "interrupted", 2000)
        .await
        .unwrap();
    assert_eq!(n, 2);
    let status = |id: &'static str| {
        let store = store.clone();
        async move { store.get_match(id).await.unwrap() }
    };
    let m1 = status("m1").await;
    assert_eq!(
        (m1.status.as_str(), m1.updated_at_ms),
        ("interrupted", 2000)
    );
    assert_eq!(status("m2").await.status, "open");
    assert_eq!(status("m3").await.status, "open");
    assert_eq!(status("m4").await.status, "finished");
    assert_eq!(status("m5").await.status, "interrupted");
    // A match of no owner is a single server's, settled at its start.
    assert_eq!(status("m6").await.status, "open");
    store.close().await;
}

async fn leased_upserts_write_only_for_the_holder(db: &Db) {
    let store = db.open().await;
    store
        .upsert_training(&training("t1", "queued", 1))
        .await
        .unwrap();
    store
        .take_lease(LeaseKind::Training, "t1", "a", 0, 1000)
        .await
        .unwrap();
    let running = TrainingRecord {
        status: "running".into(),
        done: 7,
        ..training("t1", "queued", 1)
    };
    assert!(!store.upsert_training_leased(&running, "b").await.unwrap());
    assert_eq!(store.get_training("t1").await.unwrap().status, "queued");
    assert!(store.upsert_training_leased(&running, "a").await.unwrap());
    assert_eq!(store.get_training("t1").await.unwrap(), running);
    store
        .upsert_tournament(&tournament("u1", "pending", 1))
        .await
        .unwrap();
    store
        .take_lease(LeaseKind::Tournament, "u1", "a", 0, 1000)
        .await
        .unwrap();
    let done = TournamentRecord {
        status: "finished".into(),
        ..tournament("u1", "pending", 1)
    };
    assert!(!store.upsert_tournament_leased(&done, "b").await.unwrap());
    assert_eq!(store.get_tournament("u1").await.unwrap().status, "pending");
    assert!(store.upsert_tournament_leased(&done, "a").await.unwrap());
    assert_eq!(store.get_tournament("u1").await.unwrap().status, "finished");
    store.close().await;
}

async fn tournament_writes_are_announced_to_every_server(db: &Db) {
    let one = db.open().await;
    // Another server on a shared database; the same one on a SQLite file.
    let two = if one.shared() {
        db.open().await
    } else {
        one.clone()
    };
    let mut heard = two.tournament_changes();
    // LISTEN is asynchronous: write until the listener hears, at most 5 s.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    one.upsert_tournament(&tournament("u1", "pending", 1))
        .await
        .unwrap();
    let first = loop {
        match tokio::time::timeout(std::time::Duration::from_millis(200), heard.recv()).await {
            Ok(got) => break got.unwrap(),
            Err(_) => {
                assert!(std::time::Instant::now() < deadline, "no change was heard");
                one.upsert_tournament(&tournament("u1", "pending", 1))
                    .await
                    .unwrap();
            }
        }
    };
    assert_eq!(first, "u1");
    while heard.try_recv().is_ok() {}
    one.commit_pairings(&[pairing("u1", 0, None)], &[], &[])
        .await
        .unwrap();
    let got = tokio::time::timeout(std::time::Duration::from_secs(5), heard.recv())
        .await
        .expect("a stored pairing is announced")
        .unwrap();
    assert_eq!(got, "u1");
    one.close().await;
    two.close().await;
}

async fn exclusive_sections_run_one_at_a_time(db: &Db) {
    let one = db.open().await;
    if !one.shared() {
        // One server a file: nothing to exclude, the section is open at once.
        let _a = one.exclusive(7).await.unwrap();
        let _b = one.exclusive(7).await.unwrap();
        one.close().await;
        return;
    }
    let two = db.open().await;
    let held = one.exclusive(7).await.unwrap();
    let waiting = tokio::spawn(async move {
        let _got = two.exclusive(7).await.unwrap();
        two.close().await;
    });
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    assert!(
        !waiting.is_finished(),
        "a second holder entered the section"
    );
    // Another key is another section.
    drop(one.exclusive(8).await.unwrap());
    drop(held);
    tokio::time::timeout(std::time::Duration::from_secs(5), waiting)
        .await
        .expect("the section opens once its holder leaves")
        .unwrap();
    one.close().await;
}

fn queued(tournament_id: &str, number: u32, created_at_ms: i64) -> PairingWorkRecord {
    PairingWorkRecord {
        id: PairingWorkRecord::id_of(tournament_id, number),
        tournament_id: tournament_id.into(),
        number,
        defender: 0,
        invader: 1,
        defender_policy: "pol_d".into(),
        invader_policy: "pol_i".into(),
        created_at_ms,
    }
}

async fn queued_pairings_are_claimed_once_and_stored_once_by_their_holder(db: &Db) {
    let store = db.open().await;
    store
        .upsert_tournament(&tournament("u1", "running", 1))
        .await
        .unwrap();
    let work = [
        queued("u1", 0, 10),
        queued("u1", 1, 10),
        queued("u1", 2, 11),
    ];
    store.queue_pairings(&work).await.unwrap();
    // Queued twice: kept as it was.
    let mut again = queued("u1", 0, 99);
    again.defender_policy = "other".into();
    store.queue_pairings(&[again]).await.unwrap();
    assert_eq!(store.pairing_work("u1/00000").await.unwrap(), work[0]);
    // A pairing of a tournament that does not exist is not queued.
    assert!(matches!(
        store.queue_pairings(&[queued("nope", 0, 1)]).await,
        Err(StoreError::NotFound(_))
    ));
    let w = Work::Pairing;
    assert_eq!(
        store.claim_work(w, "a", 100, 200).await.unwrap().as_deref(),
        Some("u1/00000")
    );
    assert_eq!(
        store.claim_work(w, "b", 100, 200).await.unwrap().as_deref(),
        Some("u1/00001")
    );
    // A non-holder stores nothing; the holder stores the pairing, its match and episodes,
    // and the row goes.
    let m = a_match("m0", "finished", 5);
    let eps = [episode("m0", 0), episode("m0", 1)];
    let p0 = pairing("u1", 0, Some("m0"));
    assert!(
        !store
            .commit_pairing_work("u1/00000", "b", &p0, std::slice::from_ref(&m), &eps)
            .await
            .unwrap()
    );
    assert!(matches!(
        store.get_match("m0").await,
        Err(StoreError::NotFound(_))
    ));
    assert!(
        store
            .commit_pairing_work("u1/00000", "a", &p0, std::slice::from_ref(&m), &eps)
            .await
            .unwrap()
    );
    assert_eq!(store.list_pairings("u1").await.unwrap(), vec![p0.clone()]);
    assert_eq!(store.list_episodes("m0").await.unwrap().len(), 2);
    assert!(matches!(
        store.pairing_work("u1/00000").await,
        Err(StoreError::NotFound(_))
    ));
    // b's lease on pairing 1 expires; c plays it again. b, late, stores nothing.
    assert_eq!(
        store.claim_work(w, "c", 300, 600).await.unwrap().as_deref(),
        Some("u1/00001")
    );
    let late = a_match("m1b", "finished", 6);
    assert!(
        !store
            .commit_pairing_work(
                "u1/00001",
                "b",
                &pairing("u1", 1, Some("m1b")),
                &[late],
                &[]
            )
            .await
            .unwrap()
    );
    assert!(matches!(
        store.get_match("m1b").await,
        Err(StoreError::NotFound(_))
    ));
    // A pairing stored meanwhile by other means (the coordinator's commit): the holder's
    // play is dropped with its row, and the stored result stays.
    store
        .commit_pairings(&[pairing("u1", 1, None)], &[], &[])
        .await
        .unwrap();
    assert!(matches!(
        store.pairing_work("u1/00001").await,
        Err(StoreError::NotFound(_))
    ));
    assert_eq!(
        store.claim_work(w, "c", 300, 600).await.unwrap().as_deref(),
        Some("u1/00002")
    );
    store
        .commit_pairings(&[pairing("u1", 2, None)], &[], &[])
        .await
        .unwrap();
    store.queue_pairings(&[queued("u1", 2, 12)]).await.unwrap();
    assert!(
        !store
            .commit_pairing_work(
                "u1/00002",
                "c",
                &pairing("u1", 2, Some("m2")),
                &[a_match("m2", "finished", 7)],
                &[]
            )
            .await
            .unwrap()
    );
    assert!(matches!(
        store.get_match("m2").await,
        Err(StoreError::NotFound(_))
    ));
    assert!(matches!(
        store.pairing_work("u1/00002").await,
        Err(StoreError::NotFound(_))
    ));
    let stored = store.list_pairings("u1").await.unwrap();
    assert_eq!(
        stored
            .iter()
            .map(|p| p.match_id.clone())
            .collect::<Vec<_>>(),
        vec![Some("m0".to_string()), None, None]
    );
    assert_eq!(
        store.claim_work(w, "d", 10_000, 20_000).await.unwrap(),
        None
    );
    store.close().await;
}

async fn concurrent_pairing_workers_store_every_queued_pairing_once(db: &Db) {
    let store = db.open().await;
    store
        .upsert_tournament(&tournament("u1", "running", 1))
        .await
        .unwrap();
    let work: Vec<PairingWorkRecord> = (0..16).map(|k| queued("u1", k, 10)).collect();
    store.queue_pairings(&work).await.unwrap();
    let mut tasks = tokio::task::JoinSet::new();
    for c in 0..4 {
        let store = store.clone();
        tasks.spawn(async move {
            let me = format!("w{c}");
            let mut stored = 0;
            while let Some(id) = store
                .claim_work(Work::Pairing, &me, 100, 10_000)
                .await
                .unwrap()
            {
                let w = store.pairing_work(&id).await.unwrap();
                let m = format!("m{}", w.number);
                let ok = store
                    .commit_pairing_work(
                        &id,
                        &me,
                        &pairing("u1", w.number, Some(&m)),
                        &[a_match(&m, "finished", 5)],
                        &[episode(&m, 0)],
                    )
                    .await
                    .unwrap();
                assert!(ok, "{id}: its holder stores it");
                stored += 1;
            }
            stored
        });
    }
    let mut total = 0;
    while let Some(n) = tasks.join_next().await {
        total += n.unwrap();
    }
    assert_eq!(total, 16);
    let numbers: Vec<u32> = store
        .list_pairings("u1")
        .await
        .unwrap()
        .iter()
        .map(|p| p.number)
        .collect();
    assert_eq!(numbers, (0..16).collect::<Vec<_>>());
    store.close().await;
}

async fn queued_pairings_are_announced_and_withdrawn_with_their_tournament(db: &Db) {
    let one = db.open().await;
    let two = if one.shared() {
        db.open().await
    } else {
        one.clone()
    };
    for id in ["u1", "u2"] {
        one.upsert_tournament(&tournament(id, "running", 1))
            .await
            .unwrap();
    }
    let mut heard = two.tournament_changes();
    // LISTEN is asynchronous: queue until the listener hears, at most 5 s.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    let mut n = 0;
    loop {
        one.queue_pairings(&[queued("u1", n, 1)]).await.unwrap();
        n += 1;
        match tokio::time::timeout(std::time::Duration::from_millis(200), heard.recv()).await {
            Ok(got) => {
                assert_eq!(got.unwrap(), "u1");
                break;
            }
            Err(_) => assert!(
                std::time::Instant::now() < deadline,
                "no queueing was heard"
            ),
        }
    }
    one.queue_pairings(&[queued("u2", 0, 1)]).await.unwrap();
    assert_eq!(one.withdraw_pairing_work("u1").await.unwrap(), u64::from(n));
    assert!(matches!(
        one.pairing_work("u1/00000").await,
        Err(StoreError::NotFound(_))
    ));
    assert_eq!(
        one.claim_work(Work::Pairing, "a", 100, 200)
            .await
            .unwrap()
            .as_deref(),
        Some("u2/00000")
    );
    one.close().await;
    two.close().await;
}

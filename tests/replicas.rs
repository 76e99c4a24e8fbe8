//! Several `territory serve` processes on one PostgreSQL database, each a replica: started
//! together on a fresh database (the references built once), one of them killed with
//! SIGKILL while it runs a tournament, a training or holds a match, and the others going
//! on with that work. Each test has a database of its own, dropped after it.
//!
//! Without a PostgreSQL server (`TERRITORY_TEST_POSTGRES`, by default
//! postgres://postgres@127.0.0.1:5432/postgres) they say so in one line and pass, unless
//! `TERRITORY_REQUIRE_POSTGRES` is set (CI), which fails them.

use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use sqlx::Connection as _;

mod support;

use support::eventually;
use support::pg::PgDb;
use support::process::Process;

/// The lease of these replicas: short, so that a death is noticed within seconds.
const LEASE_MS: u64 = 1500;

/// A database of its own on the test server, dropped with it.
async fn fresh_database() -> Option<PgDb> {
    PgDb::create("territory_replicas", "replica tests").await
}

/// A replica: `territory serve` on `db` with this file's lease and one training and one
/// pairing worker, and more `serve` flags.
fn replica(db: &str, extra: &[&str]) -> Process {
    let lease = LEASE_MS.to_string();
    let mut flags = vec![
        "--lease-ms",
        &lease,
        "--training-workers",
        "1",
        "--pairing-workers",
        "1",
    ];
    flags.extend_from_slice(extra);
    Process::start(db, &flags)
}

/// `n` replicas started at once on `db` (a fresh database: they race to build the
/// reference policies), once each is ready.
fn start_replicas(db: &str, n: usize) -> Vec<Process> {
    let handles: Vec<_> = (0..n)
        .map(|_| {
            let db = db.to_string();
            std::thread::spawn(move || replica(&db, &[]))
        })
        .collect();
    let replicas: Vec<Process> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    for r in &replicas {
        r.wait_ready(Duration::from_secs(120));
    }
    replicas
}

/// A match on the replica at `base`: a remote invader against the reference Minimax-Q
/// defender; its id and the invader's token.
async fn open_remote_match(base: &str) -> (String, String) {
    let created = post(
        &format!("{base}/v1/matches"),
        json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "minimax-q"}}),
    )
    .await;
    let id = created["id"].as_str().unwrap().to_string();
    let token = created["seats"]["invader"]["token"]
        .as_str()
        .or_else(|| created["token"].as_str())
        .unwrap_or_else(|| panic!("a seat token in {created}"))
        .to_string();
    (id, token)
}

/// A client that does not follow redirects: the tests look at them.
fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

async fn call(
    method: reqwest::Method,
    url: &str,
    token: Option<&str>,
    body: Option<Value>,
) -> (u16, reqwest::header::HeaderMap, Value) {
    let mut req = client().request(method, url);
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    if let Some(b) = body {
        req = req.json(&b);
    }
    let resp = req.send().await.unwrap_or_else(|e| panic!("{url}: {e}"));
    let status = resp.status().as_u16();
    let headers = resp.headers().clone();
    let text = resp.text().await.unwrap();
    (
        status,
        headers,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

async fn get(url: &str) -> Value {
    let (status, _, v) = call(reqwest::Method::GET, url, None, None).await;
    assert_eq!(status, 200, "GET {url}: {v}");
    v
}

async fn post(url: &str, body: Value) -> Value {
    let (status, _, v) = call(reqwest::Method::POST, url, None, Some(body)).await;
    assert!((200..300).contains(&status), "POST {url}: {status} {v}");
    v
}

async fn lease_owner(db: &PgDb, kind: &str, id: &str) -> Option<(String, i64)> {
    let mut conn = db.connect().await;
    let row: Option<(String, i64)> =
        sqlx::query_as("SELECT owner, until_ms FROM leases WHERE kind = $1 AND id = $2")
            .bind(kind)
            .bind(id)
            .fetch_optional(&mut conn)
            .await
            .unwrap();
    let _ = conn.close().await;
    row
}

const ENTRANTS: [&str; 4] = ["nash", "random", "minimax-q", "wolf-phc"];

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn three_replicas_finish_a_tournament_whose_coordinator_was_killed() {
    let Some(db) = fresh_database().await else {
        return;
    };
    let mut replicas = start_replicas(&db.url, 3);
    // The references were built once, and every replica serves the same ones.
    let ids = |v: &Value| {
        let mut ids: Vec<String> = v["policies"]
            .as_array()
            .unwrap_or_else(|| v.as_array().expect("a list"))
            .iter()
            .map(|p| p["id"].as_str().unwrap().to_string())
            .collect();
        ids.sort();
        ids
    };
    let first = ids(&get(&format!("{}/v1/policies", replicas[0].http)).await);
    assert!(!first.is_empty());
    for r in &replicas[1..] {
        assert_eq!(ids(&get(&format!("{}/v1/policies", r.http)).await), first);
    }
    // A policy uploaded to one replica is served by the others within a round.
    let nash = get(&format!(
        "{}/v1/policies/paper-6x6/defender/nash",
        replicas[0].http
    ))
    .await;
    let (status, _, up) = call(
        reqwest::Method::POST,
        &format!("{}/v1/policies", replicas[0].http),
        None,
        Some(json!({"name": "uploaded-on-first", "document": nash["document"]})),
    )
    .await;
    assert!((200..300).contains(&status), "{status} {up}");
    let up_id = up["id"].as_str().unwrap().to_string();
    eventually(
        Duration::from_secs(10),
        "the upload reaches the third replica",
        || async {
            let (status, _, _) = call(
                reqwest::Method::GET,
                &format!("{}/v1/policies/{up_id}", replicas[2].http),
                None,
                None,
            )
            .await;
            (status == 200).then_some(())
        },
    )
    .await;
    let building: Vec<bool> = replicas
        .iter()
        .map(|r| r.logged("storing reference policy"))
        .collect();
    assert_eq!(
        building.iter().filter(|b| **b).count(),
        1,
        "exactly one replica builds the references: {building:?}"
    );

    let episodes = 20_000;
    let body = json!({
        "preset": "paper-6x6", "episodes": episodes, "seed": 11,
        "entrants": ENTRANTS.iter().map(|n| json!({"name": n, "policy": n})).collect::<Vec<_>>(),
    });
    let created = post(&format!("{}/v1/tournaments", replicas[0].http), body).await;
    let id = created["id"].as_str().unwrap().to_string();
    let total = ENTRANTS.len() * (ENTRANTS.len() - 1);
    // Its pairings are work items: replicas other than the coordinator play them too.
    let played_on = |replicas: &[Process]| {
        replicas
            .iter()
            .filter(|r| r.logged_all(&["played a queued pairing", &id]))
            .count()
    };
    eventually(
        Duration::from_secs(60),
        "pairings played on two replicas",
        || async { (played_on(&replicas) >= 2).then_some(()) },
    )
    .await;
    let at_kill =
        get(&format!("{}/v1/tournaments/{id}", replicas[1].http)).await["progress"]["done"]
            .as_u64()
            .unwrap() as usize;
    // The coordinator dies (it plays pairings too: one may be cut).
    let mut conn = db.connect().await;
    let cut: Vec<String> = sqlx::query_scalar(
        "SELECT id FROM leases WHERE kind = 'pairing' AND owner = $1 ORDER BY id",
    )
    .bind(&replicas[0].id)
    .fetch_all(&mut conn)
    .await
    .unwrap();
    replicas[0].kill();
    let killed_at = Instant::now();
    assert!(
        at_kill < total,
        "the tournament ended before its coordinator was killed; give it more episodes"
    );
    // Another replica takes it over within two leases of its lease's end, and finishes.
    let t = eventually(
        Duration::from_secs(120),
        "the tournament finishes",
        || async {
            let t = get(&format!("{}/v1/tournaments/{id}", replicas[1].http)).await;
            (t["status"] == "finished").then_some(t)
        },
    )
    .await;
    let took_over = replicas[1..]
        .iter()
        .find(|r| r.logged("resuming a tournament"))
        .expect("a live replica resumed the tournament");
    assert!(took_over.logged(&id));
    eprintln!(
        "tournament {id}: {at_kill} of {total} pairings stored at the kill, {cut:?} being played by the killed replica; finished {:.1} s after it on {}",
        killed_at.elapsed().as_secs_f64(),
        took_over.id
    );
    // Every pairing stored exactly once, and nothing left queued.
    let numbers: Vec<i64> = sqlx::query_scalar(
        "SELECT number FROM tournament_pairings WHERE tournament_id = $1 ORDER BY number",
    )
    .bind(&id)
    .fetch_all(&mut conn)
    .await
    .unwrap();
    let queued: i64 =
        sqlx::query_scalar("SELECT count(*) FROM pairing_work WHERE tournament_id = $1")
            .bind(&id)
            .fetch_one(&mut conn)
            .await
            .unwrap();
    let _ = conn.close().await;
    assert_eq!(numbers, (0..total as i64).collect::<Vec<_>>());
    assert_eq!(queued, 0, "the queue of an ended tournament is empty");

    // The standings are those of `territory tournament` with the same entrants and seed.
    let mut cli = Command::new(env!("CARGO_BIN_EXE_territory"));
    cli.args([
        "tournament",
        "--preset",
        "paper-6x6",
        "--seed",
        "11",
        "--json",
    ])
    .args(["--episodes", &episodes.to_string()]);
    for n in ENTRANTS {
        cli.args(["--entrant", n]);
    }
    let out = cli.output().expect("the CLI runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let local: Value = serde_json::from_slice(&out.stdout).unwrap();
    for role in ["defender", "invader"] {
        let rows = |v: &Value| {
            v["standings"][role]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| {
                    (
                        r["name"].as_str().unwrap().to_string(),
                        r["episodes"].as_u64().unwrap(),
                        r["mean_distance"].as_f64().unwrap(),
                    )
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(rows(&t), rows(&local), "{role} standings");
    }
    assert_eq!(
        t["pairwise"]["mean_distance"],
        local["standings"]["pairwise"]["mean_distance"]
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_training_on_a_killed_replica_finishes_on_another_with_the_same_result() {
    let Some(db) = fresh_database().await else {
        return;
    };
    let mut replicas = start_replicas(&db.url, 2);
    let request = json!({
        "preset": "paper-6x6", "iterations": 300000, "seed": 5, "eval_every": 50000,
        "eval_episodes": 50,
        "defender": "minimax-q", "invader": "minimax-q",
    });
    let started = post(
        &format!("{}/v1/trainings", replicas[0].http),
        request.clone(),
    )
    .await;
    let id = started["id"].as_str().unwrap().to_string();
    // Claimed by the replica it was sent to (its worker was free), then that one dies
    // while it runs.
    let owner = eventually(
        Duration::from_secs(30),
        "the training is claimed",
        || async { lease_owner(&db, "training", &id).await.map(|(o, _)| o) },
    )
    .await;
    assert_eq!(owner, replicas[0].id);
    eventually(Duration::from_secs(30), "the training runs", || async {
        let t = get(&format!("{}/v1/trainings/{id}", replicas[1].http)).await;
        (t["status"] == "running").then_some(())
    })
    .await;
    replicas[0].kill();
    let killed_at = Instant::now();
    let done = eventually(
        Duration::from_secs(240),
        "the training finishes",
        || async {
            let t = get(&format!("{}/v1/trainings/{id}", replicas[1].http)).await;
            assert_ne!(t["status"], "failed", "{t}");
            (t["status"] == "finished").then_some(t)
        },
    )
    .await;
    assert!(replicas[1].logged("claimed a training"));
    eprintln!(
        "training {id}: finished {:.1} s after its replica was killed",
        killed_at.elapsed().as_secs_f64()
    );
    // The same request run again without interruption gives the same result.
    let again = post(&format!("{}/v1/trainings", replicas[1].http), request).await;
    let again_id = again["id"].as_str().unwrap().to_string();
    let clean = eventually(
        Duration::from_secs(240),
        "the second run finishes",
        || async {
            let t = get(&format!("{}/v1/trainings/{again_id}", replicas[1].http)).await;
            (t["status"] == "finished").then_some(t)
        },
    )
    .await;
    assert_eq!(done["curve"], clean["curve"]);
    for role in ["defender_policy", "invader_policy"] {
        let hash = |t: &Value| {
            let url = format!(
                "{}/v1/policies/{}",
                replicas[1].http,
                t[role].as_str().unwrap()
            );
            async move { get(&url).await["hash"].clone() }
        };
        assert_eq!(hash(&done).await, hash(&clean).await, "{role}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_match_held_by_another_replica_is_redirected_there_and_interrupted_when_it_dies() {
    let Some(db) = fresh_database().await else {
        return;
    };
    let mut replicas = start_replicas(&db.url, 2);
    let (a, b) = (&replicas[0], &replicas[1]);
    let (id, token) = open_remote_match(&a.http).await;
    // REST: the other replica answers 307 to the same path on the owner.
    let path = format!("/v1/matches/{id}/step?expected_step=0");
    let (status, headers, body) = call(
        reqwest::Method::POST,
        &format!("{}{path}", b.http),
        Some(&token),
        Some(json!({"action": "right"})),
    )
    .await;
    assert_eq!(status, 307, "{body}");
    assert_eq!(body["error"]["code"], "elsewhere");
    assert_eq!(
        headers["location"].to_str().unwrap(),
        format!("{}{path}", a.http)
    );
    assert_eq!(headers["x-territory-owner"].to_str().unwrap(), a.id);
    // Followed by hand, with the token, it plays.
    let (status, _, body) = call(
        reqwest::Method::POST,
        headers["location"].to_str().unwrap(),
        Some(&token),
        Some(json!({"action": "right"})),
    )
    .await;
    assert_eq!(status, 200, "{body}");
    // gRPC: UNAVAILABLE, the owner in the metadata.
    let mut matches =
        territory::grpc::pb::matches_client::MatchesClient::connect(format!("http://{}", b.grpc))
            .await
            .unwrap();
    let mut req = tonic::Request::new(territory::grpc::pb::StepRequest {
        match_id: id.clone(),
        action: 1,
        expected_step: None,
    });
    req.metadata_mut()
        .insert("authorization", format!("Bearer {token}").parse().unwrap());
    let e = matches.step(req).await.expect_err("redirected");
    assert_eq!(e.code(), tonic::Code::Unavailable, "{e:?}");
    assert!(e.message().starts_with("elsewhere"), "{e:?}");
    let md = e.metadata();
    assert_eq!(md.get("x-territory-owner").unwrap().to_str().unwrap(), a.id);
    assert_eq!(
        md.get("x-territory-owner-grpc").unwrap().to_str().unwrap(),
        a.grpc
    );
    assert_eq!(
        md.get("x-error-code").unwrap().to_str().unwrap(),
        "elsewhere"
    );
    // A live replica's match is never marked interrupted by another; its view is the
    // owner's (the stored one lags behind).
    // Time itself: three leases pass, in which the owner renews its lease and no other
    // replica may take the match.
    tokio::time::sleep(Duration::from_millis(3 * LEASE_MS)).await;
    let (status, _, _) = call(
        reqwest::Method::GET,
        &format!("{}/v1/matches/{id}", b.http),
        None,
        None,
    )
    .await;
    assert_eq!(status, 307);
    let m = get(&format!("{}/v1/matches/{id}", a.http)).await;
    assert_eq!(m["status"], "open", "{m}");
    // Its owner dies: once its lease has expired, the other marks the match interrupted
    // and answers for it itself.
    replicas[0].kill();
    let b = &replicas[1];
    eventually(
        Duration::from_secs(5 * LEASE_MS / 1000 + 10),
        "the match is interrupted",
        || async {
            let (status, _, m) = call(
                reqwest::Method::GET,
                &format!("{}/v1/matches/{id}", b.http),
                None,
                None,
            )
            .await;
            (status == 200 && m["status"] == "interrupted").then_some(())
        },
    )
    .await;
    let (status, _, body) = call(
        reqwest::Method::POST,
        &format!("{}/v1/matches/{id}/step", b.http),
        Some(&token),
        Some(json!({"action": "right"})),
    )
    .await;
    assert_eq!(
        (status, body["error"]["code"].as_str()),
        (409, Some("match_over")),
        "{body}"
    );
}

/// A request that follows `elsewhere` redirects by hand, the token re-sent (as the clients
/// do); a replica that cannot be reached (it died) is retried for a while from `base`.
async fn follow(
    method: reqwest::Method,
    base: &str,
    path: &str,
    token: &str,
    body: Option<Value>,
) -> (u16, Value) {
    let started = Instant::now();
    let mut url = format!("{base}{path}");
    loop {
        let mut req = client().request(method.clone(), &url).bearer_auth(token);
        if let Some(b) = &body {
            req = req.json(b);
        }
        match req.send().await {
            Ok(resp) if resp.status().as_u16() == 307 => {
                url = resp.headers()["location"].to_str().unwrap().to_string();
            }
            Ok(resp) => {
                let status = resp.status().as_u16();
                let text = resp.text().await.unwrap();
                let v: Value = serde_json::from_str(&text).unwrap_or(Value::String(text));
                if status == 503 && v["error"]["code"] == "tournament_resuming" {
                    // Between the coordinator's death and a takeover: ask again, as its
                    // Retry-After says (the takeover is seen only by asking).
                    assert!(started.elapsed() < Duration::from_secs(60), "{url}: {v}");
                    tokio::time::sleep(Duration::from_millis(500)).await;
                    url = format!("{base}{path}");
                    continue;
                }
                return (status, v);
            }
            Err(e) => {
                // The owner is gone: ask our replica again until it answers for itself
                // (once the owner's lease has run out, seen only by asking).
                assert!(started.elapsed() < Duration::from_secs(60), "{url}: {e}");
                tokio::time::sleep(Duration::from_millis(200)).await;
                url = format!("{base}{path}");
            }
        }
    }
}

/// Plays a tournament match over REST with the scripted agents (`support`) until it is
/// over, or `moves` moves.
async fn play_assignment(base: &str, a: &Value, moves: Option<usize>) -> Value {
    let (mid, seat) = (
        a["match_id"].as_str().unwrap(),
        a["token"].as_str().unwrap(),
    );
    let invader = a["role"] == "invader";
    let mut last = Value::Null;
    for n in 0..2000 {
        if moves.is_some_and(|m| n >= m) {
            return last;
        }
        let (status, r) = follow(
            reqwest::Method::POST,
            base,
            &format!("/v1/matches/{mid}/reset"),
            seat,
            None,
        )
        .await;
        if status != 200 {
            assert_eq!(r["error"]["code"], "match_over", "{r}");
            return last;
        }
        let obs = &r["observation"];
        let action = if invader {
            support::invader_action(obs).to_string()
        } else {
            support::defender_action(obs)
        };
        let (status, r) = follow(
            reqwest::Method::POST,
            base,
            &format!("/v1/matches/{mid}/step"),
            seat,
            Some(json!({"action": action})),
        )
        .await;
        if status != 200 {
            assert_eq!(r["error"]["code"], "match_over", "{r}");
            return last;
        }
        last = r;
        if last["match_status"] != "open" {
            return last;
        }
    }
    panic!("the match never ended");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_remote_entrant_on_a_dying_replica_reconnects_to_another_and_finishes() {
    let Some(db) = fresh_database().await else {
        return;
    };
    let mut replicas = start_replicas(&db.url, 2);
    let created = post(
        &format!("{}/v1/tournaments", replicas[0].http),
        json!({
            "preset": "paper-6x6", "episodes": 3, "seed": 4, "move_deadline_ms": 10000, "grace_ms": 120000,
            "entrants": [{"name": "nash", "policy": "nash"}, {"name": "me", "remote": true}]
        }),
    )
    .await;
    let id = created["id"].as_str().unwrap().to_string();
    let token = created["entrants"][1]["token"]
        .as_str()
        .unwrap()
        .to_string();
    // The agent talks to the second replica only; it is sent to the coordinator.
    let b = replicas[1].http.clone();
    let next = |after: Option<String>| {
        let (b, id, token) = (b.clone(), id.clone(), token.clone());
        async move {
            let after = after.map(|a| format!("&after={a}")).unwrap_or_default();
            let path = format!("/v1/tournaments/{id}/next?wait_ms=5000{after}");
            let (status, v) = follow(reqwest::Method::GET, &b, &path, &token, None).await;
            if status == 409 {
                assert_eq!(v["error"]["code"], "tournament_over", "{v}");
                return json!({"status": "finished", "match": null});
            }
            assert_eq!(status, 200, "{v}");
            v
        }
    };
    let first = next(None).await["match"].clone();
    assert!(!first.is_null(), "a first match");
    let cut = first["match_id"].as_str().unwrap().to_string();
    play_assignment(&b, &first, Some(2)).await;
    // The coordinator dies two moves into the match; the agent goes on from the same
    // replica, which takes the tournament over and plays the cut pairing again.
    replicas[0].kill();
    let mut played = Vec::new();
    loop {
        let n = next(played.last().cloned()).await;
        if n["match"].is_null() {
            if n["status"] == "finished" {
                break;
            }
            continue;
        }
        let last = play_assignment(&b, &n["match"], None).await;
        assert_eq!(last["match_status"], "finished", "{last}");
        played.push(n["match"]["match_id"].as_str().unwrap().to_string());
    }
    assert_eq!(
        played.len(),
        2,
        "both pairings played after the takeover: {played:?}"
    );
    assert!(!played.contains(&cut));
    let cut_match = get(&format!("{b}/v1/matches/{cut}")).await;
    assert_eq!(cut_match["status"], "interrupted", "{cut_match}");
    let t = get(&format!("{b}/v1/tournaments/{id}")).await;
    assert_eq!(t["status"], "finished");
    for role in ["defender", "invader"] {
        let me = t["standings"][role]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == "me")
            .unwrap();
        assert_eq!(me["episodes"], 3, "{role}: {me}");
        assert_eq!(me["forfeits"], 0);
    }
}

/// One dm_env_rpc connection to `grpc`: each request sent is answered by one response.
struct World {
    tx: tokio::sync::mpsc::Sender<territory::grpc::dm_pb::EnvironmentRequest>,
    rx: tonic::Streaming<territory::grpc::dm_pb::EnvironmentResponse>,
}

impl World {
    async fn open(grpc: &str) -> World {
        use territory::grpc::dm_pb::environment_client::EnvironmentClient;
        let mut client = EnvironmentClient::connect(format!("http://{grpc}"))
            .await
            .expect("connect");
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let rx = client
            .process(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await
            .expect("Process")
            .into_inner();
        World { tx, rx }
    }

    async fn send(
        &mut self,
        payload: territory::grpc::dm_pb::environment_request::Payload,
    ) -> territory::grpc::dm_pb::environment_response::Payload {
        self.tx
            .send(territory::grpc::dm_pb::EnvironmentRequest {
                payload: Some(payload),
            })
            .await
            .expect("send");
        let r = self.rx.message().await.expect("a response").expect("open");
        r.payload.expect("a payload")
    }

    async fn join(&mut self, name: &str) -> territory::grpc::dm_pb::environment_response::Payload {
        use territory::grpc::dm_pb::{JoinWorldRequest, environment_request::Payload};
        self.send(Payload::JoinWorld(JoinWorldRequest {
            world_name: name.to_string(),
            settings: Default::default(),
        }))
        .await
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_world_held_by_another_replica_is_answered_with_its_owner() {
    use territory::grpc::dm_pb::{
        CreateWorldRequest, environment_request::Payload as Req,
        environment_response::Payload as Res,
    };
    let Some(db) = fresh_database().await else {
        return;
    };
    let mut replicas = start_replicas(&db.url, 2);
    let mut creator = World::open(&replicas[0].grpc).await;
    let name = match creator
        .send(Req::CreateWorld(CreateWorldRequest {
            settings: Default::default(),
        }))
        .await
    {
        Res::CreateWorld(r) => r.world_name,
        other => panic!("CreateWorld: {other:?}"),
    };
    // Asked of the other replica: UNAVAILABLE, the owner named in the message and in a
    // google.rpc.ErrorInfo.
    let mut other = World::open(&replicas[1].grpc).await;
    let Res::Error(s) = other.join(&name).await else {
        panic!("a join on the other replica is refused");
    };
    assert_eq!(s.code, tonic::Code::Unavailable as i32, "{s:?}");
    assert!(s.message.starts_with("elsewhere"), "{}", s.message);
    assert!(s.message.contains(&replicas[0].grpc), "{}", s.message);
    assert!(
        !s.message.contains(&name),
        "the name is a credential: {}",
        s.message
    );
    assert_eq!(s.details.len(), 1, "{s:?}");
    assert_eq!(
        s.details[0].type_url,
        "type.googleapis.com/google.rpc.ErrorInfo"
    );
    let info: territory::grpc::ErrorInfo =
        prost::Message::decode(s.details[0].value.as_slice()).expect("an ErrorInfo");
    assert_eq!(info.reason, "ELSEWHERE");
    assert_eq!(info.metadata["x-territory-owner"], replicas[0].id);
    assert_eq!(info.metadata["x-territory-owner-grpc"], replicas[0].grpc);
    assert_eq!(info.metadata["x-territory-owner-http"], replicas[0].http);
    // The stream goes on: a name nobody holds is not found, with no owner.
    let Res::Error(s) = other.join(&"0".repeat(32)).await else {
        panic!("an unknown world is refused");
    };
    assert!(s.message.starts_with("world_not_found"), "{}", s.message);
    assert!(s.details.is_empty());
    // Its owner seats an agent in it.
    let mut agent = World::open(&replicas[0].grpc).await;
    assert!(matches!(agent.join(&name).await, Res::JoinWorld(_)));
    // The owner dies and its world with it: once its lease expired, nobody holds it.
    replicas[0].kill();
    // Polls: the end of the dead owner's lease is seen only by asking.
    let started = Instant::now();
    loop {
        match other.join(&name).await {
            Res::Error(s) if s.message.starts_with("world_not_found") => break,
            Res::Error(s) if s.message.starts_with("elsewhere") => {}
            r => panic!("{r:?}"),
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the dead owner's world is still named"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_replica_paused_past_its_lease_ends_the_matches_the_others_interrupted() {
    let Some(db) = fresh_database().await else {
        return;
    };
    let replicas = start_replicas(&db.url, 2);
    let (a, b) = (&replicas[0], &replicas[1]);
    let (id, token) = open_remote_match(&a.http).await;
    let step = |base: String| {
        let (id, token) = (id.clone(), token.clone());
        async move {
            call(
                reqwest::Method::POST,
                &format!("{base}/v1/matches/{id}/step"),
                Some(&token),
                Some(json!({"action": "right"})),
            )
            .await
        }
    };
    let (status, _, body) = step(a.http.clone()).await;
    assert_eq!(status, 200, "{body}");
    // The owner stops answering (SIGSTOP) for longer than its lease: the other replica
    // presumes it dead and marks its match interrupted.
    a.signal("STOP");
    let stored = || async {
        let mut conn = db.connect().await;
        let status: String = sqlx::query_scalar("SELECT status FROM matches WHERE id = $1")
            .bind(&id)
            .fetch_one(&mut conn)
            .await
            .unwrap();
        let _ = conn.close().await;
        status
    };
    eventually(
        Duration::from_secs(30),
        "the paused replica's match marked interrupted",
        || async { (stored().await == "interrupted").then_some(()) },
    )
    .await;
    // It wakes: the match is over there too, and its record stays interrupted.
    a.signal("CONT");
    eventually(
        Duration::from_secs(15),
        "the woken owner refuses moves on the interrupted match",
        || async {
            let (status, _, body) = step(a.http.clone()).await;
            match status {
                200 => None,
                // Still served: the next episode, and look again.
                _ if body["error"]["code"] == "episode_over" => {
                    let (status, _, body) = call(
                        reqwest::Method::POST,
                        &format!("{}/v1/matches/{id}/reset", a.http),
                        Some(&token),
                        None,
                    )
                    .await;
                    assert!(
                        status == 200 || body["error"]["code"] == "match_over",
                        "{status} {body}"
                    );
                    None
                }
                _ => {
                    assert!(
                        body["error"]["code"] == "match_over"
                            || body["error"]["code"] == "match_not_found",
                        "{status} {body}"
                    );
                    Some(())
                }
            }
        },
    )
    .await;
    // The renewal that noticed the pause ends the matches first and logs after, and its
    // line reaches this test through a reader thread: wait for it.
    eventually(
        Duration::from_secs(10),
        "the owner noticed its pause",
        || async {
            a.logged("this replica's lease expired before it was renewed")
                .then_some(())
        },
    )
    .await;
    assert_eq!(stored().await, "interrupted");
    let m = get(&format!("{}/v1/matches/{id}", b.http)).await;
    assert_eq!(m["status"], "interrupted", "{m}");
    let m = get(&format!("{}/v1/matches/{id}", a.http)).await;
    assert_eq!(m["status"], "interrupted", "{m}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_replica_advertises_the_host_it_is_given_with_its_bound_ports() {
    let Some(db) = fresh_database().await else {
        return;
    };
    let a = start_replicas(&db.url, 1).remove(0);
    let b = replica(&db.url, &["--advertise", "localhost"]);
    let (id, _) = open_remote_match(&b.http).await;
    let (status, headers, body) = call(
        reqwest::Method::GET,
        &format!("{}/v1/matches/{id}", a.http),
        None,
        None,
    )
    .await;
    assert_eq!(status, 307, "{body}");
    let port = |addr: &str| addr.rsplit(':').next().unwrap().to_string();
    assert_eq!(
        headers["location"].to_str().unwrap(),
        format!("http://localhost:{}/v1/matches/{id}", port(&b.http))
    );
    assert_eq!(
        headers["x-territory-owner-grpc"].to_str().unwrap(),
        format!("localhost:{}", port(&b.grpc))
    );
}

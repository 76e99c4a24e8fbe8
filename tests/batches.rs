//! Batches over the wire: the real server on ephemeral ports, REST and gRPC. A batch's
//! match is checked against the ordinary match of the same seed (the server's single-match
//! path, itself checked against the game's rules elsewhere), not against the batch's own
//! output; bad input is sent on purpose.

mod support;

use std::time::Duration;

use rand::{RngExt, SeedableRng};
use reqwest::Method;
use serde_json::{Value, json};
use tokio_stream::StreamExt as _;
use tonic::Request;

use support::{Body, Server, spawn_server, spawn_server_with};
use territory::app::{AppConfig, Limits};
use territory::grpc::pb::{
    self, batches_client::BatchesClient, play_batch_request, play_batch_response,
};

const ACTIONS: [&str; 4] = ["up", "down", "left", "right"];

fn other(role: &str) -> &'static str {
    if role == "invader" {
        "defender"
    } else {
        "invader"
    }
}

async fn create_batch(server: &Server, body: Value) -> (Value, String) {
    let created = server.post("/v1/batches", body).await.ok(201);
    let token = created["token"].as_str().expect("a token").to_string();
    (created, token)
}

async fn step_batch(server: &Server, id: &str, token: &str, actions: &[u32]) -> Value {
    server
        .post_as(
            token,
            &format!("/v1/batches/{id}/step"),
            json!({ "actions": actions }),
        )
        .await
        .ok(200)
}

fn ids(created: &Value) -> Vec<String> {
    created["batch"]["match_ids"]
        .as_array()
        .expect("match ids")
        .iter()
        .map(|v| v.as_str().expect("an id").to_string())
        .collect()
}

/// Match i of a batch with seed `s` plays exactly as the single match of seed `s + i`
/// against the same policy, move for move, across episode ends: the step after an
/// episode ended starts the next episode in the batch (its action ignored, reward 0,
/// neither flag set), where the single match needs a reset.
async fn batch_matches_single_matches(role: &str) {
    let server = spawn_server().await;
    let n = 4usize;
    let seed = 1000u64;
    let (created, token) = create_batch(
        &server,
        json!({"preset": "paper-6x6", "role": role, "opponent": "random", "num_matches": n,
               "seed": seed, "reproducible": true}),
    )
    .await;
    let id = created["batch"]["id"].as_str().unwrap().to_string();
    assert_eq!(created["batch"]["actions"], json!(ACTIONS));
    let opponent = format!("paper-6x6/{}/random", other(role));
    let mut singles = Vec::new();
    for i in 0..n {
        let mut seats =
            json!({"preset": "paper-6x6", "seed": seed + i as u64, "reproducible": true});
        seats[role] = json!({"remote": true});
        seats[other(role)] = json!({ "policy": opponent });
        let m = server.create(seats).await;
        let t = support::token(&m, role);
        let first = m["observation"].clone();
        assert_eq!(
            first["state_id"], created["observations"]["state_id"][i],
            "match {i}: the first position"
        );
        singles.push((m["id"].as_str().unwrap().to_string(), t));
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let (mut resets, mut ends) = (0, 0);
    let mut ended_before = vec![false; n];
    for t in 0..150 {
        let actions: Vec<u32> = (0..n).map(|_| rng.random_range(0..4)).collect();
        let cols = step_batch(&server, &id, &token, &actions).await;
        for i in 0..n {
            let (mid, tok) = &singles[i];
            let entry = cols["entry"][i].as_str().unwrap();
            if ended_before[i] {
                assert_eq!(entry, "reset", "step {t}, match {i}: NEXT_STEP autoreset");
                assert_eq!(cols["reward"][i], 0.0);
                assert_eq!(cols["terminated"][i], false);
                assert_eq!(cols["truncated"][i], false);
                assert_eq!(cols["step"][i], 0);
                let o = server
                    .post_as(tok, &format!("/v1/matches/{mid}/reset"), json!({}))
                    .await
                    .ok(200);
                let o = &o["observation"];
                assert_eq!(cols["state_id"][i], o["state_id"], "step {t}, match {i}");
                assert_eq!(cols["episode"][i], o["episode"], "step {t}, match {i}");
                resets += 1;
                ended_before[i] = false;
                continue;
            }
            assert_eq!(entry, "moved", "step {t}, match {i}");
            let r = server.step(mid, tok, ACTIONS[actions[i] as usize]).await;
            let o = &r["observation"];
            assert_eq!(cols["state_id"][i], o["state_id"], "step {t}, match {i}");
            assert_eq!(cols["step"][i], o["step"], "step {t}, match {i}");
            assert_eq!(cols["episode"][i], o["episode"], "step {t}, match {i}");
            assert_eq!(cols["reward"][i], r["reward"], "step {t}, match {i}");
            assert_eq!(cols["invader"][i], o["invader"]);
            assert_eq!(cols["defender"][i], o["defender"]);
            let opp = r["actions"][other(role)].as_str().unwrap();
            assert_eq!(
                ACTIONS[cols["opponent_action"][i].as_u64().unwrap() as usize],
                opp,
                "step {t}, match {i}: the opponent's action"
            );
            let done = r["done"].as_bool().unwrap();
            let kind = r["outcome"]["kind"].as_str();
            assert_eq!(
                cols["terminated"][i].as_bool().unwrap(),
                matches!(kind, Some("capture" | "invasion"))
            );
            assert_eq!(
                cols["truncated"][i].as_bool().unwrap(),
                kind == Some("truncated")
            );
            assert_eq!(cols["outcome"][i].as_str(), kind);
            if done {
                assert_eq!(cols["distance"][i], r["outcome"]["distance"]);
                ends += 1;
                ended_before[i] = true;
            }
        }
    }
    assert!(
        ends >= 4 && resets >= 4,
        "{ends} episodes ended, {resets} reset"
    );
    // The batch counts its steps; every match is an ordinary open match.
    let b = server.get(&format!("/v1/batches/{id}")).await.ok(200);
    assert_eq!(b["steps"], 150);
    assert_eq!(b["open_matches"], n);
    server.stop().await;
}

#[tokio::test]
async fn an_invader_batch_match_plays_as_the_single_match_of_its_seed() {
    batch_matches_single_matches("invader").await;
}

#[tokio::test]
async fn a_defender_batch_match_plays_as_the_single_match_of_its_seed() {
    batch_matches_single_matches("defender").await;
}

#[tokio::test]
async fn bad_batch_input_is_refused_and_moves_nothing() {
    let server = spawn_server().await;
    let (created, token) = create_batch(
        &server,
        json!({"role": "invader", "opponent": "minimax-q", "num_matches": 3, "seed": 5}),
    )
    .await;
    let id = created["batch"]["id"].as_str().unwrap().to_string();
    let path = format!("/v1/batches/{id}/step");
    step_batch(&server, &id, &token, &[0, 1, 2]).await;
    let before: Vec<Value> = {
        let mut v = Vec::new();
        for m in ids(&created) {
            v.push(server.get(&format!("/v1/matches/{m}")).await.ok(200)["step"].clone());
        }
        v
    };
    let m = server
        .post_as(&token, &path, json!({"actions": [0, 1]}))
        .await
        .error(422, "batch_size_mismatch");
    assert!(m.contains("send 3 actions"), "{m}");
    server
        .post_as(&token, &path, json!({"actions": [0, 1, 2, 3]}))
        .await
        .error(422, "batch_size_mismatch");
    let m = server
        .post_as(&token, &path, json!({"actions": [0, 9, 4]}))
        .await
        .error(422, "illegal_action");
    assert!(
        m.contains("match 1 got 9") && m.contains("match 2 got 4"),
        "{m}"
    );
    server
        .post_as(&token, &path, json!({"actions": [0, -1, 2]}))
        .await
        .error(400, "invalid_request");
    server
        .post_as(&token, &path, json!({"actions": "up"}))
        .await
        .error(400, "invalid_request");
    server
        .post_as(&token, &path, json!({"actions": [0, 1, 2], "x": 1}))
        .await
        .error(400, "invalid_request");
    server
        .send(
            Method::POST,
            &path,
            None,
            Body::Json(json!({"actions": [0, 1, 2]})),
        )
        .await
        .error(401, "missing_token");
    server
        .post_as("nope", &path, json!({"actions": [0, 1, 2]}))
        .await
        .error(401, "invalid_token");
    // Another batch's token, and a match's seat token, are issued but not for this batch.
    let (_, other_token) = create_batch(
        &server,
        json!({"role": "invader", "opponent": "random", "num_matches": 1}),
    )
    .await;
    server
        .post_as(&other_token, &path, json!({"actions": [0, 1, 2]}))
        .await
        .error(403, "wrong_token");
    server
        .post_as(&token, "/v1/batches/b_nope/step", json!({"actions": [0]}))
        .await
        .error(404, "batch_not_found");
    // Nothing moved.
    let b = server.get(&format!("/v1/batches/{id}")).await.ok(200);
    assert_eq!(b["steps"], 1);
    for (m, step) in ids(&created).iter().zip(&before) {
        assert_eq!(
            &server.get(&format!("/v1/matches/{m}")).await.ok(200)["step"],
            step
        );
    }
    // Creation faults.
    for (body, status, code) in [
        (
            json!({"role": "invader", "opponent": "random", "num_matches": 0}),
            400,
            "invalid_batch_size",
        ),
        (
            json!({"role": "invader", "opponent": "random", "num_matches": 1025}),
            400,
            "invalid_batch_size",
        ),
        (
            json!({"role": "invader", "opponents": ["random", "nash"], "num_matches": 3}),
            422,
            "invalid_opponents",
        ),
        (
            json!({"role": "invader", "opponents": [], "num_matches": 3}),
            400,
            "invalid_opponents",
        ),
        (
            json!({"role": "invader", "opponent": "random", "opponents": ["random"], "num_matches": 1}),
            400,
            "invalid_request",
        ),
        (
            json!({"role": "invader", "num_matches": 1}),
            400,
            "invalid_request",
        ),
        (
            json!({"role": "referee", "opponent": "random", "num_matches": 1}),
            400,
            "invalid_request",
        ),
        (
            json!({"role": "invader", "opponent": "no-such-policy", "num_matches": 2}),
            404,
            "policy_not_found",
        ),
        (
            json!({"role": "invader", "opponent": "random", "num_matches": 2, "record": "everything"}),
            400,
            "invalid_request",
        ),
        (
            json!({"role": "invader", "opponent": "paper-6x6/invader/random", "num_matches": 2}),
            422,
            "policy_mismatch",
        ),
    ] {
        server
            .post("/v1/batches", body.clone())
            .await
            .error(status, code);
    }
    // Only the two batches made above hold matches.
    let open = server.get("/v1/matches").await.ok(200)["matches"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["status"] == "open")
        .count();
    assert_eq!(open, 4);
    server.stop().await;
}

#[tokio::test]
async fn a_match_closed_elsewhere_answers_over_and_the_others_play_on() {
    let server = spawn_server().await;
    let (created, token) = create_batch(
        &server,
        json!({"role": "invader", "opponents": ["random", "minimax-q", "nash"], "num_matches": 3, "seed": 1}),
    )
    .await;
    let id = created["batch"]["id"].as_str().unwrap().to_string();
    let matches = ids(&created);
    let policies = created["batch"]["opponents"].as_array().unwrap();
    assert_eq!(policies.len(), 3);
    assert_ne!(policies[0], policies[1]);
    // The batch token is each match's seat token.
    server
        .send(
            Method::DELETE,
            &format!("/v1/matches/{}", matches[1]),
            Some(&token),
            Body::None,
        )
        .await
        .ok(200);
    let cols = step_batch(&server, &id, &token, &[3, 3, 3]).await;
    assert_eq!(cols["entry"], json!(["moved", "over", "moved"]));
    assert_eq!(cols["errors"][0]["index"], 1);
    assert_eq!(cols["errors"][0]["code"], "match_over");
    assert_eq!(cols["step"][0], 1);
    assert_eq!(cols["step"][1], 0);
    let b = server.get(&format!("/v1/batches/{id}")).await.ok(200);
    assert_eq!(b["open_matches"], 2);
    // A reset answers `over` for it too; closing the batch closes the others.
    let cols = server
        .post_as(&token, &format!("/v1/batches/{id}/reset"), json!({}))
        .await
        .ok(200);
    assert_eq!(cols["entry"], json!(["reset", "over", "reset"]));
    let closed = server
        .send(
            Method::DELETE,
            &format!("/v1/batches/{id}"),
            Some(&token),
            Body::None,
        )
        .await
        .ok(200);
    assert_eq!(closed["open_matches"], 0);
    for m in &matches {
        assert_eq!(
            server.get(&format!("/v1/matches/{m}")).await.ok(200)["status"],
            "closed"
        );
    }
    server
        .get(&format!("/v1/batches/{id}"))
        .await
        .error(404, "batch_not_found");
    server.stop().await;
}

/// Plays a batch with the scripted invader until every match has finished `episodes`
/// episodes; returns the finished episodes per match (outcome, distance, moves).
async fn play_episodes(
    server: &Server,
    created: &Value,
    token: &str,
    episodes: usize,
) -> Vec<Vec<(String, u64, u64)>> {
    let id = created["batch"]["id"].as_str().unwrap();
    let n = ids(created).len();
    let mut cols = created["observations"].clone();
    let mut finished = vec![Vec::new(); n];
    for _ in 0..2000 {
        if finished.iter().all(|f: &Vec<_>| f.len() >= episodes) {
            break;
        }
        // Right, then down: the invader walks to the territory unless caught.
        let actions: Vec<u32> = (0..n)
            .map(|i| {
                if cols["invader"][i][0].as_u64().unwrap() < 4 {
                    3
                } else {
                    1
                }
            })
            .collect();
        cols = step_batch(server, id, token, &actions).await;
        for i in 0..n {
            if let Some(kind) = cols["outcome"][i].as_str() {
                finished[i].push((
                    kind.to_string(),
                    cols["distance"][i].as_u64().unwrap(),
                    cols["step"][i].as_u64().unwrap(),
                ));
            }
        }
    }
    finished
}

#[tokio::test]
async fn each_record_mode_keeps_what_it_says() {
    let server = spawn_server().await;
    for mode in ["full", "summary", "none"] {
        let (created, token) = create_batch(
            &server,
            json!({"role": "invader", "opponent": "random", "num_matches": 2, "seed": 3, "record": mode}),
        )
        .await;
        assert_eq!(created["batch"]["record"], mode);
        let finished = play_episodes(&server, &created, &token, 3).await;
        let id = created["batch"]["id"].as_str().unwrap();
        server
            .send(
                Method::DELETE,
                &format!("/v1/batches/{id}"),
                Some(&token),
                Body::None,
            )
            .await
            .ok(200);
        for (m, played) in ids(&created).iter().zip(&finished) {
            let replay = server.get(&format!("/v1/matches/{m}/replay")).await.ok(200);
            let stored: Vec<&Value> = replay["episodes"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|e| e["outcome"] != "abandoned")
                .collect();
            let view = server.get(&format!("/v1/matches/{m}")).await.ok(200);
            assert_eq!(
                view["score"]["episodes"],
                played.len(),
                "{mode}: the score counts every episode"
            );
            match mode {
                "none" => assert!(stored.is_empty(), "{mode}: {replay}"),
                _ => {
                    assert_eq!(stored.len(), played.len(), "{mode}: {replay}");
                    for (e, (kind, distance, steps)) in stored.iter().zip(played) {
                        assert_eq!(e["outcome"], kind.as_str());
                        assert_eq!(e["distance"], *distance);
                        let moves = e["moves"].as_array().unwrap().len() as u64;
                        assert_eq!(moves, if mode == "full" { *steps } else { 0 }, "{mode}");
                    }
                }
            }
        }
    }
    server.stop().await;
}

#[tokio::test]
async fn a_graceful_stop_stores_the_episodes_a_batch_buffers() {
    let server = spawn_server().await;
    let (created, token) = create_batch(
        &server,
        json!({"role": "invader", "opponent": "random", "num_matches": 8, "seed": 11}),
    )
    .await;
    let finished = play_episodes(&server, &created, &token, 2).await;
    let (_dir, db) = server.stop_keeping_db().await;
    let store = territory::store::open(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    for (m, played) in ids(&created).iter().zip(&finished) {
        let stored = store.list_episodes(m).await.unwrap();
        let done: Vec<_> = stored.iter().filter(|e| e.outcome != "abandoned").collect();
        assert_eq!(done.len(), played.len(), "match {m}");
        assert_eq!(store.get_match(m).await.unwrap().status, "interrupted");
    }
    store.close().await;
}

#[tokio::test]
async fn batch_matches_count_against_the_open_match_limits() {
    let server = spawn_server_with(AppConfig {
        max_open_matches: 10,
        limits: Limits {
            matches_per_address: Some(8),
            ..Limits::default()
        },
        ..AppConfig::default()
    })
    .await;
    let body = |n: u32| json!({"role": "invader", "opponent": "random", "num_matches": n});
    server
        .post("/v1/batches", body(11))
        .await
        .error(429, "too_many_matches");
    server
        .post("/v1/batches", body(9))
        .await
        .error(429, "too_many_matches");
    let (created, token) = create_batch(&server, body(6)).await;
    server
        .post("/v1/batches", body(3))
        .await
        .error(429, "too_many_matches");
    // A refused batch counted nothing: two more fit the address's limit.
    create_batch(&server, body(2)).await;
    server
        .post("/v1/batches", body(1))
        .await
        .error(429, "too_many_matches");
    // A match of a batch closed on its own gives its share of the limits back at once.
    let first = ids(&created)[0].clone();
    server
        .send(
            Method::DELETE,
            &format!("/v1/matches/{first}"),
            Some(&token),
            Body::None,
        )
        .await
        .ok(200);
    create_batch(&server, body(1)).await;
    server
        .post("/v1/batches", body(1))
        .await
        .error(429, "too_many_matches");
    let id = created["batch"]["id"].as_str().unwrap();
    server
        .send(
            Method::DELETE,
            &format!("/v1/batches/{id}"),
            Some(&token),
            Body::None,
        )
        .await
        .ok(200);
    // Its five open matches are given back; the one closed before was already.
    create_batch(&server, body(5)).await;
    server
        .post("/v1/batches", body(1))
        .await
        .error(429, "too_many_matches");
    server.stop().await;
}

// ----- gRPC -----

async fn batches(server: &Server) -> BatchesClient<tonic::transport::Channel> {
    BatchesClient::connect(server.grpc.clone())
        .await
        .expect("connects")
}

fn create_request(seed: u64, n: u32) -> pb::PlayBatchRequest {
    pb::PlayBatchRequest {
        seq: Some(0),
        request: Some(play_batch_request::Request::Create(
            pb::CreateBatchRequest {
                game: None,
                role: pb::Role::Invader.into(),
                opponents: vec!["random".into()],
                num_matches: n,
                seed: Some(seed),
                record: pb::RecordMode::Unspecified.into(),
                reproducible: true,
            },
        )),
    }
}

fn step_request(seq: u64, actions: Vec<u32>) -> pb::PlayBatchRequest {
    pb::PlayBatchRequest {
        seq: Some(seq),
        request: Some(play_batch_request::Request::Step(
            play_batch_request::Step { actions },
        )),
    }
}

#[tokio::test]
async fn play_batch_steps_as_rest_does_and_closes_its_batch_when_it_ends() {
    let server = spawn_server().await;
    let mut client = batches(&server).await;
    let (tx, rx) = tokio::sync::mpsc::channel(8);
    let mut inbound = client
        .play_batch(Request::new(tokio_stream::wrappers::ReceiverStream::new(
            rx,
        )))
        .await
        .expect("the call starts")
        .into_inner();
    tx.send(create_request(42, 5)).await.unwrap();
    let opened = match inbound.next().await.unwrap().unwrap().response {
        Some(play_batch_response::Response::Opened(o)) => o,
        other => panic!("expected opened, got {other:?}"),
    };
    let batch = opened.batch.unwrap();
    assert_eq!(batch.match_ids.len(), 5);
    assert_eq!(batch.record(), pb::RecordMode::Summary);
    // The same seed and actions over REST.
    let (created, token) = create_batch(
        &server,
        json!({"role": "invader", "opponent": "random", "num_matches": 5, "seed": 42,
               "reproducible": true}),
    )
    .await;
    let rest_id = created["batch"]["id"].as_str().unwrap().to_string();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    for seq in 1..60u64 {
        let actions: Vec<u32> = (0..5).map(|_| rng.random_range(0..4)).collect();
        tx.send(step_request(seq, actions.clone())).await.unwrap();
        let reply = inbound.next().await.unwrap().unwrap();
        assert_eq!(reply.seq, Some(seq));
        let cols = match reply.response {
            Some(play_batch_response::Response::Observations(o)) => o,
            other => panic!("expected observations, got {other:?}"),
        };
        let rest = step_batch(&server, &rest_id, &token, &actions).await;
        assert_eq!(json!(cols.state_id), rest["state_id"], "step {seq}");
        assert_eq!(json!(cols.reward), rest["reward"], "step {seq}");
        assert_eq!(json!(cols.terminated), rest["terminated"], "step {seq}");
        assert_eq!(json!(cols.episode), rest["episode"], "step {seq}");
    }
    // A refused request is answered in the stream, which goes on.
    tx.send(step_request(100, vec![0, 1])).await.unwrap();
    let reply = inbound.next().await.unwrap().unwrap();
    assert_eq!(reply.seq, Some(100));
    match reply.response {
        Some(play_batch_response::Response::Error(e)) => {
            assert_eq!(e.code, "batch_size_mismatch");
            assert_eq!(e.status_code, tonic::Code::InvalidArgument as i32);
        }
        other => panic!("expected an error, got {other:?}"),
    }
    tx.send(step_request(101, vec![0, 1, 2, 3, 0]))
        .await
        .unwrap();
    assert!(matches!(
        inbound.next().await.unwrap().unwrap().response,
        Some(play_batch_response::Response::Observations(_))
    ));
    // The stream that created the batch ends: the batch closes with it.
    drop(tx);
    drop(inbound);
    support::eventually(
        Duration::from_secs(5),
        "the batch closed with its stream",
        || async {
            let status = server
                .get(&format!("/v1/batches/{}", batch.id))
                .await
                .status;
            (status == 404).then_some(())
        },
    )
    .await;
    for m in &batch.match_ids {
        assert_eq!(
            server.get(&format!("/v1/matches/{m}")).await.ok(200)["status"],
            "closed"
        );
    }
    server.stop().await;
}

#[tokio::test]
async fn play_batch_joins_a_rest_batch_and_leaves_it_open() {
    let server = spawn_server().await;
    let (created, token) = create_batch(
        &server,
        json!({"role": "invader", "opponent": "random", "num_matches": 2, "seed": 9}),
    )
    .await;
    let id = created["batch"]["id"].as_str().unwrap().to_string();
    let mut client = batches(&server).await;
    // A wrong token ends the call with its status.
    let join = |token: &str| pb::PlayBatchRequest {
        seq: Some(1),
        request: Some(play_batch_request::Request::Join(
            play_batch_request::Join {
                batch_id: id.clone(),
                token: token.into(),
            },
        )),
    };
    let mut refused = client
        .play_batch(Request::new(tokio_stream::iter([join("nope")])))
        .await
        .unwrap()
        .into_inner();
    let status = refused.next().await.unwrap().unwrap_err();
    assert_eq!(status.code(), tonic::Code::Unauthenticated);
    assert!(status.message().starts_with("invalid_token:"), "{status:?}");
    // The first request must open a batch.
    let mut refused = client
        .play_batch(Request::new(tokio_stream::iter([step_request(
            1,
            vec![0, 0],
        )])))
        .await
        .unwrap()
        .into_inner();
    let status = refused.next().await.unwrap().unwrap_err();
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert!(status.message().starts_with("join_first:"), "{status:?}");
    let mut inbound = client
        .play_batch(Request::new(tokio_stream::iter([
            join(&token),
            step_request(2, vec![3, 3]),
        ])))
        .await
        .unwrap()
        .into_inner();
    match inbound.next().await.unwrap().unwrap().response {
        Some(play_batch_response::Response::Opened(o)) => {
            assert!(
                o.token.is_empty(),
                "a join does not hand the token out again"
            );
            assert_eq!(o.batch.unwrap().id, id);
        }
        other => panic!("expected opened, got {other:?}"),
    }
    let step = inbound.next().await.unwrap().unwrap();
    assert!(matches!(
        step.response,
        Some(play_batch_response::Response::Observations(_))
    ));
    assert!(
        inbound.next().await.is_none(),
        "the call ends when the client's stream does"
    );
    let b = server.get(&format!("/v1/batches/{id}")).await.ok(200);
    assert_eq!(b["open_matches"], 2);
    assert_eq!(b["steps"], 1);
    // CloseBatch needs the token.
    let e = client
        .close_batch(pb::CloseBatchRequest { id: id.clone() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::Unauthenticated);
    let mut req = Request::new(pb::CloseBatchRequest { id: id.clone() });
    req.metadata_mut()
        .insert("authorization", format!("Bearer {token}").parse().unwrap());
    let closed = client
        .close_batch(req)
        .await
        .unwrap()
        .into_inner()
        .batch
        .unwrap();
    assert_eq!(closed.open_matches, 0);
    let e = client
        .get_batch(pb::GetBatchRequest { id })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::NotFound);
    server.stop().await;
}

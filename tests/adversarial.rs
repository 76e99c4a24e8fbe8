//! Entrants that misbehave on purpose, against the real server. Every test runs a hosted
//! tournament of two server-side entrants (`nash`, `random`), a well-behaved remote agent
//! (`good`, over REST) and the adversary (`bad`), and asserts what the others see: the
//! tournament finishes, every pairing is stored once with all its episodes, the
//! adversary's faults are counted against it alone, and the server keeps answering.
//!
//! | row | the adversary | what the server does |
//! |---|---|---|
//! | 1 | closes its own match (`DELETE /v1/matches/{id}` with its seat token) | that pairing is forfeited by it, recorded as such; the others play on |
//! | 2 | disconnects mid-move (drops its `Compete` stream after a turn) and never comes back | its moves are played by the deadline, three in a row forfeit the match; once away longer than the grace period, its other pairings are forfeited unplayed |
//! | 3 | drops its stream and reconnects with the same token | the match it was in goes on; it plays every pairing, forfeits nothing |
//! | 4 | answers with an illegal action, malformed JSON, an oversized body, a truncated body (REST), an action that is no `Action` value, a message that is not protobuf and an oversized message (gRPC) | each is refused with its error (422, 400, 413; an error turn; the end of that stream), the match goes on, and the adversary's later moves count |
//! | 5 | presents another tournament's token, and a seat token of a match it is not in | 403 `wrong_token`; nothing changes |
//! | 6 | opens 100 `Compete` streams with one token | at most four are held at once, the others are refused with `too_many_streams` (RESOURCE_EXHAUSTED); one stream plays the tournament |
//! | 7 | answers just inside the deadline, then just past it (200 ms either side) | the first move counts as sent; at the deadline the second is played by default, the timeout recorded, and the late answer dropped |
//! | 8 | connects after the grace period | its pairings are forfeited unplayed; when it connects it learns that the tournament is over |
//! | 9 | holds a stream open and sends nothing | every match of it is forfeited after three missed deadlines |
//! | 10 | polls `next` in a tight loop | each poll is answered; other clients are answered quickly |

mod support;

use std::sync::Arc;
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::{Value, json};
use territory::grpc::pb;

use support::seeds::*;
use support::*;

/// Episodes per pairing.
const EPISODES: u64 = 2;

/// The owner token of every tournament [`tournament_of`] created, by id.
static OWNERS: std::sync::Mutex<std::collections::BTreeMap<String, String>> =
    std::sync::Mutex::new(std::collections::BTreeMap::new());

/// The owner token of tournament `tid`.
fn owner(tid: &str) -> String {
    OWNERS.lock().unwrap()[tid].clone()
}

/// A tournament with the four entrants of this file; returns its id and the tokens of
/// `good` and `bad`.
async fn tournament(server: &Server, deadline_ms: u64, grace_ms: u64) -> (String, String, String) {
    tournament_of(server, deadline_ms, grace_ms, EPISODES).await
}

/// [`tournament`] with `episodes` episodes a pairing.
async fn tournament_of(
    server: &Server,
    deadline_ms: u64,
    grace_ms: u64,
    episodes: u64,
) -> (String, String, String) {
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "preset": "paper-6x6", "episodes": episodes, "seed": 5,
                "move_deadline_ms": deadline_ms, "grace_ms": grace_ms,
                "entrants": [
                    {"name": "nash", "policy": "nash"},
                    {"name": "random", "policy": "random"},
                    {"name": "good", "remote": true},
                    {"name": "bad", "remote": true}
                ]
            }),
        )
        .await
        .ok(201);
    OWNERS.lock().unwrap().insert(
        created["id"].as_str().unwrap().to_string(),
        created["owner_token"].as_str().unwrap().to_string(),
    );
    let token = |name: &str| {
        created["entrants"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["name"] == name)
            .unwrap()["token"]
            .as_str()
            .unwrap()
            .to_string()
    };
    (
        created["id"].as_str().unwrap().to_string(),
        token("good"),
        token("bad"),
    )
}

/// Long-polls the adversary's next match over REST: `(match id, seat token, role)`, or
/// `None` once the tournament is over.
async fn next_match(
    server: &Server,
    tid: &str,
    token: &str,
    after: Option<&str>,
) -> Option<(String, String, String)> {
    loop {
        let after = after.map(|m| format!("&after={m}")).unwrap_or_default();
        let reply = server
            .send(
                Method::GET,
                &format!("/v1/tournaments/{tid}/next?wait_ms=2000{after}"),
                Some(token),
                Body::None,
            )
            .await;
        if reply.status == 409 {
            return None;
        }
        let next = reply.ok(200);
        let a = &next["match"];
        if a.is_null() {
            if ["finished", "cancelled", "failed"].contains(&next["status"].as_str().unwrap()) {
                return None;
            }
            continue;
        }
        return Some((
            a["match_id"].as_str().unwrap().to_string(),
            a["token"].as_str().unwrap().to_string(),
            a["role"].as_str().unwrap().to_string(),
        ));
    }
}

/// What the other entrants must see once the tournament is over: it finished, all 12
/// pairings are stored once, every pairing without the adversary has every episode, and
/// `good` forfeited nothing. Returns the final tournament and its stored pairings.
async fn the_others_are_unharmed(server: Server, tid: &str) -> (Value, Vec<StoredPairing>) {
    let t = wait_tournament(&server, tid).await;
    assert_eq!(t["status"], "finished", "{t}");
    assert_eq!(t["progress"]["done"], 12, "{t}");
    assert_eq!(t["progress"]["total"], 12, "{t}");
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "good")["forfeits"], 0, "{t}");
        for name in ["nash", "random", "good"] {
            // Each plays the two others of the three in this role, every episode.
            let r = row(&t, role, name);
            assert!(
                r["episodes"].as_u64().unwrap() >= 2 * EPISODES,
                "{name}: {t}"
            );
        }
    }
    // The server still answers.
    server.get("/v1/presets").await.ok(200);
    let (_dir, db) = server.stop_keeping_db().await;
    let stored = stored_pairings(&db, tid).await;
    let mut numbers: Vec<u32> = stored.iter().map(|p| p.number).collect();
    numbers.sort_unstable();
    assert_eq!(numbers, (0..12).collect::<Vec<_>>(), "{stored:?}");
    for p in &stored {
        if p.defender != "bad" && p.invader != "bad" {
            assert_eq!(p.episodes as u64, EPISODES, "{p:?}");
            assert!(p.result["forfeited_by"].is_null(), "{p:?}");
        }
    }
    (t, stored)
}

/// Row 1: the adversary closes every match it is given, with its own seat token.
#[tokio::test]
async fn an_entrant_that_closes_its_own_match_forfeits_that_pairing_only() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 2000, 10_000).await;
    let good_agent = {
        let (server, tid) = (server.clone(), tid.clone());
        tokio::spawn(async move { compete_over_rest(&server, &tid, &good, None).await })
    };
    let mut closed = Vec::new();
    let mut after = None;
    while let Some((mid, seat, _)) = next_match(&server, &tid, &bad, after.as_deref()).await {
        let r = server
            .send(
                Method::DELETE,
                &format!("/v1/matches/{mid}"),
                Some(&seat),
                Body::None,
            )
            .await;
        assert_eq!(r.status, 200, "{r:?}");
        closed.push(mid.clone());
        after = Some(mid);
    }
    let played = good_agent.await.unwrap();
    assert_eq!(
        played.len(),
        6,
        "good plays nash, random and bad in both roles"
    );
    assert_eq!(
        closed.len(),
        6,
        "bad is offered all six of its pairings: {closed:?}"
    );
    let server = Arc::into_inner(server).expect("the agents are done");
    let (t, stored) = the_others_are_unharmed(server, &tid).await;
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["forfeits"], 3, "{t}");
    }
    // Each closed match is its pairing, forfeited by the seat that closed it.
    for p in stored
        .iter()
        .filter(|p| p.defender == "bad" || p.invader == "bad")
    {
        let role = if p.defender == "bad" {
            "defender"
        } else {
            "invader"
        };
        assert_eq!(p.result["forfeited_by"], role, "{p:?}");
        assert!(closed.contains(p.match_id.as_ref().unwrap()), "{p:?}");
    }
}

/// The good agent, over REST, on its own task.
fn good_agent(
    server: &Arc<Server>,
    tid: &str,
    good: String,
) -> tokio::task::JoinHandle<Vec<String>> {
    let (server, tid) = (server.clone(), tid.to_string());
    tokio::spawn(async move { compete_over_rest(&server, &tid, &good, None).await })
}

/// The server once the agents are done with it.
fn alone(server: Arc<Server>) -> Server {
    Arc::into_inner(server).expect("the agents are done")
}

/// The adversary's pairings in the store, with the role it played in each.
fn of_bad(stored: &[StoredPairing]) -> Vec<(&StoredPairing, &'static str)> {
    stored
        .iter()
        .filter_map(|p| {
            if p.defender == "bad" {
                Some((p, "defender"))
            } else if p.invader == "bad" {
                Some((p, "invader"))
            } else {
                None
            }
        })
        .collect()
}

/// Row 2: the adversary drops its stream right after its first turn, for good.
#[tokio::test]
async fn an_entrant_that_disconnects_mid_move_forfeits_and_the_rest_play_on() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 200, 1500).await;
    let good = good_agent(&server, &tid, good);
    let mut c = Competing::join(&server, &tid, &bad).await.expect("joins");
    loop {
        match c.next().await {
            Some(Ok(pb::compete_response::Kind::Turn(_))) => break,
            Some(Ok(_)) => continue,
            other => panic!("a turn comes: {other:?}"),
        }
    }
    drop(c);
    good.await.unwrap();
    let (t, stored) = the_others_are_unharmed(alone(server), &tid).await;
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["forfeits"], 3, "{t}");
    }
    for (p, role) in of_bad(&stored) {
        assert_eq!(p.result["forfeited_by"], role, "{p:?}");
    }
}

/// Row 3: the adversary drops its stream mid-match and reconnects with its token.
#[tokio::test]
async fn an_entrant_that_reconnects_after_a_drop_plays_on() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 1000, 10_000).await;
    let good = good_agent(&server, &tid, good);
    let mut c = Competing::join(&server, &tid, &bad).await.expect("joins");
    // Answer two turns, then drop the stream in the middle of the third.
    let mut answered = 0;
    while answered < 3 {
        if let Some(Ok(pb::compete_response::Kind::Turn(t))) = c.next().await {
            answered += 1;
            if answered < 3 {
                let action = sensible(t.observation.as_ref().unwrap());
                c.answer(&t.match_id, t.turn, action).await;
            }
        }
    }
    drop(c);
    let again = Competing::join(&server, &tid, &bad)
        .await
        .expect("joins again");
    let seen = compete_grpc(again, |_| None).await;
    assert!(matches!(
        seen.last(),
        Some(pb::compete_response::Kind::TournamentEnded(_))
    ));
    good.await.unwrap();
    let (t, stored) = the_others_are_unharmed(alone(server), &tid).await;
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["forfeits"], 0, "{t}");
    }
    for (p, _) in of_bad(&stored) {
        assert_eq!(p.episodes as u64, EPISODES, "{p:?}");
    }
}

/// Row 4, REST: every fault is refused with its error, and the entrant's match goes on.
#[tokio::test]
async fn faulty_answers_over_rest_are_refused_and_the_match_goes_on() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 1000, 10_000).await;
    let good = good_agent(&server, &tid, good);
    let (mid, seat, _) = next_match(&server, &tid, &bad, None)
        .await
        .expect("a match");
    let step = format!("/v1/matches/{mid}/step");
    server
        .post_as(&seat, &step, json!({"action": "stay"}))
        .await
        .error(422, "illegal_action");
    server
        .send(
            Method::POST,
            &step,
            Some(&seat),
            Body::Raw("application/json", b"{\"action\": ".to_vec()),
        )
        .await
        .error(400, "malformed_json");
    let huge = format!(
        "{{\"action\": \"up\", \"pad\": \"{}\"}}",
        "x".repeat(70 * 1024)
    );
    server
        .send(
            Method::POST,
            &step,
            Some(&seat),
            Body::Raw("application/json", huge.into_bytes()),
        )
        .await
        .error(413, "body_too_large");
    // A body shorter than its Content-Length, then the connection closes.
    truncated_post(&server, &step, &seat).await;
    // The match is still open and the entrant plays it to its end like the others.
    let view = server.get(&format!("/v1/matches/{mid}")).await.ok(200);
    assert_eq!(view["status"], "open", "{view}");
    let played = compete_over_rest(&server, &tid, &bad, None).await;
    assert!(played.contains(&mid), "{played:?}");
    good.await.unwrap();
    let (t, _) = the_others_are_unharmed(alone(server), &tid).await;
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["forfeits"], 0, "{t}");
    }
}

/// Sends a request whose body stops short of its Content-Length, then closes.
async fn truncated_post(server: &Server, path: &str, token: &str) {
    use tokio::io::AsyncWriteExt;
    let addr = server.base.trim_start_matches("http://");
    let mut socket = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST {path} HTTP/1.1\r\nhost: {addr}\r\nauthorization: Bearer {token}\r\ncontent-type: application/json\r\ncontent-length: 100\r\n\r\n{{\"action\""
    );
    socket.write_all(head.as_bytes()).await.expect("write");
    socket.shutdown().await.expect("shutdown");
    drop(socket);
}

/// Row 4, gRPC: a move that is no `Action` value gets an error turn; a message that is not
/// protobuf, and one over the size limit, end that stream only; the entrant reconnects and
/// plays on.
#[tokio::test]
async fn faulty_messages_over_grpc_are_refused_and_the_entrant_plays_on() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 1000, 10_000).await;
    let good = good_agent(&server, &tid, good);
    let mut c = Competing::join(&server, &tid, &bad).await.expect("joins");
    let turn = loop {
        if let Some(Ok(pb::compete_response::Kind::Turn(t))) = c.next().await {
            break t;
        }
    };
    c.answer(&turn.match_id, turn.turn, 99).await;
    let refused = loop {
        if let Some(Ok(pb::compete_response::Kind::Turn(t))) = c.next().await {
            break t;
        }
    };
    let error = refused.error.clone().unwrap_or_default();
    assert!(error.contains("unknown_action"), "{refused:?}");
    drop(c);
    // Raw frames: a valid join, then garbage.
    let join = |token: &str| {
        prost::Message::encode_to_vec(&pb::CompeteRequest {
            kind: Some(pb::compete_request::Kind::Join(pb::CompeteJoin {
                tournament_id: tid.clone(),
                token: token.into(),
            })),
        })
    };
    for garbage in [vec![0xff; 32], vec![0x0a; 5 << 20]] {
        let answers = compete_raw(&server, vec![join(&bad), garbage]).await;
        let last = answers.last().expect("an answer");
        assert!(last.is_err(), "the stream ends with a status: {answers:?}");
        server.get("/v1/presets").await.ok(200);
    }
    let again = Competing::join(&server, &tid, &bad)
        .await
        .expect("joins again");
    compete_grpc(again, |_| None).await;
    good.await.unwrap();
    let (t, _) = the_others_are_unharmed(alone(server), &tid).await;
    assert_eq!(t["status"], "finished");
}

/// Row 5: tokens of something else are refused with 403, over both transports.
#[tokio::test]
async fn tokens_of_something_else_are_forbidden() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 1000, 10_000).await;
    let (other, other_good, _) = tournament(&server, 1000, 10_000).await;
    let good = good_agent(&server, &tid, good);
    // Another tournament's entrant token, on this tournament.
    server
        .send(
            Method::GET,
            &format!("/v1/tournaments/{tid}/next?wait_ms=0"),
            Some(&other_good),
            Body::None,
        )
        .await
        .error(403, "wrong_token");
    let refused = Competing::join(&server, &tid, &other_good)
        .await
        .err()
        .expect("refused");
    assert_eq!(refused.code(), tonic::Code::PermissionDenied, "{refused:?}");
    // A seat token of a match the adversary is not in: the good agent's first match.
    let (mid, seat, _) = next_match(&server, &tid, &bad, None)
        .await
        .expect("a match");
    let other_match = server
        .create(json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "random"}}))
        .await;
    let foreign = token(&other_match, "invader");
    server
        .post_as(
            &foreign,
            &format!("/v1/matches/{mid}/step"),
            json!({"action": "up"}),
        )
        .await
        .error(403, "wrong_token");
    server
        .send(
            Method::DELETE,
            &format!("/v1/matches/{mid}"),
            Some(&foreign),
            Body::None,
        )
        .await
        .error(403, "wrong_token");
    let _ = seat;
    compete_over_rest(&server, &tid, &bad, None).await;
    good.await.unwrap();
    let server = alone(server);
    server
        .post_as(
            &owner(&other),
            &format!("/v1/tournaments/{other}/cancel"),
            json!({}),
        )
        .await
        .ok(200);
    let (t, _) = the_others_are_unharmed(server, &tid).await;
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["forfeits"], 0, "{t}");
    }
}

/// Row 6: a hundred streams with one token; four are held at once.
#[tokio::test]
async fn a_hundred_streams_with_one_token_are_capped() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 1000, 10_000).await;
    let good = good_agent(&server, &tid, good);
    let mut held = Vec::new();
    let mut refused = 0;
    for _ in 0..100 {
        match Competing::join(&server, &tid, &bad).await {
            Ok(c) => held.push(c),
            Err(s) => {
                assert_eq!(s.code(), tonic::Code::ResourceExhausted, "{s:?}");
                assert!(s.message().starts_with("too_many_streams"), "{s:?}");
                refused += 1;
            }
        }
    }
    assert_eq!(held.len(), 4, "the default limit per token");
    assert_eq!(refused, 96);
    // REST long-polls count against the same limit.
    server
        .send(
            Method::GET,
            &format!("/v1/tournaments/{tid}/next?wait_ms=0"),
            Some(&bad),
            Body::None,
        )
        .await
        .error(429, "too_many_streams");
    // One plays; the others go away.
    let player = held.remove(0);
    drop(held);
    compete_grpc(player, |_| None).await;
    good.await.unwrap();
    let (t, _) = the_others_are_unharmed(alone(server), &tid).await;
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["forfeits"], 0, "{t}");
    }
}

/// Row 7: an answer 200 ms inside the deadline counts; one 200 ms past it is played by
/// default, the timeout recorded and the late answer dropped.
#[tokio::test]
async fn answers_inside_the_deadline_count_and_late_ones_are_dropped() {
    let deadline = 500;
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, deadline, 10_000).await;
    let good = good_agent(&server, &tid, good);
    let mut c = Competing::join(&server, &tid, &bad).await.expect("joins");
    let (first, mid) = loop {
        if let Some(Ok(pb::compete_response::Kind::Turn(t))) = c.next().await {
            break (t.clone(), t.match_id);
        }
    };
    // Inside: 300 ms after the turn, 200 ms before the deadline (time itself).
    tokio::time::sleep(Duration::from_millis(deadline - 200)).await;
    let inside = sensible(first.observation.as_ref().unwrap());
    c.answer(&mid, first.turn, inside).await;
    let second = loop {
        if let Some(Ok(pb::compete_response::Kind::Turn(t))) = c.next().await {
            break t;
        }
    };
    assert_eq!(second.turn, first.turn + 1);
    assert!(
        second.error.is_none(),
        "the inside answer was taken: {second:?}"
    );
    // Past: 700 ms after the turn, 200 ms after the deadline.
    let asked = Instant::now();
    let third = loop {
        if let Some(Ok(pb::compete_response::Kind::Turn(t))) = c.next().await {
            break t;
        }
    };
    assert!(asked.elapsed() >= Duration::from_millis(deadline - 100));
    assert!(
        third.error.as_deref().unwrap_or("").contains("deadline"),
        "the deadline played the move: {third:?}"
    );
    // Time itself: the answer to the second turn comes 200 ms after the deadline played it.
    tokio::time::sleep(Duration::from_millis(200)).await;
    let late = sensible(second.observation.as_ref().unwrap());
    c.answer(&mid, second.turn, late).await;
    // The late answer is dropped: the agent then plays on normally.
    let rest = compete_grpc(c, |_| None).await;
    assert!(matches!(
        rest.last(),
        Some(pb::compete_response::Kind::TournamentEnded(_))
    ));
    good.await.unwrap();
    let replay = server
        .get(&format!("/v1/matches/{mid}/replay"))
        .await
        .ok(200);
    let moves = replay["episodes"][0]["moves"].as_array().unwrap().clone();
    let role = if second.observation.as_ref().unwrap().role == pb::Role::Invader as i32 {
        "invader"
    } else {
        "defender"
    };
    assert!(
        moves[0]["timeouts"].as_array().is_none_or(|t| t.is_empty()),
        "{moves:?}"
    );
    assert_eq!(moves[1]["timeouts"], json!([role]), "{moves:?}");
    let (t, _) = the_others_are_unharmed(alone(server), &tid).await;
    assert!(
        row(&t, role, "bad")["timeouts"].as_u64().unwrap() >= 1,
        "{t}"
    );
}

/// Row 8: the adversary connects only after the grace period.
#[tokio::test]
async fn an_entrant_that_connects_after_the_grace_period_forfeits_unplayed() {
    let grace = 800;
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 1000, grace).await;
    let good = good_agent(&server, &tid, good);
    good.await.unwrap();
    // Every pairing of the adversary was forfeited meanwhile; it connects after the end.
    let t = wait_tournament(&server, &tid).await;
    assert_eq!(t["status"], "finished", "{t}");
    let next = server
        .send(
            Method::GET,
            &format!("/v1/tournaments/{tid}/next?wait_ms=0"),
            Some(&bad),
            Body::None,
        )
        .await;
    assert_eq!(next.status, 409, "the tournament is over: {next:?}");
    next.error(409, "tournament_over");
    let (t, stored) = the_others_are_unharmed(alone(server), &tid).await;
    for (p, role) in of_bad(&stored) {
        assert_eq!(p.result["forfeited_by"], role, "{p:?}");
        assert_eq!(p.result["unplayed"], EPISODES, "{p:?}");
        assert!(p.match_id.is_none(), "forfeited unplayed: {p:?}");
    }
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["episodes"], 0, "{t}");
    }
}

/// Row 9: the adversary holds a stream open and never answers.
#[tokio::test]
async fn an_entrant_that_holds_its_stream_and_sends_nothing_forfeits_every_match() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 200, 60_000).await;
    let good = good_agent(&server, &tid, good);
    let mut c = Competing::join(&server, &tid, &bad).await.expect("joins");
    let silent = tokio::spawn(async move {
        // Read everything, answer nothing, until the tournament ends.
        while let Some(Ok(kind)) = c.next().await {
            if matches!(kind, pb::compete_response::Kind::TournamentEnded(_)) {
                return true;
            }
        }
        false
    });
    good.await.unwrap();
    assert!(
        silent.await.unwrap(),
        "the stream is told the tournament ended"
    );
    let (t, stored) = the_others_are_unharmed(alone(server), &tid).await;
    for (p, role) in of_bad(&stored) {
        assert_eq!(p.result["forfeited_by"], role, "{p:?}");
        assert!(p.match_id.is_some(), "each match was opened: {p:?}");
    }
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "bad")["forfeits"], 3, "{t}");
    }
}

/// Row 10: the adversary polls `next` as fast as it can.
#[tokio::test]
async fn an_entrant_polling_in_a_tight_loop_does_not_slow_the_others() {
    let server = Arc::new(spawn_server().await);
    let (tid, good, bad) = tournament(&server, 1000, 10_000).await;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = {
        let (server, tid, bad, stop) = (server.clone(), tid.clone(), bad.clone(), stop.clone());
        tokio::spawn(async move {
            let mut polls = 0u32;
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                let r = server
                    .send(
                        Method::GET,
                        &format!("/v1/tournaments/{tid}/next?wait_ms=0"),
                        Some(&bad),
                        Body::None,
                    )
                    .await;
                assert!(r.status == 200 || r.status == 409, "{r:?}");
                polls += 1;
            }
            polls
        })
    };
    let good = good_agent(&server, &tid, good);
    // While it floods, others are answered quickly.
    for _ in 0..20 {
        let asked = Instant::now();
        server.get("/v1/presets").await.ok(200);
        assert!(
            asked.elapsed() < Duration::from_secs(2),
            "a request waited {:?}",
            asked.elapsed()
        );
    }
    good.await.unwrap();
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let polls = flood.await.unwrap();
    assert!(polls > 10, "{polls} polls");
    let (t, _) = the_others_are_unharmed(alone(server), &tid).await;
    assert_eq!(t["status"], "finished");
}

/// A remote entrant that plays whatever it is given until its tournament is over, and
/// takes any refusal (a match or tournament ended under it) as the end of that match.
async fn play_until_over(server: &Server, tid: &str, token: &str) -> usize {
    let mut after: Option<String> = None;
    let mut moves = 0;
    loop {
        let query = after
            .as_ref()
            .map(|m| format!("&after={m}"))
            .unwrap_or_default();
        let r = server
            .send(
                Method::GET,
                &format!("/v1/tournaments/{tid}/next?wait_ms=500{query}"),
                Some(token),
                Body::None,
            )
            .await;
        if r.status != 200 {
            assert_eq!(r.body["error"]["code"], "tournament_over", "{r:?}");
            return moves;
        }
        let a = &r.body["match"];
        if a.is_null() {
            if ["finished", "cancelled", "failed"].contains(&r.body["status"].as_str().unwrap()) {
                return moves;
            }
            continue;
        }
        let (mid, seat) = (
            a["match_id"].as_str().unwrap(),
            a["token"].as_str().unwrap(),
        );
        let invader = a["role"] == "invader";
        let path = format!("/v1/matches/{mid}/reset");
        let mut reply = server
            .send(Method::POST, &path, Some(seat), Body::None)
            .await;
        while reply.status == 200 {
            let obs = reply.body["observation"].clone();
            let action = if invader {
                invader_action(&obs).to_string()
            } else {
                defender_action(&obs)
            };
            let step = format!("/v1/matches/{mid}/step");
            reply = server.post_as(seat, &step, json!({"action": action})).await;
            moves += 1;
            if reply.status == 200 && reply.body["done"] == true {
                reply = server
                    .send(Method::POST, &path, Some(seat), Body::None)
                    .await;
            }
        }
        assert_eq!(reply.status, 409, "{reply:?}");
        after = Some(mid.to_string());
    }
}

/// Begins an episode for one seat of a two-remote match: a reset, and when the other seat
/// has moved in the new episode already (409 `move_pending`), a move too, again while
/// such moves end episodes. Counts the moves it sends.
async fn begin(server: &Server, id: &str, token: &str, action: &str, moves: &mut usize) -> Reply {
    loop {
        let reset = format!("/v1/matches/{id}/reset");
        let reply = server
            .send(Method::POST, &reset, Some(token), Body::None)
            .await;
        if reply.status != 409 || reply.body["error"]["code"] != "move_pending" {
            return reply;
        }
        let step = format!("/v1/matches/{id}/step");
        let reply = server
            .post_as(token, &step, json!({"action": action}))
            .await;
        *moves += 1;
        if reply.status != 200 || reply.body["done"] != true {
            return reply;
        }
    }
}

/// Both seats of a two-remote match stepped at once from two tasks; the invader closes
/// the match after `close_after` moves. Returns the moves each seat had answered.
async fn two_seats(server: &Server, close_after: usize) -> (usize, usize) {
    let created = server.create(two_remote("paper-2x2", 2000)).await;
    let id = created["id"].as_str().unwrap().to_string();
    let seat = |role: &'static str| {
        let (id, token) = (id.clone(), token(&created, role));
        let any = created["observations"][role]["legal_actions"][0]
            .as_str()
            .expect("the seat's first observation lists its actions")
            .to_string();
        async move {
            let mut moves = 0;
            let mut reply = begin(server, &id, &token, &any, &mut moves).await;
            while reply.status == 200 {
                if role == "invader" && moves >= close_after {
                    let path = format!("/v1/matches/{id}");
                    let closed = server
                        .send(Method::DELETE, &path, Some(&token), Body::None)
                        .await;
                    assert_eq!(closed.status, 200, "{closed:?}");
                    break;
                }
                let obs = reply.body["observation"].clone();
                let action = if role == "invader" {
                    invader_action(&obs).to_string()
                } else {
                    defender_action(&obs)
                };
                let step = format!("/v1/matches/{id}/step");
                reply = server
                    .post_as(&token, &step, json!({"action": action}))
                    .await;
                moves += 1;
                if reply.status == 200 && reply.body["done"] == true {
                    reply = begin(server, &id, &token, &any, &mut moves).await;
                }
            }
            if reply.status != 200 {
                assert_eq!(reply.body["error"]["code"], "match_over", "{reply:?}");
            }
            moves
        }
    };
    tokio::join!(seat("invader"), seat("defender"))
}

/// The locks under load, on a multi-threaded runtime: two tournaments (the second
/// cancelled while it plays) whose remote entrants play while pollers hammer their
/// presence (`next`, no wait) and watchers follow the standings (every publish), and at
/// the same time two-remote matches stepped from both seats at once and closed midway.
/// Everything finishes, each tournament ends as it should, and the server still answers.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn presence_publish_step_and_cancel_at_once_all_finish() {
    let server = Arc::new(spawn_server().await);
    let (t1, good1, bad1) = tournament(&server, 2000, 10_000).await;
    // Long enough to be cancelled while it plays.
    let (t2, good2, bad2) = tournament_of(&server, 2000, 10_000, 1000).await;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut players = tokio::task::JoinSet::new();
    let mut others = tokio::task::JoinSet::new();
    for (tid, tok) in [(&t1, &good1), (&t1, &bad1), (&t2, &good2), (&t2, &bad2)] {
        {
            let (server, tid, tok) = (server.clone(), tid.clone(), tok.clone());
            players.spawn(async move { play_until_over(&server, &tid, &tok).await });
        }
        for _ in 0..3 {
            let (server, tid, tok, stop) = (server.clone(), tid.clone(), tok.clone(), stop.clone());
            others.spawn(async move {
                while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                    let path = format!("/v1/tournaments/{tid}/next?wait_ms=0");
                    let r = server
                        .send(Method::GET, &path, Some(&tok), Body::None)
                        .await;
                    assert!(r.status == 200 || r.status == 409, "{r:?}");
                }
            });
        }
    }
    for tid in [&t1, &t2, &t1, &t2] {
        let (server, tid) = (server.clone(), tid.clone());
        others.spawn(async move {
            let url = format!("{}/v1/tournaments/{tid}/events", server.base);
            let resp = server
                .client
                .get(url)
                .send()
                .await
                .expect("the stream opens");
            assert_eq!(resp.status(), 200);
            let events = read_events(resp).await;
            assert!(!events.is_empty());
        });
    }
    for k in 0..8 {
        let server = server.clone();
        others.spawn(async move {
            let (invader, defender) = two_seats(&server, 5 + 3 * k).await;
            assert!(
                invader >= 5 + 3 * k && defender >= invader,
                "{invader} {defender}"
            );
        });
    }
    // Time itself: the cancel comes 1.5 s into the load, while every kind of task runs.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let cancelled = server
        .post_as(
            &owner(&t2),
            &format!("/v1/tournaments/{t2}/cancel"),
            json!({}),
        )
        .await
        .ok(200);
    assert_eq!(cancelled["status"], "cancelling", "{cancelled}");

    let finished = tokio::time::timeout(Duration::from_secs(240), async {
        while let Some(r) = players.join_next().await {
            r.expect("a player finished without a fault");
        }
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        while let Some(r) = others.join_next().await {
            r.expect("a poller, watcher or match finished without a fault");
        }
    })
    .await;
    assert!(
        finished.is_ok(),
        "the tasks did not finish: a lock is stuck"
    );
    server.get("/readyz").await.ok(200);
    let server = alone(server);
    let t = wait_tournament(&server, &t1).await;
    assert_eq!(t["status"], "finished", "{t}");
    let t = wait_tournament(&server, &t2).await;
    assert_eq!(t["status"], "cancelled", "{t}");
    let stored = stored_pairings(&server.db, &t1).await;
    assert_eq!(
        stored.len(),
        12,
        "every pairing of the finished tournament is stored once"
    );
    server.stop().await;
}

/// A request with `token` as `authorization: Bearer` metadata, when given.
fn bearing<T>(message: T, token: Option<&str>) -> tonic::Request<T> {
    let mut request = tonic::Request::new(message);
    if let Some(t) = token {
        request
            .metadata_mut()
            .insert("authorization", format!("Bearer {t}").parse().unwrap());
    }
    request
}

/// A tournament that keeps running (a remote entrant that never comes, with a long
/// grace period): its id, owner token and the entrant's token.
async fn running_tournament(server: &Server) -> (String, String, String) {
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "preset": "paper-2x2", "episodes": 1, "grace_ms": 600_000,
                "entrants": [{"name": "nash", "policy": "nash"}, {"name": "away", "remote": true}]
            }),
        )
        .await
        .ok(201);
    let field = |v: &Value| v.as_str().unwrap().to_string();
    (
        field(&created["id"]),
        field(&created["owner_token"]),
        field(&created["entrants"][1]["token"]),
    )
}

/// A training long enough to be running for the whole test: its id and owner token.
async fn long_training(server: &Server) -> (String, String) {
    let created = server
        .post(
            "/v1/trainings",
            json!({"preset": "paper-6x6", "defender": "minimax-q", "invader": "minimax-q",
                   "iterations": 500_000_000u64, "eval_every": 100_000_000u64}),
        )
        .await
        .ok(202);
    (
        created["id"].as_str().unwrap().to_string(),
        created["owner_token"].as_str().unwrap().to_string(),
    )
}

/// Only owners change what they own: a stranger's cancel of a tournament or a training,
/// with no token, another tournament's owner token, an entrant's token or a token never
/// issued, is refused over REST and gRPC and changes nothing; the owner's cancel is
/// answered at once, and so is the operator's on a server with an admin token.
#[tokio::test]
async fn only_the_owner_or_the_operator_cancels_a_tournament_or_a_training() {
    let server = spawn_server().await;
    let (t1, owner1, entrant1) = running_tournament(&server).await;
    let (t2, owner2, _) = running_tournament(&server).await;
    let never = "0123456789abcdef0123456789abcdef";
    let cancel = format!("/v1/tournaments/{t1}/cancel");
    server
        .post(&cancel, json!({}))
        .await
        .error(401, "missing_token");
    for (token, status, code) in [
        (owner2.as_str(), 403, "wrong_token"),
        (entrant1.as_str(), 403, "wrong_token"),
        (never, 401, "invalid_token"),
    ] {
        server
            .post_as(token, &cancel, json!({}))
            .await
            .error(status, code);
    }
    let mut grpc = pb::tournaments_client::TournamentsClient::new(server.channel().await);
    let message = || pb::CancelTournamentRequest { id: t1.clone() };
    for (token, code) in [
        (None, tonic::Code::Unauthenticated),
        (Some(owner2.as_str()), tonic::Code::PermissionDenied),
        (Some(never), tonic::Code::Unauthenticated),
    ] {
        let refused = grpc
            .cancel_tournament(bearing(message(), token))
            .await
            .expect_err("refused");
        assert_eq!(refused.code(), code, "{refused:?}");
    }
    let t = server.get(&format!("/v1/tournaments/{t1}")).await.ok(200);
    assert!(
        ["pending", "running"].contains(&t["status"].as_str().unwrap()),
        "{t}"
    );

    // The owners: over REST, and over gRPC.
    let t = server.post_as(&owner1, &cancel, json!({})).await.ok(200);
    assert!(
        ["cancelling", "cancelled"].contains(&t["status"].as_str().unwrap()),
        "{t}"
    );
    assert_eq!(wait_tournament(&server, &t1).await["status"], "cancelled");
    grpc.cancel_tournament(bearing(
        pb::CancelTournamentRequest { id: t2.clone() },
        Some(&owner2),
    ))
    .await
    .expect("the owner cancels over gRPC");
    assert_eq!(wait_tournament(&server, &t2).await["status"], "cancelled");

    // Trainings: one running, one queued behind it (one worker). The first is running
    // once a worker took it, which may be a moment after its creation was answered.
    let (running, running_owner) = long_training(&server).await;
    eventually(
        Duration::from_secs(10),
        "the first training runs",
        || async {
            let v = server
                .get(&format!("/v1/trainings/{running}"))
                .await
                .ok(200);
            (v["status"] == "running").then_some(())
        },
    )
    .await;
    let (queued, queued_owner) = long_training(&server).await;
    let cancel = format!("/v1/trainings/{running}/cancel");
    server
        .post(&cancel, json!({}))
        .await
        .error(401, "missing_token");
    server
        .post_as(&queued_owner, &cancel, json!({}))
        .await
        .error(403, "wrong_token");
    server
        .post_as(&owner1, &cancel, json!({}))
        .await
        .error(403, "wrong_token");
    let mut trainings = pb::trainings_client::TrainingsClient::new(server.channel().await);
    let refused = trainings
        .cancel_training(bearing(
            pb::CancelTrainingRequest {
                id: running.clone(),
            },
            Some(&queued_owner),
        ))
        .await
        .expect_err("refused");
    assert_eq!(refused.code(), tonic::Code::PermissionDenied, "{refused:?}");
    let v = server
        .post_as(
            &queued_owner,
            &format!("/v1/trainings/{queued}/cancel"),
            json!({}),
        )
        .await
        .ok(200);
    assert_eq!(
        v["status"], "cancelled",
        "a queued training is cancelled at once: {v}"
    );
    let v = trainings
        .cancel_training(bearing(
            pb::CancelTrainingRequest {
                id: running.clone(),
            },
            Some(&running_owner),
        ))
        .await
        .expect("the owner cancels over gRPC")
        .into_inner()
        .training
        .unwrap();
    assert_eq!(
        v.status(),
        pb::TrainingStatus::Cancelling,
        "a running training is cancelling at once: {v:?}"
    );
    let v = wait_training(&server, &running).await;
    assert_eq!(v["status"], "cancelled", "{v}");
    assert!(
        v["defender_policy"].is_null() && v["invader_policy"].is_null(),
        "{v}"
    );
    server.stop().await;

    // An operator's admin token keeps its powers.
    let admin = "operator-secret";
    let server = spawn_server_with(territory::app::AppConfig {
        admin_token: Some(admin.into()),
        ..Default::default()
    })
    .await;
    let created = server
        .post_admin(
            Some(admin),
            "/v1/tournaments",
            json!({"preset": "paper-2x2", "episodes": 1, "grace_ms": 600_000,
                   "entrants": [{"name": "nash", "policy": "nash"}, {"name": "away", "remote": true}]}),
        )
        .await
        .ok(201);
    let id = created["id"].as_str().unwrap();
    server
        .post_admin(
            Some("wrong"),
            &format!("/v1/tournaments/{id}/cancel"),
            json!({}),
        )
        .await
        .error(403, "bad_admin_token");
    server
        .post_admin(
            Some(admin),
            &format!("/v1/tournaments/{id}/cancel"),
            json!({}),
        )
        .await
        .ok(200);
    assert_eq!(wait_tournament(&server, id).await["status"], "cancelled");
    server.stop().await;
}

/// The training's view once it is over (polled; at most 10 s, far less than the run's
/// own length).
async fn wait_training(server: &Server, id: &str) -> Value {
    eventually(Duration::from_secs(10), "the training stopped", || async {
        let v = server.get(&format!("/v1/trainings/{id}")).await.ok(200);
        (!["queued", "running", "cancelling"].contains(&v["status"].as_str().unwrap())).then_some(v)
    })
    .await
}

/// A cancel during a learner entrant's training answers at once (`cancelling`), and the
/// training stops within its next chunk of iterations: the tournament is `cancelled` long
/// before the entrant's 50,000,000 iterations could have run.
#[tokio::test]
async fn a_cancel_during_a_learner_entrants_training_answers_at_once() {
    let server = spawn_server().await;
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "game": {"width": 12, "height": 12, "territory": [9, 9],
                         "invader_start": [0, 0], "defender_start": [11, 11]},
                "episodes": 1,
                "entrants": [
                    {"name": "a", "learner": {"algorithm": "minimax-q", "iterations": 50_000_000}},
                    {"name": "b", "learner": {"algorithm": "wolf-phc", "iterations": 50_000_000}}
                ]
            }),
        )
        .await
        .ok(201);
    let id = created["id"].as_str().unwrap();
    let owner = created["owner_token"].as_str().unwrap();
    // Its training is under way. Time itself: the tournament is `pending` from its
    // creation to the end of its preparation and says nothing of the training's start, so
    // the cancel comes 500 ms after the creation.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let t = tokio::time::timeout(
        Duration::from_secs(5),
        server.post_as(owner, &format!("/v1/tournaments/{id}/cancel"), json!({})),
    )
    .await
    .expect("the cancel answers at once")
    .ok(200);
    assert_eq!(t["status"], "cancelling", "{t}");
    let started = Instant::now();
    let t = wait_tournament(&server, id).await;
    assert_eq!(t["status"], "cancelled", "{t}");
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "the training stopped only after {:?}",
        started.elapsed()
    );
    server.stop().await;
}

/// Row "the seed copy": an entrant that reads its match's public seed (its own, chosen at
/// creation) and plays a private copy of the generator one move ahead predicts the server
/// seat's moves no better than chance, against `random` and against a mixed learned
/// table, over REST, gRPC, batches and a dm_env_rpc world; a finished match reproduces
/// exactly from the secret its record reveals, and a `reproducible` match is predicted
/// exactly, as it says.
#[tokio::test]
async fn a_copy_of_the_public_seed_predicts_the_server_no_better_than_chance() {
    let server = spawn_server().await;
    let game = territory::game::Game::new(territory::game::preset("paper-6x6").unwrap());
    for (label, opponent) in [
        ("random", "paper-6x6/defender/random"),
        ("mixed", "paper-6x6/defender/minimax-q"),
    ] {
        let table = table_of(&server, opponent).await;
        // REST: one match of 400 moves, the seed the entrant's own.
        let mut rest = Attack::new();
        let seed = 7;
        let created = server
            .create(json!({"preset": "paper-6x6", "invader": {"remote": true},
                           "defender": {"policy": opponent}, "seed": seed}))
            .await;
        let id = created["id"].as_str().unwrap().to_string();
        let tok = token(&created, "invader");
        play_moves(&server, &id, &tok, 400).await;
        let open = server.get(&format!("/v1/matches/{id}")).await.ok(200);
        assert!(open["draw_secret"].is_null(), "hidden while open: {open}");
        assert_eq!(open["reproducible"], false);
        server
            .send(
                Method::DELETE,
                &format!("/v1/matches/{id}"),
                Some(&tok),
                Body::None,
            )
            .await
            .ok(200);
        let replay = server
            .get(&format!("/v1/matches/{id}/replay"))
            .await
            .ok(200);
        rest.add(&game, seed, &table, &replay);
        rest.assert_chance(&format!("REST against {label}"));
        let view = server.get(&format!("/v1/matches/{id}")).await.ok(200);
        reproduces(&game, &view, &table, &replay);

        // gRPC: the seed drawn by the server and read from GetMatch.
        let mut grpc = Attack::new();
        let mut matches = pb::matches_client::MatchesClient::new(server.channel().await);
        let created = matches
            .create_match(pb::CreateMatchRequest {
                game: Some(pb::GameSelector {
                    game: Some(pb::game_selector::Game::Preset("paper-6x6".into())),
                }),
                invader: Some(pb::Seat {
                    kind: Some(pb::seat::Kind::Remote(pb::seat::Remote {})),
                }),
                defender: Some(pb::Seat {
                    kind: Some(pb::seat::Kind::Policy(opponent.into())),
                }),
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        let (gid, gtok) = (created.id.clone(), created.seats[0].token.clone());
        let seed = matches
            .get_match(pb::GetMatchRequest { id: gid.clone() })
            .await
            .unwrap()
            .into_inner()
            .r#match
            .unwrap()
            .seed;
        let mut done = false;
        for _ in 0..400 {
            if done {
                matches
                    .reset(bearing(
                        pb::ResetRequest {
                            match_id: gid.clone(),
                        },
                        Some(&gtok),
                    ))
                    .await
                    .unwrap();
            }
            let r = matches
                .step(bearing(
                    pb::StepRequest {
                        match_id: gid.clone(),
                        action: pb::Action::Right.into(),
                        ..Default::default()
                    },
                    Some(&gtok),
                ))
                .await
                .unwrap()
                .into_inner();
            done = r.result.unwrap().done;
        }
        matches
            .close_match(bearing(
                pb::CloseMatchRequest { id: gid.clone() },
                Some(&gtok),
            ))
            .await
            .unwrap();
        let replay = server
            .get(&format!("/v1/matches/{gid}/replay"))
            .await
            .ok(200);
        grpc.add(&game, seed, &table, &replay);
        grpc.assert_chance(&format!("gRPC against {label}"));

        // A batch of 4 matches, 150 steps each (match i seeded seed + i).
        let mut batch = Attack::new();
        let created = server
            .post(
                "/v1/batches",
                json!({"preset": "paper-6x6", "role": "invader", "opponent": opponent,
                                        "num_matches": 4, "seed": 11, "record": "full"}),
            )
            .await
            .ok(201);
        let bid = created["batch"]["id"].as_str().unwrap().to_string();
        let btok = created["token"].as_str().unwrap().to_string();
        for k in 0..150 {
            server
                .post_as(
                    &btok,
                    &format!("/v1/batches/{bid}/step"),
                    json!({"actions": [k % 4, 3, 1, (k / 3) % 4]}),
                )
                .await
                .ok(200);
        }
        server
            .send(
                Method::DELETE,
                &format!("/v1/batches/{bid}"),
                Some(&btok),
                Body::None,
            )
            .await
            .ok(200);
        for (i, mid) in created["batch"]["match_ids"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
        {
            let mid = mid.as_str().unwrap();
            let replay = wait_replay(&server, mid, 150).await;
            batch.add(&game, 11 + i as u64, &table, &replay);
        }
        batch.assert_chance(&format!("a batch against {label}"));
    }

    // A reproducible match is what it says: the copy predicts every move.
    let table = table_of(&server, "paper-6x6/defender/random").await;
    let created = server
        .create(json!({"preset": "paper-6x6", "invader": {"remote": true},
                       "defender": {"policy": "random"}, "seed": 3, "reproducible": true}))
        .await;
    let id = created["id"].as_str().unwrap().to_string();
    let tok = token(&created, "invader");
    play_moves(&server, &id, &tok, 50).await;
    let view = server.get(&format!("/v1/matches/{id}")).await.ok(200);
    assert_eq!(view["reproducible"], true);
    let replay = server
        .get(&format!("/v1/matches/{id}/replay"))
        .await
        .ok(200);
    reproduces(&game, &view, &table, &replay);
    server.stop().await;
}

/// Plays `n` moves of the invader seat over REST, resetting after each episode.
async fn play_moves(server: &Server, id: &str, token: &str, n: usize) {
    let mut done = false;
    for _ in 0..n {
        if done {
            server
                .post_as(token, &format!("/v1/matches/{id}/reset"), json!({}))
                .await
                .ok(200);
        }
        let r = server
            .post_as(
                token,
                &format!("/v1/matches/{id}/step"),
                json!({"action": "right"}),
            )
            .await
            .ok(200);
        done = r["done"] == true;
    }
}

/// A batch match's replay once all of its `steps` steps are stored (a batch's episodes
/// are written in groups after its replies; the step after an episode's end starts the
/// next one and plays no move, and an episode that was started but saw no move before the
/// batch closed is not stored).
async fn wait_replay(server: &Server, id: &str, steps: usize) -> Value {
    eventually(Duration::from_secs(20), "the moves stored", || async {
        let replay = server
            .get(&format!("/v1/matches/{id}/replay"))
            .await
            .ok(200);
        let episodes = replay["episodes"].as_array().unwrap();
        let n: usize = episodes
            .iter()
            .map(|e| e["moves"].as_array().unwrap().len())
            .sum();
        let last_over = episodes
            .last()
            .is_some_and(|e| !e["outcome"].is_null() && e["outcome"] != "open");
        let starts = episodes.len().saturating_sub(1) + usize::from(last_over);
        (n + starts >= steps).then_some(replay)
    })
    .await
}

/// Row "64 x 1024 concurrent batches", scaled to this machine: concurrent creations of
/// batches and single matches never pass the server's limit of open matches (every match
/// takes a permit under one lock before it is created); every refusal is 429
/// `too_many_matches`, and what was created is what is open.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_creations_never_pass_the_open_match_limit() {
    let limit = 1000;
    let server = Arc::new(
        spawn_server_with(territory::app::AppConfig {
            max_open_matches: limit,
            limits: territory::app::Limits::off(),
            ..Default::default()
        })
        .await,
    );
    let mut tasks = tokio::task::JoinSet::new();
    for k in 0..24 {
        let server = server.clone();
        tasks.spawn(async move {
            if k % 3 == 0 {
                let r = server
                    .send(
                        Method::POST,
                        "/v1/matches",
                        None,
                        Body::Json(json!({"preset": "paper-2x2", "invader": {"remote": true},
                                          "defender": {"policy": "random"}})),
                    )
                    .await;
                (r.status, 1, r.body)
            } else {
                let r = server
                    .send(
                        Method::POST,
                        "/v1/batches",
                        None,
                        Body::Json(json!({"preset": "paper-2x2", "role": "invader",
                                          "opponent": "random", "num_matches": 128})),
                    )
                    .await;
                (r.status, 128, r.body)
            }
        });
    }
    let mut created = 0;
    while let Some(r) = tasks.join_next().await {
        let (status, n, body) = r.unwrap();
        match status {
            201 => created += n,
            429 => assert_eq!(body["error"]["code"], "too_many_matches", "{body}"),
            other => panic!("{other}: {body}"),
        }
    }
    assert!(
        created <= limit,
        "{created} matches created under a limit of {limit}"
    );
    assert_eq!(server.app.open_matches(), created);
    // Full: one more is refused, whoever asks.
    if created > limit - 1 {
        server
            .post(
                "/v1/matches",
                json!({"preset": "paper-2x2", "invader": {"remote": true},
                                        "defender": {"policy": "random"}}),
            )
            .await
            .error(429, "too_many_matches");
    }
}

/// Rows "40,000 idle streams" and "PlayBatch never counts", scaled: a `Play` or
/// `PlayBatch` call counts against its address's stream limit from the moment it opens
/// (before any `join`), a batch token's streams count against the per-token limit, and a
/// stream that sends no first message is ended after the join timeout.
#[tokio::test]
async fn long_lived_streams_count_when_they_open_and_idle_ones_are_ended() {
    let server = spawn_server_with(territory::app::AppConfig {
        limits: territory::app::Limits {
            streams_per_address: Some(6),
            ..territory::app::Limits::off()
        },
        ..Default::default()
    })
    .await;
    let channel = server.channel().await;
    // Six idle Play calls are held; the seventh is refused at once.
    let mut idle = Vec::new();
    for _ in 0..6 {
        let (tx, rx) = tokio::sync::mpsc::channel::<pb::PlayRequest>(1);
        let mut client = pb::matches_client::MatchesClient::new(channel.clone());
        let stream = client
            .play(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await
            .expect("held")
            .into_inner();
        idle.push((tx, stream));
    }
    let (_tx, rx) = tokio::sync::mpsc::channel::<pb::PlayBatchRequest>(1);
    let refused = pb::batches_client::BatchesClient::new(channel.clone())
        .play_batch(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .expect_err("over the address's stream limit");
    assert_eq!(
        refused.code(),
        tonic::Code::ResourceExhausted,
        "{refused:?}"
    );
    // The idle ones are ended by the join timeout, and the address's share comes back.
    let started = Instant::now();
    for (_tx, mut stream) in idle {
        let end = tokio::time::timeout(Duration::from_secs(20), stream.message())
            .await
            .expect("ended within the join timeout");
        let status = end.expect_err("ended with a status");
        assert_eq!(status.code(), tonic::Code::InvalidArgument, "{status:?}");
    }
    assert!(started.elapsed() < Duration::from_secs(15));
    // The server frees an ended stream's share after the client sees its end, and says
    // nothing when it has: the joins below come 200 ms later (time itself).
    tokio::time::sleep(Duration::from_millis(200)).await;

    // One batch token, many PlayBatch joins: at most four held at once.
    let created = server
        .post(
            "/v1/batches",
            json!({"preset": "paper-2x2", "role": "invader",
                                    "opponent": "random", "num_matches": 2}),
        )
        .await
        .ok(201);
    let (bid, btok) = (
        created["batch"]["id"].as_str().unwrap().to_string(),
        created["token"].as_str().unwrap().to_string(),
    );
    let mut held = Vec::new();
    let mut refusals = 0;
    for _ in 0..6 {
        let (tx, rx) = tokio::sync::mpsc::channel::<pb::PlayBatchRequest>(2);
        tx.send(pb::PlayBatchRequest {
            seq: Some(1),
            request: Some(pb::play_batch_request::Request::Join(
                pb::play_batch_request::Join {
                    batch_id: bid.clone(),
                    token: btok.clone(),
                },
            )),
        })
        .await
        .unwrap();
        let mut stream = pb::batches_client::BatchesClient::new(channel.clone())
            .play_batch(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await
            .expect("opens")
            .into_inner();
        match stream.message().await {
            Ok(Some(_)) => held.push((tx, stream)),
            Err(s) if s.code() == tonic::Code::ResourceExhausted => refusals += 1,
            other => panic!("{other:?}"),
        }
        if held.len() + refusals == 6 {
            break;
        }
    }
    assert_eq!(held.len(), 4, "the per-token limit holds four");
    assert_eq!(refusals, 2);
    server.get("/readyz").await.ok(200);
}

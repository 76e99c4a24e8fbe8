//! Entrants that misbehave on purpose, against the real server. Every test runs a hosted
//! tournament of two server-side entrants (`nash`, `random`), a well-behaved remote agent
//! (`good`, over REST) and the adversary (`bad`), and asserts what the others see: the
//! tournament finishes, every pairing is stored once with all its episodes, the
//! adversary's faults are counted against it alone, and the server keeps answering.
//!
//! | row | the adversary | what the server does |
//! |---|---|---|
//! | 1 | closes its own match (`DELETE /v1/matches/{id}` with its seat token) | that pairing is forfeited by it, recorded as such; the others play on |

mod support;

use std::sync::Arc;

use reqwest::Method;
use serde_json::{Value, json};

use support::*;

/// Episodes per pairing.
const EPISODES: u64 = 2;

/// A tournament with the four entrants of this file; returns its id and the tokens of
/// `good` and `bad`.
async fn tournament(server: &Server, deadline_ms: u64, grace_ms: u64) -> (String, String, String) {
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "preset": "paper-6x6", "episodes": EPISODES, "seed": 5,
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

//! The REST front end over the wire: the real server (`server::run`, REST and gRPC on
//! `127.0.0.1:0`) over a fresh SQLite file per test, driven with reqwest (see `support`).

mod support;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::{Value, json};

use support::*;
use territory::app::AppConfig;

/// Checks a body against a component of the OpenAPI document: it has every required
/// property and nothing the schema does not list.
#[track_caller]
fn conforms(doc: &Value, schema: &str, body: &Value) {
    let s = &doc["components"]["schemas"][schema];
    let props: BTreeSet<&str> = s["properties"]
        .as_object()
        .unwrap_or_else(|| panic!("schema {schema} has properties"))
        .keys()
        .map(String::as_str)
        .collect();
    let keys: BTreeSet<&str> = body
        .as_object()
        .unwrap_or_else(|| panic!("{schema}: not an object: {body}"))
        .keys()
        .map(String::as_str)
        .collect();
    let extra: Vec<_> = keys.difference(&props).collect();
    assert!(
        extra.is_empty(),
        "{schema}: fields {extra:?} are not documented"
    );
    for r in s["required"].as_array().into_iter().flatten() {
        let r = r.as_str().unwrap();
        assert!(
            keys.contains(r),
            "{schema}: required field {r} is missing in {body}"
        );
    }
}

// ----- the tests -----

#[tokio::test]
async fn every_read_route_answers() {
    let server = spawn_server().await;
    assert_eq!(
        server.get("/healthz").await.ok(200),
        json!({"status": "ok"})
    );
    assert_eq!(server.get("/readyz").await.ok(200)["status"], "ready");

    let presets = server.get("/v1/presets").await.ok(200);
    let names: Vec<_> = presets["presets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].clone())
        .collect();
    assert_eq!(names, vec![json!("paper-2x2"), json!("paper-6x6")]);
    let six = server.get("/v1/presets/paper-6x6").await.ok(200);
    assert_eq!(six["game"]["width"], 6);
    server
        .get("/v1/presets/nope")
        .await
        .error(404, "unknown_preset");
    server
        .get("/v1/presets/nope/solution")
        .await
        .error(404, "unknown_preset");

    let by_get = server.get("/v1/presets/paper-2x2/solution").await.ok(200);
    let by_post = server
        .post("/v1/solutions", json!({"preset": "paper-2x2"}))
        .await
        .ok(200);
    assert_eq!(by_get, by_post);
    let custom = server
        .post("/v1/solutions", json!({"game": by_get["game"].clone()}))
        .await
        .ok(200);
    assert_eq!(custom["value"], by_get["value"]);
    assert!(by_get["tolerance"].as_f64().unwrap() < 1e-6);

    let policies = server.get("/v1/policies").await.ok(200);
    let listed = policies["policies"].as_array().unwrap();
    assert!(listed.len() >= 20, "{} policies", listed.len());
    let minimax = listed
        .iter()
        .find(|p| p["name"] == DEFENDER)
        .expect("the reference defender");
    let id = minimax["id"].as_str().unwrap();
    let by_id = server.get(&format!("/v1/policies/{id}")).await.ok(200);
    let by_tail = server
        .get(&format!("/v1/policies/{DEFENDER}"))
        .await
        .ok(200);
    let by_encoded = server
        .get(&format!("/v1/policies/{}", DEFENDER.replace('/', "%2F")))
        .await
        .ok(200);
    assert_eq!(by_id, by_tail);
    assert_eq!(by_id, by_encoded);
    assert_eq!(&by_id["policy"], minimax);
    assert_eq!(by_id["document"]["format"], "territory-policy/v1");
    server
        .get("/v1/policies/no/such/policy")
        .await
        .error(404, "policy_not_found");
    // A bare label, which a match seat expands, is not a policy name here: the error says
    // which full names it stands for.
    let label = server
        .get("/v1/policies/minimax-q")
        .await
        .error(404, "policy_not_found");
    for full in [
        "paper-6x6/defender/minimax-q",
        "paper-6x6/invader/minimax-q",
        "paper-2x2/defender/minimax-q",
    ] {
        assert!(label.contains(full), "{label}");
    }

    assert!(server.get("/v1/matches").await.ok(200)["matches"].is_array());
    assert!(server.get("/v1/trainings").await.ok(200)["trainings"].is_array());
    server
        .get("/v1/trainings/t_nope")
        .await
        .error(404, "training_not_found");
    server
        .get("/v1/trainings/t_nope/events")
        .await
        .error(404, "training_not_found");
    server.stop().await;
}

#[tokio::test]
async fn a_seeded_match_is_played_to_the_end_reset_and_replayed() {
    let server = spawn_server().await;
    let created = server.create(against_minimax_q(7)).await;
    let id = created["id"].as_str().unwrap().to_string();
    let tok = token(&created, "invader");
    assert!(created["seats"].get("defender").is_none(), "{created}");
    let first = &created["observation"];
    assert_eq!(first, &created["observations"]["invader"]);
    assert_eq!(
        (
            first["role"].clone(),
            first["episode"].clone(),
            first["step"].clone()
        ),
        (json!("invader"), json!(1), json!(0))
    );
    assert_eq!(
        (first["invader"].clone(), first["defender"].clone()),
        (json!([0, 0]), json!([0, 5]))
    );

    let results = play_episode(&server, &id, &tok, first).await;
    let last = results.last().unwrap();
    let outcome = last["outcome"].clone();
    assert!(
        ["capture", "invasion", "truncated"].contains(&outcome["kind"].as_str().unwrap()),
        "{last}"
    );
    assert_eq!(last["observation"]["done"], true);
    for (k, r) in results.iter().enumerate() {
        assert_eq!(r["observation"]["step"], k + 1);
        assert_eq!(r["match_status"], "open");
        assert_eq!(r["timeouts"], json!([]));
        assert_eq!(r["outcome"].is_null(), k + 1 < results.len(), "{r}");
    }
    server
        .post_as(
            &tok,
            &format!("/v1/matches/{id}/step"),
            json!({"action": "right"}),
        )
        .await
        .error(409, "episode_over");

    let view = server.get(&format!("/v1/matches/{id}")).await.ok(200);
    assert_eq!(
        (view["status"].clone(), view["done"].clone()),
        (json!("open"), json!(true))
    );
    assert_eq!(view["score"]["episodes"], 1);
    assert_eq!(view["seats"]["defender"]["policy"], DEFENDER);

    let reset = server
        .send(
            Method::POST,
            &format!("/v1/matches/{id}/reset"),
            Some(&tok),
            Body::None,
        )
        .await
        .ok(200);
    assert_eq!(
        (
            reset["observation"]["episode"].clone(),
            reset["observation"]["step"].clone()
        ),
        (json!(2), json!(0))
    );
    assert_eq!(reset["observation"]["done"], false);

    let replay = server
        .get(&format!("/v1/matches/{id}/replay"))
        .await
        .ok(200);
    let episodes = replay["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 1, "{replay}");
    let ep = &episodes[0];
    assert_eq!(ep["number"], 1);
    assert_eq!(
        (ep["invader_start"].clone(), ep["defender_start"].clone()),
        (json!([0, 0]), json!([0, 5]))
    );
    assert_eq!(ep["outcome"], outcome["kind"]);
    assert_eq!(ep["distance"], outcome["distance"]);
    let moves = ep["moves"].as_array().unwrap();
    assert_eq!(moves.len(), results.len());
    for (m, r) in moves.iter().zip(&results) {
        assert_eq!(
            (&m["invader"], &m["defender"]),
            (&r["actions"]["invader"], &r["actions"]["defender"])
        );
    }

    // The same seed and the same invader moves give the same defender moves.
    let again = server.create(against_minimax_q(7)).await;
    let again_id = again["id"].as_str().unwrap();
    let replayed = play_episode(
        &server,
        again_id,
        &token(&again, "invader"),
        &again["observation"],
    )
    .await;
    let actions = |rs: &[Value]| rs.iter().map(|r| r["actions"].clone()).collect::<Vec<_>>();
    assert_eq!(actions(&replayed), actions(&results));

    let closed = server
        .send(
            Method::DELETE,
            &format!("/v1/matches/{id}"),
            Some(&tok),
            Body::None,
        )
        .await
        .ok(200);
    assert_eq!(closed["status"], "closed");
    assert_eq!(
        server.get(&format!("/v1/matches/{id}")).await.ok(200)["status"],
        "closed"
    );
    let listed = server.get("/v1/matches?limit=10").await.ok(200);
    let ids: Vec<_> = listed["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].clone())
        .collect();
    assert!(
        ids.contains(&json!(id)) && ids.contains(&json!(again_id)),
        "{ids:?}"
    );
    assert_eq!(
        server.get("/v1/matches?limit=1").await.ok(200)["matches"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
    server.stop().await;
}

#[tokio::test]
async fn two_remote_seats_stepping_at_once_see_the_same_move() {
    let server = spawn_server().await;
    let created = server.create(two_remote("paper-6x6", 5000)).await;
    let id = created["id"].as_str().unwrap();
    let (inv, def) = (token(&created, "invader"), token(&created, "defender"));
    assert_eq!(created["observations"]["defender"]["role"], "defender");
    let path = format!("/v1/matches/{id}/step");
    for (k, (a, d)) in [("right", "up"), ("down", "up"), ("right", "left")]
        .into_iter()
        .enumerate()
    {
        let (ri, rd) = tokio::join!(
            server.post_as(&inv, &path, json!({"action": a, "step": k})),
            server.post_as(&def, &path, json!({"action": d, "step": k})),
        );
        let (ri, rd) = (ri.ok(200), rd.ok(200));
        assert_eq!(ri["actions"], json!({"invader": a, "defender": d}));
        assert_eq!(ri["actions"], rd["actions"]);
        assert_eq!(ri["observation"]["role"], "invader");
        assert_eq!(rd["observation"]["role"], "defender");
        for field in ["invader", "defender", "step", "state_id"] {
            assert_eq!(
                ri["observation"][field], rd["observation"][field],
                "{field}"
            );
        }
        assert_eq!(
            ri["reward"].as_f64().unwrap(),
            -rd["reward"].as_f64().unwrap()
        );
    }
    // An action that answers an old observation is refused.
    server
        .post_as(&inv, &path, json!({"action": "right", "step": 0}))
        .await
        .error(409, "stale_step");
    server.stop().await;
}

#[tokio::test]
async fn a_seat_that_misses_three_deadlines_forfeits() {
    let server = spawn_server().await;
    let opened = Instant::now();
    let created = server.create(two_remote("paper-6x6", 100)).await;
    let id = created["id"].as_str().unwrap();
    let inv = token(&created, "invader");
    for k in 1..=3 {
        let sent = Instant::now();
        let r = server.step(id, &inv, "right").await;
        let waited = sent.elapsed();
        // Each reply waits for the deadline (the defender never answers)...
        assert!(
            waited >= Duration::from_millis(50),
            "move {k} came after {waited:?}"
        );
        assert!(
            waited < Duration::from_secs(3),
            "move {k} came after {waited:?}"
        );
        assert_eq!(r["timeouts"], json!(["defender"]), "{r}");
        assert_eq!(
            r["match_status"],
            if k < 3 { "open" } else { "forfeited" },
            "{r}"
        );
    }
    // ...and each deadline runs from the previous move: three of them at least.
    let total = opened.elapsed();
    assert!(
        total >= Duration::from_millis(300),
        "three moves took {total:?}"
    );
    let view = server.get(&format!("/v1/matches/{id}")).await.ok(200);
    assert_eq!(view["status"], "forfeited");
    assert_eq!(view["forfeited_by"], "defender");
    assert_eq!(view["seats"]["defender"]["forfeited"], true);
    assert_eq!(view["seats"]["defender"]["timeouts"], 3);
    server
        .post_as(
            &inv,
            &format!("/v1/matches/{id}/step"),
            json!({"action": "right"}),
        )
        .await
        .error(409, "match_over");
    let replay = server
        .get(&format!("/v1/matches/{id}/replay"))
        .await
        .ok(200);
    let moves = replay["episodes"][0]["moves"].as_array().unwrap();
    assert!(
        moves.iter().all(|m| m["timeouts"] == json!(["defender"])),
        "{replay}"
    );
    server.stop().await;
}

#[tokio::test]
async fn seat_tokens_belong_to_their_match() {
    let server = spawn_server().await;
    let a = server.create(against_minimax_q(1)).await;
    let b = server.create(against_minimax_q(2)).await;
    let (a_id, b_tok) = (a["id"].as_str().unwrap(), token(&b, "invader"));
    let step = format!("/v1/matches/{a_id}/step");
    server
        .post_as(&b_tok, &step, json!({"action": "right"}))
        .await
        .error(403, "wrong_token");
    server
        .post(&step, json!({"action": "right"}))
        .await
        .error(401, "missing_token");
    let basic = server
        .client
        .post(format!("{}{step}", server.base))
        .header("authorization", "Basic Zm9vOmJhcg==")
        .json(&json!({"action": "right"}))
        .send()
        .await
        .unwrap();
    assert_eq!(basic.status().as_u16(), 401);
    let reset = format!("/v1/matches/{a_id}/reset");
    server
        .send(Method::POST, &reset, Some(&b_tok), Body::None)
        .await
        .error(403, "wrong_token");
    server
        .send(Method::POST, &reset, None, Body::None)
        .await
        .error(401, "missing_token");
    let close = format!("/v1/matches/{a_id}");
    server
        .send(Method::DELETE, &close, Some(&b_tok), Body::None)
        .await
        .error(403, "wrong_token");
    server
        .send(Method::DELETE, &close, None, Body::None)
        .await
        .error(401, "missing_token");
    // A token the server never issued is unauthenticated (RFC 6750 `invalid_token`), on
    // every route that takes a seat token; a closed match's own token is `match_over`.
    let never = "0123456789abcdef0123456789abcdef";
    server
        .post_as(never, &step, json!({"action": "right"}))
        .await
        .error(401, "invalid_token");
    server
        .send(Method::POST, &reset, Some(never), Body::None)
        .await
        .error(401, "invalid_token");
    server
        .send(Method::DELETE, &close, Some(never), Body::None)
        .await
        .error(401, "invalid_token");
    // The match is untouched and its own token still works.
    server.step(a_id, &token(&a, "invader"), "right").await;
    let b_id = b["id"].as_str().unwrap();
    server
        .send(
            Method::DELETE,
            &format!("/v1/matches/{b_id}"),
            Some(&b_tok),
            Body::None,
        )
        .await
        .ok(200);
    // `b`'s token was issued by this server, for another match: still 403 after `b` closed.
    server
        .post_as(&b_tok, &step, json!({"action": "right"}))
        .await
        .error(403, "wrong_token");
    server
        .post_as(
            &b_tok,
            &format!("/v1/matches/{b_id}/step"),
            json!({"action": "right"}),
        )
        .await
        .error(409, "match_over");
    // On the closed match, no token and a token never issued are refused as on an open
    // one: a caller without its seat's token learns nothing about the match.
    let b_step = format!("/v1/matches/{b_id}/step");
    server
        .send(
            Method::POST,
            &b_step,
            None,
            Body::Json(json!({"action": "right"})),
        )
        .await
        .error(401, "missing_token");
    server
        .post_as(never, &b_step, json!({"action": "right"}))
        .await
        .error(401, "invalid_token");
    server
        .send(
            Method::POST,
            &format!("/v1/matches/{b_id}/reset"),
            None,
            Body::None,
        )
        .await
        .error(401, "missing_token");
    server.stop().await;
}

/// One bad request and what it must get.
struct Bad {
    what: &'static str,
    method: Method,
    path: String,
    token: Option<String>,
    body: Body,
    status: u16,
    code: &'static str,
    /// A word the message must contain.
    says: &'static str,
}

#[tokio::test]
async fn bad_requests_get_json_errors_and_the_server_keeps_serving() {
    let server = spawn_server().await;
    // Matches the table needs: one fresh, one 2x2, one whose episode is over.
    let six = server.create(against_minimax_q(3)).await;
    let (six_id, six_tok) = (
        six["id"].as_str().unwrap().to_string(),
        token(&six, "invader"),
    );
    let two = json!({"preset": "paper-2x2", "invader": {"remote": true}, "defender": {"policy": "paper-2x2/defender/nash"}, "seed": 1});
    let small = server.create(two.clone()).await;
    let (small_id, small_tok) = (
        small["id"].as_str().unwrap().to_string(),
        token(&small, "invader"),
    );
    let over = server.create(two.clone()).await;
    let (over_id, over_tok) = (
        over["id"].as_str().unwrap().to_string(),
        token(&over, "invader"),
    );
    play_episode(&server, &over_id, &over_tok, &over["observation"]).await;

    let game = |patch: Value| {
        let mut g = json!({"width": 6, "height": 6, "territory": [4, 4], "invader_start": [0, 0], "defender_start": [0, 5]});
        for (k, v) in patch.as_object().unwrap() {
            g[k] = v.clone();
        }
        json!({"game": g, "invader": {"remote": true}, "defender": {"remote": true}})
    };
    let create = |body: Body, status, code, says, what| Bad {
        what,
        method: Method::POST,
        path: "/v1/matches".into(),
        token: None,
        body,
        status,
        code,
        says,
    };
    let step = |id: &str, tok: &str, body: Value, status, code, says, what| Bad {
        what,
        method: Method::POST,
        path: format!("/v1/matches/{id}/step"),
        token: Some(tok.to_string()),
        body: Body::Json(body),
        status,
        code,
        says,
    };
    let huge = format!(
        "{{\"preset\": \"paper-6x6\", \"pad\": \"{}\"}}",
        "x".repeat(70 * 1024)
    );
    let table = vec![
        create(
            Body::Raw("application/json", b"{\"preset\": ".to_vec()),
            400,
            "malformed_json",
            "",
            "truncated JSON",
        ),
        create(
            Body::Raw("application/json", b"not json".to_vec()),
            400,
            "malformed_json",
            "",
            "not JSON",
        ),
        create(
            Body::Raw("text/plain", b"{}".to_vec()),
            400,
            "invalid_request",
            "Content-Type",
            "wrong content type",
        ),
        create(
            Body::None,
            400,
            "invalid_request",
            "Content-Type",
            "no body",
        ),
        create(
            Body::Json(json!({"preset": "paper-6x6", "invader": {"remote": true}})),
            400,
            "invalid_request",
            "defender",
            "missing field",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"remote": true}, "colour": "red"}),
            ),
            400,
            "invalid_request",
            "colour",
            "unknown field",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"remote": "yes"}}),
            ),
            400,
            "invalid_request",
            "",
            "wrong type",
        ),
        create(
            Body::Json(json!({"invader": "remote", "defender": {"policy": "random"}})),
            400,
            "invalid_request",
            r#"a seat: {"policy": "<id, name or label>"} or {"remote": true}"#,
            "a seat given as a string",
        ),
        create(
            Body::Json(json!([])),
            400,
            "invalid_request",
            "a JSON object",
            "an array for a body",
        ),
        Bad {
            what: "a learner entrant given as a label",
            method: Method::POST,
            path: "/v1/tournaments".into(),
            token: None,
            body: Body::Json(json!({"entrants": [{"name": "a", "learner": "minimax-q"},
                                                 {"name": "b", "policy": "nash"}]})),
            status: 400,
            code: "invalid_learner",
            says: r#"a learner: {"algorithm": "minimax-q"}"#,
        },
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "game": {}, "invader": {"remote": true}, "defender": {"remote": true}}),
            ),
            400,
            "invalid_request",
            "both",
            "preset and game",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-9x9", "invader": {"remote": true}, "defender": {"remote": true}}),
            ),
            400,
            "unknown_preset",
            "paper-9x9",
            "unknown preset",
        ),
        create(
            Body::Json(game(json!({"width": 0}))),
            400,
            "invalid_spec",
            "width",
            "width 0",
        ),
        create(
            Body::Json(game(json!({"width": 65}))),
            400,
            "invalid_spec",
            "width",
            "width 65",
        ),
        create(
            Body::Json(game(json!({"territory": [9, 9]}))),
            422,
            "invalid_spec",
            "territory",
            "territory off the grid",
        ),
        create(
            Body::Json(game(json!({"gravity": 1}))),
            400,
            "invalid_spec",
            "gravity",
            "unknown spec field",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"remote": false}}),
            ),
            400,
            "invalid_request",
            "remote",
            "a seat that is neither",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"policy": "paper-6x6/invader/nash"}, "defender": {"policy": DEFENDER}}),
            ),
            422,
            "no_remote_seat",
            "remote",
            "no remote seat",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "nobody"}}),
            ),
            404,
            "policy_not_found",
            "nobody",
            "unknown policy",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "paper-6x6/invader/nash"}}),
            ),
            422,
            "policy_mismatch",
            "defender",
            "policy of the other role",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "paper-2x2/defender/nash"}}),
            ),
            422,
            "policy_mismatch",
            "",
            "policy of another game",
        ),
        create(
            Body::Json(
                json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"remote": true}, "move_deadline_ms": 0}),
            ),
            400,
            "invalid_deadline",
            "move_deadline_ms",
            "deadline 0",
        ),
        create(
            Body::Raw("application/json", huge.into_bytes()),
            413,
            "body_too_large",
            "bytes",
            "oversized body",
        ),
        step(
            &six_id,
            &six_tok,
            json!({"action": "jump"}),
            400,
            "unknown_action",
            "jump",
            "unknown action",
        ),
        step(
            &six_id,
            &six_tok,
            json!({"action": 3}),
            400,
            "unknown_action",
            "integers are action indices in a batch only",
            "an integer action",
        ),
        step(
            &six_id,
            &six_tok,
            json!({"action": null}),
            400,
            "unknown_action",
            "an action is one of up, down, left, right or stay",
            "a null action",
        ),
        create(
            Body::Json(
                json!({"game": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "random"}}),
            ),
            400,
            "invalid_spec",
            "a preset is named by `preset`",
            "a preset's name where a spec goes",
        ),
        step(
            &six_id,
            &six_tok,
            json!({"action": "stay"}),
            422,
            "illegal_action",
            "stay",
            "stay where it is not an action",
        ),
        step(
            &small_id,
            &small_tok,
            json!({"action": "up"}),
            422,
            "illegal_action",
            "up",
            "2x2 invader up",
        ),
        step(
            &six_id,
            &six_tok,
            json!({"action": "right", "step": 4}),
            409,
            "stale_step",
            "step",
            "stale step",
        ),
        step(
            &six_id,
            &six_tok,
            json!({"move": "right"}),
            400,
            "invalid_request",
            "",
            "step without action",
        ),
        step(
            &over_id,
            &over_tok,
            json!({"action": "right"}),
            409,
            "episode_over",
            "reset",
            "step after the episode ended",
        ),
        step(
            "m_nope",
            &six_tok,
            json!({"action": "right"}),
            404,
            "match_not_found",
            "m_nope",
            "unknown match",
        ),
        Bad {
            what: "unknown match (GET)",
            method: Method::GET,
            path: "/v1/matches/m_nope".into(),
            token: None,
            body: Body::None,
            status: 404,
            code: "match_not_found",
            says: "m_nope",
        },
        Bad {
            what: "unknown replay",
            method: Method::GET,
            path: "/v1/matches/m_nope/replay".into(),
            token: None,
            body: Body::None,
            status: 404,
            code: "match_not_found",
            says: "",
        },
        Bad {
            what: "bad limit",
            method: Method::GET,
            path: "/v1/matches?limit=lots".into(),
            token: None,
            body: Body::None,
            status: 400,
            code: "invalid_request",
            says: "limit",
        },
        Bad {
            what: "limit 0",
            method: Method::GET,
            path: "/v1/matches?limit=0".into(),
            token: None,
            body: Body::None,
            status: 400,
            code: "invalid_request",
            says: "limit",
        },
        Bad {
            what: "unknown route",
            method: Method::GET,
            path: "/v2/everything".into(),
            token: None,
            body: Body::None,
            status: 404,
            code: "not_found",
            says: "/v2/everything",
        },
        Bad {
            what: "wrong method",
            method: Method::PUT,
            path: "/v1/matches".into(),
            token: None,
            body: Body::None,
            status: 405,
            code: "method_not_allowed",
            says: "PUT",
        },
        Bad {
            what: "wrong method on a parameterised route",
            method: Method::PATCH,
            path: format!("/v1/matches/{six_id}"),
            token: None,
            body: Body::None,
            status: 405,
            code: "method_not_allowed",
            says: "PATCH",
        },
        Bad {
            what: "solution of a bad spec",
            method: Method::POST,
            path: "/v1/solutions".into(),
            token: None,
            body: Body::Json(json!({"game": {"width": 3}})),
            status: 400,
            code: "invalid_spec",
            says: "height",
        },
        Bad {
            what: "training with a bad learner",
            method: Method::POST,
            path: "/v1/trainings".into(),
            token: None,
            body: Body::Json(
                json!({"preset": "paper-2x2", "defender": "telepathy", "invader": "random", "iterations": 10, "seed": 1}),
            ),
            status: 400,
            code: "invalid_learner",
            says: "telepathy",
        },
        Bad {
            what: "training of zero iterations",
            method: Method::POST,
            path: "/v1/trainings".into(),
            token: None,
            body: Body::Json(
                json!({"preset": "paper-2x2", "defender": "random", "invader": "random", "iterations": 0, "seed": 1}),
            ),
            status: 400,
            code: "invalid_iterations",
            says: "iterations",
        },
        Bad {
            what: "policy upload that is not a policy",
            method: Method::POST,
            path: "/v1/policies".into(),
            token: None,
            body: Body::Json(json!({"name": "junk", "document": {"format": "nope"}})),
            status: 400,
            code: "invalid_policy",
            says: "",
        },
    ];
    for bad in table {
        let reply = server
            .send(
                bad.method.clone(),
                &bad.path,
                bad.token.as_deref(),
                bad.body,
            )
            .await;
        assert_eq!(reply.status, bad.status, "{}: {reply:?}", bad.what);
        let message = reply.error(bad.status, bad.code);
        assert!(
            !message.contains("expected struct") && !message.contains("expected enum"),
            "{}: {message:?} names a type of the server's code",
            bad.what
        );
        assert!(
            message.contains(bad.says),
            "{}: {message:?} should mention {:?}",
            bad.what,
            bad.says
        );
        assert_eq!(
            reply
                .headers
                .get("content-type")
                .and_then(|v| v.to_str().ok()),
            Some("application/json"),
            "{}",
            bad.what
        );
        if bad.status == 405 {
            assert!(
                reply.headers.contains_key("allow"),
                "{}: {reply:?}",
                bad.what
            );
        }
        // A good request still works after it.
        let good = server.create(against_minimax_q(5)).await;
        let r = server
            .step(
                good["id"].as_str().unwrap(),
                &token(&good, "invader"),
                "right",
            )
            .await;
        assert_eq!(r["observation"]["step"], 1, "after {}", bad.what);
    }
    // The standing matches were not disturbed.
    assert_eq!(
        server.step(&six_id, &six_tok, "right").await["observation"]["step"],
        1
    );
    server.stop().await;
}

#[tokio::test]
async fn too_many_open_matches_are_refused_until_one_closes() {
    let server = spawn_server_with(AppConfig {
        max_open_matches: 2,
        ..AppConfig::default()
    })
    .await;
    let first = server.create(against_minimax_q(1)).await;
    server.create(against_minimax_q(2)).await;
    let refused = server.post("/v1/matches", against_minimax_q(3)).await;
    refused.error(429, "too_many_matches");
    assert_eq!(refused.headers["retry-after"], "1", "{refused:?}");
    let close = format!("/v1/matches/{}", first["id"].as_str().unwrap());
    server
        .send(
            Method::DELETE,
            &close,
            Some(&token(&first, "invader")),
            Body::None,
        )
        .await
        .ok(200);
    server.create(against_minimax_q(3)).await;
    server.stop().await;
}

/// Whether two JSON values are equal, numbers compared by value.
fn same_json(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => x.as_f64() == y.as_f64(),
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same_json(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}

#[tokio::test]
async fn policies_round_trip_and_are_refused_when_taken_or_tampered() {
    let server = spawn_server().await;
    // A mixed 6x6 policy (smooth fictitious play keeps mixing) is larger than the ordinary
    // body limit: uploads have their own.
    let original = server
        .get("/v1/policies/paper-6x6/defender/smooth-fp")
        .await
        .ok(200);
    let document = original["document"].clone();
    assert!(document.to_string().len() > territory::http::BODY_LIMIT);
    let uploaded = server
        .post(
            "/v1/policies",
            json!({"name": "copies/defender", "document": document}),
        )
        .await
        .ok(201);
    assert_eq!(uploaded["name"], "copies/defender");
    assert_eq!(uploaded["hash"], original["policy"]["hash"]);
    assert_eq!(uploaded["reference"], false);
    assert_ne!(uploaded["id"], original["policy"]["id"]);
    let fetched = server.get("/v1/policies/copies%2Fdefender").await.ok(200);
    // The same document, up to the spelling of numbers (`1` and `1.0` are one number).
    assert!(
        same_json(&fetched["document"], &document),
        "{}",
        fetched["document"]
    );
    assert_eq!(fetched["policy"], uploaded);
    let listed = server.get("/v1/policies").await.ok(200);
    assert!(listed["policies"].as_array().unwrap().contains(&uploaded));

    server
        .post(
            "/v1/policies",
            json!({"name": "copies/defender", "document": document}),
        )
        .await
        .error(409, "policy_exists");
    let mut tampered = document.clone();
    let n = tampered["actions"].as_array().unwrap().len();
    tampered["states"][0]["probs"] = json!(vec![1.0 / n as f64; n]);
    let message = server
        .post(
            "/v1/policies",
            json!({"name": "copies/tampered", "document": tampered}),
        )
        .await
        .error(422, "invalid_policy");
    assert!(message.contains("hash"), "{message}");
    let huge = json!({"name": "copies/huge", "document": {"pad": "x".repeat(territory::http::POLICY_BODY_LIMIT)}});
    server
        .post("/v1/policies", huge)
        .await
        .error(413, "body_too_large");
    // The uploaded copy can sit in a match.
    let created = server
        .create(json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "copies/defender"}, "seed": 1}))
        .await;
    let view = server
        .get(&format!("/v1/matches/{}", created["id"].as_str().unwrap()))
        .await
        .ok(200);
    assert_eq!(view["seats"]["defender"]["policy_id"], uploaded["id"]);
    server.stop().await;
}

#[tokio::test]
async fn uploads_and_trainings_need_the_admin_token_when_the_server_has_one() {
    let server = spawn_server_with(AppConfig {
        admin_token: Some(ADMIN.into()),
        ..AppConfig::default()
    })
    .await;
    let document = server
        .get(&format!("/v1/policies/{DEFENDER}"))
        .await
        .ok(200)["document"]
        .clone();
    let upload = json!({"name": "admin/defender", "document": document});
    server
        .post_admin(None, "/v1/policies", upload.clone())
        .await
        .error(401, "admin_token_required");
    server
        .post_admin(Some("guess"), "/v1/policies", upload.clone())
        .await
        .error(403, "bad_admin_token");
    server
        .post_admin(Some(ADMIN), "/v1/policies", upload)
        .await
        .ok(201);
    let training = json!({"preset": "paper-2x2", "defender": "random", "invader": "random", "iterations": 100, "seed": 1});
    server
        .post_admin(None, "/v1/trainings", training.clone())
        .await
        .error(401, "admin_token_required");
    server
        .post_admin(Some("guess"), "/v1/trainings", training)
        .await
        .error(403, "bad_admin_token");
    // The token is read before the body: a stranger's request, well-formed or not, is
    // refused for the token, as over gRPC.
    for (path, bad) in [
        ("/v1/policies", json!({"name": 5})),
        (
            "/v1/trainings",
            json!({"preset": "paper-2x2", "iterations": "many"}),
        ),
        ("/v1/tournaments", json!({"entrants": [{"name": "a"}]})),
    ] {
        server
            .post_admin(None, path, bad.clone())
            .await
            .error(401, "admin_token_required");
        server
            .post_admin(Some("guess"), path, bad)
            .await
            .error(403, "bad_admin_token");
    }
    server.stop().await;
}

#[tokio::test]
async fn a_training_job_is_followed_to_the_end_by_polling_and_by_events() {
    let server = spawn_server().await;
    let job = server
        .post(
            "/v1/trainings",
            json!({
                "preset": "paper-2x2", "defender": "minimax-q",
                "invader": {"algorithm": "wolf-phc", "params": {}},
                "iterations": 20_000, "seed": 3, "eval_every": 2_000, "eval_episodes": 20
            }),
        )
        .await
        .ok(202);
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_str().unwrap().to_string();

    let events = async {
        let resp = server
            .client
            .get(format!("{}/v1/trainings/{id}/events", server.base))
            .send()
            .await
            .expect("the stream opens");
        assert_eq!(resp.status().as_u16(), 200);
        let content_type = resp.headers()["content-type"].to_str().unwrap().to_string();
        assert!(
            content_type.starts_with("text/event-stream"),
            "{content_type}"
        );
        read_events(resp).await
    };
    let polled = eventually(Duration::from_secs(60), "the job finished", || async {
        let view = server.get(&format!("/v1/trainings/{id}")).await.ok(200);
        (view["status"] != "queued" && view["status"] != "running").then_some(view)
    });
    let (events, polled) = tokio::join!(events, polled);

    assert_eq!(polled["status"], "finished", "{polled}");
    assert_eq!(polled["done"], 20_000);
    assert!(!polled["curve"].as_array().unwrap().is_empty(), "{polled}");
    assert!(!events.is_empty());
    assert!(
        events.iter().all(|(name, _)| name == "progress"),
        "{events:?}"
    );
    let done: Vec<u64> = events
        .iter()
        .map(|(_, v)| v["done"].as_u64().unwrap())
        .collect();
    assert!(done.windows(2).all(|w| w[0] <= w[1]), "{done:?}");
    let (_, last) = events.last().unwrap();
    assert_eq!(last, &polled);

    let listed = server.get("/v1/policies").await.ok(200);
    let ids: Vec<&Value> = listed["policies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| &p["id"])
        .collect();
    for role in ["defender_policy", "invader_policy"] {
        assert!(
            ids.contains(&&polled[role]),
            "{role} {} is not listed",
            polled[role]
        );
    }
    let name = format!("trainings/{id}/defender/minimax-q");
    let trained = server.get(&format!("/v1/policies/{name}")).await.ok(200);
    assert_eq!(trained["policy"]["id"], polled["defender_policy"]);
    assert_eq!(trained["policy"]["iterations"], 20_000);
    let trainings = server.get("/v1/trainings").await.ok(200);
    assert!(trainings["trainings"].as_array().unwrap().contains(&polled));
    // Following a finished job gives its final state at once.
    let replayed = read_events(
        server
            .client
            .get(format!("{}/v1/trainings/{id}/events", server.base))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(replayed.len(), 1);
    assert_eq!(replayed[0].1, polled);
    server.stop().await;
}

#[tokio::test]
async fn health_readiness_and_metrics() {
    let server = spawn_server().await;
    assert_eq!(
        server.get("/healthz").await.ok(200),
        json!({"status": "ok"})
    );
    let ready = server.get("/readyz").await.ok(200);
    assert_eq!(ready["checks"], json!({"app": "ok", "database": "ok"}));

    let created = server.create(against_minimax_q(9)).await;
    server
        .step(
            created["id"].as_str().unwrap(),
            &token(&created, "invader"),
            "right",
        )
        .await;
    server.get("/v2/nothing").await.error(404, "not_found");
    let metrics = server.get("/metrics").await;
    assert_eq!(metrics.status, 200);
    assert_eq!(
        metrics.headers["content-type"],
        "application/openmetrics-text; version=1.0.0; charset=utf-8"
    );
    let text = &metrics.text;
    // A Prometheus text-format parser reads it, and finds every family with its help.
    let scrape = prometheus_parse::Scrape::parse(text.lines().map(|l| Ok(l.to_string())))
        .expect("the exposition parses");
    for family in [
        "territory_requests",
        "territory_step_seconds",
        "territory_move_timeouts",
        "territory_episodes",
        "territory_open_matches",
        "territory_training_jobs",
        "territory_policies",
        "process_resident_memory_bytes",
    ] {
        assert!(
            scrape.docs.contains_key(family),
            "no family {family} in\n{text}"
        );
    }
    let sample = |name: &str, labels: &[(&str, &str)]| {
        scrape
            .samples
            .iter()
            .find(|s| s.metric == name && labels.iter().all(|(k, v)| s.labels.get(k) == Some(*v)))
    };
    let counter = |name: &str, labels: &[(&str, &str)]| match sample(name, labels) {
        Some(s) => match s.value {
            prometheus_parse::Value::Counter(v) | prometheus_parse::Value::Untyped(v) => v,
            ref other => panic!("{name}: {other:?}"),
        },
        None => panic!("no sample {name} {labels:?} in\n{text}"),
    };
    // (This parser reads no `}` inside a label value, so route templates with `{id}` are
    // checked by their exact lines below.)
    let opened = [
        ("transport", "http"),
        ("route", "/v1/matches"),
        ("status", "201"),
    ];
    assert_eq!(counter("territory_requests_total", &opened), 1.0);
    let unmatched = [
        ("transport", "http"),
        ("route", "unmatched"),
        ("status", "404"),
    ];
    assert_eq!(counter("territory_requests_total", &unmatched), 1.0);
    match &sample("territory_step_seconds", &[])
        .expect("the step histogram")
        .value
    {
        prometheus_parse::Value::Histogram(buckets) => {
            let inf = buckets
                .iter()
                .find(|b| b.less_than == f64::INFINITY)
                .expect("+Inf");
            assert_eq!(inf.count, 1.0);
        }
        other => panic!("territory_step_seconds: {other:?}"),
    }
    for line in [
        "territory_requests_total{transport=\"http\",route=\"/v1/matches/{id}/step\",status=\"200\"} 1",
        "territory_requests_total{transport=\"http\",route=\"/v1/matches\",status=\"201\"} 1",
        "territory_requests_total{transport=\"http\",route=\"unmatched\",status=\"404\"} 1",
        "territory_step_seconds_count 1",
        "territory_open_matches 1",
    ] {
        assert!(
            text.lines().any(|l| l == line),
            "no line {line:?} in\n{text}"
        );
    }
    assert!(
        text.contains("# TYPE territory_step_seconds histogram"),
        "{text}"
    );
    assert!(
        text.contains("territory_step_seconds_bucket{le=\"+Inf\"} 1"),
        "{text}"
    );
    assert!(!text.contains(&token(&created, "invader")));

    // A stopped app is not ready, and says why in the JSON error body.
    server.app.shutdown().await;
    let down = server.get("/readyz").await;
    down.error(503, "not_ready");
    assert_eq!(
        down.body["checks"],
        json!({"app": "not_ready", "database": "unreachable"})
    );
    assert_eq!(
        server.get("/healthz").await.ok(200),
        json!({"status": "ok"})
    );
}

/// A concrete path for a route template.
fn concrete(template: &str) -> String {
    template
        .replace("{*name}", "some/policy")
        .replace("{name}", "some-name")
        .replace("{id}", "some-id")
}

#[tokio::test]
async fn the_openapi_document_lists_every_route_and_describes_the_bodies() {
    let server = spawn_server().await;
    let doc = server.get("/openapi.json").await.ok(200);
    assert!(
        doc["openapi"].as_str().unwrap().starts_with("3."),
        "{}",
        doc["openapi"]
    );

    // The document's (method, path) pairs are exactly the router's.
    let mut documented = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            documented.insert((method.to_uppercase(), path.clone()));
        }
    }
    let routes = territory::http::routes();
    let served: BTreeSet<(String, String)> = routes
        .iter()
        .map(|r| (r.method.name().to_string(), r.documented_path()))
        .collect();
    assert_eq!(documented, served);
    for expected in [
        ("POST", "/v1/matches"),
        ("POST", "/v1/matches/{id}/step"),
        ("POST", "/v1/matches/{id}/reset"),
        ("DELETE", "/v1/matches/{id}"),
        ("GET", "/v1/policies/{name}"),
        ("GET", "/v1/trainings/{id}/events"),
        ("GET", "/metrics"),
        ("GET", "/openapi.json"),
    ] {
        assert!(
            served.contains(&(expected.0.to_string(), expected.1.to_string())),
            "{expected:?}"
        );
    }

    // And the router really serves them: each documented method reaches a handler (no
    // `not_found` / `method_not_allowed` from the router), every other method is a 405.
    let paths: BTreeSet<&str> = routes.iter().map(|r| r.path.as_str()).collect();
    for path in paths {
        let url = concrete(path);
        for method in [
            Method::GET,
            Method::POST,
            Method::DELETE,
            Method::PUT,
            Method::PATCH,
        ] {
            let listed = routes
                .iter()
                .any(|r| r.path == path && r.method.name() == method.as_str());
            let reply = server.send(method.clone(), &url, None, Body::None).await;
            let code = reply.body["error"]["code"].as_str().unwrap_or("");
            if listed {
                assert!(
                    reply.status != 405 && code != "not_found",
                    "{method} {url} is documented but not served: {reply:?}"
                );
            } else {
                assert_eq!(
                    reply.status, 405,
                    "{method} {url} is served but not documented: {reply:?}"
                );
            }
        }
    }

    // The documented bodies are the bodies the server sends.
    let created = server.create(against_minimax_q(4)).await;
    conforms(&doc, "CreatedMatch", &created);
    conforms(&doc, "SeatToken", &created["seats"]["invader"]);
    conforms(&doc, "Observation", &created["observation"]);
    let id = created["id"].as_str().unwrap();
    let results = play_episode(
        &server,
        id,
        &token(&created, "invader"),
        &created["observation"],
    )
    .await;
    conforms(&doc, "StepResult", &results[0]);
    conforms(&doc, "StepResult", results.last().unwrap());
    conforms(&doc, "OutcomeView", &results.last().unwrap()["outcome"]);
    conforms(&doc, "JointActions", &results[0]["actions"]);
    let view = server.get(&format!("/v1/matches/{id}")).await.ok(200);
    conforms(&doc, "MatchView", &view);
    conforms(&doc, "SeatView", &view["seats"]["defender"]);
    conforms(&doc, "Score", &view["score"]);
    conforms(&doc, "GameSpec", &view["game"]);
    conforms(&doc, "MatchList", &server.get("/v1/matches").await.ok(200));
    let replay = server
        .get(&format!("/v1/matches/{id}/replay"))
        .await
        .ok(200);
    conforms(&doc, "ReplayView", &replay);
    conforms(&doc, "EpisodeView", &replay["episodes"][0]);
    conforms(&doc, "MoveView", &replay["episodes"][0]["moves"][0]);
    let reset = server
        .send(
            Method::POST,
            &format!("/v1/matches/{id}/reset"),
            Some(&token(&created, "invader")),
            Body::None,
        )
        .await
        .ok(200);
    conforms(&doc, "ResetReply", &reset);
    let policy = server
        .get(&format!("/v1/policies/{DEFENDER}"))
        .await
        .ok(200);
    conforms(&doc, "PolicyReply", &policy);
    conforms(&doc, "PolicyDocument", &policy["document"]);
    conforms(&doc, "PolicyView", &policy["policy"]);
    conforms(
        &doc,
        "PolicyList",
        &server.get("/v1/policies").await.ok(200),
    );
    let presets = server.get("/v1/presets").await.ok(200);
    conforms(&doc, "PresetList", &presets);
    conforms(&doc, "PresetView", &presets["presets"][0]);
    let solution = server.get("/v1/presets/paper-2x2/solution").await.ok(200);
    conforms(&doc, "SolutionView", &solution);
    let job = server
        .post("/v1/trainings", json!({"preset": "paper-2x2", "defender": "random", "invader": "random", "iterations": 100, "seed": 1}))
        .await
        .ok(202);
    // A training's creation is the training (flattened) with its owner token.
    assert!(job["owner_token"].is_string(), "{job}");
    let mut training = job.clone();
    training.as_object_mut().unwrap().remove("owner_token");
    conforms(&doc, "TrainingView", &training);
    conforms(&doc, "LearnerSpec", &job["defender"]);
    conforms(
        &doc,
        "TrainingList",
        &server.get("/v1/trainings").await.ok(200),
    );
    conforms(&doc, "Health", &server.get("/healthz").await.ok(200));
    conforms(&doc, "Readiness", &server.get("/readyz").await.ok(200));
    let error = server.get("/v1/matches/m_nope").await;
    conforms(&doc, "ErrorBody", &error.body);
    conforms(&doc, "ErrorDetail", &error.body["error"]);
    server.stop().await;
}

#[tokio::test]
async fn an_idle_match_expires_as_abandoned_and_keeps_its_moves() {
    let server = spawn_server_with(AppConfig {
        match_ttl: Duration::from_millis(300),
        ..AppConfig::default()
    })
    .await;
    let created = server.create(against_minimax_q(5)).await;
    let id = created["id"].as_str().unwrap().to_string();
    let tok = token(&created, "invader");
    let step = format!("/v1/matches/{id}/step");
    server
        .send(
            Method::POST,
            &step,
            Some(&tok),
            Body::Json(json!({"action": "up"})),
        )
        .await
        .ok(200);
    // The sweeper runs every TTL/10; wait (bounded) until it has closed the match.
    let view = eventually(Duration::from_secs(10), "the match expired", || async {
        let v = server.get(&format!("/v1/matches/{id}")).await.ok(200);
        (v["status"] != "open").then_some(v)
    })
    .await;
    assert_eq!(view["status"], "abandoned");
    assert_eq!(view["score"]["abandoned"], 1);
    let replay = server
        .get(&format!("/v1/matches/{id}/replay"))
        .await
        .ok(200);
    assert_eq!(replay["episodes"][0]["outcome"], "abandoned");
    assert_eq!(replay["episodes"][0]["moves"].as_array().unwrap().len(), 1);
    let late = server
        .send(
            Method::POST,
            &step,
            Some(&tok),
            Body::Json(json!({"action": "up"})),
        )
        .await;
    assert!(late.error(409, "match_over").contains("abandoned"));
    // The server goes on: a new match works.
    server.create(against_minimax_q(6)).await;
    server.stop().await;
}

#[tokio::test]
async fn a_match_is_followed_move_by_move_as_server_sent_events() {
    let server = spawn_server().await;
    let created = server.create(against_minimax_q(11)).await;
    let id = created["id"].as_str().unwrap().to_string();
    let tok = token(&created, "invader");
    let resp = server
        .client
        .get(format!("{}/v1/matches/{id}/events", server.base))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 200);
    let events = tokio::spawn(read_events(resp));
    let results = play_episode(&server, &id, &tok, &created["observation"]).await;
    let closed = server
        .send(
            Method::DELETE,
            &format!("/v1/matches/{id}"),
            Some(&tok),
            Body::None,
        )
        .await
        .ok(200);
    assert_eq!(closed["status"], "closed");
    let events = events.await.unwrap();

    assert!(events.len() >= 2, "{events:?}");
    assert!(events.iter().all(|(name, _)| name == "match"), "{events:?}");
    let (_, first) = &events[0];
    assert_eq!(first["id"], id.as_str());
    assert_eq!(
        first["trail"][0]["invader"],
        created["observation"]["invader"]
    );
    assert_eq!(
        first["trail"][0]["defender"],
        created["observation"]["defender"]
    );
    let (_, last) = events.last().unwrap();
    assert_eq!(last["status"], "closed");
    // Every event's trail is the episode so far: the start and one point per move.
    let mut prev_step = -1i64;
    for (_, e) in &events {
        let step = e["step"].as_i64().unwrap();
        assert_eq!(e["trail"].as_array().unwrap().len() as i64, step + 1, "{e}");
        assert!(
            step > prev_step || e["status"] != "open",
            "steps go forward: {events:?}"
        );
        prev_step = step;
    }
    // The episode's trail is what the seat saw after each move, and the last move is
    // the one the seat was told about.
    let trail = last["trail"].as_array().unwrap();
    assert_eq!(trail.len(), results.len() + 1);
    for (point, r) in trail[1..].iter().zip(&results) {
        assert_eq!(point["invader"], r["observation"]["invader"]);
        assert_eq!(point["defender"], r["observation"]["defender"]);
    }
    let final_move = &results.last().unwrap()["actions"];
    assert_eq!(last["last_move"]["invader"], final_move["invader"]);
    assert_eq!(last["last_move"]["defender"], final_move["defender"]);

    // A match that is over gives its stored view once.
    let resp = server
        .client
        .get(format!("{}/v1/matches/{id}/events", server.base))
        .send()
        .await
        .unwrap();
    let again = read_events(resp).await;
    assert_eq!(again.len(), 1);
    assert_eq!(again[0].1["status"], "closed");
    server
        .get("/v1/matches/m_nope/events")
        .await
        .error(404, "match_not_found");
    server.stop().await;
}

#[tokio::test]
async fn the_web_application_is_served_at_the_root() {
    let server = spawn_server().await;
    let resp = server
        .client
        .get(format!("{}/", server.base))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 200);
    assert!(
        resp.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/html")
    );
    assert!(resp.text().await.unwrap().contains("<html"));
    server
        .get("/ui/no-such-file.js")
        .await
        .error(404, "not_found");
    server.stop().await;
}

// ----- tournaments -----

#[tokio::test]
async fn a_tournament_of_server_entrants_gives_standings_that_follow_from_the_rules() {
    let server = spawn_server().await;
    let episodes = 1500u64;
    let created = server
        .post("/v1/tournaments", json!({
            "preset": "paper-6x6", "episodes": episodes, "seed": 9,
            "entrants": [
                {"name": "nash", "policy": "nash"},
                {"name": "random", "policy": "random"},
                {"name": "mq", "defender": "paper-6x6/defender/minimax-q", "invader": "minimax-q"},
                {"name": "wolf", "learner": {"algorithm": "wolf-phc:exploration=0.05", "iterations": 30000}}
            ]
        }))
        .await
        .ok(201);
    assert_eq!(created["status"], "pending");
    assert!(
        created["entrants"]
            .as_array()
            .unwrap()
            .iter()
            .all(|e| e["token"].is_null())
    );
    let id = created["id"].as_str().unwrap().to_string();
    let t = wait_tournament(&server, &id).await;
    assert_eq!(t["status"], "finished", "{t}");
    assert_eq!(t["progress"], json!({"done": 12, "total": 12, "failed": 0}));
    // Nash play on this board ends at distance 2 (GAME.md).
    assert!((t["nash_distance"].as_f64().unwrap() - 2.0).abs() < 1e-9);

    // Exploitability: the listed figures of the policies, zero for Nash.
    let nash_def = server
        .get("/v1/policies/paper-6x6/defender/nash")
        .await
        .ok(200);
    let nash = &t["entrants"][0];
    assert_eq!(
        nash["exploitability"]["defender"],
        nash_def["policy"]["exploitability"]
    );
    assert!(nash["exploitability"]["defender"].as_f64().unwrap().abs() < 1e-6);
    assert!(nash["exploitability"]["invader"].as_f64().unwrap().abs() < 1e-6);
    let random_inv = server
        .get("/v1/policies/paper-6x6/invader/random")
        .await
        .ok(200);
    assert_eq!(
        t["entrants"][1]["exploitability"]["invader"],
        random_inv["policy"]["exploitability"]
    );
    let wolf = &t["entrants"][3];
    assert_eq!(wolf["kind"], "learner");
    assert!(wolf["exploitability"]["defender"].as_f64().unwrap() >= -1e-6);
    let wolf_policy = server
        .get(&format!(
            "/v1/policies/{}",
            wolf["defender"].as_str().unwrap()
        ))
        .await
        .ok(200);
    assert_eq!(
        wolf_policy["policy"]["name"],
        format!("tournaments/{id}/wolf/defender")
    );

    // Every entrant met the three others in both roles.
    for role in ["defender", "invader"] {
        let rows = t["standings"][role].as_array().unwrap();
        assert_eq!(rows.len(), 4);
        for r in rows {
            assert_eq!(r["episodes"], 3 * episodes, "{r}");
            let rates = ["capture_rate", "invasion_rate", "truncation_rate"]
                .iter()
                .map(|k| r[*k].as_f64().unwrap())
                .sum::<f64>();
            assert!((rates - 1.0).abs() < 1e-9);
            let (lo, hi, m) = (
                r["ci95"][0].as_f64().unwrap(),
                r["ci95"][1].as_f64().unwrap(),
                r["mean_distance"].as_f64().unwrap(),
            );
            assert!(lo <= m && m <= hi);
            assert_eq!(r["forfeits"], 0);
            assert_eq!(r["timeouts"], 0);
        }
        let means: Vec<f64> = rows
            .iter()
            .map(|r| r["mean_distance"].as_f64().unwrap())
            .collect();
        if role == "defender" {
            assert!(means.windows(2).all(|w| w[0] >= w[1]), "{means:?}");
        } else {
            assert!(means.windows(2).all(|w| w[0] <= w[1]), "{means:?}");
        }
    }
    let ratings: f64 = ["defender", "invader"]
        .iter()
        .flat_map(|r| {
            t["standings"][*r]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x["rating"].as_f64().unwrap())
        })
        .sum();
    assert!(ratings.abs() < 1e-6, "ratings sum to zero: {ratings}");
    // Nash defends better than random, in distance and in rating.
    assert!(
        row(&t, "defender", "nash")["rating"].as_f64()
            > row(&t, "defender", "random")["rating"].as_f64()
    );

    // Nash against Nash-like reference play: the pairwise matrix against the exact value.
    // Nash defender against the random invader: the exact mean from the solver.
    let game = territory::game::Game::new(territory::game::preset("paper-6x6").unwrap());
    let solved = territory::solve::shapley(&game, 1e-10, 100_000);
    let uniform = territory::policy::PolicyTable::uniform(&game, territory::game::Role::Invader);
    let exact = territory::solve::evaluate_exact(
        &game,
        solved.policy(territory::game::Role::Defender),
        &uniform,
    );
    let simulated = t["pairwise"]["mean_distance"][0][1].as_f64().unwrap();
    // Distances lie in 0..=10: the standard error of 1500 episodes is below 10/sqrt(1500)/2.
    assert!(
        (simulated - exact.mean_distance).abs() < 4.0 * 5.0 / (episodes as f64).sqrt(),
        "{simulated} vs {}",
        exact.mean_distance
    );
    assert!(t["pairwise"]["mean_distance"][0][0].is_null());
    assert_eq!(
        t["pairwise"]["mean_distance"][0][2], 2.0,
        "Nash against minimax-Q ends at 2 (both play the saddle point)"
    );

    // Each pairing's episodes are stored as a match, replayable.
    let listed = server.get("/v1/tournaments").await.ok(200);
    assert_eq!(listed["tournaments"][0]["id"], id.as_str());
    assert_eq!(listed["tournaments"][0]["standings"], t["standings"]);
    server.stop().await;
}

#[tokio::test]
async fn remote_entrants_play_over_rest_and_an_absent_one_forfeits() {
    let server = spawn_server().await;
    let episodes = 3;
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "preset": "paper-6x6", "episodes": episodes, "seed": 2,
                "move_deadline_ms": 300, "grace_ms": 400,
                "entrants": [
                    {"name": "nash", "policy": "nash"},
                    {"name": "me", "remote": true},
                    {"name": "ghost", "remote": true}
                ]
            }),
        )
        .await
        .ok(201);
    let id = created["id"].as_str().unwrap().to_string();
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
    let (me, ghost) = (token("me"), token("ghost"));
    assert_ne!(me, ghost);
    let events = tokio::spawn(read_events(
        server
            .client
            .get(format!("{}/v1/tournaments/{id}/events", server.base))
            .send()
            .await
            .unwrap(),
    ));
    // Tokens: none, a wrong one, another tournament's.
    server
        .get(&format!("/v1/tournaments/{id}/next"))
        .await
        .error(401, "missing_token");
    server
        .send(
            Method::GET,
            &format!("/v1/tournaments/{id}/next"),
            Some("nope"),
            Body::None,
        )
        .await
        .error(401, "invalid_token");
    server
        .send(
            Method::GET,
            "/v1/tournaments/tr_nope/next",
            Some(&me),
            Body::None,
        )
        .await
        .error(404, "tournament_not_found");

    let played = compete_over_rest(&server, &id, &me, Some(Duration::from_millis(700))).await;
    let t = wait_tournament(&server, &id).await;
    assert_eq!(t["status"], "finished", "{t}");
    assert_eq!(t["progress"]["done"], 6);
    // `me` played nash in both roles; its pairings with the ghost were forfeited by the ghost.
    assert_eq!(played.len(), 2, "{played:?}");
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "me")["episodes"], episodes, "{t}");
        assert_eq!(row(&t, role, "ghost")["episodes"], 0);
        assert_eq!(row(&t, role, "ghost")["forfeits"], 2);
        assert_eq!(row(&t, role, "me")["forfeits"], 0);
        assert!(row(&t, role, "ghost")["mean_distance"].is_null());
        // Forfeited episodes count as lost: the ghost rates lowest.
        let ghost_rating = row(&t, role, "ghost")["rating"].as_f64().unwrap();
        assert!(
            t["standings"][role]
                .as_array()
                .unwrap()
                .iter()
                .all(|r| r["name"] == "ghost" || r["rating"].as_f64().unwrap() > ghost_rating)
        );
    }
    // The late first move was played by the deadline and recorded as a timeout.
    let timeouts = row(&t, "defender", "me")["timeouts"].as_u64().unwrap()
        + row(&t, "invader", "me")["timeouts"].as_u64().unwrap();
    assert!(timeouts >= 1, "{t}");
    let first = server
        .get(&format!("/v1/matches/{}", played[0]))
        .await
        .ok(200);
    assert_eq!(first["status"], "finished", "{first}");
    assert_eq!(first["score"]["episodes"], episodes);
    // The agent reset after every episode: in a paced match that only reads the next one.
    assert_eq!(first["score"]["abandoned"], 0, "{first}");
    let seats = first["seats"].as_object().unwrap();
    assert!(
        seats.values().any(|s| s["timeouts"].as_u64().unwrap() >= 1),
        "{first}"
    );
    let replay = server
        .get(&format!("/v1/matches/{}/replay", played[0]))
        .await
        .ok(200);
    assert!(
        replay["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|e| e["moves"].as_array().unwrap())
            .any(|m| !m["timeouts"].as_array().unwrap().is_empty())
    );

    // The event stream: the tournament first, every pairing, the final state last.
    let events = events.await.unwrap();
    assert_eq!(events[0].0, "tournament");
    let finished: Vec<&Value> = events
        .iter()
        .filter(|(n, _)| n == "match_finished")
        .map(|(_, v)| v)
        .collect();
    assert_eq!(finished.len(), 6, "{events:?}");
    let started: Vec<&Value> = events
        .iter()
        .filter(|(n, _)| n == "match_started")
        .map(|(_, v)| v)
        .collect();
    assert!(started.iter().any(|s| s["match_id"] == played[0].as_str()));
    let (last_name, last) = events.last().unwrap();
    assert_eq!(last_name, "tournament");
    assert_eq!(last["status"], "finished");

    // Over: no more matches, and the entrant is told so.
    server
        .send(
            Method::GET,
            &format!("/v1/tournaments/{id}/next"),
            Some(&me),
            Body::None,
        )
        .await
        .error(409, "tournament_over");
    server.stop().await;
}

#[tokio::test]
async fn a_running_tournament_is_cancelled() {
    let server = spawn_server().await;
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "preset": "paper-2x2", "episodes": 5, "grace_ms": 600000,
                "entrants": [{"name": "nash", "policy": "nash"}, {"name": "late", "remote": true}]
            }),
        )
        .await
        .ok(201);
    let id = created["id"].as_str().unwrap().to_string();
    // Wait until its first match is waiting for the remote entrant.
    let token = created["entrants"][1]["token"]
        .as_str()
        .unwrap()
        .to_string();
    let next = server
        .send(
            Method::GET,
            &format!("/v1/tournaments/{id}/next?wait_ms=10000"),
            Some(&token),
            Body::None,
        )
        .await
        .ok(200);
    let mid = next["match"]["match_id"].as_str().unwrap().to_string();
    let owner = created["owner_token"].as_str().unwrap();
    let t = server
        .post_as(owner, &format!("/v1/tournaments/{id}/cancel"), json!({}))
        .await
        .ok(200);
    assert!(
        ["cancelling", "cancelled"].contains(&t["status"].as_str().unwrap()),
        "{t}"
    );
    let t = wait_tournament(&server, &id).await;
    assert_eq!(t["status"], "cancelled", "{t}");
    assert_eq!(
        server.get(&format!("/v1/matches/{mid}")).await.ok(200)["status"],
        "closed"
    );
    server
        .post_as(owner, &format!("/v1/tournaments/{id}/cancel"), json!({}))
        .await
        .error(409, "tournament_over");
    server
        .post_as(owner, "/v1/tournaments/tr_nope/cancel", json!({}))
        .await
        .error(404, "tournament_not_found");
    server.stop().await;
}

#[tokio::test]
async fn bad_tournaments_are_refused_and_the_server_goes_on() {
    let server = spawn_server().await;
    let two = |extra: Value| {
        let mut body = json!({"preset": "paper-6x6", "episodes": 10, "entrants": [{"name": "a", "policy": "nash"}, {"name": "b", "policy": "random"}]});
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        body
    };
    let cases: Vec<(Value, u16, &str)> = vec![
        (
            json!({"preset": "paper-6x6", "entrants": []}),
            400,
            "too_few_entrants",
        ),
        (
            json!({"preset": "paper-6x6", "entrants": [{"name": "a", "policy": "nash"}]}),
            400,
            "too_few_entrants",
        ),
        (
            json!({"preset": "nope", "entrants": [{"name": "a", "policy": "nash"}, {"name": "b", "policy": "random"}]}),
            400,
            "unknown_preset",
        ),
        (two(json!({"episodes": 0})), 400, "invalid_episodes"),
        (
            two(json!({"episodes": 1_000_000_000u64})),
            400,
            "invalid_episodes",
        ),
        (two(json!({"move_deadline_ms": 0})), 400, "invalid_deadline"),
        (
            two(json!({"grace_ms": 100_000_000u64})),
            400,
            "invalid_grace",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "policy": "nash"}, {"name": "a", "policy": "random"}]}),
            ),
            422,
            "duplicate_entrant",
        ),
        (
            two(
                json!({"entrants": [{"name": "a b", "policy": "nash"}, {"name": "b", "policy": "random"}]}),
            ),
            400,
            "invalid_entrant",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "policy": "nash", "remote": true}, {"name": "b", "policy": "random"}]}),
            ),
            400,
            "invalid_entrant",
        ),
        (
            two(json!({"entrants": [{"name": "a"}, {"name": "b", "policy": "random"}]})),
            400,
            "invalid_entrant",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "policy": "no-such"}, {"name": "b", "policy": "random"}]}),
            ),
            404,
            "policy_not_found",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "policy": "paper-2x2/defender/nash"}, {"name": "b", "policy": "random"}]}),
            ),
            422,
            "policy_mismatch",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "defender": "paper-6x6/invader/nash", "invader": "nash"}, {"name": "b", "policy": "random"}]}),
            ),
            422,
            "policy_mismatch",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "learner": {"algorithm": "nope"}}, {"name": "b", "policy": "random"}]}),
            ),
            400,
            "invalid_learner",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "learner": {"algorithm": "wolf-phc", "iterations": 0}}, {"name": "b", "policy": "random"}]}),
            ),
            400,
            "invalid_iterations",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "learner": {"algorithm": "wolf-phc", "iterations": 1_000_000_000_000u64}}, {"name": "b", "policy": "random"}]}),
            ),
            400,
            "invalid_iterations",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "learner": {"algorithm": "wolf-phc", "params": {"alpha": -1}}}, {"name": "b", "policy": "random"}]}),
            ),
            422,
            "invalid_learner",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "learner": {"algorithm": "random"}}, {"name": "b", "policy": "random"}]}),
            ),
            422,
            "invalid_learner",
        ),
        (
            two(
                json!({"entrants": [{"name": "a", "learner": {"algorithm": "wolf-phc", "opponent": "no-such"}}, {"name": "b", "policy": "random"}]}),
            ),
            404,
            "policy_not_found",
        ),
        (two(json!({"bogus": 1})), 400, "invalid_request"),
    ];
    for (body, status, code) in cases {
        let r = server.post("/v1/tournaments", body.clone()).await;
        assert_eq!(
            (r.status, r.body["error"]["code"].as_str().unwrap_or("")),
            (status, code),
            "{body}: {r:?}"
        );
        // And the server keeps serving.
        server.get("/v1/presets").await.ok(200);
    }
    server
        .get("/v1/tournaments/tr_nope")
        .await
        .error(404, "tournament_not_found");
    server
        .get("/v1/tournaments?limit=0")
        .await
        .error(400, "invalid_request");
    assert_eq!(
        server.get("/v1/tournaments").await.ok(200)["tournaments"],
        json!([])
    );
    server.stop().await;
}

#[tokio::test]
async fn a_remote_entrant_that_connects_late_within_the_grace_period_plays_everything() {
    let server = spawn_server().await;
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "preset": "paper-6x6", "episodes": 2, "seed": 6,
                "move_deadline_ms": 100, "grace_ms": 20000,
                "entrants": [{"name": "nash", "policy": "nash"}, {"name": "late", "remote": true}]
            }),
        )
        .await
        .ok(201);
    let id = created["id"].as_str().unwrap().to_string();
    let token = created["entrants"][1]["token"]
        .as_str()
        .unwrap()
        .to_string();
    // Longer than three deadlines: a match opened before it connects would be forfeited
    // (time itself).
    tokio::time::sleep(Duration::from_millis(600)).await;
    let t = server.get(&format!("/v1/tournaments/{id}")).await.ok(200);
    assert_eq!(
        t["progress"]["done"], 0,
        "nothing is played before it connects: {t}"
    );
    let played = compete_over_rest(&server, &id, &token, None).await;
    assert_eq!(played.len(), 2);
    let t = wait_tournament(&server, &id).await;
    for role in ["defender", "invader"] {
        assert_eq!(row(&t, role, "late")["episodes"], 2, "{t}");
        assert_eq!(row(&t, role, "late")["forfeits"], 0, "{t}");
    }
    // A label names the preset's reference policy in a match too.
    let m = server
        .create(json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "minimax-q"}}))
        .await;
    assert_eq!(
        m["seats"]["invader"]["token"].as_str().map(str::len),
        Some(32)
    );
    let view = server
        .get(&format!("/v1/matches/{}", m["id"].as_str().unwrap()))
        .await
        .ok(200);
    assert_eq!(
        view["seats"]["defender"]["policy"],
        "paper-6x6/defender/minimax-q"
    );
    server.stop().await;
}

/// A custom game: a 3x4 board with its territory in a corner.
fn custom_game(width: u32) -> Value {
    json!({"width": width, "height": 4, "territory": [width - 1, 3],
           "invader_start": [0, 0], "defender_start": [width - 1, 2]})
}

/// `nash` and `random` exist on every game: made on first use, listed with their exact
/// exploitability (a Nash strategy's is 0), seated over REST and gRPC, entered in a
/// tournament; a learned label on a custom game says what to do instead.
#[tokio::test]
async fn nash_and_random_exist_on_every_game() {
    use territory::grpc::pb;
    let server = spawn_server().await;
    let game = custom_game(3);
    let created = server
        .post(
            "/v1/matches",
            json!({"game": game, "defender": {"policy": "nash"}, "invader": {"remote": true}}),
        )
        .await
        .ok(201);
    assert!(
        created["seats"]["invader"]["token"].is_string(),
        "{created}"
    );
    let policies = server.get("/v1/policies").await.ok(200);
    let listed = |name_end: &str| -> Value {
        policies["policies"]
            .as_array()
            .expect("a list")
            .iter()
            .find(|p| {
                let n = p["name"].as_str().unwrap();
                n.starts_with("custom-") && n.ends_with(name_end)
            })
            .cloned()
            .unwrap_or_else(|| panic!("no custom {name_end} in {policies}"))
    };
    let nash = listed("/defender/nash");
    assert_eq!(nash["reference"], true, "{nash}");
    assert!(
        nash["exploitability"].as_f64().unwrap().abs() < 1e-6,
        "{nash}"
    );
    // Its name says which game: 12 hex digits of the rules' hash.
    let name = nash["name"].as_str().unwrap();
    let hash = name
        .split('/')
        .next()
        .unwrap()
        .trim_start_matches("custom-");
    assert!(
        hash.len() == 12 && hash.chars().all(|c| c.is_ascii_hexdigit()),
        "{name}"
    );

    // Over gRPC, `random` on the same game; then both on another game of its own name.
    let mut matches = pb::matches_client::MatchesClient::new(server.channel().await);
    let seat = |policy: &str| pb::Seat {
        kind: Some(pb::seat::Kind::Policy(policy.into())),
    };
    let remote = pb::Seat {
        kind: Some(pb::seat::Kind::Remote(pb::seat::Remote {})),
    };
    matches
        .create_match(pb::CreateMatchRequest {
            game: Some(pb::GameSelector {
                game: Some(pb::game_selector::Game::GameJson(game.to_string())),
            }),
            invader: Some(seat("random")),
            defender: Some(remote.clone()),
            ..Default::default()
        })
        .await
        .expect("random plays the invader of a custom game over gRPC");
    let policies = server.get("/v1/policies").await.ok(200);
    let random = policies["policies"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == format!("custom-{hash}/invader/random"))
        .unwrap_or_else(|| panic!("the same game's random: {policies}"));
    assert!(
        random["exploitability"].as_f64().unwrap() > 0.01,
        "{random}"
    );

    // A tournament of nash against random on a custom game: played, nash ahead.
    let t = server
        .post(
            "/v1/tournaments",
            json!({"game": custom_game(4), "episodes": 100, "seed": 3, "entrants": [
                {"name": "n", "policy": "nash"}, {"name": "r", "policy": "random"}]}),
        )
        .await
        .ok(201);
    let done = wait_tournament(&server, t["id"].as_str().unwrap()).await;
    assert_eq!(done["status"], "finished", "{done}");
    let mean = |role: &str, who: &str| row(&done, role, who)["mean_distance"].as_f64().unwrap();
    assert!(mean("defender", "n") >= mean("defender", "r"), "{done}");
    let four: Vec<String> = server.get("/v1/policies").await.ok(200)["policies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .filter(|n| n.starts_with("custom-") && !n.starts_with(&format!("custom-{hash}")))
        .collect();
    assert_eq!(
        four.len(),
        4,
        "both roles of both, for the 4-wide game: {four:?}"
    );

    // A learned label has no reference on a custom game: the error says what to do.
    let m = server
        .post(
            "/v1/matches",
            json!({"game": game, "defender": {"policy": "minimax-q"}, "invader": {"remote": true}}),
        )
        .await
        .error(404, "policy_not_found");
    for says in [
        "custom game",
        "nash",
        "learner",
        "train:minimax-q@N",
        "/v1/trainings",
        "upload",
    ] {
        assert!(m.contains(says), "{says:?} in {m}");
    }
    let e = matches
        .create_match(pb::CreateMatchRequest {
            game: Some(pb::GameSelector {
                game: Some(pb::game_selector::Game::GameJson(game.to_string())),
            }),
            invader: Some(remote),
            defender: Some(seat("minimax-q")),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::NotFound);
    assert!(
        e.message().starts_with("policy_not_found: no reference"),
        "{e:?}"
    );
    server.stop().await;
}

/// New solves count against the caller's address (a solved game is answered from
/// memory), over REST and gRPC, for a solution and for `nash` on a custom game; a game
/// over the solver's limit says the limit.
#[tokio::test]
async fn new_solves_count_against_the_address_and_the_solver_says_its_limit() {
    use territory::grpc::pb;
    let server = spawn_server_with(AppConfig {
        limits: territory::app::Limits {
            solves_per_address: Some(2),
            ..territory::app::Limits::off()
        },
        max_solve_states: 300,
        ..AppConfig::default()
    })
    .await;
    server
        .post("/v1/solutions", json!({"game": custom_game(3)}))
        .await
        .ok(200);
    server
        .post("/v1/solutions", json!({"game": custom_game(4)}))
        .await
        .ok(200);
    // Solved before: from memory, however often.
    for _ in 0..3 {
        server
            .post("/v1/solutions", json!({"game": custom_game(3)}))
            .await
            .ok(200);
    }
    let r = server
        .post("/v1/solutions", json!({"game": custom_game(2)}))
        .await;
    let m = r.error(429, "too_many_solves");
    assert!(m.contains("--max-solves-per-address"), "{m}");
    let after: u64 = r.headers["retry-after"].to_str().unwrap().parse().unwrap();
    assert!((1..=60).contains(&after), "{after}");
    // `nash` on a custom game not solved yet is a new solve too.
    server
        .post(
            "/v1/matches",
            json!({"game": custom_game(2), "defender": {"policy": "nash"}, "invader": {"remote": true}}),
        )
        .await
        .error(429, "too_many_solves");
    // A preset's solution is held from the start.
    server.get("/v1/presets/paper-6x6/solution").await.ok(200);
    let mut games = pb::games_client::GamesClient::new(server.channel().await);
    let e = games
        .get_solution(pb::GetSolutionRequest {
            game: Some(pb::GameSelector {
                game: Some(pb::game_selector::Game::GameJson(
                    custom_game(2).to_string(),
                )),
            }),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::ResourceExhausted, "{e:?}");
    assert!(e.message().starts_with("too_many_solves: "), "{e:?}");
    // Over the solver's limit (300 live states here), the error names the limit.
    let big = json!({"width": 5, "height": 5, "territory": [4, 4],
                     "invader_start": [0, 0], "defender_start": [4, 3]});
    let m = server
        .post("/v1/solutions", json!({"game": big}))
        .await
        .error(413, "game_too_large");
    assert!(
        m.contains("the solver's limit on this server is 300"),
        "{m}"
    );
    server.stop().await;
}

/// A stored record's JSON without what differs between two creations by design: ids,
/// tokens, seeds and secrets, and times.
fn without_ids(v: &Value) -> Value {
    match v {
        Value::Object(o) => Value::Object(
            o.iter()
                .filter(|(k, _)| {
                    !(k.as_str() == "id"
                        || k.ends_with("_id")
                        || k.contains("token")
                        || k.contains("seed")
                        || k.contains("secret")
                        || k.ends_with("_ms") && k.contains("_at"))
                })
                .map(|(k, v)| (k.clone(), without_ids(v)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(without_ids).collect()),
        other => other.clone(),
    }
}

/// The same match, batch, training and tournament, every optional field omitted, over
/// REST and over gRPC: the stored records agree on every field but ids, tokens, seeds, secrets and times (one
/// table of defaults in the use-case layer, which each front end maps "absent" to).
#[tokio::test]
async fn requests_with_every_optional_field_omitted_store_the_same_over_rest_and_grpc() {
    use territory::grpc::pb;
    let server = spawn_server().await;
    let channel = server.channel().await;
    let remote = || pb::Seat {
        kind: Some(pb::seat::Kind::Remote(pb::seat::Remote {})),
    };
    let policy = |p: &str| pb::Seat {
        kind: Some(pb::seat::Kind::Policy(p.into())),
    };

    let rest_match = server
        .post(
            "/v1/matches",
            json!({"invader": {"remote": true}, "defender": {"policy": "nash"}}),
        )
        .await
        .ok(201)["id"]
        .as_str()
        .unwrap()
        .to_string();
    let grpc_match = pb::matches_client::MatchesClient::new(channel.clone())
        .create_match(pb::CreateMatchRequest {
            invader: Some(remote()),
            defender: Some(policy("nash")),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .id;

    let rest_training = server
        .post(
            "/v1/trainings",
            json!({"defender": "random", "invader": "random", "iterations": 10}),
        )
        .await
        .ok(202)["id"]
        .as_str()
        .unwrap()
        .to_string();
    let learner = |a: &str| {
        Some(pb::Learner {
            algorithm: a.into(),
            params_json: String::new(),
        })
    };
    let grpc_training = pb::trainings_client::TrainingsClient::new(channel.clone())
        .start_training(pb::StartTrainingRequest {
            defender: learner("random"),
            invader: learner("random"),
            iterations: 10,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .training
        .unwrap()
        .id;

    let rest_tournament = server
        .post(
            "/v1/tournaments",
            json!({"entrants": [{"name": "n", "policy": "nash"}, {"name": "r", "policy": "random"},
                                {"name": "q", "learner": {"algorithm": "q-learning"}}]}),
        )
        .await
        .ok(201)["id"]
        .as_str()
        .unwrap()
        .to_string();
    let entrant = |name: &str, kind| pb::TournamentEntrant {
        name: name.into(),
        kind: Some(kind),
    };
    let grpc_tournament = pb::tournaments_client::TournamentsClient::new(channel)
        .create_tournament(pb::CreateTournamentRequest {
            entrants: vec![
                entrant("n", pb::tournament_entrant::Kind::Policy("nash".into())),
                entrant("r", pb::tournament_entrant::Kind::Policy("random".into())),
                entrant(
                    "q",
                    pb::tournament_entrant::Kind::Learner(pb::LearnerEntrant {
                        learner: learner("q-learning"),
                        ..Default::default()
                    }),
                ),
            ],
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .id;

    // A batch: over REST a request, over gRPC the `create` of a `PlayBatch` stream (held
    // open until the server stops).
    let rest_batch = server
        .post(
            "/v1/batches",
            json!({"role": "invader", "opponent": "random", "num_matches": 2}),
        )
        .await
        .ok(201)["batch"]["match_ids"][0]
        .as_str()
        .unwrap()
        .to_string();
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    tx.send(pb::PlayBatchRequest {
        seq: None,
        request: Some(pb::play_batch_request::Request::Create(
            pb::CreateBatchRequest {
                role: pb::Role::Invader.into(),
                opponents: vec!["random".into()],
                num_matches: 2,
                ..Default::default()
            },
        )),
    })
    .await
    .unwrap();
    let mut inbound = pb::batches_client::BatchesClient::new(server.channel().await)
        .play_batch(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let grpc_batch = match inbound.message().await.unwrap().unwrap().response {
        Some(pb::play_batch_response::Response::Opened(o)) => o.batch.unwrap().match_ids[0].clone(),
        other => panic!("expected opened, got {other:?}"),
    };

    let (_dir, db) = server.stop_keeping_db().await;
    drop((tx, inbound));
    let store = territory::store::open(&format!("sqlite://{}", db.display()))
        .await
        .expect("the database opens");
    let json = |s: &str| -> Value { serde_json::from_str(s).expect("stored JSON") };
    let (a, b) = (
        store.get_match(&rest_batch).await.unwrap(),
        store.get_match(&grpc_batch).await.unwrap(),
    );
    assert_eq!(
        without_ids(&json(&a.spec)),
        without_ids(&json(&b.spec)),
        "batch members"
    );
    let (a, b) = (
        store.get_match(&rest_match).await.unwrap(),
        store.get_match(&grpc_match).await.unwrap(),
    );
    assert_eq!(
        without_ids(&json(&a.spec)),
        without_ids(&json(&b.spec)),
        "matches"
    );
    let (a, b) = (
        store.get_training(&rest_training).await.unwrap(),
        store.get_training(&grpc_training).await.unwrap(),
    );
    assert_eq!(
        without_ids(&json(&a.request)),
        without_ids(&json(&b.request)),
        "trainings"
    );
    assert_eq!(a.total, b.total);
    let (a, b) = (
        store.get_tournament(&rest_tournament).await.unwrap(),
        store.get_tournament(&grpc_tournament).await.unwrap(),
    );
    let (sa, sb) = (json(&a.spec), json(&b.spec));
    assert_eq!(without_ids(&sa), without_ids(&sb), "tournaments");
    // The omitted fields took the documented defaults.
    assert_eq!(sa["episodes"], 100, "{sa}");
    store.close().await;
}

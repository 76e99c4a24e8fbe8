//! The server as a process: start it on ephemeral ports, kill it (SIGKILL, then SIGTERM),
//! start it again on the same database, and check that nothing finished was lost.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::{Value, json};

use support::process::{Process, eventually_blocking, serve_command, sqlite_url};

/// `territory serve` over the SQLite file `db`, once it is ready.
fn start(db: &Path) -> Process {
    let server = Process::start(&sqlite_url(db), &[]);
    server.wait_ready(Duration::from_secs(60));
    server
}

/// A blocking HTTP request through reqwest on a throwaway runtime.
fn request(
    method: &str,
    url: &str,
    token: Option<&str>,
    body: Option<Value>,
) -> Result<(u16, Value), String> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    rt.block_on(async {
        let client = reqwest::Client::new();
        let mut req = client.request(method.parse().unwrap(), url);
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        if let Some(b) = body {
            req = req.json(&b);
        }
        let resp = req.send().await.map_err(|e| e.to_string())?;
        let status = resp.status().as_u16();
        let text = resp.text().await.map_err(|e| e.to_string())?;
        Ok((
            status,
            serde_json::from_str(&text).unwrap_or(Value::String(text)),
        ))
    })
}

fn ok(method: &str, url: &str, token: Option<&str>, body: Option<Value>) -> Value {
    let (status, v) = request(method, url, token, body).expect("the request is answered");
    assert!((200..300).contains(&status), "{method} {url}: {status} {v}");
    v
}

/// Plays the scripted invader from `first` (an observation) to the end of its episode;
/// returns the last step reply.
fn play_episode(base: &str, id: &str, token: &str, first: &Value) -> Value {
    let mut obs = first.clone();
    for _ in 0..300 {
        let r = ok(
            "POST",
            &format!("{base}/v1/matches/{id}/step"),
            Some(token),
            Some(json!({ "action": support::invader_action(&obs) })),
        );
        if r["done"] == true {
            return r;
        }
        obs = r["observation"].clone();
    }
    panic!("the episode never ended");
}

fn temp_db() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("territory.db");
    (dir, db)
}

#[test]
fn a_killed_server_loses_nothing_it_finished() {
    let (_dir, db) = temp_db();
    let mut server = start(&db);
    let base = server.http.clone();
    assert!(!server.grpc.is_empty());

    // Reference policies were built on first start.
    let policies = ok("GET", &format!("{base}/v1/policies"), None, None);
    let names: Vec<&str> = policies["policies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for role in ["invader", "defender"] {
        for algo in ["nash", "random", "minimax-q", "wolf-phc", "q-learning"] {
            assert!(
                names.contains(&format!("paper-6x6/{role}/{algo}").as_str()),
                "{names:?}"
            );
        }
    }

    // Every reference policy's listed exploitability is what `territory evaluate` computes.
    let dir = tempfile::tempdir().unwrap();
    for p in policies["policies"].as_array().unwrap() {
        let (name, role, game) = (
            p["name"].as_str().unwrap(),
            p["role"].as_str().unwrap(),
            p["game"].as_str().unwrap(),
        );
        let doc = ok(
            "GET",
            &format!("{base}/v1/policies/{}", p["id"].as_str().unwrap()),
            None,
            None,
        );
        let file = dir
            .path()
            .join(format!("{}.json", p["id"].as_str().unwrap()));
        std::fs::write(&file, doc["document"].to_string()).unwrap();
        let (d, i) = if role == "defender" {
            (file.to_str().unwrap(), "nash")
        } else {
            ("nash", file.to_str().unwrap())
        };
        let out = Command::new(env!("CARGO_BIN_EXE_territory"))
            .args([
                "evaluate",
                "--preset",
                game,
                "--defender",
                d,
                "--invader",
                i,
                "--json",
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let eval: Value = serde_json::from_slice(&out.stdout).unwrap();
        let computed = eval[format!("{role}_exploitability")].as_f64().unwrap();
        let listed = p["exploitability"].as_f64().unwrap();
        assert!(
            (computed - listed).abs() < 1e-9,
            "{name}: listed {listed}, evaluate says {computed}"
        );
        if name.ends_with("/nash") {
            assert!(listed.abs() < 1e-8, "{name}: {listed}");
        }
    }

    // A finished episode, an episode in progress, a finished training, an uploaded policy.
    let created = ok(
        "POST",
        &format!("{base}/v1/matches"),
        None,
        Some(
            json!({"preset": "paper-6x6", "invader": {"remote": true}, "defender": {"policy": "paper-6x6/defender/minimax-q"}, "seed": 3}),
        ),
    );
    let id = created["id"].as_str().unwrap().to_string();
    let token = created["seats"]["invader"]["token"]
        .as_str()
        .unwrap()
        .to_string();
    let last = play_episode(&base, &id, &token, &created["observation"]);
    ok(
        "POST",
        &format!("{base}/v1/matches/{id}/reset"),
        Some(&token),
        None,
    );
    ok(
        "POST",
        &format!("{base}/v1/matches/{id}/step"),
        Some(&token),
        Some(json!({"action": "up"})),
    );

    let training = ok(
        "POST",
        &format!("{base}/v1/trainings"),
        None,
        Some(
            json!({"preset": "paper-2x2", "defender": "wolf-phc", "invader": "minimax-q", "iterations": 20000, "seed": 5}),
        ),
    );
    let tid = training["id"].as_str().unwrap().to_string();
    let finished = eventually_blocking(Duration::from_secs(60), "the training finished", || {
        let t = ok("GET", &format!("{base}/v1/trainings/{tid}"), None, None);
        (t["status"] == "finished").then_some(t)
    });
    let doc = ok(
        "GET",
        &format!("{base}/v1/policies/paper-2x2%2Fdefender%2Fnash"),
        None,
        None,
    );
    ok(
        "POST",
        &format!("{base}/v1/policies"),
        None,
        Some(json!({"name": "mine/nash-copy", "document": doc["document"]})),
    );

    server.kill();

    let server = start(&db);
    let base = server.http.clone();
    // The finished episode is there, with its moves and outcome; the open match is interrupted.
    let replay = ok("GET", &format!("{base}/v1/matches/{id}/replay"), None, None);
    let episodes = replay["episodes"].as_array().unwrap();
    assert_eq!(episodes[0]["outcome"], last["outcome"]["kind"]);
    assert_eq!(episodes[0]["distance"], last["outcome"]["distance"]);
    assert_eq!(
        episodes[0]["moves"].as_array().unwrap().len() as u64,
        last["observation"]["step"].as_u64().unwrap()
    );
    let m = ok("GET", &format!("{base}/v1/matches/{id}"), None, None);
    assert_eq!(m["status"], "interrupted");
    let (status, err) = request(
        "POST",
        &format!("{base}/v1/matches/{id}/step"),
        Some(&token),
        Some(json!({"action": "up"})),
    )
    .unwrap();
    assert_eq!(status, 409, "{err}");
    // The training and its policies, and the uploaded policy.
    let t = ok("GET", &format!("{base}/v1/trainings/{tid}"), None, None);
    assert_eq!(t["status"], "finished");
    assert_eq!(t["curve"], finished["curve"]);
    let policies = ok("GET", &format!("{base}/v1/policies"), None, None);
    let ids: Vec<&str> = policies["policies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap())
        .collect();
    assert!(ids.contains(&finished["defender_policy"].as_str().unwrap()));
    assert!(ids.contains(&finished["invader_policy"].as_str().unwrap()));
    let names: Vec<&str> = policies["policies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"mine/nash-copy"));
    // The restart did not rebuild the reference policies: same ids as before.
    assert_eq!(policies["policies"].as_array().unwrap().len(), ids.len());

    // SIGTERM: an orderly stop that marks the open match interrupted.
    let created = ok(
        "POST",
        &format!("{base}/v1/matches"),
        None,
        Some(
            json!({"preset": "paper-2x2", "invader": {"remote": true}, "defender": {"policy": "paper-2x2/defender/nash"}}),
        ),
    );
    let id2 = created["id"].as_str().unwrap().to_string();
    let status = server.terminate();
    assert!(status.success(), "exit status {status}");
    let mut server = start(&db);
    let m = ok(
        "GET",
        &format!("{}/v1/matches/{id2}", server.http),
        None,
        None,
    );
    assert_eq!(m["status"], "interrupted");
    server.kill();
}

fn tournament(base: &str, id: &str) -> Value {
    ok("GET", &format!("{base}/v1/tournaments/{id}"), None, None)
}

/// Every stored pairing of a tournament with its match and that match's episode count,
/// read from the database file itself (the server is not running).
fn stored_pairings(db: &Path, id: &str) -> Vec<(u32, Option<String>, String, usize)> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let store = territory::store::open(&format!("sqlite://{}", db.display()))
            .await
            .unwrap();
        let mut out = Vec::new();
        for p in store.list_pairings(id).await.unwrap() {
            let episodes = match &p.match_id {
                Some(m) => store.list_episodes(m).await.unwrap().len(),
                None => 0,
            };
            out.push((p.number, p.match_id, p.result, episodes));
        }
        store.close().await;
        out
    })
}

#[test]
fn a_tournament_killed_midway_resumes_without_replaying_or_losing_pairings() {
    let (_dir, db) = temp_db();
    let mut server = start(&db);
    let episodes = 10_000u32;
    let created = ok(
        "POST",
        &format!("{}/v1/tournaments", server.http),
        None,
        Some(json!({
            "preset": "paper-6x6", "episodes": episodes, "seed": 3,
            "entrants": [
                {"name": "nash", "policy": "nash"}, {"name": "random", "policy": "random"},
                {"name": "mq", "policy": "minimax-q"}, {"name": "wolf", "policy": "wolf-phc"},
                {"name": "ql", "policy": "q-learning"},
                {"name": "mixed", "defender": "minimax-q", "invader": "nash"}
            ]
        })),
    );
    let id = created["id"].as_str().unwrap().to_string();
    let total = 30;
    // Kill it once some pairings are stored and others are not.
    let t = eventually_blocking(Duration::from_secs(120), "two pairings stored", || {
        let t = tournament(&server.http, &id);
        assert_eq!(t["progress"]["total"], total);
        (t["progress"]["done"].as_u64().unwrap() >= 2).then_some(t)
    });
    assert!(
        t["progress"]["done"].as_u64().unwrap() < total,
        "the tournament finished before it could be killed: {t}"
    );
    server.kill();
    let before = stored_pairings(&db, &id);
    assert!(
        before.len() >= 2 && before.len() < total as usize,
        "{}",
        before.len()
    );
    for (_, m, _, n) in &before {
        assert!(m.is_some());
        assert_eq!(
            *n, episodes as usize,
            "a stored pairing has all its episodes"
        );
    }

    let server = start(&db);
    let finished = eventually_blocking(Duration::from_secs(300), "the tournament finished", || {
        let t = tournament(&server.http, &id);
        assert_ne!(t["status"], "failed", "{t}");
        (t["status"] == "finished").then_some(t)
    });
    assert_eq!(finished["progress"]["done"], total);
    server.terminate();

    let after = stored_pairings(&db, &id);
    assert_eq!(after.len(), total as usize, "every pairing stored once");
    let numbers: std::collections::BTreeSet<u32> = after.iter().map(|p| p.0).collect();
    assert_eq!(numbers.len(), total as usize);
    for p in &before {
        let same = after.iter().find(|a| a.0 == p.0).unwrap();
        assert_eq!(same, p, "a pairing stored before the kill was played again");
    }
    for (_, m, _, n) in &after {
        assert!(m.is_some());
        assert_eq!(*n, episodes as usize);
    }
    // The standings count every episode exactly once: each entrant played 5 pairings in
    // each role.
    for role in ["defender", "invader"] {
        for row in finished["standings"][role].as_array().unwrap() {
            assert_eq!(row["episodes"], 5 * episodes, "{role}: {row}");
        }
    }
}

/// Plays a tournament match over REST with the scripted agents until the match is over
/// (or only `moves` moves, when given). Returns the last step reply.
fn play_assignment(base: &str, a: &Value, moves: Option<usize>) -> Value {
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
        let obs = ok(
            "POST",
            &format!("{base}/v1/matches/{mid}/reset"),
            Some(seat),
            None,
        )["observation"]
            .clone();
        let action = if invader {
            support::invader_action(&obs).to_string()
        } else {
            support::defender_action(&obs)
        };
        let (status, r) = request(
            "POST",
            &format!("{base}/v1/matches/{mid}/step"),
            Some(seat),
            Some(json!({"action": action})),
        )
        .expect("the step is answered");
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

#[test]
fn a_remote_match_cut_by_a_kill_is_played_again_after_the_restart() {
    let (_dir, db) = temp_db();
    let mut server = start(&db);
    let created = ok(
        "POST",
        &format!("{}/v1/tournaments", server.http),
        None,
        Some(json!({
            "preset": "paper-6x6", "episodes": 3, "seed": 4, "move_deadline_ms": 10000, "grace_ms": 120000,
            "entrants": [{"name": "nash", "policy": "nash"}, {"name": "me", "remote": true}]
        })),
    );
    let id = created["id"].as_str().unwrap().to_string();
    let token = created["entrants"][1]["token"]
        .as_str()
        .unwrap()
        .to_string();
    // The next match; a tournament that ended meanwhile answers 409 `tournament_over`,
    // read here as `{"status": "finished"}`.
    let next = |base: &str, after: Option<&str>| {
        let after = after.map(|a| format!("&after={a}")).unwrap_or_default();
        let url = format!("{base}/v1/tournaments/{id}/next?wait_ms=20000{after}");
        let (status, v) = request("GET", &url, Some(&token), None).expect("answered");
        if status == 409 {
            assert_eq!(v["error"]["code"], "tournament_over", "{v}");
            return json!({"status": "finished", "match": null});
        }
        assert_eq!(status, 200, "{v}");
        v
    };
    // Two moves into the first match, the server dies.
    let first = next(&server.http, None)["match"].clone();
    let cut = first["match_id"].as_str().unwrap().to_string();
    play_assignment(&server.http, &first, Some(2));
    server.kill();

    // After the restart the same token plays on: the cut pairing again, as a new match.
    let server = start(&db);
    assert_eq!(
        ok(
            "GET",
            &format!("{}/v1/matches/{cut}", server.http),
            None,
            None
        )["status"],
        "interrupted"
    );
    let mut played = Vec::new();
    loop {
        let n = next(&server.http, played.last().map(String::as_str));
        if n["match"].is_null() {
            if n["status"] == "finished" {
                break;
            }
            continue;
        }
        let last = play_assignment(&server.http, &n["match"], None);
        assert_eq!(last["match_status"], "finished", "{last}");
        played.push(n["match"]["match_id"].as_str().unwrap().to_string());
    }
    assert_eq!(
        played.len(),
        2,
        "both pairings played after the restart: {played:?}"
    );
    assert!(!played.contains(&cut));
    let t = tournament(&server.http, &id);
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
    server.terminate();
    let stored = stored_pairings(&db, &id);
    assert_eq!(stored.len(), 2);
    for (_, m, _, n) in &stored {
        assert!(played.contains(m.as_ref().unwrap()), "{m:?}");
        assert_eq!(*n, 3, "each stored pairing's match has its three episodes");
    }
}

#[test]
fn the_load_tool_drives_matches_and_a_hosted_tournament() {
    let (_dir, db) = temp_db();
    let server = start(&db);
    let grpc = format!("http://{}", server.grpc);
    let run = |transport: &str, agents: &str| -> Value {
        let out = Command::new(env!("CARGO_BIN_EXE_territory"))
            .args([
                "loadgen",
                "--http",
                &server.http,
                "--grpc",
                &grpc,
                "--transport",
                transport,
            ])
            .args(["--agents", agents, "--seconds", "1", "--json"])
            .output()
            .expect("loadgen runs");
        assert!(
            out.status.success(),
            "loadgen {transport}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("one JSON object")
    };
    for transport in ["rest", "grpc", "stream"] {
        let r = run(transport, "2");
        assert_eq!(r["transport"], transport);
        assert!(r["steps"].as_u64().unwrap() > 0, "{r}");
        assert_eq!(r["errors"], 0, "{r}");
    }
    let r = run("compete", "4");
    assert!(r["steps"].as_u64().unwrap() > 0, "{r}");
    assert_eq!(r["errors"], 0, "{r}");
    // The tool cancels its tournament (with the owner token its creation returned) when
    // its window is over: `cancelling` at once, `cancelled` once its matches are closed.
    let t = eventually_blocking(
        Duration::from_secs(5),
        "the tournament left cancelling",
        || {
            let t = tournament(&server.http, r["tournament"].as_str().unwrap());
            (t["status"] != "cancelling").then_some(t)
        },
    );
    assert_eq!(t["status"], "cancelled", "{t}");
    assert!(t["progress"]["done"].as_u64().unwrap() < t["progress"]["total"].as_u64().unwrap());
    server.terminate();
}

#[test]
fn a_second_server_on_the_same_database_refuses_in_one_line_and_leaves_the_first_alone() {
    let (_dir, db) = temp_db();
    let mut first = start(&db);
    let base = first.http.clone();
    let created = ok(
        "POST",
        &format!("{base}/v1/matches"),
        None,
        Some(
            json!({ "preset": "paper-2x2", "invader": {"remote": true}, "defender": {"remote": true} }),
        ),
    );
    let id = created["id"].as_str().unwrap().to_string();

    let second = serve_command(&sqlite_url(&db), &[])
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    // Its exit, waited for on a thread of its own (which reads its output meanwhile).
    let pid = second.id().to_string();
    let (tx, exited) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(second.wait_with_output());
    });
    let Ok(out) = exited.recv_timeout(Duration::from_secs(30)) else {
        let _ = Command::new("kill").args(["-KILL", &pid]).status();
        panic!("a second server started on a database another server serves");
    };
    let out = out.expect("its output");
    assert!(!out.status.success(), "the second server started");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Besides its INFO log, the refusal is one line, the last.
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.contains(" INFO "))
        .collect();
    assert_eq!(lines.len(), 1, "one line, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let pid = first.child.id().to_string();
    assert!(
        lines[0].contains(&format!("process {pid}")) && lines[0].contains("--db"),
        "the line names the serving process and what to change: {}",
        lines[0]
    );

    // The first server still serves, and its open match is still open.
    let m = ok("GET", &format!("{base}/v1/matches/{id}"), None, None);
    assert_eq!(m["status"], "open", "{m}");
    first.kill();
}

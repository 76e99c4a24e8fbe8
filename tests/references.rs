//! The served reference policies, over the wire: a real server (REST and gRPC on
//! `127.0.0.1:0`, a fresh SQLite file) lists them with their exact figures; every figure
//! is checked against `territory evaluate` of the downloaded document and against the
//! targets of its preset (or the listing says why not, with the figure); a database that
//! holds an older reference gets the shipped one and keeps the old one under a suffix; and
//! a rebuild of the committed reference documents gives the same content hashes.

mod support;

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use tempfile::TempDir;

use support::Server;

use territory::app::AppConfig;
use territory::store::PolicyRecord;

/// The learned references of every preset, both roles.
const LEARNED: [&str; 6] = [
    "minimax-q",
    "wolf-phc",
    "q-learning",
    "nash-q",
    "smooth-fp",
    "model-based",
];

/// A server (`support`, the default configuration) over the SQLite file `db`.
async fn spawn_server(db: &Path) -> Server {
    support::spawn_server_on(db, AppConfig::default()).await
}

/// The policies a server lists.
async fn policies(server: &Server) -> Vec<Value> {
    server.get("/v1/policies").await.ok(200)["policies"]
        .as_array()
        .expect("a list")
        .clone()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number in {v}"))
}

/// `territory evaluate --json` of a defender against an invader (files or names).
fn evaluate(preset: &str, defender: &str, invader: &str) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_territory"))
        .args([
            "evaluate",
            "--preset",
            preset,
            "--defender",
            defender,
            "--invader",
            invader,
            "--json",
        ])
        .output()
        .expect("territory runs");
    assert!(out.status.success(), "{out:?}");
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[tokio::test(flavor = "multi_thread")]
async fn served_references_meet_their_figures_as_evaluate_computes_them() {
    let dir = TempDir::new().unwrap();
    let server = spawn_server(&dir.path().join("territory.db")).await;
    let listed = policies(&server).await;
    for preset in ["paper-2x2", "paper-6x6"] {
        let (t_start, t_all) = if preset == "paper-2x2" {
            (0.01, 0.01)
        } else {
            (0.05, 0.1)
        };
        for role in ["defender", "invader"] {
            for label in LEARNED {
                let name = format!("{preset}/{role}/{label}");
                let p = listed
                    .iter()
                    .find(|p| p["name"] == name.as_str())
                    .unwrap_or_else(|| panic!("{name} is listed"));
                assert_eq!(p["reference"], true, "{p}");
                assert_eq!(p["reference_version"], 2, "{p}");
                assert_eq!(p["starts"], "random", "{p}");
                assert_eq!(p["seed"], 1, "{p}");
                assert_eq!(p["parameters"]["training"]["starts"], "random", "{p}");
                let (start, all) = (
                    num(p, "exploitability"),
                    num(p, "exploitability_all_starts"),
                );

                // The listed figures are those of the policy served, as `evaluate` finds
                // them for the downloaded document.
                let doc = server.get(&format!("/v1/policies/{name}")).await.ok(200);
                assert_eq!(doc["policy"]["hash"], p["hash"]);
                let file = dir.path().join(format!("{preset}-{role}-{label}.json"));
                std::fs::write(&file, doc["document"].to_string()).unwrap();
                let file = file.to_str().unwrap();
                let v = if role == "defender" {
                    evaluate(preset, file, "nash")
                } else {
                    evaluate(preset, "nash", file)
                };
                let (e_start, e_all) = (
                    num(&v, &format!("{role}_exploitability")),
                    num(&v, &format!("{role}_exploitability_all_starts")),
                );
                assert!(
                    (start - e_start).abs() < 1e-9,
                    "{name}: {start} vs {e_start}"
                );
                assert!((all - e_all).abs() < 1e-9, "{name}: {all} vs {e_all}");

                // Within the targets, or the note says which figure misses and why.
                let within = start <= t_start && all <= t_all;
                match p["note"].as_str() {
                    None => assert!(
                        within,
                        "{name}: {start} from the start, {all} over all starts, and no note"
                    ),
                    Some(note) => {
                        assert!(!within, "{name}: a note but within the targets: {note}");
                        let shown = if start > t_start {
                            format!("{start:.4} from the start")
                        } else {
                            format!("{all:.4} over all starts")
                        };
                        assert!(note.contains(&shown), "{name}: {note:?} lacks {shown:?}");
                    }
                }
            }
        }
    }
    // The paper-6x6 references of the learners that can reach equilibrium all do, in
    // both roles: only independent Q-learning (pure policies) carries a note there.
    let six_notes: Vec<&str> = listed
        .iter()
        .filter(|p| {
            p["reference"] == true
                && p["name"].as_str().unwrap().starts_with("paper-6x6/")
                && !p["note"].is_null()
        })
        .map(|p| p["algorithm"].as_str().unwrap())
        .collect();
    assert_eq!(six_notes, ["q-learning", "q-learning"], "{six_notes:?}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn an_older_reference_is_kept_under_a_suffix_and_the_shipped_one_takes_its_name() {
    let dir = TempDir::new().unwrap();
    let db = dir.path().join("territory.db");
    let name = "paper-6x6/invader/minimax-q";
    // A database from before versions: its minimax-q invader is some other table (here
    // the uniform one, as version 1 had no version in its metadata).
    let old = {
        let store = territory::store::open(db.to_str().unwrap()).await.unwrap();
        let game = territory::game::Game::new(territory::game::preset("paper-6x6").unwrap());
        let policy = territory::policy::Policy {
            game: game.spec().clone(),
            meta: territory::policy::PolicyMeta {
                algorithm: "minimax-q".into(),
                parameters: serde_json::json!({"exploration": 0.2}),
                iterations: 2_000_000,
                seed: 1,
            },
            table: territory::policy::PolicyTable::uniform(&game, territory::game::Role::Invader),
        };
        let hash = policy.content_hash();
        let rec = PolicyRecord {
            id: territory::app::policy_id(name, &hash),
            name: name.into(),
            game: "paper-6x6".into(),
            role: "invader".into(),
            algorithm: "minimax-q".into(),
            reference: true,
            exploitability: Some(1.0),
            hash,
            body: policy.to_json().to_string(),
            created_at_ms: 1,
        };
        store.insert_policy(&rec).await.unwrap();
        store.close().await;
        rec
    };
    for _ in 0..2 {
        // Twice: the second start finds everything current and renames nothing more.
        let server = spawn_server(&db).await;
        let listed = policies(&server).await;
        let kept = listed
            .iter()
            .find(|p| p["id"] == old.id.as_str())
            .expect("the old policy is still served");
        assert_eq!(kept["name"], format!("{name}@v1"));
        assert_eq!(kept["hash"], old.hash.as_str());
        assert!(kept["reference_version"].is_null(), "{kept}");
        let current = listed.iter().find(|p| p["name"] == name).unwrap();
        assert_ne!(current["hash"], old.hash.as_str());
        assert_eq!(current["reference_version"], 2);
        let suffixed = listed
            .iter()
            .filter(|p| p["name"].as_str().unwrap().contains('@'))
            .count();
        assert_eq!(suffixed, 1);
        // Matches may still seat the old one by its new name.
        let doc = server.get(&format!("/v1/policies/{name}@v1")).await.ok(200);
        assert_eq!(doc["policy"]["id"], old.id.as_str());
        server.stop().await;
    }
}

/// `territory references check` rebuilds every reference (self-play from random starts,
/// the committed budgets and seed) and compares the content hashes with the committed
/// documents.
#[test]
fn a_rebuild_of_the_references_gives_the_committed_content_hashes() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("references");
    let out = Command::new(env!("CARGO_BIN_EXE_territory"))
        .args(["references", "check", "--dir", dir.to_str().unwrap()])
        .output()
        .expect("territory runs");
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("the 24 reference policies match a rebuild"),
        "{said}"
    );
}

//! What the process tests share: the real server (`server::run`, REST and gRPC on
//! `127.0.0.1:0`) over a copy of a template SQLite database, a REST client with the
//! JSON error body checked, and scripted agents.
//!
//! The first start of a server builds the reference policies, so each test binary builds
//! one template database once and every test starts from a copy of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::{Value, json};
use tempfile::TempDir;
use tokio::net::TcpListener;
use tokio::sync::oneshot;

use territory::app::{App, AppConfig};

pub mod dm_env;
pub mod pg;
pub mod process;
pub mod seeds;

pub const DEFENDER: &str = "paper-6x6/defender/minimax-q";
pub const ADMIN: &str = "s3cret";

// ----- the server -----

/// A database on which the reference policies are built, shared by every test.
pub fn template() -> &'static Path {
    static TEMPLATE: OnceLock<(TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = TEMPLATE.get_or_init(|| {
        let dir = TempDir::new_in(env!("CARGO_TARGET_TMPDIR")).expect("temp dir");
        let path = dir.path().join("template.db");
        let db = path.to_str().expect("utf-8 path").to_string();
        // Its own runtime on its own thread: the tests' runtimes come and go. Shutting the
        // app down closes the pool, which checkpoints the WAL into the file.
        std::thread::spawn(move || {
            let rt = tokio::runtime::Runtime::new().expect("runtime");
            rt.block_on(async {
                let app = territory::server::start_app(&db, AppConfig::default())
                    .await
                    .expect("the template app starts");
                app.shutdown().await;
            });
        })
        .join()
        .expect("the template database builds");
        (dir, path)
    });
    path
}

/// A running server over a copy of the template database.
pub struct Server {
    /// `http://127.0.0.1:PORT` of the REST listener.
    pub base: String,
    /// `http://127.0.0.1:PORT` of the gRPC listener.
    pub grpc: String,
    /// A REST client.
    pub client: reqwest::Client,
    /// The use cases behind the server.
    pub app: App,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
    /// The database file.
    pub db: PathBuf,
    /// The folder of a database copied from the template.
    _dir: Option<TempDir>,
}

/// A server with the default configuration, less the per-address limits: the tests run
/// many agents from 127.0.0.1.
pub async fn spawn_server() -> Server {
    spawn_server_with(AppConfig {
        limits: territory::app::Limits::off(),
        ..AppConfig::default()
    })
    .await
}

pub async fn spawn_server_with(config: AppConfig) -> Server {
    let dir = TempDir::new().expect("temp dir");
    let db = dir.path().join("territory.db");
    std::fs::copy(template(), &db).expect("copy the template");
    let mut server = spawn_server_on(&db, config).await;
    server._dir = Some(dir);
    server
}

/// A server over the SQLite file `db` as it is (a new file gets the reference policies
/// built on it), which the caller keeps.
pub async fn spawn_server_on(db: &Path, config: AppConfig) -> Server {
    let db = db.to_path_buf();
    let app = territory::server::start_app(db.to_str().expect("utf-8 path"), config)
        .await
        .expect("the app starts");
    let http = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let grpc = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let base = format!("http://{}", http.local_addr().expect("address"));
    let grpc_base = format!("http://{}", grpc.local_addr().expect("address"));
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(territory::server::run(http, grpc, app.clone(), async {
        let _ = stopped.await;
    }));
    Server {
        base,
        grpc: grpc_base,
        client: reqwest::Client::new(),
        app,
        stop: Some(stop),
        task,
        db,
        _dir: None,
    }
}

/// A reply: status, headers, and the body as JSON (`Value::Null` when it is not JSON).
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub headers: reqwest::header::HeaderMap,
    pub text: String,
    pub body: Value,
}

impl Reply {
    /// The body, after checking the status.
    #[track_caller]
    pub fn ok(self, status: u16) -> Value {
        assert_eq!(self.status, status, "{self:?}");
        self.body
    }

    /// Checks an error reply: status, the JSON error body and its code; returns the message.
    #[track_caller]
    pub fn error(&self, status: u16, code: &str) -> String {
        assert_eq!(self.status, status, "{self:?}");
        assert_eq!(self.body["error"]["code"], code, "{self:?}");
        let message = self.body["error"]["message"].as_str().expect("a message");
        assert!(!message.is_empty(), "{self:?}");
        message.to_string()
    }
}

/// Sends a request and reads the whole reply.
pub async fn exchange(req: reqwest::RequestBuilder) -> Reply {
    let resp = req.send().await.expect("the server answers");
    let status = resp.status().as_u16();
    let headers = resp.headers().clone();
    let text = resp.text().await.expect("a body");
    let body = serde_json::from_str(&text).unwrap_or(Value::Null);
    Reply {
        status,
        headers,
        text,
        body,
    }
}

/// What a request sends as its body.
pub enum Body {
    None,
    Json(Value),
    /// Raw bytes with this content type.
    Raw(&'static str, Vec<u8>),
}

impl Server {
    /// A gRPC channel to the server.
    pub async fn channel(&self) -> tonic::transport::Channel {
        tonic::transport::Channel::from_shared(self.grpc.clone())
            .expect("uri")
            .connect()
            .await
            .expect("connect")
    }

    pub async fn games(&self) -> pb::games_client::GamesClient<tonic::transport::Channel> {
        pb::games_client::GamesClient::new(self.channel().await)
    }

    pub async fn policies(&self) -> pb::policies_client::PoliciesClient<tonic::transport::Channel> {
        pb::policies_client::PoliciesClient::new(self.channel().await)
    }

    pub async fn trainings(
        &self,
    ) -> pb::trainings_client::TrainingsClient<tonic::transport::Channel> {
        pb::trainings_client::TrainingsClient::new(self.channel().await)
    }

    pub async fn matches(&self) -> pb::matches_client::MatchesClient<tonic::transport::Channel> {
        pb::matches_client::MatchesClient::new(self.channel().await)
    }

    pub async fn send(&self, method: Method, path: &str, token: Option<&str>, body: Body) -> Reply {
        let mut req = self.client.request(method, format!("{}{path}", self.base));
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        req = match body {
            Body::None => req,
            Body::Json(v) => req.json(&v),
            Body::Raw(content_type, bytes) => req
                .header(reqwest::header::CONTENT_TYPE, content_type)
                .body(bytes),
        };
        exchange(req).await
    }

    pub async fn get(&self, path: &str) -> Reply {
        self.send(Method::GET, path, None, Body::None).await
    }

    pub async fn post(&self, path: &str, body: Value) -> Reply {
        self.send(Method::POST, path, None, Body::Json(body)).await
    }

    pub async fn post_as(&self, token: &str, path: &str, body: Value) -> Reply {
        self.send(Method::POST, path, Some(token), Body::Json(body))
            .await
    }

    pub async fn post_admin(&self, admin: Option<&str>, path: &str, body: Value) -> Reply {
        let mut req = self.client.post(format!("{}{path}", self.base)).json(&body);
        if let Some(a) = admin {
            req = req.header("x-admin-token", a);
        }
        exchange(req).await
    }

    /// Opens a match; returns the reply body.
    pub async fn create(&self, body: Value) -> Value {
        self.post("/v1/matches", body).await.ok(201)
    }

    /// Steps a seat; insists on success.
    pub async fn step(&self, id: &str, token: &str, action: &str) -> Value {
        self.post_as(
            token,
            &format!("/v1/matches/{id}/step"),
            json!({"action": action}),
        )
        .await
        .ok(200)
    }

    /// Stops the server gracefully and checks that it stopped cleanly.
    pub async fn stop(mut self) {
        self.shut().await;
    }

    /// Stops the server gracefully; returns its database (deleted with the folder).
    pub async fn stop_keeping_db(mut self) -> (TempDir, PathBuf) {
        self.shut().await;
        let dir = self._dir.expect("a database copied from the template");
        (dir, self.db)
    }

    async fn shut(&mut self) {
        let _ = self.stop.take().expect("running").send(());
        tokio::time::timeout(Duration::from_secs(10), &mut self.task)
            .await
            .expect("the server stops within 10 s")
            .expect("the server task")
            .expect("the server stops cleanly");
    }
}

/// A tournament pairing as the database holds it.
#[derive(Debug)]
pub struct StoredPairing {
    /// Its number in the schedule.
    pub number: u32,
    /// The defending entrant.
    pub defender: String,
    /// The invading entrant.
    pub invader: String,
    /// Its match, if one was played.
    pub match_id: Option<String>,
    /// The result (JSON).
    pub result: Value,
    /// Episodes stored for its match.
    pub episodes: usize,
}

/// What the database holds of a tournament's pairings.
pub async fn stored_pairings(db: &Path, id: &str) -> Vec<StoredPairing> {
    let store = territory::store::open(&format!("sqlite://{}", db.display()))
        .await
        .expect("the database opens");
    let mut out = Vec::new();
    for p in store.list_pairings(id).await.expect("pairings") {
        let episodes = match &p.match_id {
            Some(m) => store.list_episodes(m).await.expect("episodes").len(),
            None => 0,
        };
        out.push(StoredPairing {
            number: p.number,
            defender: p.defender,
            invader: p.invader,
            match_id: p.match_id,
            result: serde_json::from_str(&p.result).expect("a stored result is JSON"),
            episodes,
        });
    }
    store.close().await;
    out
}

// ----- helpers -----

/// A remote invader against the minimax-Q defender of paper-6x6.
pub fn against_minimax_q(seed: u64) -> Value {
    json!({
        "preset": "paper-6x6", "invader": {"remote": true},
        "defender": {"policy": DEFENDER}, "seed": seed, "move_deadline_ms": 5000
    })
}

/// Both seats remote.
pub fn two_remote(preset: &str, deadline_ms: u64) -> Value {
    json!({
        "preset": preset, "invader": {"remote": true}, "defender": {"remote": true},
        "seed": 1, "move_deadline_ms": deadline_ms
    })
}

pub fn token(created: &Value, role: &str) -> String {
    created["seats"][role]["token"]
        .as_str()
        .expect("a token for the seat")
        .to_string()
}

/// The scripted invader, the one every test plays: straight for the territory, columns
/// first, with a detour up every third step (so that episodes differ from one another);
/// always one of the legal actions. `me` and `goal` are `(x, y)` cells, `legal` the names
/// of the seat's actions (`up`, `down`, `left`, `right`, `stay`).
pub fn scripted_invader(
    me: (u64, u64),
    goal: (u64, u64),
    step: u64,
    legal: &[&str],
) -> &'static str {
    let ((x, y), (gx, gy)) = (me, goal);
    let wanted = if step % 3 == 2 && y > 0 {
        "up"
    } else if x < gx {
        "right"
    } else if y < gy {
        "down"
    } else if x > gx {
        "left"
    } else {
        "up"
    };
    if legal.contains(&wanted) {
        wanted
    } else {
        ["right", "down", "left", "up", "stay"]
            .into_iter()
            .find(|a| legal.contains(a))
            .expect("some legal action")
    }
}

/// The scripted invader on a REST observation.
pub fn invader_action(o: &Value) -> &'static str {
    let cell = |k: &str| (o[k][0].as_u64().unwrap(), o[k][1].as_u64().unwrap());
    let legal: Vec<&str> = o["legal_actions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    scripted_invader(
        cell("invader"),
        cell("territory"),
        o["step"].as_u64().unwrap(),
        &legal,
    )
}

/// The name REST gives a proto action, by its enum value (`ACTION_UP` is `up`).
pub fn action_name(a: i32) -> String {
    pb::Action::try_from(a)
        .expect("a known action")
        .as_str_name()
        .trim_start_matches("ACTION_")
        .to_ascii_lowercase()
}

/// The scripted invader on a proto observation.
pub fn invader_move(o: &pb::Observation) -> pb::Action {
    let cell = |c: &Option<pb::Cell>| {
        let c = c.as_ref().expect("a cell");
        (u64::from(c.x), u64::from(c.y))
    };
    let legal: Vec<String> = o.legal_actions.iter().map(|&a| action_name(a)).collect();
    let legal: Vec<&str> = legal.iter().map(String::as_str).collect();
    let step = u64::from(o.step);
    let name = scripted_invader(cell(&o.invader), cell(&o.territory), step, &legal);
    pb::Action::from_str_name(&format!("ACTION_{}", name.to_ascii_uppercase()))
        .expect("a proto action")
}

/// Plays the scripted invader until the episode ends; returns every step result.
pub async fn play_episode(server: &Server, id: &str, token: &str, first: &Value) -> Vec<Value> {
    let mut obs = first.clone();
    let mut results = Vec::new();
    for _ in 0..500 {
        let r = server.step(id, token, invader_action(&obs)).await;
        obs = r["observation"].clone();
        let done = r["done"] == true;
        results.push(r);
        if done {
            return results;
        }
    }
    panic!("the episode did not end within 500 moves");
}

/// Reads a Server-Sent Events stream to its end; returns each (event, data) pair.
pub async fn read_events(mut resp: reqwest::Response) -> Vec<(String, Value)> {
    let mut buffer = String::new();
    while let Some(chunk) = tokio::time::timeout(Duration::from_secs(60), resp.chunk())
        .await
        .expect("an event or the end within 60 s")
        .expect("the stream reads")
    {
        buffer.push_str(std::str::from_utf8(&chunk).expect("UTF-8"));
    }
    buffer
        .split("\n\n")
        .filter(|block| block.lines().any(|l| l.starts_with("data:")))
        .map(|block| {
            let field = |name: &str| {
                block
                    .lines()
                    .filter_map(|l| l.strip_prefix(name))
                    .map(|v| v.strip_prefix(' ').unwrap_or(v))
                    .collect::<Vec<_>>()
                    .join("\n")
            };
            let data = serde_json::from_str(&field("data:")).expect("event data is JSON");
            (field("event:"), data)
        })
        .collect()
}

/// The scripted chaser, the one every test plays: of the seat's legal actions (each with
/// its name), the first that brings `me` closest to `target` (`(x, y)` cells, Manhattan
/// distance).
pub fn scripted_chaser<A: Copy>(me: (i64, i64), target: (i64, i64), legal: &[(A, &str)]) -> A {
    let after = |name: &str| match name {
        "up" => (me.0, me.1 - 1),
        "down" => (me.0, me.1 + 1),
        "left" => (me.0 - 1, me.1),
        "right" => (me.0 + 1, me.1),
        _ => me,
    };
    legal
        .iter()
        .min_by_key(|&&(_, name)| {
            let (x, y) = after(name);
            (x - target.0).abs() + (y - target.1).abs()
        })
        .expect("a legal action")
        .0
}

/// The defender on a REST observation: the scripted chaser after the invader.
pub fn defender_action(o: &Value) -> String {
    let at = |k: &str| (o[k][0].as_i64().unwrap(), o[k][1].as_i64().unwrap());
    let legal: Vec<(&str, &str)> = o["legal_actions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| (a.as_str().unwrap(), a.as_str().unwrap()))
        .collect();
    scripted_chaser(at("defender"), at("invader"), &legal).to_string()
}

/// Plays a remote entrant's tournament over REST (long-poll, then the match endpoints)
/// until it is over; with `late`, the first move of its first match comes after that
/// long (past the deadline). Returns the ids of the matches it played.
pub async fn compete_over_rest(
    server: &Server,
    tid: &str,
    token: &str,
    late: Option<Duration>,
) -> Vec<String> {
    let mut played = Vec::new();
    let mut late = late;
    loop {
        let after = played
            .last()
            .map(|m: &String| format!("&after={m}"))
            .unwrap_or_default();
        let reply = server
            .send(
                Method::GET,
                &format!("/v1/tournaments/{tid}/next?wait_ms=2000{after}"),
                Some(token),
                Body::None,
            )
            .await;
        // A tournament that ended while the agent played its last match answers 409.
        if reply.status == 409 {
            assert_eq!(reply.body["error"]["code"], "tournament_over", "{reply:?}");
            return played;
        }
        let next = reply.ok(200);
        if next["match"].is_null() {
            if ["finished", "cancelled", "failed"].contains(&next["status"].as_str().unwrap()) {
                return played;
            }
            continue;
        }
        let a = &next["match"];
        let (mid, seat) = (
            a["match_id"].as_str().unwrap().to_string(),
            a["token"].as_str().unwrap().to_string(),
        );
        let role = a["role"].as_str().unwrap().to_string();
        let first = server
            .send(
                Method::POST,
                &format!("/v1/matches/{mid}/reset"),
                Some(&seat),
                Body::None,
            )
            .await;
        if first.status == 409 {
            // The match ended before this agent's first move (the other seat forfeited).
            first.error(409, "match_over");
            played.push(mid);
            continue;
        }
        let mut obs = first.ok(200)["observation"].clone();
        if let Some(d) = late.take() {
            // Time itself: the first move comes `d` after the turn began (past its deadline).
            tokio::time::sleep(d).await;
        }
        loop {
            let action = if role == "invader" {
                invader_action(&obs).to_string()
            } else {
                defender_action(&obs)
            };
            let r = server
                .post_as(
                    &seat,
                    &format!("/v1/matches/{mid}/step"),
                    json!({"action": action}),
                )
                .await;
            if r.status != 200 {
                // The match ended under us (e.g. finished by the pacer): ask for the next one.
                assert_eq!(r.body["error"]["code"], "match_over", "{r:?}");
                break;
            }
            if r.body["match_status"] != "open" {
                break;
            }
            obs = if r.body["done"] == true {
                server
                    .send(
                        Method::POST,
                        &format!("/v1/matches/{mid}/reset"),
                        Some(&seat),
                        Body::None,
                    )
                    .await
                    .ok(200)["observation"]
                    .clone()
            } else {
                r.body["observation"].clone()
            };
        }
        played.push(mid);
    }
}

/// Polls `probe` every 20 ms until it gives a value; panics with `what` after `limit`.
/// For what a test can only see by asking (a state over REST, a row in the store).
pub async fn eventually<T, F, Fut>(limit: Duration, what: &str, mut probe: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let started = Instant::now();
    loop {
        if let Some(v) = probe().await {
            return v;
        }
        assert!(started.elapsed() < limit, "{what}: not within {limit:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The tournament's view once it has ended (within 120 s).
pub async fn wait_tournament(server: &Server, id: &str) -> Value {
    eventually(Duration::from_secs(120), "the tournament ended", || async {
        let t = server.get(&format!("/v1/tournaments/{id}")).await.ok(200);
        ["finished", "cancelled", "failed"]
            .contains(&t["status"].as_str().unwrap())
            .then_some(t)
    })
    .await
}

pub fn row<'a>(t: &'a Value, role: &str, name: &str) -> &'a Value {
    t["standings"][role]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("no {role} row for {name}: {t}"))
}

// ----- gRPC: a Compete stream -----

use territory::grpc::pb;
use tokio_stream::StreamExt as _;

/// One `Compete` stream: requests go in through `tx`, responses come out of `rx`.
pub struct Competing {
    pub tx: tokio::sync::mpsc::Sender<pb::CompeteRequest>,
    pub rx: tonic::Streaming<pb::CompeteResponse>,
}

impl Competing {
    /// Opens a stream and joins the tournament with `token`; the status of a refused join.
    pub async fn join(server: &Server, tid: &str, token: &str) -> Result<Competing, tonic::Status> {
        let channel = tonic::transport::Channel::from_shared(server.grpc.clone())
            .expect("uri")
            .connect()
            .await
            .expect("connect");
        let mut client = pb::tournaments_client::TournamentsClient::new(channel);
        let (tx, rx) = tokio::sync::mpsc::channel(16);
        tx.send(pb::CompeteRequest {
            kind: Some(pb::compete_request::Kind::Join(pb::CompeteJoin {
                tournament_id: tid.into(),
                token: token.into(),
            })),
        })
        .await
        .expect("the request channel is open");
        let rx = client
            .compete(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await?
            .into_inner();
        Ok(Competing { tx, rx })
    }

    /// The next response (`None` when the stream ended), within 60 s.
    pub async fn next(&mut self) -> Option<Result<pb::compete_response::Kind, tonic::Status>> {
        let item = tokio::time::timeout(Duration::from_secs(60), self.rx.next())
            .await
            .expect("a response or the end within 60 s")?;
        Some(item.map(|r| r.kind.expect("a response has a kind")))
    }

    /// Answers `turn` of `match_id` with `action` (a `pb::Action` value).
    pub async fn answer(&self, match_id: &str, turn: u64, action: i32) {
        let _ = self
            .tx
            .send(pb::CompeteRequest {
                kind: Some(pb::compete_request::Kind::Move(pb::CompeteMove {
                    match_id: match_id.into(),
                    turn,
                    action,
                })),
            })
            .await;
    }
}

/// A sensible action for the seat of `o`, by the scripted chaser: the invader heads for
/// the territory, the defender for the invader; always one of the seat's legal actions.
pub fn sensible(o: &pb::Observation) -> i32 {
    let cell = |c: &Option<pb::Cell>| {
        let c = c.as_ref().expect("a cell");
        (i64::from(c.x), i64::from(c.y))
    };
    let (me, target) = if o.role == pb::Role::Invader as i32 {
        (cell(&o.invader), cell(&o.territory))
    } else {
        (cell(&o.defender), cell(&o.invader))
    };
    // An action the proto does not know moves nowhere.
    let names: Vec<String> = o
        .legal_actions
        .iter()
        .map(|&a| pb::Action::try_from(a).map_or_else(|_| String::new(), |_| action_name(a)))
        .collect();
    let legal: Vec<(i32, &str)> = o
        .legal_actions
        .iter()
        .zip(&names)
        .map(|(&a, n)| (a, n.as_str()))
        .collect();
    scripted_chaser(me, target, &legal)
}

/// Plays a tournament on a `Compete` stream until it ends, answering every turn with
/// `sensible` after `delay(turn)`; returns the stream's responses.
pub async fn compete_grpc(
    mut c: Competing,
    delay: impl Fn(u64) -> Option<Duration>,
) -> Vec<pb::compete_response::Kind> {
    let mut seen = Vec::new();
    while let Some(item) = c.next().await {
        let kind = item.expect("the stream carries no error");
        if let pb::compete_response::Kind::Turn(t) = &kind {
            if let Some(d) = delay(t.turn) {
                // Time itself: the answer comes `d` after the turn (inside or past its
                // deadline, as the caller chose).
                tokio::time::sleep(d).await;
            }
            let action = sensible(t.observation.as_ref().expect("an observation"));
            c.answer(&t.match_id, t.turn, action).await;
        }
        let end = matches!(kind, pb::compete_response::Kind::TournamentEnded(_));
        seen.push(kind);
        if end {
            break;
        }
    }
    seen
}

/// A codec that sends and receives the bytes of a message as they are: for streams that
/// carry what no well-behaved client would send.
#[derive(Clone, Copy, Default)]
pub struct RawCodec;

impl tonic::codec::Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawCodec;
    type Decoder = RawCodec;

    fn encoder(&mut self) -> RawCodec {
        RawCodec
    }

    fn decoder(&mut self) -> RawCodec {
        RawCodec
    }
}

impl tonic::codec::Encoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;

    fn encode(
        &mut self,
        item: Vec<u8>,
        dst: &mut tonic::codec::EncodeBuf<'_>,
    ) -> Result<(), tonic::Status> {
        bytes::BufMut::put_slice(dst, &item);
        Ok(())
    }
}

impl tonic::codec::Decoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;

    fn decode(
        &mut self,
        src: &mut tonic::codec::DecodeBuf<'_>,
    ) -> Result<Option<Vec<u8>>, tonic::Status> {
        let n = bytes::Buf::remaining(src);
        Ok(Some(bytes::Buf::copy_to_bytes(src, n).to_vec()))
    }
}

/// Opens a `Compete` stream that sends `frames` as raw message bytes (the first must be
/// a valid join for the server to answer); returns what the server answered.
pub async fn compete_raw(
    server: &Server,
    frames: Vec<Vec<u8>>,
) -> Vec<Result<Vec<u8>, tonic::Status>> {
    let channel = tonic::transport::Channel::from_shared(server.grpc.clone())
        .expect("uri")
        .connect()
        .await
        .expect("connect");
    let mut grpc = tonic::client::Grpc::new(channel);
    grpc.ready().await.expect("ready");
    let path =
        tonic::codegen::http::uri::PathAndQuery::from_static("/territory.v1.Tournaments/Compete");
    let request = tonic::Request::new(tokio_stream::iter(frames));
    let mut out = Vec::new();
    match grpc.streaming(request, path, RawCodec).await {
        Ok(response) => {
            let mut stream = response.into_inner();
            while let Ok(Some(item)) =
                tokio::time::timeout(Duration::from_secs(10), stream.next()).await
            {
                let end = item.is_err();
                out.push(item);
                if end {
                    break;
                }
            }
        }
        Err(s) => out.push(Err(s)),
    }
    out
}

//! Attacks beside a well-behaved agent: for each attack, a fresh server with the default
//! configuration (`AppConfig::default()`, per-address limits on, as `territory serve`
//! has them) on a copy of one SQLite database whose reference policies were built once;
//! a well-behaved agent on 127.0.0.1 steps a match against `random` over REST and
//! another over unary gRPC calls, each on one kept connection, while a stranger on other
//! loopback addresses (127.0.x.y, all routed to loopback) attacks. Afterwards the agent
//! closes its matches and checks that every step it was answered is in the replays, and
//! that the server's open matches are what the attack's creations say.
//!
//! `cargo bench --bench attacks` prints one Markdown table.

use std::collections::BTreeMap;
use std::future::Future;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde_json::{Value, json};
use tempfile::TempDir;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpSocket, TcpStream};
use tokio::sync::{Semaphore, mpsc, oneshot};
use tokio::task::JoinSet;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::{Channel, Endpoint};

use territory::app::{App, AppConfig};
use territory::grpc::dm_pb::{
    self as dm, environment_client::EnvironmentClient, environment_request::Payload as DmReq,
    environment_response::Payload as DmRes,
};
use territory::grpc::pb;

/// Steps the agent takes at least, on each transport, in every row.
const MIN_STEPS: u64 = 1_000;

/// The latency target of the agent's steps.
const TARGET_P99_MS: f64 = 100.0;

// ----- the server -----

struct Server {
    app: App,
    rest: SocketAddr,
    grpc: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
    _dir: TempDir,
}

/// Builds the reference policies once, into a database every row copies.
async fn template(dir: &Path) -> PathBuf {
    let path = dir.join("template.db");
    let app = territory::server::start_app(path.to_str().expect("utf-8"), AppConfig::default())
        .await
        .expect("the template server starts");
    app.shutdown().await;
    path
}

impl Server {
    async fn start(template: &Path) -> Server {
        let dir = TempDir::new().expect("temp dir");
        let db = dir.path().join("territory.db");
        std::fs::copy(template, &db).expect("copy the template");
        let app = territory::server::start_app(db.to_str().expect("utf-8"), AppConfig::default())
            .await
            .expect("the server starts");
        let http = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let grpc = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let (rest, grpc_addr) = (http.local_addr().unwrap(), grpc.local_addr().unwrap());
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(territory::server::run(http, grpc, app.clone(), async {
            let _ = stopped.await;
        }));
        Server {
            app,
            rest,
            grpc: grpc_addr,
            stop: Some(stop),
            task,
            _dir: dir,
        }
    }

    fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.rest)
    }

    async fn stop(mut self) {
        let _ = self.stop.take().expect("running").send(());
        match tokio::time::timeout(Duration::from_secs(30), &mut self.task).await {
            Ok(Ok(Ok(()))) => {}
            other => eprintln!("the server did not stop cleanly: {other:?}"),
        }
    }
}

/// A loopback address other than the agent's: 127.0.`a`.`b`.
fn lo(a: u8, b: u8) -> Ipv4Addr {
    Ipv4Addr::new(127, 0, a, b)
}

/// A REST client whose connections leave from `from`.
fn client_from(from: Ipv4Addr) -> reqwest::Client {
    reqwest::Client::builder()
        .local_address(IpAddr::V4(from))
        .build()
        .expect("a client")
}

/// A TCP connection to `to` from `from`.
async fn connect_from(from: Ipv4Addr, to: SocketAddr) -> std::io::Result<TcpStream> {
    let socket = TcpSocket::new_v4()?;
    socket.bind(SocketAddr::new(IpAddr::V4(from), 0))?;
    let stream = socket.connect(to).await?;
    stream.set_nodelay(true)?;
    Ok(stream)
}

/// A connector for tonic whose connections leave from one loopback address.
#[derive(Clone)]
struct BoundConnector {
    from: Ipv4Addr,
    to: SocketAddr,
}

type Connecting =
    Pin<Box<dyn Future<Output = std::io::Result<hyper_util::rt::TokioIo<TcpStream>>> + Send>>;

impl tower::Service<http::Uri> for BoundConnector {
    type Response = hyper_util::rt::TokioIo<TcpStream>;
    type Error = std::io::Error;
    type Future = Connecting;

    fn poll_ready(&mut self, _: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, _: http::Uri) -> Connecting {
        let (from, to) = (self.from, self.to);
        Box::pin(async move { Ok(hyper_util::rt::TokioIo::new(connect_from(from, to).await?)) })
    }
}

/// A gRPC channel (one HTTP/2 connection) from `from`.
async fn channel_from(from: Ipv4Addr, to: SocketAddr) -> Result<Channel, tonic::transport::Error> {
    Endpoint::from_shared(format!("http://{to}"))
        .expect("uri")
        .connect_with_connector(BoundConnector { from, to })
        .await
}

fn bearer<T>(message: T, token: &str) -> tonic::Request<T> {
    let mut request = tonic::Request::new(message);
    request.metadata_mut().insert(
        "authorization",
        format!("Bearer {token}").parse().expect("ascii"),
    );
    request
}

/// The code of a REST error body.
fn code_of(body: &Value) -> String {
    body["error"]["code"].as_str().unwrap_or("-").to_string()
}

fn bump(counts: &mut BTreeMap<String, u64>, key: impl Into<String>) {
    *counts.entry(key.into()).or_insert(0) += 1;
}

fn counts_text(counts: &BTreeMap<String, u64>) -> String {
    if counts.is_empty() {
        return "none".into();
    }
    counts
        .iter()
        .map(|(k, v)| format!("{k}: {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

// ----- the agent -----

/// The agent's two matches, created before the attack starts.
struct Agent {
    client: reqwest::Client,
    base: String,
    rest_id: String,
    rest_token: String,
    rest_first: Value,
    grpc: pb::matches_client::MatchesClient<Channel>,
    grpc_id: String,
    grpc_token: String,
    grpc_first: pb::Observation,
}

/// What the agent measured on one transport.
struct Played {
    latency: Histogram<u64>,
    /// The steps answered while the attack was still running: the figure judged.
    attacked: Histogram<u64>,
    acks: u64,
    /// Steps answered while the attack was still running.
    during: u64,
    failures: BTreeMap<String, u64>,
}

impl Played {
    fn new() -> Played {
        Played {
            latency: Histogram::new(3).expect("a histogram"),
            attacked: Histogram::new(3).expect("a histogram"),
            acks: 0,
            during: 0,
            failures: BTreeMap::new(),
        }
    }

    fn ms(&self, q: f64) -> f64 {
        self.latency.value_at_quantile(q) as f64 / 1000.0
    }

    /// The p99 of the steps answered during the attack (0 when none was).
    fn attacked_p99(&self) -> f64 {
        self.attacked.value_at_quantile(0.99) as f64 / 1000.0
    }

    /// A step answered after `t`: counted, and counted as attacked while `attacked`.
    fn answered(&mut self, t: Instant, attacked: bool) {
        let us = t.elapsed().as_micros() as u64;
        self.latency.record(us).expect("in range");
        self.acks += 1;
        if attacked {
            self.attacked.record(us).expect("in range");
            self.during += 1;
        }
    }

    fn summary(&self) -> String {
        let during = if self.during == 0 {
            "-".to_string()
        } else {
            format!(
                "{:.2} (max {:.1})",
                self.attacked_p99(),
                self.attacked.max() as f64 / 1000.0
            )
        };
        format!(
            "all {:.2} / {:.2} (max {:.1}); p99 during the attack {during}",
            self.ms(0.5),
            self.ms(0.99),
            self.latency.max() as f64 / 1000.0
        )
    }
}

const PREFERENCE: [&str; 4] = ["up", "right", "down", "left"];

/// A legal action, a different preference each step.
fn rest_action(obs: &Value, k: u64) -> String {
    let legal: Vec<&str> = obs["legal_actions"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_str()).collect())
        .unwrap_or_default();
    let wanted = PREFERENCE[(k % 4) as usize];
    if legal.contains(&wanted) || legal.is_empty() {
        wanted.to_string()
    } else {
        legal[0].to_string()
    }
}

fn grpc_action(obs: &pb::Observation, k: u64) -> i32 {
    let wanted = [
        pb::Action::Up,
        pb::Action::Right,
        pb::Action::Down,
        pb::Action::Left,
    ][(k % 4) as usize] as i32;
    if obs.legal_actions.contains(&wanted) || obs.legal_actions.is_empty() {
        wanted
    } else {
        obs.legal_actions[0]
    }
}

impl Agent {
    async fn create(server: &Server) -> Agent {
        let client = reqwest::Client::new();
        let created: Value = client
            .post(server.url("/v1/matches"))
            .json(&json!({"preset": "paper-6x6", "invader": {"remote": true},
                          "defender": {"policy": "random"}}))
            .send()
            .await
            .expect("the server answers")
            .json()
            .await
            .expect("JSON");
        let rest_id = created["id"].as_str().expect("an id").to_string();
        let rest_token = created["seats"]["invader"]["token"]
            .as_str()
            .expect("a token")
            .to_string();
        let channel = Endpoint::from_shared(format!("http://{}", server.grpc))
            .expect("uri")
            .connect()
            .await
            .expect("connect");
        let mut grpc = pb::matches_client::MatchesClient::new(channel);
        let seat = |kind| Some(pb::Seat { kind: Some(kind) });
        let made = grpc
            .create_match(pb::CreateMatchRequest {
                game: Some(pb::GameSelector {
                    game: Some(pb::game_selector::Game::Preset("paper-6x6".into())),
                }),
                invader: seat(pb::seat::Kind::Remote(pb::seat::Remote {})),
                defender: seat(pb::seat::Kind::Policy("random".into())),
                seed: None,
                move_deadline_ms: None,
                reproducible: false,
            })
            .await
            .expect("a gRPC match")
            .into_inner();
        Agent {
            client,
            base: format!("http://{}", server.rest),
            rest_first: created["observation"].clone(),
            rest_id,
            rest_token,
            grpc,
            grpc_id: made.id,
            grpc_token: made.seats[0].token.clone(),
            grpc_first: made.observation.expect("an observation"),
        }
    }

    /// Steps over REST until it took `MIN_STEPS` and `stop` is set.
    async fn play_rest(&self, stop: &AtomicBool) -> Played {
        let mut out = Played::new();
        let step_url = format!("{}/v1/matches/{}/step", self.base, self.rest_id);
        let reset_url = format!("{}/v1/matches/{}/reset", self.base, self.rest_id);
        let mut obs = self.rest_first.clone();
        let mut done = false;
        let mut k = 0;
        while out.acks < MIN_STEPS || !stop.load(Ordering::Relaxed) {
            k += 1;
            if out.failures.values().sum::<u64>() > 200 {
                break;
            }
            if done {
                match self
                    .client
                    .post(&reset_url)
                    .bearer_auth(&self.rest_token)
                    .send()
                    .await
                {
                    Ok(r) if r.status() == 200 => {
                        let body: Value = r.json().await.unwrap_or(Value::Null);
                        obs = body["observation"].clone();
                        done = false;
                    }
                    Ok(r) => {
                        let status = r.status().as_u16();
                        let body: Value = r.json().await.unwrap_or(Value::Null);
                        bump(
                            &mut out.failures,
                            format!("REST reset {status} {}", code_of(&body)),
                        );
                        tokio::time::sleep(Duration::from_millis(10)).await;
                        continue;
                    }
                    Err(e) => {
                        bump(&mut out.failures, format!("REST reset: {e}"));
                        tokio::time::sleep(Duration::from_millis(10)).await;
                        continue;
                    }
                }
            }
            let t = Instant::now();
            let reply = self
                .client
                .post(&step_url)
                .bearer_auth(&self.rest_token)
                .json(&json!({"action": rest_action(&obs, k)}))
                .send()
                .await;
            match reply {
                Ok(r) => {
                    let status = r.status().as_u16();
                    let body: Value = r.json().await.unwrap_or(Value::Null);
                    if status == 200 && !body.is_null() {
                        out.answered(t, !stop.load(Ordering::Relaxed));
                        done = body["done"] == true;
                        obs = body["observation"].clone();
                    } else {
                        bump(
                            &mut out.failures,
                            format!("REST step {status} {}", code_of(&body)),
                        );
                        if code_of(&body) == "match_over" {
                            break;
                        }
                        tokio::time::sleep(Duration::from_millis(10)).await;
                    }
                }
                Err(e) => {
                    bump(&mut out.failures, format!("REST step: {e}"));
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            }
        }
        out
    }

    /// Steps over unary gRPC calls until it took `MIN_STEPS` and `stop` is set.
    async fn play_grpc(&self, stop: &AtomicBool) -> Played {
        let mut out = Played::new();
        let mut client = self.grpc.clone();
        let mut obs = self.grpc_first.clone();
        let mut done = false;
        let mut k = 0;
        while out.acks < MIN_STEPS || !stop.load(Ordering::Relaxed) {
            k += 1;
            if out.failures.values().sum::<u64>() > 200 {
                break;
            }
            if done {
                let reset = pb::ResetRequest {
                    match_id: self.grpc_id.clone(),
                };
                match client.reset(bearer(reset, &self.grpc_token)).await {
                    Ok(r) => {
                        obs = r.into_inner().observation.unwrap_or_default();
                        done = false;
                    }
                    Err(s) => {
                        bump(&mut out.failures, format!("gRPC reset {:?}", s.code()));
                        tokio::time::sleep(Duration::from_millis(10)).await;
                        continue;
                    }
                }
            }
            let request = pb::StepRequest {
                match_id: self.grpc_id.clone(),
                action: grpc_action(&obs, k),
                expected_step: Some(obs.step),
            };
            let t = Instant::now();
            match client.step(bearer(request, &self.grpc_token)).await {
                Ok(r) => {
                    out.answered(t, !stop.load(Ordering::Relaxed));
                    let result = r.into_inner().result.unwrap_or_default();
                    done = result.done;
                    obs = result.observation.unwrap_or_default();
                }
                Err(s) => {
                    let code = s.message().split(':').next().unwrap_or("").to_string();
                    bump(
                        &mut out.failures,
                        format!("gRPC step {:?} {code}", s.code()),
                    );
                    if code == "match_over" {
                        break;
                    }
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            }
        }
        out
    }

    /// Closes a match with its token, then waits until its replay holds `acks` moves;
    /// returns the moves it holds.
    async fn close_and_count(&self, server: &Server, id: &str, token: &str, acks: u64) -> u64 {
        let closed = self
            .client
            .delete(server.url(&format!("/v1/matches/{id}")))
            .bearer_auth(token)
            .send()
            .await
            .map(|r| r.status().as_u16());
        if !matches!(closed, Ok(200)) {
            eprintln!("closing {id}: {closed:?}");
        }
        let started = Instant::now();
        loop {
            let moves = match self
                .client
                .get(server.url(&format!("/v1/matches/{id}/replay")))
                .send()
                .await
            {
                Ok(r) => {
                    let replay: Value = r.json().await.unwrap_or(Value::Null);
                    replay["episodes"]
                        .as_array()
                        .map(|eps| {
                            eps.iter()
                                .map(|e| e["moves"].as_array().map_or(0, |m| m.len() as u64))
                                .sum()
                        })
                        .unwrap_or(0)
                }
                Err(_) => 0,
            };
            if moves >= acks || started.elapsed() > Duration::from_secs(20) {
                return moves;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

// ----- the attacks -----

#[derive(Clone, Copy, Debug)]
enum Attack {
    None,
    Batches,
    HalfSent,
    IdleStreams,
    Worlds,
    StrangersCancel,
    CancelDuringTraining,
}

/// What an attack did: its scale, what came back, and the open matches its creations
/// leave once the agent's matches are closed.
struct Done {
    scale: String,
    came_back: String,
    open_after: usize,
}

async fn attack(which: Attack, server: &Server, agent_open: usize) -> Done {
    match which {
        Attack::None => Done {
            scale: "baseline: the agent alone, no attack".into(),
            came_back: "-".into(),
            open_after: 0,
        },
        Attack::Batches => batches(server, agent_open).await,
        Attack::HalfSent => half_sent(server).await,
        Attack::IdleStreams => idle_streams(server).await,
        Attack::Worlds => worlds(server, agent_open).await,
        Attack::StrangersCancel => strangers_cancel(server).await,
        Attack::CancelDuringTraining => cancel_during_training(server).await,
    }
}

/// 64 concurrent batches of 1024 matches from 16 addresses.
async fn batches(server: &Server, agent_open: usize) -> Done {
    let (requests, addresses, size) = (64usize, 16u8, 1024usize);
    let clients: Vec<reqwest::Client> = (0..addresses).map(|k| client_from(lo(1, 1 + k))).collect();
    let sampling = Arc::new(AtomicBool::new(true));
    let most_open = Arc::new(AtomicUsize::new(0));
    let sampler = {
        let (app, sampling, most_open) = (server.app.clone(), sampling.clone(), most_open.clone());
        tokio::spawn(async move {
            while sampling.load(Ordering::Relaxed) {
                most_open.fetch_max(app.open_matches(), Ordering::Relaxed);
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
        })
    };
    let started = Instant::now();
    let mut tasks = JoinSet::new();
    for k in 0..requests {
        let address = k % addresses as usize;
        let client = clients[address].clone();
        let url = server.url("/v1/batches");
        tasks.spawn(async move {
            let r = client
                .post(url)
                .json(&json!({"preset": "paper-2x2", "role": "invader",
                              "opponent": "random", "num_matches": size}))
                .send()
                .await;
            match r {
                Ok(r) => {
                    let status = r.status().as_u16();
                    let body: Value = r.json().await.unwrap_or(Value::Null);
                    let whose = if status == 201 {
                        ""
                    } else if body["error"]["message"]
                        .as_str()
                        .is_some_and(|m| m.contains("address"))
                    {
                        " (address share)"
                    } else {
                        " (server limit)"
                    };
                    (
                        address,
                        format!("{status} {}{whose}", code_of(&body)),
                        status,
                    )
                }
                Err(e) => (address, format!("transport error: {e}"), 0),
            }
        });
    }
    let mut counts = BTreeMap::new();
    let mut per_address = vec![0usize; addresses as usize];
    while let Some(r) = tasks.join_next().await {
        let (address, key, status) = r.expect("a task");
        if status == 201 {
            per_address[address] += size;
        }
        bump(&mut counts, key);
    }
    let took = started.elapsed();
    tokio::time::sleep(Duration::from_millis(20)).await;
    sampling.store(false, Ordering::Relaxed);
    let _ = sampler.await;
    let created: usize = per_address.iter().sum();
    let open_now = server.app.open_matches();
    let most = most_open.load(Ordering::Relaxed);
    let most_by_one = per_address.iter().copied().max().unwrap_or(0);
    Done {
        scale: format!(
            "64 x 1024 concurrent batches: {requests} `POST /v1/batches` of {size} paper-2x2 \
             matches from {addresses} addresses, all at once"
        ),
        came_back: format!(
            "{} in {:.1} s; {created} matches created, open {open_now} (with the agent's \
             {agent_open}); most open seen {most} (limit 10000); most by one address \
             {most_by_one} (share 1250)",
            counts_text(&counts)
                .replace("201 -", "201")
                .replace("429 too_many_matches", "429 `too_many_matches`"),
            took.as_secs_f64()
        ),
        open_after: created,
    }
}

/// What became of one half-sent request.
enum HalfSent {
    /// Answered at once with this status line and error code.
    Refused(String),
    /// Held, then closed after this long (with what the server sent, if anything).
    Closed(Duration, String),
    /// Still open when the attacker gave up.
    StillOpen,
    /// The connection could not be made.
    Failed(String),
}

async fn one_half_sent(
    from: Ipv4Addr,
    to: SocketAddr,
    gate: Arc<Semaphore>,
    landed: Arc<AtomicUsize>,
) -> HalfSent {
    let permit = gate.acquire_owned().await.expect("open");
    let opened = Instant::now();
    let sent = async {
        let mut s = connect_from(from, to).await?;
        s.write_all(b"GET /v1/presets HTTP/1.1\r\nHost: x\r\n")
            .await?;
        Ok::<TcpStream, std::io::Error>(s)
    }
    .await;
    landed.fetch_add(1, Ordering::SeqCst);
    drop(permit);
    let mut s = match sent {
        Ok(s) => s,
        Err(e) => return HalfSent::Failed(e.kind().to_string()),
    };
    let mut answer = Vec::new();
    let mut buf = [0u8; 2048];
    let mut reset = false;
    let until = opened + Duration::from_secs(40);
    loop {
        let left = until.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, s.read(&mut buf)).await {
            Ok(Ok(0)) => break,
            Ok(Err(_)) => {
                reset = true;
                break;
            }
            Ok(Ok(n)) => answer.extend_from_slice(&buf[..n]),
            Err(_) => return HalfSent::StillOpen,
        }
    }
    let text = String::from_utf8_lossy(&answer);
    let status = text.lines().next().unwrap_or("").trim().to_string();
    let took = opened.elapsed();
    if status.contains("503") && took < Duration::from_secs(5) {
        let why = if text.contains("--max-connections-per-address") {
            "per address"
        } else if text.contains("--max-connections") {
            "server limit"
        } else {
            "other"
        };
        let code = if text.contains("too_many_connections") {
            "too_many_connections"
        } else {
            "?"
        };
        HalfSent::Refused(format!("503 `{code}` ({why})"))
    } else if took < Duration::from_secs(5) {
        HalfSent::Refused(format!(
            "closed at once, {}",
            if reset {
                "reset before its answer was read"
            } else {
                "no answer"
            }
        ))
    } else {
        HalfSent::Closed(took, status)
    }
}

/// Half-sent requests from 36 addresses, the first four past their share.
async fn half_sent(server: &Server) -> Done {
    let defaults = territory::app::ConnectionLimits::default();
    let (heavy, heavy_each, light, light_each) = (4u8, 300usize, 32u8, 250usize);
    let gate = Arc::new(Semaphore::new(64));
    let landed = Arc::new(AtomicUsize::new(0));
    let started = Instant::now();
    let mut tasks = JoinSet::new();
    let mut peak = 0;
    // The heavy addresses first, so that their share is what refuses them.
    for a in 0..heavy {
        for _ in 0..heavy_each {
            let (gate, landed) = (gate.clone(), landed.clone());
            tasks.spawn(one_half_sent(lo(2, 1 + a), server.rest, gate, landed));
        }
        // Let this address's connections land before the next one's.
        while landed.load(Ordering::SeqCst) < (a as usize + 1) * heavy_each
            && started.elapsed() < Duration::from_secs(30)
        {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
    for a in 0..light {
        for _ in 0..light_each {
            let (gate, landed) = (gate.clone(), landed.clone());
            tasks.spawn(one_half_sent(
                lo(2, 1 + heavy + a),
                server.rest,
                gate,
                landed,
            ));
        }
    }
    let attempted = heavy as usize * heavy_each + light as usize * light_each;
    while landed.load(Ordering::SeqCst) < attempted && started.elapsed() < Duration::from_secs(30) {
        peak = peak.max(server.app.connections().open());
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let opened_in = started.elapsed();
    let mut counts = BTreeMap::new();
    let (mut first_close, mut last_close, mut closed) = (Duration::MAX, Duration::ZERO, 0);
    while let Some(r) = tasks.join_next().await {
        peak = peak.max(server.app.connections().open());
        match r.expect("a task") {
            HalfSent::Refused(why) => bump(&mut counts, why),
            HalfSent::Closed(took, status) => {
                closed += 1;
                first_close = first_close.min(took);
                last_close = last_close.max(took);
                let how = if status.is_empty() {
                    "held, then closed with no answer".to_string()
                } else {
                    format!("held, then closed after `{status}`")
                };
                bump(&mut counts, how);
            }
            HalfSent::StillOpen => bump(&mut counts, "still open at 40 s"),
            HalfSent::Failed(e) => bump(&mut counts, format!("connect failed: {e}")),
        }
    }
    let closes = if closed > 0 {
        format!(
            "; the held ones closed {:.2}-{:.2} s after they opened (header-read timeout {} s)",
            first_close.as_secs_f64(),
            last_close.as_secs_f64(),
            defaults.header_read_timeout.as_secs()
        )
    } else {
        String::new()
    };
    Done {
        scale: format!(
            "half-sent requests: {attempted} connections (opened in {:.1} s, 64 at a time) \
             from {} addresses ({heavy} x {heavy_each}, then {light} x {light_each}), each \
             `GET /v1/presets HTTP/1.1\\r\\nHost: x\\r\\n` and nothing more; limits {} in all \
             + {} health slots, 256 per address",
            opened_in.as_secs_f64(),
            heavy + light,
            defaults.max.unwrap_or(0),
            defaults.health_slots
        ),
        came_back: format!(
            "{}; most connections the server held {peak}{closes}",
            counts_text(&counts)
        ),
        open_after: 0,
    }
}

/// One idle `Play` call: refused, or held and how it ended.
async fn one_idle_play(channel: Channel, began: Instant) -> (String, Option<Duration>, Duration) {
    let (tx, rx) = mpsc::channel::<pb::PlayRequest>(1);
    let opened = Instant::now();
    let at = opened - began;
    let mut client = pb::matches_client::MatchesClient::new(channel);
    let outcome = match tokio::time::timeout(
        Duration::from_secs(30),
        client.play(ReceiverStream::new(rx)),
    )
    .await
    {
        Err(_) => ("no answer in 30 s".to_string(), None),
        Ok(Err(s)) => (
            format!(
                "refused {:?} `{}`",
                s.code(),
                s.message().split(':').next().unwrap_or("")
            ),
            None,
        ),
        Ok(Ok(response)) => {
            let mut stream = response.into_inner();
            match tokio::time::timeout(Duration::from_secs(30), stream.message()).await {
                Err(_) => ("accepted, still open at 30 s".into(), None),
                Ok(Ok(m)) => (format!("accepted, then a message: {m:?}"), None),
                Ok(Err(s)) => (
                    format!(
                        "accepted, ended {:?} `{}`",
                        s.code(),
                        s.message().split(':').next().unwrap_or("")
                    ),
                    Some(opened.elapsed()),
                ),
            }
        }
    };
    drop(tx);
    (outcome.0, outcome.1, at)
}

/// Idle `Play` calls: 4 addresses, 5 connections each, 256 calls a connection.
async fn idle_streams(server: &Server) -> Done {
    let (addresses, connections, per_connection) = (4u8, 5usize, 256usize);
    let mut tasks = JoinSet::new();
    let mut failed = 0;
    let mut slowest_connect = Duration::ZERO;
    let started = Instant::now();
    for a in 0..addresses {
        for _ in 0..connections {
            let connecting = Instant::now();
            let channel = match channel_from(lo(3, 1 + a), server.grpc).await {
                Ok(c) => {
                    slowest_connect = slowest_connect.max(connecting.elapsed());
                    c
                }
                Err(_) => {
                    failed += 1;
                    continue;
                }
            };
            // The first call settles the connection's settings; the rest go at once.
            one_idle_play_spawned(&mut tasks, channel.clone(), started);
            tokio::time::sleep(Duration::from_millis(20)).await;
            for _ in 1..per_connection {
                one_idle_play_spawned(&mut tasks, channel.clone(), started);
            }
        }
    }
    let attempted = addresses as usize * connections * per_connection;
    let mut counts = BTreeMap::new();
    let (mut first_end, mut last_end) = (Duration::MAX, Duration::ZERO);
    let (mut first_open, mut last_open) = (Duration::MAX, Duration::ZERO);
    while let Some(r) = tasks.join_next().await {
        let (what, ended, at) = r.expect("a task");
        first_open = first_open.min(at);
        last_open = last_open.max(at);
        if let Some(t) = ended {
            first_end = first_end.min(t);
            last_end = last_end.max(t);
        }
        bump(&mut counts, what);
    }
    if failed > 0 {
        bump(&mut counts, format!("connections refused: {failed}"));
    }
    let ends = if last_end > Duration::ZERO {
        format!(
            "; the accepted ones ended {:.2}-{:.2} s after they opened",
            first_end.as_secs_f64(),
            last_end.as_secs_f64()
        )
    } else {
        String::new()
    };
    Done {
        scale: format!(
            "idle streams: {attempted} `Play` calls that never send a message, from \
             {addresses} addresses ({connections} HTTP/2 connections each, {per_connection} \
             calls a connection), the calls opened {:.2}-{:.2} s into the attack (slowest \
             connection {:.2} s); limit 1024 per address",
            first_open.as_secs_f64(),
            last_open.as_secs_f64(),
            slowest_connect.as_secs_f64()
        ),
        came_back: format!("{}{ends}", counts_text(&counts)),
        open_after: 0,
    }
}

type IdleCall = (String, Option<Duration>, Duration);

fn one_idle_play_spawned(tasks: &mut JoinSet<IdleCall>, channel: Channel, began: Instant) {
    tasks.spawn(one_idle_play(channel, began));
}

/// One dm_env_rpc connection creating worlds until refused; returns (created, refusal).
async fn create_worlds(
    from: Ipv4Addr,
    to: SocketAddr,
) -> (usize, String, Option<mpsc::Sender<dm::EnvironmentRequest>>) {
    let channel = match channel_from(from, to).await {
        Ok(c) => c,
        Err(e) => return (0, format!("connect failed: {e}"), None),
    };
    let mut client = EnvironmentClient::new(channel);
    let (tx, rx) = mpsc::channel(4);
    let mut stream = match client.process(ReceiverStream::new(rx)).await {
        Ok(r) => r.into_inner(),
        Err(s) => return (0, format!("Process refused {:?}", s.code()), None),
    };
    let mut created = 0;
    for _ in 0..64 {
        let request = dm::EnvironmentRequest {
            payload: Some(DmReq::CreateWorld(dm::CreateWorldRequest {
                settings: Default::default(),
            })),
        };
        if tx.send(request).await.is_err() {
            return (created, "the stream closed".into(), None);
        }
        match stream.message().await {
            Ok(Some(dm::EnvironmentResponse {
                payload: Some(DmRes::CreateWorld(_)),
            })) => created += 1,
            Ok(Some(dm::EnvironmentResponse {
                payload: Some(DmRes::Error(s)),
            })) => {
                let code = s.message.split(':').next().unwrap_or("").to_string();
                // Keep the stream (and its worlds) open until the count is read.
                tokio::spawn(async move {
                    let _stream = stream;
                    tokio::time::sleep(Duration::from_secs(3600)).await;
                });
                return (created, format!("`{code}`"), Some(tx));
            }
            other => return (created, format!("unexpected: {other:?}"), None),
        }
    }
    (created, "never refused".into(), Some(tx))
}

/// dm_env_rpc connections creating worlds until refused: 64 connections, 4 addresses.
async fn worlds(server: &Server, agent_open: usize) -> Done {
    let (addresses, connections) = (4u8, 64usize);
    let mut tasks = JoinSet::new();
    for k in 0..connections {
        let from = lo(4, 1 + (k % addresses as usize) as u8);
        let to = server.grpc;
        tasks.spawn(create_worlds(from, to));
    }
    let mut created = 0;
    let mut per_connection = BTreeMap::new();
    let mut refusals = BTreeMap::new();
    let mut held = Vec::new();
    while let Some(r) = tasks.join_next().await {
        let (n, refusal, tx) = r.expect("a task");
        created += n;
        bump(&mut per_connection, format!("{n} worlds"));
        bump(&mut refusals, refusal);
        held.extend(tx);
    }
    let open_held = server.app.open_matches();
    // The connections leave: the worlds nobody joined go with them.
    let left = Instant::now();
    drop(held);
    while server.app.open_matches() > agent_open && left.elapsed() < Duration::from_secs(20) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    Done {
        scale: format!(
            "world flood: {connections} dm_env_rpc `Process` connections from {addresses} \
             addresses, each creating worlds until refused"
        ),
        came_back: format!(
            "{created} worlds created ({} a connection); the next refused: {}; open while \
             held {open_held} (with the agent's {agent_open}); {} open {:.2} s after the \
             connections left",
            counts_text(&per_connection),
            counts_text(&refusals),
            server.app.open_matches(),
            left.elapsed().as_secs_f64()
        ),
        open_after: 0,
    }
}

/// A tournament that keeps running: a remote entrant that never comes, a long grace.
async fn running_tournament(client: &reqwest::Client, server: &Server) -> Value {
    client
        .post(server.url("/v1/tournaments"))
        .json(&json!({
            "preset": "paper-2x2", "episodes": 1, "grace_ms": 600_000,
            "entrants": [{"name": "nash", "policy": "nash"}, {"name": "away", "remote": true}]
        }))
        .send()
        .await
        .expect("the server answers")
        .json()
        .await
        .expect("JSON")
}

async fn status_of(client: &reqwest::Client, server: &Server, id: &str) -> String {
    let t: Value = client
        .get(server.url(&format!("/v1/tournaments/{id}")))
        .send()
        .await
        .expect("the server answers")
        .json()
        .await
        .unwrap_or(Value::Null);
    t["status"].as_str().unwrap_or("?").to_string()
}

/// A stranger's cancels of someone else's tournament.
async fn strangers_cancel(server: &Server) -> Done {
    let owner = client_from(lo(5, 1));
    let stranger = client_from(lo(5, 2));
    let theirs = running_tournament(&owner, server).await;
    let mine = running_tournament(&stranger, server).await;
    let field = |v: &Value, k: &str| v[k].as_str().unwrap_or("").to_string();
    let id = field(&theirs, "id");
    let entrant = theirs["entrants"][1]["token"]
        .as_str()
        .unwrap_or("")
        .to_string();
    let tries: [(&str, Option<String>); 4] = [
        ("no token", None),
        (
            "the stranger's own owner token",
            Some(field(&mine, "owner_token")),
        ),
        ("an entrant's token", Some(entrant)),
        ("a token never issued", Some("0".repeat(43))),
    ];
    let rounds = 50;
    let mut counts = BTreeMap::new();
    for _ in 0..rounds {
        for (what, token) in &tries {
            let mut req = stranger
                .post(server.url(&format!("/v1/tournaments/{id}/cancel")))
                .json(&json!({}));
            if let Some(t) = token {
                req = req.bearer_auth(t);
            }
            let key = match req.send().await {
                Ok(r) => {
                    let status = r.status().as_u16();
                    let body: Value = r.json().await.unwrap_or(Value::Null);
                    format!("{what}: {status} `{}`", code_of(&body))
                }
                Err(e) => format!("{what}: {e}"),
            };
            bump(&mut counts, key);
        }
    }
    let after = status_of(&owner, server, &id).await;
    // The owners end their tournaments.
    let mut cancels = Vec::new();
    for (client, t) in [(&owner, &theirs), (&stranger, &mine)] {
        let r = client
            .post(server.url(&format!("/v1/tournaments/{}/cancel", field(t, "id"))))
            .bearer_auth(field(t, "owner_token"))
            .json(&json!({}))
            .send()
            .await
            .map(|r| r.status().as_u16());
        cancels.push(format!("{r:?}"));
    }
    let started = Instant::now();
    let mut ended = String::new();
    while started.elapsed() < Duration::from_secs(10) {
        ended = status_of(&owner, server, &id).await;
        if ended == "cancelled" {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    Done {
        scale: format!(
            "a stranger's cancel: {} `POST /v1/tournaments/{{id}}/cancel` from another address \
             against a running tournament ({rounds} rounds of 4 tokens)",
            rounds * tries.len()
        ),
        came_back: format!(
            "{}; the tournament was `{after}` after them; its owner's cancel then answered {} \
             and it was `{ended}`",
            counts_text(&counts),
            cancels[0]
        ),
        open_after: 0,
    }
}

/// A tournament of two 50M-iteration learners on a 12x12 game, cancelled by its owner.
async fn cancel_during_training(server: &Server) -> Done {
    let owner = client_from(lo(6, 1));
    let created: Value = owner
        .post(server.url("/v1/tournaments"))
        .json(&json!({
            "game": {"width": 12, "height": 12, "territory": [9, 9],
                     "invader_start": [0, 0], "defender_start": [11, 11]},
            "episodes": 1,
            "entrants": [
                {"name": "a", "learner": {"algorithm": "minimax-q", "iterations": 50_000_000}},
                {"name": "b", "learner": {"algorithm": "wolf-phc", "iterations": 50_000_000}}
            ]
        }))
        .send()
        .await
        .expect("the server answers")
        .json()
        .await
        .expect("JSON");
    let id = created["id"].as_str().unwrap_or("").to_string();
    let token = created["owner_token"].as_str().unwrap_or("").to_string();
    let training_for = Duration::from_secs(3);
    tokio::time::sleep(training_for).await;
    let before = status_of(&owner, server, &id).await;
    let asked = Instant::now();
    let reply = owner
        .post(server.url(&format!("/v1/tournaments/{id}/cancel")))
        .bearer_auth(&token)
        .json(&json!({}))
        .send()
        .await;
    let answered = asked.elapsed();
    let (status, said) = match reply {
        Ok(r) => {
            let s = r.status().as_u16();
            let body: Value = r.json().await.unwrap_or(Value::Null);
            (s, body["status"].as_str().unwrap_or("?").to_string())
        }
        Err(e) => (0, e.to_string()),
    };
    let mut ended = String::new();
    while asked.elapsed() < Duration::from_secs(60) {
        ended = status_of(&owner, server, &id).await;
        if ["cancelled", "finished", "failed"].contains(&ended.as_str()) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let stopped = asked.elapsed();
    Done {
        scale: format!(
            "cancel during training: a tournament of two 50,000,000-iteration learners \
             (minimax-q, wolf-phc) on a 12x12 game, cancelled by its owner token after \
             {} s of training",
            training_for.as_secs()
        ),
        came_back: format!(
            "`{before}` before; the cancel answered {status} `{said}` in {:.1} ms; `{ended}` \
             {:.0} ms after the cancel was sent",
            answered.as_secs_f64() * 1000.0,
            stopped.as_secs_f64() * 1000.0
        ),
        open_after: 0,
    }
}

// ----- one row -----

struct Row {
    scale: String,
    came_back: String,
    rest: Played,
    grpc: Played,
    lost: String,
    intact: bool,
}

async fn row(which: Attack, template: &Path) -> Row {
    let server = Server::start(template).await;
    let agent = Agent::create(&server).await;
    let agent_open = server.app.open_matches();
    let stop = AtomicBool::new(false);
    let (rest, grpc, done) = tokio::join!(agent.play_rest(&stop), agent.play_grpc(&stop), async {
        let done =
            tokio::time::timeout(Duration::from_secs(180), attack(which, &server, agent_open))
                .await
                .unwrap_or_else(|_| Done {
                    scale: format!("{which:?}"),
                    came_back: "the attack did not finish within 180 s".into(),
                    open_after: usize::MAX,
                });
        stop.store(true, Ordering::Relaxed);
        done
    });
    let rest_moves = agent
        .close_and_count(&server, &agent.rest_id, &agent.rest_token, rest.acks)
        .await;
    let grpc_moves = agent
        .close_and_count(&server, &agent.grpc_id, &agent.grpc_token, grpc.acks)
        .await;
    let settled = Instant::now();
    while server.app.open_matches() != done.open_after
        && settled.elapsed() < Duration::from_secs(10)
    {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let open = server.app.open_matches();
    let intact = rest_moves == rest.acks && grpc_moves == grpc.acks && open == done.open_after;
    let failures: BTreeMap<String, u64> = rest
        .failures
        .iter()
        .chain(grpc.failures.iter())
        .map(|(k, v)| (k.clone(), *v))
        .collect();
    let lost = format!(
        "{}: REST {rest_moves} moves in the replay of {} steps answered 200, gRPC {grpc_moves} \
         of {} answered OK; open matches {open}, expected {}; agent refusals: {}",
        if intact { "yes" } else { "no" },
        rest.acks,
        grpc.acks,
        done.open_after,
        counts_text(&failures)
    );
    server.stop().await;
    Row {
        scale: done.scale,
        came_back: done.came_back,
        rest,
        grpc,
        lost,
        intact,
    }
}

fn open_file_limit() -> String {
    std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|l| {
            l.lines()
                .find(|l| l.starts_with("Max open files"))
                .map(|l| l.split_whitespace().nth(3).unwrap_or("?").to_string())
        })
        .unwrap_or_else(|| "?".into())
}

fn main() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(cores)
        .enable_all()
        .build()
        .expect("a runtime");
    runtime.block_on(async {
        let began = Instant::now();
        let dir = TempDir::new().expect("temp dir");
        let template = template(dir.path()).await;
        eprintln!(
            "reference policies built in {:.1} s",
            began.elapsed().as_secs_f64()
        );
        let mut rows = Vec::new();
        for which in [
            Attack::None,
            Attack::Batches,
            Attack::HalfSent,
            Attack::IdleStreams,
            Attack::Worlds,
            Attack::StrangersCancel,
            Attack::CancelDuringTraining,
        ] {
            let t = Instant::now();
            let r = row(which, &template).await;
            eprintln!("{which:?}: {:.1} s", t.elapsed().as_secs_f64());
            rows.push(r);
        }
        println!(
            "One process, {cores} cores, open-file limit {}; a fresh server per row \
             (`AppConfig::default()`: per-address limits on) on a copy of one SQLite \
             database; the agent on 127.0.0.1 steps a paper-6x6 match against `random` over \
             REST and another over unary gRPC `Step`, each on one kept connection, at least \
             {MIN_STEPS} steps each and until the attack is over; latencies in ms, p50 / p99 \
             (max).\n",
            open_file_limit()
        );
        println!(
            "| attack and scale | what came back | agent REST p50 / p99 ms | agent gRPC p50 / p99 ms | nothing lost |"
        );
        println!("|---|---|---|---|---|");
        for r in &rows {
            println!(
                "| {} | {} | {} ({} steps, {} during the attack) | {} ({} steps, {} during the attack) | {} |",
                r.scale,
                r.came_back,
                r.rest.summary(),
                r.rest.acks,
                r.rest.during,
                r.grpc.summary(),
                r.grpc.acks,
                r.grpc.during,
                r.lost
            );
        }
        println!(
            "| seed copy | not run here: see the test \
             `a_copy_of_the_public_seed_predicts_the_server_no_better_than_chance` | - | - | - |"
        );
        let misses: Vec<String> = rows
            .iter()
            .filter(|r| {
                [&r.rest, &r.grpc]
                    .iter()
                    .any(|p| p.ms(0.99) >= TARGET_P99_MS || p.attacked_p99() >= TARGET_P99_MS)
            })
            .map(|r| r.scale.split(':').next().unwrap_or("").to_string())
            .collect();
        println!(
            "\np99 under {TARGET_P99_MS} ms in every row, over all steps and over those during the attack: {}; nothing lost in every row: {}; \
             whole run {:.0} s.",
            if misses.is_empty() {
                "yes".to_string()
            } else {
                format!("no (over in: {})", misses.join(", "))
            },
            if rows.iter().all(|r| r.intact) {
                "yes"
            } else {
                "no"
            },
            began.elapsed().as_secs_f64()
        );
    });
}

//! `territory loadgen`: C concurrent remote agents, each in its own match against a server
//! policy, over REST (keep-alive), gRPC unary or the gRPC `Play` stream, or each holding a
//! batch of B matches on a `PlayBatch` stream; prints steps/s (match steps: a batch message
//! is B of them) and the latency's p50, p90, p99, p99.9 and maximum (of a step, or of a
//! batch message; an HDR histogram per agent, three significant digits, merged at the end). `--idle-matches N` instead opens N matches
//! and reports the server's resident memory.

use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use hdrhistogram::Histogram;
use serde_json::{Value, json};
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;

use super::common::CliError;
use crate::grpc::pb;
use crate::rng::{below, seeded};

/// How the agents talk to the server.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Transport {
    /// REST with keep-alive connections.
    Rest,
    /// gRPC unary Step calls.
    Grpc,
    /// The gRPC Play stream, one per agent.
    Stream,
    /// A hosted tournament of `--agents` remote entrants, each on a gRPC Compete stream
    /// (remote against remote: every move waits for both agents).
    Compete,
    /// One gRPC PlayBatch stream per agent, each a batch of `--batch` matches.
    Batch,
}

/// What a batch keeps of its episodes (`--record`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Record {
    /// Every move.
    Full,
    /// Outcome and distance (the server's default).
    Summary,
    /// No episode rows.
    None,
}

/// Arguments of `territory loadgen`.
#[derive(Debug, Args)]
pub struct LoadgenArgs {
    /// The server's REST base URL.
    #[arg(long, default_value = "http://127.0.0.1:8080")]
    pub http: String,
    /// The server's gRPC address (`host:port` or `http://host:port`).
    #[arg(long, default_value = super::common::DEFAULT_GRPC)]
    pub grpc: String,
    /// Concurrent agents, each in its own match.
    #[arg(long, default_value_t = 64)]
    pub agents: usize,
    /// rest, grpc (unary), stream (the Play stream), compete or batch (PlayBatch).
    #[arg(long, value_enum, default_value_t = Transport::Stream)]
    pub transport: Transport,
    /// Matches per agent with `--transport batch` (1 to 1024).
    #[arg(long, default_value_t = 64)]
    pub batch: u32,
    /// What a batch keeps of its episodes (`--transport batch`; the server's default,
    /// summary, when absent).
    #[arg(long, value_enum)]
    pub record: Option<Record>,
    /// How long to run, in seconds (after every match is open).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// The game.
    #[arg(long, default_value = "paper-6x6")]
    pub preset: String,
    /// The server policy in the defender's seat; the agents play the invader.
    #[arg(long, default_value = "paper-6x6/defender/minimax-q")]
    pub opponent: String,
    /// Instead of playing: open this many matches, leave them idle, report the server's memory.
    #[arg(long, value_name = "N")]
    pub idle_matches: Option<usize>,
    /// Worker threads of the load generator's runtime.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// What one agent measured.
struct Tally {
    /// Step latencies (batch transport: message latencies) in nanoseconds.
    latencies: Histogram<u64>,
    /// Match steps of the batch transport (the others count one step a latency).
    batch_steps: u64,
    errors: u64,
    episodes: u64,
}

impl Default for Tally {
    fn default() -> Self {
        Tally {
            // Three significant digits, growing to whatever the slowest step took.
            latencies: Histogram::new(3).expect("3 significant digits is a valid precision"),
            batch_steps: 0,
            errors: 0,
            episodes: 0,
        }
    }
}

impl Tally {
    /// Records the latency of one step that started at `t`.
    fn step(&mut self, t: Instant) {
        let ns = u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX);
        // The histogram grows to fit; only a value past its largest possible range is
        // clamped.
        if self.latencies.record(ns).is_err() {
            self.latencies.saturating_record(ns);
        }
    }
}

/// The latency percentiles of a run, in microseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Latency {
    p50: f64,
    p90: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

impl Latency {
    /// The percentiles of `h` (nanoseconds), or None when it holds no step. Each is the
    /// value of the step at that rank (the ceil(q * n)-th fastest), to three significant
    /// digits.
    fn of(h: &Histogram<u64>) -> Option<Latency> {
        if h.is_empty() {
            return None;
        }
        let us = |ns: u64| ns as f64 / 1e3;
        Some(Latency {
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
        })
    }
}

const ACTIONS: [&str; 4] = ["up", "down", "left", "right"];

pub fn run(args: LoadgenArgs) -> Result<(), CliError> {
    if args.agents == 0 || args.seconds.is_nan() || args.seconds <= 0.0 || args.threads == 0 {
        return Err(CliError::new(
            "--agents, --seconds and --threads must be positive",
        ));
    }
    if !(1..=crate::app::MAX_BATCH).contains(&args.batch) {
        return Err(CliError::new(format!(
            "--batch must be between 1 and {}",
            crate::app::MAX_BATCH
        )));
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(args.threads)
        .enable_all()
        .build()
        .map_err(|e| CliError::new(format!("cannot start the runtime: {e}")))?;
    runtime.block_on(async move {
        match args.idle_matches {
            Some(n) => idle(&args, n).await,
            None if args.transport == Transport::Compete => compete_load(&args).await,
            None => load(&args).await,
        }
    })
}

fn rest_client() -> reqwest::Client {
    reqwest::Client::builder()
        .pool_max_idle_per_host(1024)
        .tcp_nodelay(true)
        .build()
        .expect("a client")
}

async fn create_rest(
    client: &reqwest::Client,
    args: &LoadgenArgs,
    seed: u64,
) -> Result<(String, String), CliError> {
    let body = json!({"preset": args.preset, "invader": {"remote": true}, "defender": {"policy": args.opponent}, "seed": seed});
    let resp = client
        .post(format!("{}/v1/matches", args.http))
        .json(&body)
        .send()
        .await
        .map_err(|e| {
            CliError::new(format!(
                "cannot reach {}: {e} (is `territory serve` running there?)",
                args.http
            ))
        })?;
    let status = resp.status();
    let v: Value = resp
        .json()
        .await
        .map_err(|e| CliError::new(format!("bad reply: {e}")))?;
    if !status.is_success() {
        return Err(CliError::new(format!(
            "creating a match failed: {status} {v}"
        )));
    }
    let id = v["id"].as_str().unwrap_or_default().to_string();
    let token = v["seats"]["invader"]["token"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    Ok((id, token))
}

async fn grpc_channel(url: &str) -> Result<tonic::transport::Channel, CliError> {
    // `host:port`, as `serve` prints it, or a URL.
    let owned;
    let url = if url.contains("://") {
        url
    } else {
        owned = format!("http://{url}");
        &owned
    };
    tonic::transport::Endpoint::from_shared(url.to_string())
        .map_err(|e| CliError::new(format!("bad --grpc URL {url}: {e}")))?
        .tcp_nodelay(true)
        .connect()
        .await
        .map_err(|e| {
            CliError::new(format!(
                "cannot reach {url}: {e} (is `territory serve` running there?)"
            ))
        })
}

fn auth<T>(msg: T, token: &str) -> tonic::Request<T> {
    let mut req = tonic::Request::new(msg);
    req.metadata_mut().insert(
        "authorization",
        format!("Bearer {token}").parse().expect("ascii token"),
    );
    req
}

/// Opens the agent's match, says so on `ready`, waits for the window's end on `go`, then
/// plays until then.
async fn agent(
    args: &LoadgenArgs,
    k: usize,
    ready: tokio::sync::oneshot::Sender<()>,
    mut go: tokio::sync::watch::Receiver<Option<Instant>>,
) -> Result<Tally, CliError> {
    let mut ready = Some(ready);
    let mut rng = seeded(k as u64 + 1);
    let mut tally = Tally::default();
    let mut pick = move || ACTIONS[below(&mut rng, 4)];
    match args.transport {
        Transport::Batch => {
            let channel = grpc_channel(&args.grpc).await?;
            let mut client = pb::batches_client::BatchesClient::new(channel);
            let (tx, rx) = mpsc::channel(4);
            let record = match args.record {
                None => pb::RecordMode::Unspecified,
                Some(Record::Full) => pb::RecordMode::Full,
                Some(Record::Summary) => pb::RecordMode::Summary,
                Some(Record::None) => pb::RecordMode::None,
            };
            let create = pb::CreateBatchRequest {
                game: Some(pb::GameSelector {
                    game: Some(pb::game_selector::Game::Preset(args.preset.clone())),
                }),
                role: pb::Role::Invader.into(),
                opponents: vec![args.opponent.clone()],
                num_matches: args.batch,
                seed: Some(k as u64 * u64::from(args.batch)),
                record: record.into(),
                reproducible: false,
            };
            tx.send(pb::PlayBatchRequest {
                seq: Some(0),
                request: Some(pb::play_batch_request::Request::Create(create)),
            })
            .await
            .map_err(|_| CliError::new("stream closed"))?;
            let mut replies = client
                .play_batch(ReceiverStream::new(rx))
                .await
                .map_err(|s| CliError::new(format!("PlayBatch failed: {}", s.message())))?
                .into_inner();
            match replies.next().await {
                Some(Ok(pb::PlayBatchResponse {
                    response: Some(pb::play_batch_response::Response::Opened(_)),
                    ..
                })) => {}
                Some(Err(s)) => {
                    return Err(CliError::new(format!(
                        "opening a batch failed: {}",
                        s.message()
                    )));
                }
                other => {
                    return Err(CliError::new(format!("opening a batch failed: {other:?}")));
                }
            }
            let until = open_gate(&mut ready, &mut go).await;
            let mut seq = 1;
            let n = args.batch as usize;
            let mut rng = seeded(k as u64 + 1);
            while Instant::now() < until {
                let t = Instant::now();
                let actions = (0..n).map(|_| below(&mut rng, 4) as u32).collect();
                let step =
                    pb::play_batch_request::Request::Step(pb::play_batch_request::Step { actions });
                if tx
                    .send(pb::PlayBatchRequest {
                        seq: Some(seq),
                        request: Some(step),
                    })
                    .await
                    .is_err()
                {
                    tally.errors += 1;
                    break;
                }
                seq += 1;
                let reply = replies.next().await;
                tally.step(t);
                match reply.and_then(Result::ok).and_then(|r| r.response) {
                    Some(pb::play_batch_response::Response::Observations(o)) => {
                        let moved = o
                            .entry
                            .iter()
                            .filter(|&&e| e == pb::BatchEntry::Moved as i32)
                            .count();
                        tally.batch_steps += n as u64;
                        tally.errors += (n - moved) as u64
                            - o.entry
                                .iter()
                                .filter(|&&e| e == pb::BatchEntry::Reset as i32)
                                .count() as u64;
                        tally.episodes += o
                            .terminated
                            .iter()
                            .zip(&o.truncated)
                            .filter(|(a, b)| **a || **b)
                            .count() as u64;
                    }
                    _ => tally.errors += 1,
                }
            }
        }
        Transport::Rest => {
            let client = rest_client();
            let (id, token) = create_rest(&client, args, k as u64).await?;
            let until = open_gate(&mut ready, &mut go).await;
            let (step_url, reset_url) = (
                format!("{}/v1/matches/{id}/step", args.http),
                format!("{}/v1/matches/{id}/reset", args.http),
            );
            while Instant::now() < until {
                let t = Instant::now();
                let r = client
                    .post(&step_url)
                    .bearer_auth(&token)
                    .json(&json!({"action": pick()}))
                    .send()
                    .await;
                let v: Option<Value> = match r {
                    Ok(resp) if resp.status().is_success() => resp.json().await.ok(),
                    _ => None,
                };
                tally.step(t);
                match v {
                    None => tally.errors += 1,
                    Some(v) if v["done"] == true => {
                        tally.episodes += 1;
                        let _ = client.post(&reset_url).bearer_auth(&token).send().await;
                    }
                    Some(_) => {}
                }
            }
        }
        Transport::Grpc | Transport::Stream | Transport::Compete => {
            let channel = grpc_channel(&args.grpc).await?;
            let mut client = pb::matches_client::MatchesClient::new(channel);
            let seat = |policy: Option<String>| pb::Seat {
                kind: Some(match policy {
                    None => pb::seat::Kind::Remote(pb::seat::Remote {}),
                    Some(p) => pb::seat::Kind::Policy(p),
                }),
            };
            let created = client
                .create_match(pb::CreateMatchRequest {
                    game: Some(pb::GameSelector {
                        game: Some(pb::game_selector::Game::Preset(args.preset.clone())),
                    }),
                    invader: Some(seat(None)),
                    defender: Some(seat(Some(args.opponent.clone()))),
                    seed: Some(k as u64),
                    move_deadline_ms: None,
                    reproducible: false,
                })
                .await
                .map_err(|s| CliError::new(format!("creating a match failed: {}", s.message())))?
                .into_inner();
            let token = created
                .seats
                .first()
                .map(|s| s.token.clone())
                .unwrap_or_default();
            let action = |name: &str| match name {
                "up" => pb::Action::Up,
                "down" => pb::Action::Down,
                "left" => pb::Action::Left,
                _ => pb::Action::Right,
            } as i32;
            if args.transport == Transport::Grpc {
                let until = open_gate(&mut ready, &mut go).await;
                while Instant::now() < until {
                    let t = Instant::now();
                    let req = pb::StepRequest {
                        match_id: created.id.clone(),
                        action: action(pick()),
                        expected_step: None,
                    };
                    let r = client.step(auth(req, &token)).await;
                    tally.step(t);
                    match r {
                        Err(_) => tally.errors += 1,
                        Ok(resp) if resp.get_ref().result.as_ref().is_some_and(|r| r.done) => {
                            tally.episodes += 1;
                            let _ = client
                                .reset(auth(
                                    pb::ResetRequest {
                                        match_id: created.id.clone(),
                                    },
                                    &token,
                                ))
                                .await;
                        }
                        Ok(_) => {}
                    }
                }
            } else {
                let (tx, rx) = mpsc::channel(4);
                let join = pb::PlayRequest {
                    seq: Some(0),
                    request: Some(pb::play_request::Request::Join(pb::play_request::Join {
                        match_id: created.id.clone(),
                        token,
                    })),
                };
                tx.send(join)
                    .await
                    .map_err(|_| CliError::new("stream closed"))?;
                let mut replies = client
                    .play(ReceiverStream::new(rx))
                    .await
                    .map_err(|s| CliError::new(format!("Play failed: {}", s.message())))?
                    .into_inner();
                let _joined = replies.next().await;
                let until = open_gate(&mut ready, &mut go).await;
                let mut seq = 1;
                while Instant::now() < until {
                    let t = Instant::now();
                    let act = pb::play_request::Request::Act(pb::play_request::Act {
                        action: action(pick()),
                        expected_step: None,
                    });
                    if tx
                        .send(pb::PlayRequest {
                            seq: Some(seq),
                            request: Some(act),
                        })
                        .await
                        .is_err()
                    {
                        tally.errors += 1;
                        break;
                    }
                    seq += 1;
                    let reply = replies.next().await;
                    tally.step(t);
                    match reply.and_then(Result::ok).and_then(|r| r.response) {
                        Some(pb::play_response::Response::Step(r)) if r.done => {
                            tally.episodes += 1;
                            let reset =
                                pb::play_request::Request::Reset(pb::play_request::Reset {});
                            let _ = tx
                                .send(pb::PlayRequest {
                                    seq: Some(seq),
                                    request: Some(reset),
                                })
                                .await;
                            seq += 1;
                            let _ = replies.next().await;
                        }
                        Some(pb::play_response::Response::Step(_)) => {}
                        _ => tally.errors += 1,
                    }
                }
            }
        }
    }
    Ok(tally)
}

/// Tells the driver this agent's match is open, then waits for the end of the window.
async fn open_gate(
    ready: &mut Option<tokio::sync::oneshot::Sender<()>>,
    go: &mut tokio::sync::watch::Receiver<Option<Instant>>,
) -> Instant {
    if let Some(r) = ready.take() {
        let _ = r.send(());
    }
    let _ = go.wait_for(|v| v.is_some()).await;
    go.borrow().unwrap_or_else(Instant::now)
}

/// `--transport compete`: one tournament, every agent a remote entrant on its own Compete
/// stream answering every turn at once; counts the agents' moves in the window, then
/// cancels the tournament.
async fn compete_load(args: &LoadgenArgs) -> Result<(), CliError> {
    if args.agents < 2 {
        return Err(CliError::new(
            "--transport compete needs at least two --agents",
        ));
    }
    let client = rest_client();
    let entrants: Vec<Value> = (0..args.agents)
        .map(|k| json!({"name": format!("agent-{k}"), "remote": true}))
        .collect();
    let created: Value = client
        .post(format!("{}/v1/tournaments", args.http))
        .json(&json!({"preset": args.preset, "episodes": 1000, "seed": 1, "entrants": entrants}))
        .send()
        .await
        .map_err(|e| CliError::new(format!("cannot reach {}: {e}", args.http)))?
        .json()
        .await
        .map_err(|e| CliError::new(format!("creating the tournament failed: {e}")))?;
    let id = created["id"]
        .as_str()
        .ok_or_else(|| CliError::new(format!("creating the tournament failed: {created}")))?
        .to_string();
    let tokens: Vec<String> = created["entrants"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|e| e["token"].as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    let (go_tx, go_rx) = tokio::sync::watch::channel(None::<Instant>);
    let mut tasks = Vec::new();
    for (k, token) in tokens.into_iter().enumerate() {
        let (grpc, id, mut go) = (args.grpc.clone(), id.clone(), go_rx.clone());
        tasks.push(tokio::spawn(async move {
            let channel = grpc_channel(&grpc).await?;
            let mut client = pb::tournaments_client::TournamentsClient::new(channel);
            let (tx, rx) = mpsc::channel(4);
            let join = pb::CompeteRequest {
                kind: Some(pb::compete_request::Kind::Join(pb::CompeteJoin {
                    tournament_id: id,
                    token,
                })),
            };
            tx.send(join)
                .await
                .map_err(|_| CliError::new("stream closed"))?;
            let mut inbound = client
                .compete(ReceiverStream::new(rx))
                .await
                .map_err(|s| CliError::new(format!("Compete failed: {}", s.message())))?
                .into_inner();
            let mut rng = seeded(k as u64);
            let mut tally = Tally::default();
            let _ = go.wait_for(|v| v.is_some()).await;
            let until = go.borrow().unwrap_or_else(Instant::now);
            let mut sent: Option<Instant> = None;
            while let Some(Ok(m)) = inbound.next().await {
                if let Some(t) = sent.take() {
                    tally.step(t);
                }
                if Instant::now() >= until {
                    break;
                }
                match m.kind {
                    Some(pb::compete_response::Kind::Turn(t)) => {
                        let legal = t.observation.map(|o| o.legal_actions).unwrap_or_default();
                        if legal.is_empty() {
                            tally.errors += 1;
                            continue;
                        }
                        let action = legal[below(&mut rng, legal.len())];
                        let mv = pb::CompeteRequest {
                            kind: Some(pb::compete_request::Kind::Move(pb::CompeteMove {
                                match_id: t.match_id,
                                turn: t.turn,
                                action,
                            })),
                        };
                        if t.last.as_ref().is_some_and(|l| l.done) {
                            tally.episodes += 1;
                        }
                        if tx.send(mv).await.is_err() {
                            break;
                        }
                        sent = Some(Instant::now());
                    }
                    Some(pb::compete_response::Kind::TournamentEnded(_)) => break,
                    _ => {}
                }
            }
            Ok::<Tally, CliError>(tally)
        }));
    }
    // The agents join during the first second; the window starts after it.
    tokio::time::sleep(Duration::from_secs(1)).await;
    let started = Instant::now();
    go_tx.send_replace(Some(started + Duration::from_secs_f64(args.seconds)));
    let all = collect(tasks).await?;
    let elapsed = started.elapsed().as_secs_f64();
    let _ = client
        .post(format!("{}/v1/tournaments/{id}/cancel", args.http))
        .bearer_auth(created["owner_token"].as_str().unwrap_or_default())
        .send()
        .await;
    report(args, all, elapsed, Some(&id));
    Ok(())
}

async fn load(args: &LoadgenArgs) -> Result<(), CliError> {
    // Every agent opens its match first; the clock starts when all are ready.
    let (go_tx, go_rx) = tokio::sync::watch::channel(None::<Instant>);
    let shared = std::sync::Arc::new(clone_args(args));
    let mut tasks = Vec::new();
    let mut readies = Vec::new();
    for k in 0..args.agents {
        let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
        readies.push(ready_rx);
        let (a, go) = (shared.clone(), go_rx.clone());
        tasks.push(tokio::spawn(
            async move { agent(&a, k, ready_tx, go).await },
        ));
    }
    for (k, r) in readies.into_iter().enumerate() {
        if r.await.is_err() {
            // The agent failed before it was ready: report its error.
            let t = tasks.swap_remove(k);
            t.await
                .map_err(|e| CliError::new(format!("agent panicked: {e}")))??;
            return Err(CliError::new("an agent could not open its match"));
        }
    }
    let started = Instant::now();
    go_tx.send_replace(Some(started + Duration::from_secs_f64(args.seconds)));
    let all = collect(tasks).await?;
    report(args, all, started.elapsed().as_secs_f64(), None);
    Ok(())
}

/// Waits for every agent and adds up what they measured.
async fn collect(
    tasks: Vec<tokio::task::JoinHandle<Result<Tally, CliError>>>,
) -> Result<Tally, CliError> {
    let mut all = Tally::default();
    for t in tasks {
        let tally = t
            .await
            .map_err(|e| CliError::new(format!("agent panicked: {e}")))??;
        all.latencies
            .add(&tally.latencies)
            .map_err(|e| CliError::new(format!("cannot merge the agents' latencies: {e}")))?;
        all.errors += tally.errors;
        all.episodes += tally.episodes;
        all.batch_steps += tally.batch_steps;
    }
    Ok(all)
}

/// Prints steps/s and the latency percentiles of a run (and the tournament it drove).
fn report(args: &LoadgenArgs, all: Tally, elapsed: f64, tournament: Option<&str>) {
    println!("{}", render(args, &all, elapsed, tournament));
}

/// The report of a run: one JSON object with `--json`, else one line of `key=value`.
fn render(args: &LoadgenArgs, all: &Tally, elapsed: f64, tournament: Option<&str>) -> String {
    let batched = args.transport == Transport::Batch;
    let messages = all.latencies.len();
    let steps = if batched { all.batch_steps } else { messages };
    let rate = steps as f64 / elapsed;
    let latency = Latency::of(&all.latencies);
    let transport = format!("{:?}", args.transport).to_lowercase();
    if args.json && batched {
        let field = |f: fn(&Latency) -> f64| json!(latency.as_ref().map(f));
        let record = args.record.map(|r| format!("{r:?}").to_lowercase());
        json!({"transport": transport, "agents": args.agents, "batch": args.batch, "record": record,
               "seconds": elapsed, "steps": steps, "steps_per_second": rate,
               "messages": messages, "messages_per_second": messages as f64 / elapsed,
               "message_p50_us": field(|l| l.p50), "message_p90_us": field(|l| l.p90),
               "message_p99_us": field(|l| l.p99), "message_p999_us": field(|l| l.p999),
               "message_max_us": field(|l| l.max),
               "errors": all.errors, "episodes": all.episodes})
        .to_string()
    } else if args.json {
        // No step, no latency: the percentiles are null.
        let field = |f: fn(&Latency) -> f64| json!(latency.as_ref().map(f));
        let mut v = json!({"transport": transport, "agents": args.agents, "seconds": elapsed, "steps": steps, "steps_per_second": rate,
                           "p50_us": field(|l| l.p50), "p90_us": field(|l| l.p90), "p99_us": field(|l| l.p99),
                           "p999_us": field(|l| l.p999), "max_us": field(|l| l.max),
                           "errors": all.errors, "episodes": all.episodes});
        if let Some(t) = tournament {
            v["tournament"] = json!(t);
        }
        v.to_string()
    } else {
        let t = tournament
            .map(|t| format!(" tournament={t}"))
            .unwrap_or_default();
        let l = latency
            .map(|l| {
                format!(
                    "p50={:.0}us p90={:.0}us p99={:.0}us p99.9={:.0}us max={:.0}us",
                    l.p50, l.p90, l.p99, l.p999, l.max
                )
            })
            .unwrap_or_else(|| "p50=- p90=- p99=- p99.9=- max=-".into());
        let b = if batched {
            let record = args
                .record
                .map_or("default".into(), |r| format!("{r:?}").to_lowercase());
            format!(
                " batch={} record={record} messages={messages} messages/s={:.0} (latency per message)",
                args.batch,
                messages as f64 / elapsed
            )
        } else {
            String::new()
        };
        format!(
            "transport={transport} agents={} seconds={elapsed:.1} steps={steps} steps/s={rate:.0}{b} {l} episodes={} errors={}{t}",
            args.agents, all.episodes, all.errors
        )
    }
}

fn clone_args(a: &LoadgenArgs) -> LoadgenArgs {
    LoadgenArgs {
        http: a.http.clone(),
        grpc: a.grpc.clone(),
        agents: a.agents,
        transport: a.transport,
        batch: a.batch,
        record: a.record,
        seconds: a.seconds,
        preset: a.preset.clone(),
        opponent: a.opponent.clone(),
        idle_matches: a.idle_matches,
        threads: a.threads,
        json: a.json,
    }
}

async fn idle(args: &LoadgenArgs, n: usize) -> Result<(), CliError> {
    let client = rest_client();
    let rss = |client: reqwest::Client, base: String| async move {
        let text = client
            .get(format!("{base}/metrics"))
            .send()
            .await
            .map_err(|e| CliError::new(format!("cannot reach {base}: {e}")))?
            .text()
            .await
            .map_err(|e| CliError::new(e.to_string()))?;
        Ok::<_, CliError>(
            text.lines()
                .find_map(|l| l.strip_prefix("process_resident_memory_bytes "))
                .and_then(|v| v.trim().parse::<f64>().ok())
                .unwrap_or(f64::NAN),
        )
    };
    let before = rss(client.clone(), args.http.clone()).await?;
    let started = Instant::now();
    let mut opened = 0usize;
    let mut pending = tokio::task::JoinSet::new();
    for k in 0..n {
        let (c, a) = (client.clone(), clone_args(args));
        pending.spawn(async move { create_rest(&c, &a, k as u64).await });
        if pending.len() >= 32
            && let Some(r) = pending.join_next().await
        {
            r.map_err(|e| CliError::new(e.to_string()))??;
            opened += 1;
        }
    }
    while let Some(r) = pending.join_next().await {
        r.map_err(|e| CliError::new(e.to_string()))??;
        opened += 1;
    }
    let after = rss(client.clone(), args.http.clone()).await?;
    let mb = |b: f64| b / (1024.0 * 1024.0);
    if args.json {
        println!(
            "{}",
            json!({"idle_matches": opened, "seconds": started.elapsed().as_secs_f64(), "rss_before_bytes": before, "rss_after_bytes": after})
        );
    } else {
        println!(
            "idle_matches={opened} opened_in={:.1}s server_rss_before={:.1}MB server_rss_after={:.1}MB",
            started.elapsed().as_secs_f64(),
            mb(before),
            mb(after)
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests;

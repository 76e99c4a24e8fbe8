//! The connection limits over the wire: the real server, strangers on raw TCP sockets
//! bound to other loopback addresses (127.0.0.2 and up), and a well-behaved agent on
//! 127.0.0.1 that keeps playing.
//!
//! | attack | what the server does |
//! |---|---|
//! | one address opens more connections than it may, each sending half a request | the first `--max-connections-per-address` are held; every other one is answered 503 `too_many_connections` and closed |
//! | half-sent requests, and connections that send nothing, on either port | closed at the header-read timeout |
//! | many addresses fill the server | past `--max-connections`, `--health-slots` connections answer health checks only (REST and gRPC), the rest are refused |

mod support;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use serde_json::json;
use territory::app::{AppConfig, ConnectionLimits, Limits};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

use support::*;

/// The header-read timeout of these servers.
const TIMEOUT: Duration = Duration::from_secs(2);

async fn server(max: usize, health_slots: usize, per_address: Option<usize>) -> Server {
    spawn_server_with(AppConfig {
        limits: Limits {
            connections_per_address: per_address,
            ..Limits::off()
        },
        connections: ConnectionLimits {
            max: Some(max),
            health_slots,
            header_read_timeout: TIMEOUT,
        },
        ..AppConfig::default()
    })
    .await
}

fn address(base: &str) -> SocketAddr {
    base.trim_start_matches("http://")
        .parse()
        .expect("host:port")
}

/// A connection to `to` from the loopback address `from`.
async fn connect_from(from: [u8; 4], to: SocketAddr) -> TcpStream {
    let socket = TcpSocket::new_v4().expect("a socket");
    socket
        .bind(SocketAddr::from((from, 0)))
        .expect("bind a loopback address");
    socket.connect(to).await.expect("the port accepts")
}

/// What the server sent on `s` so far, without waiting.
fn sent_now(s: &TcpStream) -> String {
    let mut buf = vec![0u8; 4096];
    match s.try_read(&mut buf) {
        Ok(n) => String::from_utf8_lossy(&buf[..n]).into_owned(),
        Err(_) => String::new(),
    }
}

/// Whether the server closed `s` within `limit` (end of stream or a reset).
async fn closed_within(s: &mut TcpStream, limit: Duration) -> bool {
    let mut buf = [0u8; 4096];
    let until = Instant::now() + limit;
    loop {
        let left = until.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, s.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return true,
            Ok(Ok(_)) => continue,
            Err(_) => return false,
        }
    }
}

/// One whole HTTP/1.1 request on a fresh connection from `from`; the raw answer.
async fn request_from(from: [u8; 4], to: SocketAddr, path: &str) -> String {
    let mut s = connect_from(from, to).await;
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n").as_bytes())
        .await
        .unwrap();
    let mut answer = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut answer)).await;
    String::from_utf8_lossy(&answer).into_owned()
}

/// The agent's move: a match against `random`, stepped `n` times, each step timed.
async fn agent_steps(server: &Server, n: usize) -> Duration {
    let created = server
        .create(json!({"preset": "paper-6x6", "invader": {"remote": true},
                       "defender": {"policy": "random"}}))
        .await;
    let id = created["id"].as_str().unwrap().to_string();
    let tok = token(&created, "invader");
    let mut slowest = Duration::ZERO;
    let mut done = false;
    for _ in 0..n {
        let t = Instant::now();
        if done {
            server
                .post_as(&tok, &format!("/v1/matches/{id}/reset"), json!({}))
                .await
                .ok(200);
        }
        let r = server
            .post_as(
                &tok,
                &format!("/v1/matches/{id}/step"),
                json!({"action": "up"}),
            )
            .await
            .ok(200);
        done = r["done"] == true;
        slowest = slowest.max(t.elapsed());
    }
    slowest
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_address_holds_its_share_and_half_sent_requests_are_closed_in_time() {
    let server = server(1000, 2, Some(8)).await;
    let rest = address(&server.base);
    let grpc = address(&server.grpc);
    agent_steps(&server, 5).await;

    // Twelve half-sent requests from one address: eight are held, four answered 503.
    let opened = Instant::now();
    let mut held = Vec::new();
    for _ in 0..12 {
        let mut s = connect_from([127, 0, 0, 2], rest).await;
        s.write_all(b"GET /v1/presets HTTP/1.1\r\nHost: t\r\n")
            .await
            .unwrap();
        held.push(s);
    }
    // Time itself: 300 ms on, well inside the header timeout, four were answered at once
    // and eight are still held (none answered, none closed).
    tokio::time::sleep(Duration::from_millis(300)).await;
    let answers: Vec<String> = held.iter().map(sent_now).collect();
    let refused: Vec<&String> = answers.iter().filter(|a| !a.is_empty()).collect();
    assert_eq!(refused.len(), 4, "{answers:?}");
    for a in &refused {
        assert!(a.starts_with("HTTP/1.1 503"), "{a}");
        assert!(a.contains("\"code\":\"too_many_connections\""), "{a}");
        assert!(a.contains("--max-connections-per-address"), "{a}");
    }
    // The gRPC port counts against the same share: a ninth connection is closed there.
    let mut over = connect_from([127, 0, 0, 2], grpc).await;
    assert!(closed_within(&mut over, Duration::from_millis(500)).await);

    // Another address, and the agent, are served meanwhile.
    let answer = request_from([127, 0, 0, 3], rest, "/healthz").await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    let slowest = agent_steps(&server, 20).await;
    assert!(slowest < TIMEOUT, "{slowest:?}");

    // At the header-read timeout every held connection is closed, on both ports: a
    // silent one on the gRPC port too.
    let mut silent = connect_from([127, 0, 0, 4], grpc).await;
    for s in held.iter_mut() {
        assert!(closed_within(s, TIMEOUT * 2).await, "held past the timeout");
    }
    let at = opened.elapsed();
    assert!(
        at >= TIMEOUT.mul_f64(0.9),
        "closed before the timeout, at {at:?}"
    );
    assert!(closed_within(&mut silent, TIMEOUT * 2).await);
    // The address has its share back.
    let answer = request_from([127, 0, 0, 2], rest, "/v1/presets").await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_connection_limit_health_checks_still_answer_on_both_ports() {
    let max = 24;
    let server = server(max, 2, None).await;
    let rest = address(&server.base);
    let grpc = address(&server.grpc);
    agent_steps(&server, 3).await;

    // Strangers on several addresses fill the server to its limit exactly.
    let base = server.app.connections().open();
    let mut held = Vec::new();
    for k in 0..(max - base) {
        let from = [127, 0, 1, 2 + (k % 6) as u8];
        held.push(connect_from(from, if k % 2 == 0 { rest } else { grpc }).await);
    }
    eventually(
        Duration::from_secs(5),
        "the strangers' connections counted",
        || async { (server.app.connections().open() >= max).then_some(()) },
    )
    .await;
    assert_eq!(server.app.connections().open(), max);

    // The two health slots: one on the gRPC port answers its health check and nothing
    // else, one on the REST port answers /healthz.
    let channel = tonic::transport::Endpoint::from_shared(server.grpc.clone())
        .unwrap()
        .connect()
        .await
        .expect("a health slot takes the connection");
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let status = health
        .check(tonic_health::pb::HealthCheckRequest::default())
        .await
        .expect("the health check answers")
        .into_inner()
        .status;
    assert_eq!(
        status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    let games = territory::grpc::pb::games_client::GamesClient::new(channel)
        .list_presets(territory::grpc::pb::ListPresetsRequest::default())
        .await
        .expect_err("only health checks on a health slot");
    assert_eq!(games.code(), tonic::Code::Unavailable, "{games:?}");
    assert!(
        games.message().starts_with("too_many_connections"),
        "{games:?}"
    );

    let mut slot = connect_from([127, 0, 0, 9], rest).await;
    slot.write_all(
        b"GET /v1/presets HTTP/1.1\r\nHost: t\r\n\r\nGET /healthz HTTP/1.1\r\nHost: t\r\n\r\n",
    )
    .await
    .unwrap();
    // Both answers, with the connection kept open (it holds its slot).
    let mut answer = String::new();
    let until = Instant::now() + Duration::from_secs(5);
    while !answer.contains("\"status\":\"ok\"") && Instant::now() < until {
        let mut buf = [0u8; 4096];
        match tokio::time::timeout(Duration::from_millis(200), slot.read(&mut buf)).await {
            Ok(Ok(n)) if n > 0 => answer.push_str(&String::from_utf8_lossy(&buf[..n])),
            Ok(_) => break,
            Err(_) => {}
        }
    }
    let (first, second) = answer
        .split_once("HTTP/1.1 200")
        .unwrap_or_else(|| panic!("{answer}"));
    assert!(first.starts_with("HTTP/1.1 503"), "{answer}");
    assert!(first.contains("too_many_connections"), "{answer}");
    assert!(second.contains("\"status\":\"ok\""), "{answer}");

    // Past the health slots: refused with a 503 on REST, closed on gRPC.
    let refused = request_from([127, 0, 0, 10], rest, "/healthz").await;
    assert!(refused.starts_with("HTTP/1.1 503"), "{refused}");
    assert!(refused.contains("--max-connections"), "{refused}");
    let mut closed = connect_from([127, 0, 0, 10], grpc).await;
    assert!(closed_within(&mut closed, Duration::from_millis(500)).await);

    // Once the strangers' connections time out, the agent is served again.
    drop(held);
    eventually(TIMEOUT * 3, "the strangers' connections closed", || async {
        (server.app.connections().open() < max).then_some(())
    })
    .await;
    agent_steps(&server, 5).await;
    server.stop().await;
}

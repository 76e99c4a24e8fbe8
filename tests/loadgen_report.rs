//! The load tool's report against a real server: steps/s and the latency percentiles
//! (p50, p90, p99, p99.9, max), in JSON and as one text line.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::Value;

/// A running `territory serve` on ephemeral ports with a temporary database.
struct Server {
    child: Child,
    http: String,
    grpc: String,
    _dir: tempfile::TempDir,
}

impl Server {
    fn start() -> Server {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("territory.db");
        let mut child = Command::new(env!("CARGO_BIN_EXE_territory"))
            .args([
                "serve",
                "--http",
                "127.0.0.1:0",
                "--grpc",
                "127.0.0.1:0",
                "--db",
            ])
            .arg(format!("sqlite://{}", db.display()))
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary starts");
        let (tx, rx) = mpsc::channel();
        let stderr = child.stderr.take().expect("piped");
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let started = Instant::now();
        let mut seen = Vec::new();
        let (http, grpc) = loop {
            let left = Duration::from_secs(180).saturating_sub(started.elapsed());
            let line = rx.recv_timeout(left).unwrap_or_else(|_| {
                panic!("no `listening` line; log so far:\n{}", seen.join("\n"))
            });
            let field = |name: &str| {
                line.split_whitespace()
                    .find_map(|w| w.strip_prefix(&format!("{name}=")))
                    .map(|v| v.trim_matches(|c| c == '"' || c == ',').to_string())
            };
            if line.contains("listening")
                && let (Some(h), Some(g)) = (field("http"), field("grpc"))
            {
                break (h, g);
            }
            seen.push(line);
        };
        let server = Server {
            child,
            http: format!("http://{http}"),
            grpc: format!("http://{grpc}"),
            _dir: dir,
        };
        server.wait_ready();
        server
    }

    fn wait_ready(&self) {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let url = format!("{}/readyz", self.http);
        let started = Instant::now();
        while !rt.block_on(async {
            reqwest::get(&url)
                .await
                .is_ok_and(|r| r.status().is_success())
        }) {
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "the server never became ready"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// `territory loadgen` against this server; its standard output.
    fn loadgen(&self, transport: &str, json: bool) -> String {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_territory"));
        cmd.args(["loadgen", "--http", &self.http, "--grpc", &self.grpc])
            .args(["--transport", transport, "--agents", "2", "--seconds", "1"]);
        if json {
            cmd.arg("--json");
        }
        let out = cmd.output().expect("loadgen runs");
        assert!(
            out.status.success(),
            "loadgen {transport}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).expect("UTF-8")
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The percentiles must rise (p50 <= p90 <= p99 <= p99.9 <= max); a step over loopback
/// HTTP or gRPC takes at least a microsecond, and none can take longer than the whole run.
fn check_percentiles(what: &str, values: &[f64], run_seconds: f64) {
    assert_eq!(values.len(), 5, "{what}: {values:?}");
    assert!(values[0] >= 1.0, "{what}: {values:?}");
    assert!(
        values.windows(2).all(|w| w[0] <= w[1]),
        "{what}: {values:?}"
    );
    assert!(values[4] <= run_seconds * 1e6 * 1.001, "{what}: {values:?}");
}

#[test]
fn the_report_gives_the_rate_and_every_percentile() {
    let server = Server::start();
    for transport in ["rest", "grpc", "stream"] {
        let v: Value =
            serde_json::from_str(server.loadgen(transport, true).trim()).expect("one JSON object");
        assert_eq!(v["transport"], transport);
        assert_eq!(v["errors"], 0, "{v}");
        let steps = v["steps"].as_u64().unwrap();
        let seconds = v["seconds"].as_f64().unwrap();
        assert!(steps > 0 && seconds >= 1.0, "{v}");
        let rate = v["steps_per_second"].as_f64().unwrap();
        assert!(
            (rate * seconds - steps as f64).abs() < 1e-6 * steps as f64,
            "{v}"
        );
        let percentiles: Vec<f64> = ["p50_us", "p90_us", "p99_us", "p999_us", "max_us"]
            .iter()
            .map(|k| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}")))
            .collect();
        check_percentiles(transport, &percentiles, seconds);
    }

    // The text line carries the same five figures.
    let line = server.loadgen("rest", false);
    let field = |key: &str| -> f64 {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{key}=")))
            .and_then(|v| v.strip_suffix("us").unwrap_or(v).parse().ok())
            .unwrap_or_else(|| panic!("{key} in {line}"))
    };
    let percentiles: Vec<f64> = ["p50", "p90", "p99", "p99.9", "max"]
        .iter()
        .map(|k| field(k))
        .collect();
    check_percentiles("text", &percentiles, field("seconds"));
    assert!(field("steps") > 0.0 && field("errors") == 0.0, "{line}");
}

//! The load tool's report against a real server: steps/s and the latency percentiles
//! (p50, p90, p99, p99.9, max), in JSON and as one text line.

mod support;

use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use support::process::{Process, sqlite_url};

/// A running `territory serve` (`support::process`) with a temporary database, which it
/// outlives by nothing: the process is killed before the folder is removed.
struct Server {
    process: Process,
    _dir: tempfile::TempDir,
}

impl Server {
    fn start() -> Server {
        let dir = tempfile::tempdir().unwrap();
        let process = Process::start(&sqlite_url(&dir.path().join("territory.db")), &[]);
        process.wait_ready(Duration::from_secs(120));
        Server { process, _dir: dir }
    }

    /// `territory loadgen` against this server; its standard output.
    fn loadgen(&self, transport: &str, json: bool) -> String {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_territory"));
        let grpc = format!("http://{}", self.process.grpc);
        cmd.args(["loadgen", "--http", &self.process.http, "--grpc", &grpc])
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

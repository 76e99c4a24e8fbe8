//! Counters for `/metrics` (Prometheus text format): requests by route and status, the
//! step latency histogram, open matches and training jobs.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Upper bounds of the step latency buckets, in seconds.
const BUCKETS: [f64; 12] = [
    0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.05, 0.25, 1.0, 5.0,
];

/// The server's counters.
#[derive(Default)]
pub struct Metrics {
    /// (transport, route, status) -> count.
    requests: Mutex<BTreeMap<(&'static str, String, String), u64>>,
    step_buckets: [AtomicU64; BUCKETS.len()],
    step_count: AtomicU64,
    step_sum_ns: AtomicU64,
    timeouts: AtomicU64,
    episodes: AtomicU64,
}

impl Metrics {
    /// Counts one request.
    pub fn record_request(&self, transport: &'static str, route: &str, status: &str) {
        *self
            .requests
            .lock()
            .expect("lock")
            .entry((transport, route.to_string(), status.to_string()))
            .or_insert(0) += 1;
    }

    /// Counts one step and its latency.
    pub fn record_step(&self, elapsed: Duration) {
        let s = elapsed.as_secs_f64();
        for (b, bound) in self.step_buckets.iter().zip(BUCKETS) {
            if s <= bound {
                b.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.step_count.fetch_add(1, Ordering::Relaxed);
        self.step_sum_ns
            .fetch_add(elapsed.as_nanos() as u64, Ordering::Relaxed);
    }

    /// Counts a move whose default action was played for a seat.
    pub fn record_timeout(&self) {
        self.timeouts.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a finished episode.
    pub fn record_episode(&self) {
        self.episodes.fetch_add(1, Ordering::Relaxed);
    }

    /// Steps served so far.
    pub fn steps(&self) -> u64 {
        self.step_count.load(Ordering::Relaxed)
    }

    /// The Prometheus text exposition.
    pub fn render(&self, open_matches: usize, trainings: usize, policies: usize) -> String {
        let mut out = String::new();
        out += "# HELP territory_requests_total Requests by transport, route and status.\n# TYPE territory_requests_total counter\n";
        for ((t, route, status), n) in self.requests.lock().expect("lock").iter() {
            let _ = writeln!(
                out,
                "territory_requests_total{{transport=\"{t}\",route=\"{route}\",status=\"{status}\"}} {n}"
            );
        }
        out += "# HELP territory_step_seconds Latency of a seat's step, from request to reply.\n# TYPE territory_step_seconds histogram\n";
        for (b, bound) in self.step_buckets.iter().zip(BUCKETS) {
            let _ = writeln!(
                out,
                "territory_step_seconds_bucket{{le=\"{bound}\"}} {}",
                b.load(Ordering::Relaxed)
            );
        }
        let count = self.step_count.load(Ordering::Relaxed);
        let _ = writeln!(out, "territory_step_seconds_bucket{{le=\"+Inf\"}} {count}");
        let _ = writeln!(
            out,
            "territory_step_seconds_sum {}",
            self.step_sum_ns.load(Ordering::Relaxed) as f64 / 1e9
        );
        let _ = writeln!(out, "territory_step_seconds_count {count}");
        let gauges = [
            (
                "territory_open_matches",
                "Matches open now.",
                "gauge",
                open_matches as u64,
            ),
            (
                "territory_training_jobs",
                "Training jobs queued or running.",
                "gauge",
                trainings as u64,
            ),
            (
                "territory_policies",
                "Policies the server can seat.",
                "gauge",
                policies as u64,
            ),
            (
                "territory_move_timeouts_total",
                "Moves where a seat's default action was played.",
                "counter",
                self.timeouts.load(Ordering::Relaxed),
            ),
            (
                "territory_episodes_total",
                "Episodes finished and stored.",
                "counter",
                self.episodes.load(Ordering::Relaxed),
            ),
        ];
        let rss = resident_bytes();
        let gauges = gauges.into_iter().chain(rss.map(|b| {
            (
                "process_resident_memory_bytes",
                "Resident memory of the server process.",
                "gauge",
                b,
            )
        }));
        for (name, help, kind, v) in gauges {
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {v}"
            );
        }
        out
    }
}

/// The process's resident memory, from `/proc/self/status` (Linux; `None` elsewhere).
fn resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

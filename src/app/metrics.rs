//! The server's metrics for `/metrics`, kept and written by `prometheus-client` in the
//! OpenMetrics text format (which Prometheus scrapes): requests by transport, route
//! template or gRPC method, and status (counted by one layer per front end), the step
//! latency histogram, open matches, training jobs, policies, move timeouts, episodes and
//! the process's resident memory.

use std::time::Duration;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;

/// The content type of [`Metrics::render`]'s text.
pub const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// Upper bounds of the step latency buckets, in seconds.
const BUCKETS: [f64; 12] = [
    0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.05, 0.25, 1.0, 5.0,
];

/// The labels of one request count.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RequestLabels {
    /// `http` or `grpc`.
    transport: &'static str,
    /// The route template (`/v1/matches/{id}/step`) or the gRPC method
    /// (`/territory.v1.Matches/Step`).
    route: String,
    /// The HTTP status code or the gRPC status name.
    status: String,
}

/// The server's metrics.
pub struct Metrics {
    registry: Registry,
    requests: Family<RequestLabels, Counter>,
    step_seconds: Histogram,
    steps: Counter,
    timeouts: Counter,
    episodes: Counter,
    open_matches: Gauge,
    training_jobs: Gauge,
    policies: Gauge,
    resident_bytes: Gauge,
}

impl Default for Metrics {
    fn default() -> Metrics {
        let requests = Family::<RequestLabels, Counter>::default();
        let step_seconds = Histogram::new(BUCKETS);
        let (steps, timeouts, episodes) = Default::default();
        let (open_matches, training_jobs, policies, resident_bytes) = Default::default();
        let mut registry = Registry::default();
        registry.register(
            "territory_requests",
            "Requests by transport, route and status",
            requests.clone(),
        );
        registry.register(
            "territory_step_seconds",
            "Latency of a seat's step, from request to reply",
            step_seconds.clone(),
        );
        registry.register(
            "territory_move_timeouts",
            "Moves where a seat's default action was played",
            Counter::clone(&timeouts),
        );
        registry.register(
            "territory_episodes",
            "Episodes finished and stored",
            Counter::clone(&episodes),
        );
        registry.register(
            "territory_open_matches",
            "Matches open now",
            Gauge::clone(&open_matches),
        );
        registry.register(
            "territory_training_jobs",
            "Training jobs queued or running",
            Gauge::clone(&training_jobs),
        );
        registry.register(
            "territory_policies",
            "Policies the server can seat",
            Gauge::clone(&policies),
        );
        registry.register(
            "process_resident_memory_bytes",
            "Resident memory of the server process",
            Gauge::clone(&resident_bytes),
        );
        Metrics {
            registry,
            requests,
            step_seconds,
            steps,
            timeouts,
            episodes,
            open_matches,
            training_jobs,
            policies,
            resident_bytes,
        }
    }
}

impl Metrics {
    /// Counts one request: `route` is a route template or a gRPC method the server serves
    /// (never a path a client made up), `status` its HTTP status or gRPC status name.
    pub fn record_request(&self, transport: &'static str, route: &str, status: &str) {
        self.requests
            .get_or_create(&RequestLabels {
                transport,
                route: route.to_string(),
                status: status.to_string(),
            })
            .inc();
    }

    /// Counts one step and its latency.
    pub fn record_step(&self, elapsed: Duration) {
        self.step_seconds.observe(elapsed.as_secs_f64());
        self.steps.inc();
    }

    /// Counts the match steps of one batch step and the episodes they ended (no latency:
    /// a batch's step is not one move).
    pub fn record_batch_step(&self, steps: u64, episodes: u64) {
        self.steps.inc_by(steps);
        self.episodes.inc_by(episodes);
    }

    /// Counts a move whose default action was played for a seat.
    pub fn record_timeout(&self) {
        self.timeouts.inc();
    }

    /// Counts a finished episode.
    pub fn record_episode(&self) {
        self.episodes.inc();
    }

    /// Steps served so far.
    pub fn steps(&self) -> u64 {
        self.steps.get()
    }

    /// The text exposition (OpenMetrics, [`CONTENT_TYPE`]), with the gauges read now.
    pub fn render(&self, open_matches: usize, trainings: usize, policies: usize) -> String {
        let gauge = |n: usize| i64::try_from(n).unwrap_or(i64::MAX);
        self.open_matches.set(gauge(open_matches));
        self.training_jobs.set(gauge(trainings));
        self.policies.set(gauge(policies));
        if let Some(b) = resident_bytes() {
            self.resident_bytes
                .set(i64::try_from(b).unwrap_or(i64::MAX));
        }
        let mut out = String::new();
        encode(&mut out, &self.registry).expect("writing to a String does not fail");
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

//! `territory serve`: the game server.

use std::net::SocketAddr;
use std::time::Duration;

use clap::Args;

use super::common::CliError;
use crate::app::{AppConfig, Limits};

/// Arguments of `territory serve`; each flag can also come from its environment variable.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address of the REST API (port 0: any free port; the bound address is logged).
    #[arg(long, env = "TERRITORY_HTTP", default_value = super::common::DEFAULT_HTTP)]
    pub http: SocketAddr,
    /// Address of the gRPC API (port 0: any free port).
    #[arg(long, env = "TERRITORY_GRPC", default_value = super::common::DEFAULT_GRPC)]
    pub grpc: SocketAddr,
    /// Database URL: sqlite://PATH (created if missing), or postgres://USER@HOST:PORT/DB
    /// (several servers may share one: each is a replica).
    #[arg(long, env = "TERRITORY_DB", default_value = "sqlite://territory.db")]
    pub db: String,
    /// Open matches at most.
    #[arg(long, env = "TERRITORY_MAX_OPEN_MATCHES", default_value_t = 10_000)]
    pub max_open_matches: usize,
    /// Seconds without a request after which a match is closed as abandoned.
    #[arg(long, env = "TERRITORY_MATCH_TTL_SECS", default_value_t = 600)]
    pub match_ttl_secs: u64,
    /// Training jobs that run at once.
    #[arg(long, env = "TERRITORY_TRAINING_WORKERS", default_value_t = 1)]
    pub training_workers: usize,
    /// Queued tournament pairings played at once (default: one per core).
    #[arg(long, env = "TERRITORY_PAIRING_WORKERS")]
    pub pairing_workers: Option<usize>,
    /// Log format: text or json.
    #[arg(long, env = "TERRITORY_LOG_FORMAT", default_value = "text")]
    pub log_format: String,
    /// When set, uploads, trainings and tournaments need this token (`x-admin-token`).
    #[arg(long, env = "TERRITORY_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Open matches one client address may hold at once (0: no limit; default: an eighth
    /// of --max-open-matches).
    #[arg(long, env = "TERRITORY_MAX_MATCHES_PER_ADDRESS")]
    pub max_matches_per_address: Option<usize>,
    /// Queued or running trainings one client address may hold (0: no limit; default: a
    /// third of the training slots, workers and queue).
    #[arg(long, env = "TERRITORY_MAX_TRAININGS_PER_ADDRESS")]
    pub max_trainings_per_address: Option<usize>,
    /// Running tournaments one client address may hold (0: no limit; default: a quarter
    /// of the server's running tournaments).
    #[arg(long, env = "TERRITORY_MAX_TOURNAMENTS_PER_ADDRESS")]
    pub max_tournaments_per_address: Option<usize>,
    /// Streams and long-polls one client address may hold open (0: no limit; default
    /// 1024).
    #[arg(long, env = "TERRITORY_MAX_STREAMS_PER_ADDRESS")]
    pub max_streams_per_address: Option<usize>,
    /// Connections the server holds at most, both ports together (0: no limit); past it,
    /// --health-slots more serve health checks only and the rest are refused.
    #[arg(long, env = "TERRITORY_MAX_CONNECTIONS", default_value_t = crate::app::connections::MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// Connections one client address may hold, both ports together (0: no limit;
    /// default 256; a --trusted-proxy counts only against --max-connections).
    #[arg(long, env = "TERRITORY_MAX_CONNECTIONS_PER_ADDRESS")]
    pub max_connections_per_address: Option<usize>,
    /// New exact solutions (games not solved before: POST /v1/solutions, `nash` or
    /// `random` on a custom game) one client address may ask for in a minute (0: no
    /// limit; default 30).
    #[arg(long, env = "TERRITORY_MAX_SOLVES_PER_ADDRESS")]
    pub max_solves_per_address: Option<usize>,
    /// Connections past --max-connections that serve /healthz, /readyz and gRPC health
    /// only.
    #[arg(long, env = "TERRITORY_HEALTH_SLOTS", default_value_t = crate::app::connections::HEALTH_SLOTS)]
    pub health_slots: usize,
    /// Seconds a connection may take to send a request's head (REST) or the HTTP/2
    /// preface (gRPC), and an HTTP/1 connection may sit idle between requests.
    #[arg(long, env = "TERRITORY_HEADER_READ_TIMEOUT_SECS", default_value_t = crate::app::connections::HEADER_READ_TIMEOUT.as_secs())]
    pub header_read_timeout_secs: u64,
    /// Streams and long-polls one seat or entrant token may hold open (0: no limit).
    #[arg(long, env = "TERRITORY_MAX_STREAMS_PER_TOKEN", default_value_t = 4)]
    pub max_streams_per_token: usize,
    /// A proxy whose `X-Forwarded-For` names the client, for the per-address limits
    /// (repeat, or comma-separated in the variable); without one, the peer is the client.
    #[arg(
        long = "trusted-proxy",
        env = "TERRITORY_TRUSTED_PROXIES",
        value_delimiter = ','
    )]
    pub trusted_proxies: Vec<std::net::IpAddr>,
    /// The host name or address other replicas send clients to, with the bound ports,
    /// e.g. 10.0.0.5 (--advertise-http and --advertise-grpc name whole addresses instead).
    #[arg(long, env = "TERRITORY_ADVERTISE")]
    pub advertise: Option<String>,
    /// The REST base URL other replicas send clients to, e.g. http://10.0.0.5:8080
    /// (default: the bound address; a wildcard one as 127.0.0.1).
    #[arg(long, env = "TERRITORY_ADVERTISE_HTTP")]
    pub advertise_http: Option<String>,
    /// The gRPC address (host:port) other replicas send clients to (default: the bound
    /// address; a wildcard one as 127.0.0.1).
    #[arg(long, env = "TERRITORY_ADVERTISE_GRPC")]
    pub advertise_grpc: Option<String>,
    /// Milliseconds a replica's lease lasts unrenewed: a dead replica's trainings and
    /// tournaments move to another after at most this long (renewed every third of it).
    #[arg(long, env = "TERRITORY_LEASE_MS", default_value_t = 10_000)]
    pub lease_ms: u64,
}

pub fn run(args: ServeArgs) -> Result<(), CliError> {
    init_tracing(&args.log_format)?;
    if args.lease_ms < 300 {
        return Err(CliError::new(
            "--lease-ms must be at least 300 (renewals come every third of it)",
        ));
    }
    if let Some(h) = &args.advertise
        && (h.is_empty()
            || h.contains('/')
            || h.contains(char::is_whitespace)
            || (h.contains(':')
                && h.trim_start_matches('[')
                    .trim_end_matches(']')
                    .parse::<std::net::Ipv6Addr>()
                    .is_err()))
    {
        return Err(CliError::new(format!(
            "--advertise must be a host name or address such as 10.0.0.5 (no scheme, no port), got {h:?}"
        )));
    }
    if let Some(u) = &args.advertise_http
        && !(u.starts_with("http://") || u.starts_with("https://"))
    {
        return Err(CliError::new(format!(
            "--advertise-http must be a base URL such as http://10.0.0.5:8080, got {u:?}"
        )));
    }
    if args.max_open_matches == 0
        || args.match_ttl_secs == 0
        || args.header_read_timeout_secs == 0
        || args.training_workers == 0
        || args.pairing_workers == Some(0)
    {
        return Err(CliError::new(
            "--max-open-matches, --match-ttl-secs, --header-read-timeout-secs, --training-workers and --pairing-workers must be at least 1",
        ));
    }
    let defaults = AppConfig::default();
    let shares = Limits::shares(
        args.max_open_matches,
        args.training_workers + defaults.training_queue,
        defaults.max_running_tournaments,
    );
    // Given: that many, 0 none; absent: the share of the global limit.
    let per_address = |given: Option<usize>, share: Option<usize>| match given {
        Some(0) => None,
        Some(n) => Some(n),
        None => share,
    };
    let config = AppConfig {
        max_open_matches: args.max_open_matches,
        match_ttl: Duration::from_secs(args.match_ttl_secs),
        training_workers: args.training_workers,
        pairing_workers: args
            .pairing_workers
            .unwrap_or(AppConfig::default().pairing_workers),
        admin_token: args.admin_token.filter(|t| !t.is_empty()),
        limits: Limits {
            matches_per_address: per_address(
                args.max_matches_per_address,
                shares.matches_per_address,
            ),
            trainings_per_address: per_address(
                args.max_trainings_per_address,
                shares.trainings_per_address,
            ),
            tournaments_per_address: per_address(
                args.max_tournaments_per_address,
                shares.tournaments_per_address,
            ),
            streams_per_address: per_address(
                args.max_streams_per_address,
                shares.streams_per_address,
            ),
            streams_per_token: (args.max_streams_per_token > 0)
                .then_some(args.max_streams_per_token),
            connections_per_address: per_address(
                args.max_connections_per_address,
                shares.connections_per_address,
            ),
            solves_per_address: per_address(args.max_solves_per_address, shares.solves_per_address),
        },
        connections: crate::app::ConnectionLimits {
            max: (args.max_connections > 0).then_some(args.max_connections),
            health_slots: args.health_slots,
            header_read_timeout: Duration::from_secs(args.header_read_timeout_secs),
        },
        trusted_proxies: args.trusted_proxies,
        replica: crate::app::ReplicaConfig {
            lease: Duration::from_millis(args.lease_ms),
            advertise_http: args
                .advertise_http
                .map(|u| u.trim_end_matches('/').to_string()),
            advertise_grpc: args.advertise_grpc,
            advertise_host: args.advertise,
        },
        ..AppConfig::default()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::new(format!("cannot start the runtime: {e}")))?;
    runtime.block_on(async move {
        let bind = |addr: SocketAddr, what: &str| {
            let what = what.to_string();
            async move {
                tokio::net::TcpListener::bind(addr)
                    .await
                    .map_err(|e| CliError::new(format!("cannot listen on {addr} for {what}: {e} (choose another address with --{what})")))
            }
        };
        let http = bind(args.http, "http").await?;
        let grpc = bind(args.grpc, "grpc").await?;
        tracing::info!(db = %redact(&args.db), "opening the database");
        let app = crate::server::start_app(&args.db, config).await.map_err(|e| CliError::new(e.to_string()))?;
        tracing::info!(policies = app.policy_count(), "ready");
        crate::server::run(http, grpc, app, crate::server::signal()).await.map_err(|e| CliError::new(e.to_string()))
    })
}

/// A database URL without its password.
fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => format!("{}://***{}", &url[..s], &url[at..]),
        _ => url.to_string(),
    }
}

fn init_tracing(format: &str) -> Result<(), CliError> {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()));
    let result = match format {
        "text" => builder.try_init(),
        "json" => builder.json().try_init(),
        other => {
            return Err(CliError::new(format!(
                "--log-format must be text or json, got {other:?}"
            )));
        }
    };
    result.map_err(|e| CliError::new(format!("cannot set up logging: {e}")))
}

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
    #[arg(long, env = "TERRITORY_HTTP", default_value = "127.0.0.1:8080")]
    pub http: SocketAddr,
    /// Address of the gRPC API (port 0: any free port).
    #[arg(long, env = "TERRITORY_GRPC", default_value = "127.0.0.1:50051")]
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
    /// Open matches one client address may hold at once (default: no limit).
    #[arg(long, env = "TERRITORY_MAX_MATCHES_PER_ADDRESS")]
    pub max_matches_per_address: Option<usize>,
    /// Queued or running trainings one client address may hold (default: no limit).
    #[arg(long, env = "TERRITORY_MAX_TRAININGS_PER_ADDRESS")]
    pub max_trainings_per_address: Option<usize>,
    /// Running tournaments one client address may hold (default: no limit).
    #[arg(long, env = "TERRITORY_MAX_TOURNAMENTS_PER_ADDRESS")]
    pub max_tournaments_per_address: Option<usize>,
    /// Streams and long-polls one client address may hold open (default: no limit).
    #[arg(long, env = "TERRITORY_MAX_STREAMS_PER_ADDRESS")]
    pub max_streams_per_address: Option<usize>,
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
        || args.training_workers == 0
        || args.pairing_workers == Some(0)
    {
        return Err(CliError::new(
            "--max-open-matches, --match-ttl-secs, --training-workers and --pairing-workers must be at least 1",
        ));
    }
    let per_address = [
        ("--max-matches-per-address", args.max_matches_per_address),
        (
            "--max-trainings-per-address",
            args.max_trainings_per_address,
        ),
        (
            "--max-tournaments-per-address",
            args.max_tournaments_per_address,
        ),
        ("--max-streams-per-address", args.max_streams_per_address),
    ];
    if let Some((flag, _)) = per_address.iter().find(|(_, v)| *v == Some(0)) {
        return Err(CliError::new(format!(
            "{flag} must be at least 1 (leave it out for no limit)"
        )));
    }
    let config = AppConfig {
        max_open_matches: args.max_open_matches,
        match_ttl: Duration::from_secs(args.match_ttl_secs),
        training_workers: args.training_workers,
        pairing_workers: args
            .pairing_workers
            .unwrap_or(AppConfig::default().pairing_workers),
        admin_token: args.admin_token.filter(|t| !t.is_empty()),
        limits: Limits {
            matches_per_address: args.max_matches_per_address,
            trainings_per_address: args.max_trainings_per_address,
            tournaments_per_address: args.max_tournaments_per_address,
            streams_per_address: args.max_streams_per_address,
            streams_per_token: (args.max_streams_per_token > 0)
                .then_some(args.max_streams_per_token),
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

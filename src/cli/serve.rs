//! `territory serve`: the game server.

use std::net::SocketAddr;
use std::time::Duration;

use clap::Args;

use super::common::CliError;
use crate::app::AppConfig;

/// Arguments of `territory serve`; each flag can also come from its environment variable.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address of the REST API (port 0: any free port; the bound address is logged).
    #[arg(long, env = "TERRITORY_HTTP", default_value = "127.0.0.1:8080")]
    pub http: SocketAddr,
    /// Address of the gRPC API (port 0: any free port).
    #[arg(long, env = "TERRITORY_GRPC", default_value = "127.0.0.1:50051")]
    pub grpc: SocketAddr,
    /// Database URL: sqlite://PATH (created if missing).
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
    /// Log format: text or json.
    #[arg(long, env = "TERRITORY_LOG_FORMAT", default_value = "text")]
    pub log_format: String,
}

pub fn run(args: ServeArgs) -> Result<(), CliError> {
    init_tracing(&args.log_format)?;
    if args.max_open_matches == 0 || args.match_ttl_secs == 0 || args.training_workers == 0 {
        return Err(CliError::new(
            "--max-open-matches, --match-ttl-secs and --training-workers must be at least 1",
        ));
    }
    let admin_token = std::env::var("TERRITORY_ADMIN_TOKEN")
        .ok()
        .filter(|t| !t.is_empty());
    let config = AppConfig {
        max_open_matches: args.max_open_matches,
        match_ttl: Duration::from_secs(args.match_ttl_secs),
        training_workers: args.training_workers,
        admin_token,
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

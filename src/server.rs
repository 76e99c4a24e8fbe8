//! Wiring: the use cases, both front ends and the shutdown signal. `main` reads the
//! configuration and calls [`run`]; tests call [`run`] on listeners bound to port 0.

use std::future::Future;

use tokio::net::TcpListener;
use tokio::sync::watch;

use crate::app::{App, AppConfig};

/// Starts the use-case layer over the database at `db_url`.
pub async fn start_app(db_url: &str, config: AppConfig) -> anyhow::Result<App> {
    let store = crate::store::open(db_url)
        .await
        .map_err(|e| anyhow::anyhow!("cannot open the database: {e}"))?;
    App::start(config, store)
        .await
        .map_err(|e| anyhow::anyhow!("cannot start: {}", e.message))
}

/// How long shutdown waits for in-flight requests and open streams before it drops
/// their connections.
pub const DRAIN_LIMIT: std::time::Duration = std::time::Duration::from_secs(10);

/// Serves REST on `http` and gRPC on `grpc` until `shutdown` resolves; then stops
/// accepting, lets in-flight requests finish (for at most [`DRAIN_LIMIT`]: a client that
/// holds a finished stream open cannot hold the stop), marks open matches interrupted and
/// closes the database.
pub async fn run(
    http: TcpListener,
    grpc: TcpListener,
    app: App,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let (stop_tx, stop_rx) = watch::channel(false);
    tokio::spawn(async move {
        shutdown.await;
        let _ = stop_tx.send(true);
    });
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    if let Err(e) = app
        .advertise_bound(http.local_addr()?, grpc.local_addr()?)
        .await
    {
        tracing::warn!(error = %e.message, "could not advertise this replica's addresses");
    }
    tracing::info!(http = %http.local_addr()?, grpc = %grpc.local_addr()?, replica = %app.replica_id(), "listening");
    let rest = crate::http::serve(
        http,
        app.clone(),
        crate::http::router(app.clone()),
        stopped(stop_rx.clone()),
    );
    let rpc = crate::grpc::serve(grpc, app.clone(), stopped(stop_rx.clone()));
    let both = async {
        tokio::join!(
            async {
                rest.await;
                Ok::<(), anyhow::Error>(())
            },
            async { rpc.await.map_err(anyhow::Error::from) }
        )
    };
    let drained = async {
        stopped(stop_rx.clone()).await;
        tokio::time::sleep(DRAIN_LIMIT).await;
    };
    let (r1, r2) = tokio::select! {
        r = both => r,
        _ = drained => {
            tracing::warn!(limit_s = DRAIN_LIMIT.as_secs(), "connections still open at the drain limit: dropping them");
            (Ok(()), Ok(()))
        }
    };
    app.shutdown().await;
    tracing::info!("stopped");
    r1.and(r2)
}

/// Resolves on SIGINT or SIGTERM.
pub async fn signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutdown signal received");
}

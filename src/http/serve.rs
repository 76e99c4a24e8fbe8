//! Serving the REST router on a listener: HTTP/1.1 (with a header-read timeout) and
//! HTTP/2, every connection counted under the connection limits ([`crate::net`]). A
//! connection over a limit is answered one 503 `too_many_connections` and closed; one in
//! a health slot serves `/healthz` and `/readyz` only.

use std::convert::Infallible;
use std::future::Future;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use axum::Router;
use axum::extract::ConnectInfo;
use axum::response::IntoResponse;
use hyper::body::Incoming as Body;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto::Builder;
use hyper_util::server::graceful::GracefulShutdown;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use super::error::{ApiError, ErrorBody, ErrorDetail};
use crate::app::{App, ErrorCode, HEALTH_ONLY, is_health_check, too_many_connections};
use crate::net::{Accepted, Incoming};

/// Refused connections being answered at once, at most; past it a refused connection is
/// closed unanswered.
const MAX_REFUSING: usize = 64;

/// How long a refused connection's answer may take.
const REFUSAL_TIME: Duration = Duration::from_secs(1);

/// Serves `router` on `listener` until `shutdown` resolves, then stops accepting and lets
/// the open connections finish.
pub async fn serve(
    listener: TcpListener,
    app: App,
    router: Router,
    shutdown: impl Future<Output = ()>,
) {
    let connections = app.connections().clone();
    let mut builder = Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(connections.limits().header_read_timeout);
    builder
        .http2()
        .timer(TokioTimer::new())
        .keep_alive_interval(Duration::from_secs(30))
        .keep_alive_timeout(Duration::from_secs(10))
        .enable_connect_protocol();
    let graceful = GracefulShutdown::new();
    let refusing = std::sync::Arc::new(AtomicUsize::new(0));
    let mut incoming = Incoming::new(listener, connections);
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            a = incoming.accept() => a,
            () = &mut shutdown => break,
        };
        let conn = match accepted {
            Accepted::Admitted(conn) => conn,
            Accepted::Refused(stream, why) => {
                if refusing.fetch_add(1, Ordering::Relaxed) < MAX_REFUSING {
                    let refusing = refusing.clone();
                    tokio::spawn(async move {
                        let _ = tokio::time::timeout(REFUSAL_TIME, refuse(stream, &why)).await;
                        refusing.fetch_sub(1, Ordering::Relaxed);
                    });
                } else {
                    refusing.fetch_sub(1, Ordering::Relaxed);
                }
                continue;
            }
        };
        let peer = conn.peer();
        let health_only = conn.health_only();
        let router = router.clone();
        let service = hyper::service::service_fn(move |mut req: http::Request<Body>| {
            let mut router = router.clone();
            async move {
                if health_only && !is_health_check(req.uri().path()) {
                    return Ok::<_, Infallible>(
                        ApiError::from(too_many_connections(HEALTH_ONLY)).into_response(),
                    );
                }
                req.extensions_mut().insert(ConnectInfo(peer));
                tower::Service::call(&mut router, req).await
            }
        });
        let served = builder
            .serve_connection_with_upgrades(TokioIo::new(conn), service)
            .into_owned();
        let served = graceful.watch(served);
        tokio::spawn(async move {
            if let Err(e) = served.await {
                tracing::trace!(%peer, error = %e, "connection ended");
            }
        });
    }
    drop(incoming);
    graceful.shutdown().await;
}

/// Answers a refused connection 503 `too_many_connections` with `why`, then closes it
/// after reading what it sent (so that the answer is not lost to a reset).
async fn refuse(mut stream: TcpStream, why: &str) {
    let body = serde_json::to_vec(&ErrorBody {
        error: ErrorDetail {
            code: ErrorCode::TooManyConnections,
            message: why.to_string(),
        },
    })
    .unwrap_or_default();
    let head = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\n\
         retry-after: 1\r\nconnection: close\r\ncontent-length: {}\r\n\r\n",
        body.len()
    );
    if stream.write_all(head.as_bytes()).await.is_err() || stream.write_all(&body).await.is_err() {
        return;
    }
    let _ = stream.shutdown().await;
    let mut sink = [0u8; 4096];
    let mut read = 0;
    while read < 65_536 {
        match stream.read(&mut sink).await {
            Ok(0) | Err(_) => break,
            Ok(n) => read += n,
        }
    }
}

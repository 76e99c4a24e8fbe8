//! The gRPC half of the health slots: a call on a connection that holds one of
//! [`crate::app::ConnectionLimits::health_slots`] is answered `UNAVAILABLE`
//! (`too_many_connections`) unless it is a `grpc.health.v1.Health` call.

use std::sync::Arc;
use std::task::{Context, Poll};

use tonic::body::Body;
use tonic::transport::server::TcpConnectInfo;

use super::error::status;
use crate::app::{Connections, HEALTH_ONLY, is_health_check, too_many_connections};

/// The layer, over every service of the gRPC port.
#[derive(Clone)]
pub(crate) struct HealthOnlyLayer {
    connections: Arc<Connections>,
}

impl HealthOnlyLayer {
    pub(crate) fn new(connections: Arc<Connections>) -> HealthOnlyLayer {
        HealthOnlyLayer { connections }
    }
}

impl<S> tower::Layer<S> for HealthOnlyLayer {
    type Service = HealthOnly<S>;

    fn layer(&self, inner: S) -> HealthOnly<S> {
        HealthOnly {
            inner,
            connections: self.connections.clone(),
        }
    }
}

/// A service that serves health checks only on health-only connections.
#[derive(Clone)]
pub(crate) struct HealthOnly<S> {
    inner: S,
    connections: Arc<Connections>,
}

impl<S, B> tower::Service<http::Request<B>> for HealthOnly<S>
where
    S: tower::Service<http::Request<B>, Response = http::Response<Body>>,
    S::Future: Send + 'static,
    S::Error: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = S::Error;
    type Future = std::pin::Pin<
        Box<dyn std::future::Future<Output = Result<http::Response<Body>, S::Error>> + Send>,
    >;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<B>) -> Self::Future {
        let refused = !is_health_check(req.uri().path())
            && req
                .extensions()
                .get::<TcpConnectInfo>()
                .and_then(TcpConnectInfo::remote_addr)
                .is_some_and(|peer| self.connections.is_health_only(peer));
        if refused {
            let answer = status(&too_many_connections(HEALTH_ONLY)).into_http::<Body>();
            return Box::pin(std::future::ready(Ok(answer)));
        }
        Box::pin(self.inner.call(req))
    }
}

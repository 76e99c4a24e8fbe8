//! Counts every gRPC call by its method and final status, in one tower layer around the
//! whole server: a call that fails before its first message is counted from the response
//! headers (a trailers-only answer), any other when its body ends, from the trailers, or
//! as `CANCELLED` when the client went away first. A path the server does not serve is
//! counted as [`UNKNOWN_METHOD`], so a stranger's made-up paths add no label values.

use std::collections::HashSet;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use http_body::{Frame, SizeHint};
use tonic::Code;
use tonic::body::Body;
use tonic::codegen::Bytes;

use super::error::code_name;
use crate::app::App;

/// The method label of a path no service of this server has.
pub(crate) const UNKNOWN_METHOD: &str = "unknown";

/// The layer: every call through it is counted in the app's metrics.
#[derive(Clone)]
pub(crate) struct CountLayer {
    app: App,
    methods: Arc<HashSet<String>>,
}

impl CountLayer {
    /// Counts calls of `methods` (`/package.Service/Method`) by name, others as unknown.
    pub(crate) fn new(app: App, methods: impl IntoIterator<Item = String>) -> CountLayer {
        CountLayer {
            app,
            methods: Arc::new(methods.into_iter().collect()),
        }
    }
}

impl<S> tower::Layer<S> for CountLayer {
    type Service = Count<S>;

    fn layer(&self, inner: S) -> Count<S> {
        Count {
            inner,
            layer: self.clone(),
        }
    }
}

/// A service whose calls are counted.
#[derive(Clone)]
pub(crate) struct Count<S> {
    inner: S,
    layer: CountLayer,
}

impl<S, B> tower::Service<http::Request<B>> for Count<S>
where
    S: tower::Service<http::Request<B>, Response = http::Response<Body>>,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<Self::Response, Self::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<B>) -> Self::Future {
        let path = request.uri().path();
        let method = if self.layer.methods.contains(path) {
            path.to_string()
        } else {
            UNKNOWN_METHOD.to_string()
        };
        let app = self.layer.app.clone();
        let call = self.inner.call(request);
        Box::pin(async move {
            let response = call.await?;
            let (parts, body) = response.into_parts();
            if let Some(code) = parts.headers.get("grpc-status") {
                let code = Code::from_bytes(code.as_bytes());
                app.metrics()
                    .record_request("grpc", &method, code_name(code));
                return Ok(http::Response::from_parts(parts, body));
            }
            let body = Body::new(Counted {
                inner: body,
                call: Some((app, method)),
            });
            Ok(http::Response::from_parts(parts, body))
        })
    }
}

/// A response body that counts its call once it ends.
struct Counted {
    inner: Body,
    /// The call to count, until it is counted.
    call: Option<(App, String)>,
}

impl Counted {
    fn count(&mut self, code: Code) {
        if let Some((app, method)) = self.call.take() {
            app.metrics()
                .record_request("grpc", &method, code_name(code));
        }
    }
}

impl http_body::Body for Counted {
    type Data = Bytes;
    type Error = tonic::Status;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, tonic::Status>>> {
        let this = &mut *self;
        let polled = Pin::new(&mut this.inner).poll_frame(cx);
        match &polled {
            Poll::Ready(Some(Ok(frame))) => {
                if let Some(trailers) = frame.trailers_ref() {
                    let code = trailers
                        .get("grpc-status")
                        .map_or(Code::Unknown, |c| Code::from_bytes(c.as_bytes()));
                    this.count(code);
                }
            }
            Poll::Ready(Some(Err(status))) => this.count(status.code()),
            Poll::Ready(None) => this.count(Code::Unknown),
            Poll::Pending => {}
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        // The body was dropped before its trailers: the client went away.
        self.count(Code::Cancelled);
    }
}

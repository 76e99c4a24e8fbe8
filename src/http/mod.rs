//! The REST front end (axum): routes, wire types, the JSON error body, request counting
//! and the OpenAPI document. A thin adapter over [`crate::app`]: every handler converts
//! its request, calls one use case and sends the view back; no game logic lives here.
//!
//! The router is built from one table ([`routes`]), so the set of served routes can be
//! compared with `/openapi.json` by a test and the two cannot drift apart unnoticed.

mod batches;
pub mod contract;
mod dto;
mod error;
mod extract;
mod games;
mod matches;
mod ops;
mod policies;
mod serve;
mod sse;
mod tournaments;
mod trainings;
mod web;

use std::time::Duration;

use axum::Router;
use axum::extract::{DefaultBodyLimit, MatchedPath, Request, State};
use axum::handler::Handler;
use axum::http::{Method, StatusCode, Uri};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodFilter, on};
use tower_http::trace::{DefaultMakeSpan, DefaultOnResponse, TraceLayer};
use utoipa::openapi::security::{ApiKey, ApiKeyValue, HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};

pub use error::{ApiError, ErrorBody, ErrorDetail, status_of};
pub use extract::ADMIN_HEADER;
pub use ops::PROMETHEUS_CONTENT_TYPE;
pub use serve::serve;

use crate::app::{App, ErrorCode, detached};

/// The largest request body, in bytes; a larger one is refused with 413 `body_too_large`.
pub const BODY_LIMIT: usize = 64 * 1024;

/// The largest body of a policy upload: a policy document holds a row per position (a
/// 6x6 policy is already larger than [`BODY_LIMIT`]), so uploads get a limit of their own.
pub const POLICY_BODY_LIMIT: usize = 16 * 1024 * 1024;

/// How much longer than the longest move deadline a request may take before it is
/// answered with 503 `request_timeout` (a step legitimately waits up to its deadline).
pub const REQUEST_TIMEOUT_MARGIN: Duration = Duration::from_secs(30);

/// The route label of requests that matched no route (never the raw path, whose values
/// are unbounded).
pub const UNMATCHED_ROUTE: &str = "unmatched";

/// An HTTP method the table uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Verb {
    /// `GET` (and `HEAD`).
    Get,
    /// `POST`.
    Post,
    /// `DELETE`.
    Delete,
}

impl Verb {
    /// The method's name, e.g. `GET`.
    pub fn name(self) -> &'static str {
        match self {
            Verb::Get => "GET",
            Verb::Post => "POST",
            Verb::Delete => "DELETE",
        }
    }

    fn filter(self) -> MethodFilter {
        match self {
            Verb::Get => MethodFilter::GET,
            Verb::Post => MethodFilter::POST,
            Verb::Delete => MethodFilter::DELETE,
        }
    }
}

/// One route the router serves: a method and the path template as axum matches it
/// (`{id}` is a segment, `{*name}` the rest of the path).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Route {
    /// The method.
    pub method: Verb,
    /// The path template.
    pub path: &'static str,
}

/// The router under construction and the list of what it serves.
struct Table {
    router: Router<App>,
    routes: Vec<Route>,
}

impl Table {
    fn new() -> Table {
        Table {
            router: Router::new(),
            routes: Vec::new(),
        }
    }

    /// Adds a route whose body may be [`BODY_LIMIT`] bytes.
    fn add<H, T>(self, method: Verb, path: &'static str, handler: H) -> Table
    where
        H: Handler<T, App>,
        T: 'static,
    {
        self.add_with_limit(method, path, handler, BODY_LIMIT)
    }

    /// Adds a route whose body may be `limit` bytes.
    fn add_with_limit<H, T>(
        mut self,
        method: Verb,
        path: &'static str,
        handler: H,
        limit: usize,
    ) -> Table
    where
        H: Handler<T, App>,
        T: 'static,
    {
        let handler = handler.layer(DefaultBodyLimit::max(limit));
        self.router = self.router.route(path, on(method.filter(), handler));
        self.routes.push(Route { method, path });
        self
    }
}

fn table() -> Table {
    use Verb::{Delete, Get, Post};
    Table::new()
        .add(Get, "/healthz", ops::healthz)
        .add(Get, "/readyz", ops::readyz)
        .add(Get, "/metrics", ops::metrics)
        .add(Get, "/openapi.json", ops::openapi)
        .add(Get, "/v1/presets", games::list)
        .add(Get, "/v1/presets/{name}", games::get)
        .add(Get, "/v1/presets/{name}/solution", games::preset_solution)
        .add(Post, "/v1/solutions", games::solve)
        .add(Post, "/v1/matches", matches::create)
        .add(Get, "/v1/matches", matches::list)
        .add(Get, "/v1/matches/{id}", matches::get)
        .add(Delete, "/v1/matches/{id}", matches::close)
        .add(Post, "/v1/matches/{id}/step", matches::step)
        .add(Post, "/v1/matches/{id}/reset", matches::reset)
        .add(Get, "/v1/matches/{id}/replay", matches::replay)
        .add(Get, "/v1/matches/{id}/events", matches::events)
        .add(Post, "/v1/batches", batches::create)
        .add(Get, "/v1/batches/{id}", batches::get)
        .add(Delete, "/v1/batches/{id}", batches::close)
        .add(Post, "/v1/batches/{id}/step", batches::step)
        .add(Post, "/v1/batches/{id}/reset", batches::reset)
        .add(Get, "/v1/policies", policies::list)
        .add_with_limit(Post, "/v1/policies", policies::upload, POLICY_BODY_LIMIT)
        .add(Get, "/v1/policies/{*name}", policies::get)
        .add(Get, "/v1/schemas/policy.json", policies::schema)
        .add(Post, "/v1/trainings", trainings::start)
        .add(Get, "/v1/trainings", trainings::list)
        .add(Get, "/v1/trainings/{id}", trainings::get)
        .add(Post, "/v1/trainings/{id}/cancel", trainings::cancel)
        .add(Get, "/v1/trainings/{id}/events", trainings::events)
        .add(Post, "/v1/tournaments", tournaments::create)
        .add(Get, "/v1/tournaments", tournaments::list)
        .add(Get, "/v1/tournaments/{id}", tournaments::get)
        .add(Post, "/v1/tournaments/{id}/cancel", tournaments::cancel)
        .add(Get, "/v1/tournaments/{id}/events", tournaments::events)
        .add(Get, "/v1/tournaments/{id}/next", tournaments::next)
}

/// Every route [`router`] serves, in the order they are added.
pub fn routes() -> Vec<Route> {
    table().routes
}

/// The REST API over `app`: the routes of [`routes`], JSON errors for unknown routes
/// (404) and wrong methods (405), body limits ([`BODY_LIMIT`], [`POLICY_BODY_LIMIT`] for
/// uploads), a request time limit, request counting by route template and status, and
/// tracing that never records headers (they carry seat and admin tokens).
pub fn router(app: App) -> Router {
    let time_limit = app.config().max_move_deadline + REQUEST_TIMEOUT_MARGIN;
    table()
        .router
        .merge(web::router())
        // Applies to the routes added so far: all of them.
        .method_not_allowed_fallback(method_not_allowed)
        .fallback(not_found)
        .layer(middleware::from_fn_with_state(time_limit, limit_time))
        .layer(middleware::from_fn(error::redirect_elsewhere))
        .layer(middleware::from_fn_with_state(app.clone(), count_requests))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(DefaultMakeSpan::new().include_headers(false))
                .on_response(DefaultOnResponse::new().include_headers(false)),
        )
        .with_state(app)
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::no_route(uri.path())
}

async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    ApiError::method_not_allowed(method.as_str(), uri.path())
}

/// Counts every request by its route template (`/v1/matches/{id}/step`) and status.
async fn count_requests(State(app): State<App>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_owned());
    let response = next.run(req).await;
    app.metrics().record_request(
        "http",
        route.as_deref().unwrap_or(UNMATCHED_ROUTE),
        response.status().as_str(),
    );
    response
}

/// Answers 503 `request_timeout` when the handler takes longer than `limit`. State
/// changes survive it: they run detached (see [`crate::app::detached`]).
async fn limit_time(State(limit): State<Duration>, req: Request, next: Next) -> Response {
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(response) => response,
        Err(_) => ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            ErrorCode::RequestTimeout,
            format!("no reply within {} s", limit.as_secs()),
        )
        .into_response(),
    }
}

/// The OpenAPI document of [`router`].
#[derive(OpenApi)]
#[openapi(
    info(
        title = "territory",
        description = "Game server for the guarding-a-territory grid game (Lu & Schwartz, 2010): \
                       matches between remote agents and server policies, policies, training jobs, \
                       exact solutions. Every 4xx and 5xx has the body {\"error\": {\"code\", \"message\"}}."
    ),
    paths(
        ops::healthz,
        ops::readyz,
        ops::metrics,
        ops::openapi,
        games::list,
        games::get,
        games::preset_solution,
        games::solve,
        matches::create,
        matches::list,
        matches::get,
        matches::close,
        matches::step,
        matches::reset,
        matches::replay,
        matches::events,
        batches::create,
        batches::get,
        batches::close,
        batches::step,
        batches::reset,
        policies::list,
        policies::upload,
        policies::get,
        policies::schema,
        trainings::start,
        trainings::list,
        trainings::get,
        trainings::cancel,
        trainings::events,
        tournaments::create,
        tournaments::list,
        tournaments::get,
        tournaments::cancel,
        tournaments::events,
        tournaments::next,
    ),
    components(schemas(
        ErrorBody,
        crate::game::GameSpec,
        crate::learn::LearnerSpec,
        crate::app::views::LiveMatchView,
        crate::app::views::PairingEvent,
        crate::policy::PolicyFile,
    )),
    modifiers(&SecuritySchemes),
    tags(
        (name = "matches", description = "Play: open a match, step, reset, replay"),
        (name = "batches", description = "Many matches a request, for learners: open, step, reset, close"),
        (name = "policies", description = "Stored policies"),
        (name = "trainings", description = "Training jobs"),
        (name = "tournaments", description = "Round-robin tournaments of policies, learners and remote agents"),
        (name = "games", description = "Presets and exact solutions"),
        (name = "operations", description = "Health, readiness, metrics, this document"),
    )
)]
pub struct ApiDoc;

/// Declares the two credentials: the seat token and the admin token.
struct SecuritySchemes;

impl Modify for SecuritySchemes {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        let components = doc.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "seat_token",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
        components.add_security_scheme(
            "admin_token",
            SecurityScheme::ApiKey(ApiKey::Header(ApiKeyValue::new(ADMIN_HEADER))),
        );
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use super::*;

    /// `{*name}` in axum is `{name}` in OpenAPI.
    fn openapi_path(path: &str) -> String {
        path.replace("{*", "{")
    }

    #[test]
    fn the_document_lists_exactly_the_served_routes() {
        let doc = contract::document();
        let mut documented = BTreeSet::new();
        for (path, item) in doc["paths"].as_object().unwrap() {
            for method in item.as_object().unwrap().keys() {
                if [
                    "get", "post", "put", "delete", "patch", "head", "options", "trace",
                ]
                .contains(&method.as_str())
                {
                    documented.insert((method.to_uppercase(), path.clone()));
                }
            }
        }
        let served: BTreeSet<_> = routes()
            .iter()
            .map(|r| (r.method.name().to_string(), openapi_path(r.path)))
            .collect();
        assert_eq!(routes().len(), served.len(), "a route is added twice");
        assert_eq!(documented, served);
    }

    /// Every `$ref` of the document, with where it is.
    fn refs<'a>(v: &'a serde_json::Value, at: String, out: &mut Vec<(String, &'a str)>) {
        match v {
            serde_json::Value::Object(o) => {
                if let Some(serde_json::Value::String(r)) = o.get("$ref") {
                    out.push((at.clone(), r));
                }
                for (k, v) in o {
                    refs(v, format!("{at}/{k}"), out);
                }
            }
            serde_json::Value::Array(a) => {
                for (k, v) in a.iter().enumerate() {
                    refs(v, format!("{at}/{k}"), out);
                }
            }
            _ => {}
        }
    }

    #[test]
    fn every_route_documents_its_bodies_and_every_reference_resolves() {
        let doc = contract::document();
        let mut found = Vec::new();
        refs(doc, String::new(), &mut found);
        for (at, r) in &found {
            let name = r
                .strip_prefix("#/components/schemas/")
                .unwrap_or_else(|| panic!("{at}: {r} is not a component"));
            assert!(
                doc["components"]["schemas"][name].is_object(),
                "{at}: {r} is not in the document"
            );
        }
        for (path, item) in doc["paths"].as_object().unwrap() {
            for (method, op) in item.as_object().unwrap() {
                if let Some(body) = op.get("requestBody") {
                    let schema = &body["content"]["application/json"]["schema"];
                    assert!(
                        schema.is_object(),
                        "{method} {path}: the request body's schema"
                    );
                }
                for (status, response) in op["responses"].as_object().unwrap() {
                    let content = response["content"].as_object();
                    assert!(
                        content.is_some_and(|c| c.values().all(|m| m["schema"].is_object())),
                        "{method} {path} {status}: every response documents its body"
                    );
                }
            }
        }
    }

    #[test]
    fn operation_ids_are_unique() {
        let doc = contract::document();
        let mut seen = BTreeSet::new();
        for item in doc["paths"].as_object().unwrap().values() {
            for op in item.as_object().unwrap().values() {
                if let Some(id) = op.get("operationId").and_then(|v| v.as_str()) {
                    assert!(seen.insert(id.to_string()), "operationId {id} twice");
                }
            }
        }
        assert_eq!(seen.len(), routes().len());
    }
}

//! The REST front end (axum): routes, wire types, the JSON error body, request counting
//! and the OpenAPI document. A thin adapter over [`crate::app`]: every handler converts
//! its request, calls one use case and sends the view back; no game logic lives here.
//!
//! Each route is declared once: its handler's `#[utoipa::path]` says the method, the
//! path, the bodies and the success answer, and its row in [`table`] the errors it may
//! answer and its body limit. The router, the document's paths and their error answers
//! ([`contract`]) are all built from that.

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
use axum::http::{Method, StatusCode, Uri};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use tower_http::trace::{DefaultMakeSpan, DefaultOnResponse, TraceLayer};
use utoipa::openapi::path::PathItem;
use utoipa::openapi::security::{ApiKey, ApiKeyValue, HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::{UtoipaMethodRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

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

    /// The one method of `item`, an operation as `#[utoipa::path]` declares it.
    fn of(item: &PathItem) -> Verb {
        match (&item.get, &item.post, &item.delete) {
            (Some(_), None, None) => Verb::Get,
            (None, Some(_), None) => Verb::Post,
            (None, None, Some(_)) => Verb::Delete,
            _ => panic!("a route is one GET, POST or DELETE operation"),
        }
    }
}

/// One route the router serves: a method and the path template as axum matches it
/// (`{id}` is a segment, `{*name}` the rest of the path).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Route {
    /// The method.
    pub method: Verb,
    /// The path template.
    pub path: String,
}

impl Route {
    /// The path as the document writes it (`{*name}` in axum is `{name}` in OpenAPI).
    pub fn documented_path(&self) -> String {
        self.path.replace("{*", "{")
    }
}

/// The errors a route may answer, by status (see [`contract`] for those every route adds).
pub type Errors = &'static [(u16, &'static [ErrorCode])];

/// The router under construction, its document's paths, and what it serves.
struct Table {
    router: Router<App>,
    doc: utoipa::openapi::OpenApi,
    routes: Vec<(Route, Errors)>,
}

impl Table {
    fn new() -> Table {
        Table {
            router: Router::new(),
            doc: ApiDoc::openapi(),
            routes: Vec::new(),
        }
    }

    /// Adds a route whose body may be [`BODY_LIMIT`] bytes.
    fn add(self, route: UtoipaMethodRouter<App>, errors: Errors) -> Table {
        self.add_with_limit(route, errors, BODY_LIMIT)
    }

    /// Adds a route (what `routes!` makes of one handler) whose body may be `limit` bytes.
    fn add_with_limit(
        mut self,
        route: UtoipaMethodRouter<App>,
        errors: Errors,
        limit: usize,
    ) -> Table {
        let (schemas, paths, handler) = route.layer(DefaultBodyLimit::max(limit));
        for (path, item) in paths.paths {
            let route = Route {
                method: Verb::of(&item),
                path,
            };
            self.router = self.router.route(&route.path, handler.clone());
            self.doc
                .paths
                .paths
                .entry(route.documented_path())
                .or_default()
                .merge_operations(item);
            self.routes.push((route, errors));
        }
        self.doc
            .components
            .get_or_insert_with(Default::default)
            .schemas
            .extend(schemas);
        self
    }
}

/// Every route, in the order they are served: its handler (whose `#[utoipa::path]` says
/// the rest) and the errors it may answer by status.
fn table() -> Table {
    use crate::app::ErrorCode as C;
    Table::new()
        .add(routes!(ops::healthz), &[])
        .add(routes!(ops::readyz), &[])
        .add(routes!(ops::metrics), &[])
        .add(routes!(ops::openapi), &[])
        .add(routes!(games::list), &[])
        .add(routes!(games::get), &[(404, &[C::UnknownPreset])])
        .add(
            routes!(games::preset_solution),
            &[(404, &[C::UnknownPreset])],
        )
        .add(
            routes!(games::solve),
            &[
                (
                    400,
                    &[
                        C::MalformedJson,
                        C::InvalidRequest,
                        C::InvalidSpec,
                        C::UnknownPreset,
                    ],
                ),
                (413, &[C::BodyTooLarge, C::GameTooLarge]),
                (422, &[C::InvalidSpec]),
                (429, &[C::TooManySolves]),
            ],
        )
        .add(
            routes!(matches::create),
            &[
                (
                    400,
                    &[
                        C::MalformedJson,
                        C::InvalidRequest,
                        C::InvalidSpec,
                        C::UnknownPreset,
                        C::InvalidDeadline,
                    ],
                ),
                (404, &[C::PolicyNotFound]),
                (413, &[C::BodyTooLarge, C::GameTooLarge]),
                (422, &[C::InvalidSpec, C::PolicyMismatch, C::NoRemoteSeat]),
                (429, &[C::TooManyMatches, C::TooManySolves]),
            ],
        )
        .add(routes!(matches::list), &[(400, &[C::InvalidRequest])])
        .add(routes!(matches::get), &[(404, &[C::MatchNotFound])])
        .add(
            routes!(matches::close),
            &[
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::WrongToken]),
                (404, &[C::MatchNotFound]),
                (409, &[C::MatchOver]),
            ],
        )
        .add(
            routes!(matches::step),
            &[
                (
                    400,
                    &[C::MalformedJson, C::InvalidRequest, C::UnknownAction],
                ),
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::WrongToken]),
                (404, &[C::MatchNotFound]),
                (
                    409,
                    &[C::EpisodeOver, C::StaleStep, C::ActionPending, C::MatchOver],
                ),
                (413, &[C::BodyTooLarge]),
                (422, &[C::IllegalAction]),
            ],
        )
        .add(
            routes!(matches::reset),
            &[
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::WrongToken]),
                (404, &[C::MatchNotFound]),
                (409, &[C::MovePending, C::MatchOver]),
            ],
        )
        .add(routes!(matches::replay), &[(404, &[C::MatchNotFound])])
        .add(
            routes!(matches::events),
            &[(404, &[C::MatchNotFound]), (429, &[C::TooManyStreams])],
        )
        .add(
            routes!(batches::create),
            &[
                (
                    400,
                    &[
                        C::MalformedJson,
                        C::InvalidRequest,
                        C::InvalidSpec,
                        C::UnknownPreset,
                        C::InvalidBatchSize,
                        C::InvalidOpponents,
                    ],
                ),
                (404, &[C::PolicyNotFound]),
                (413, &[C::BodyTooLarge, C::GameTooLarge]),
                (
                    422,
                    &[C::InvalidSpec, C::PolicyMismatch, C::InvalidOpponents],
                ),
                (429, &[C::TooManyMatches, C::TooManySolves]),
            ],
        )
        .add(routes!(batches::get), &[(404, &[C::BatchNotFound])])
        .add(
            routes!(batches::close),
            &[
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::WrongToken]),
                (404, &[C::BatchNotFound]),
            ],
        )
        .add(
            routes!(batches::step),
            &[
                (400, &[C::MalformedJson, C::InvalidRequest]),
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::WrongToken]),
                (404, &[C::BatchNotFound]),
                (413, &[C::BodyTooLarge]),
                (422, &[C::BatchSizeMismatch, C::IllegalAction]),
            ],
        )
        .add(
            routes!(batches::reset),
            &[
                (400, &[C::MalformedJson, C::InvalidRequest]),
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::WrongToken]),
                (404, &[C::BatchNotFound]),
            ],
        )
        .add(routes!(policies::list), &[])
        .add_with_limit(
            routes!(policies::upload),
            &[
                (
                    400,
                    &[
                        C::MalformedJson,
                        C::InvalidRequest,
                        C::InvalidPolicy,
                        C::InvalidName,
                    ],
                ),
                (401, &[C::AdminTokenRequired]),
                (403, &[C::BadAdminToken]),
                (409, &[C::PolicyExists]),
                (413, &[C::BodyTooLarge, C::GameTooLarge]),
                (422, &[C::InvalidPolicy]),
            ],
            POLICY_BODY_LIMIT,
        )
        .add(routes!(policies::get), &[(404, &[C::PolicyNotFound])])
        .add(routes!(policies::schema), &[])
        .add(
            routes!(trainings::start),
            &[
                (
                    400,
                    &[
                        C::MalformedJson,
                        C::InvalidRequest,
                        C::InvalidSpec,
                        C::UnknownPreset,
                        C::InvalidLearner,
                        C::InvalidIterations,
                        C::InvalidEvalEvery,
                        C::InvalidEvalEpisodes,
                    ],
                ),
                (401, &[C::AdminTokenRequired]),
                (403, &[C::BadAdminToken]),
                (413, &[C::BodyTooLarge, C::GameTooLarge]),
                (
                    422,
                    &[C::InvalidSpec, C::InvalidLearner, C::InvalidEvalEvery],
                ),
                (
                    429,
                    &[C::TrainingQueueFull, C::TooManyTrainings, C::TooManySolves],
                ),
            ],
        )
        .add(routes!(trainings::list), &[])
        .add(routes!(trainings::get), &[(404, &[C::TrainingNotFound])])
        .add(
            routes!(trainings::cancel),
            &[
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::BadAdminToken, C::WrongToken]),
                (404, &[C::TrainingNotFound]),
            ],
        )
        .add(
            routes!(trainings::events),
            &[(404, &[C::TrainingNotFound]), (429, &[C::TooManyStreams])],
        )
        .add(
            routes!(tournaments::create),
            &[
                (
                    400,
                    &[
                        C::MalformedJson,
                        C::InvalidRequest,
                        C::InvalidSpec,
                        C::UnknownPreset,
                        C::TooFewEntrants,
                        C::TooManyEntrants,
                        C::InvalidEntrant,
                        C::InvalidLearner,
                        C::InvalidIterations,
                        C::InvalidEpisodes,
                        C::InvalidDeadline,
                        C::InvalidGrace,
                    ],
                ),
                (401, &[C::AdminTokenRequired]),
                (403, &[C::BadAdminToken]),
                (404, &[C::PolicyNotFound]),
                (413, &[C::BodyTooLarge, C::GameTooLarge]),
                (
                    422,
                    &[
                        C::InvalidSpec,
                        C::DuplicateEntrant,
                        C::TournamentTooLarge,
                        C::PolicyMismatch,
                        C::InvalidLearner,
                    ],
                ),
                (429, &[C::TooManyTournaments, C::TooManySolves]),
            ],
        )
        .add(routes!(tournaments::list), &[(400, &[C::InvalidRequest])])
        .add(
            routes!(tournaments::get),
            &[(404, &[C::TournamentNotFound])],
        )
        .add(
            routes!(tournaments::cancel),
            &[
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::BadAdminToken, C::WrongToken]),
                (404, &[C::TournamentNotFound]),
                (409, &[C::TournamentOver]),
            ],
        )
        .add(
            routes!(tournaments::events),
            &[(404, &[C::TournamentNotFound]), (429, &[C::TooManyStreams])],
        )
        .add(
            routes!(tournaments::next),
            &[
                (400, &[C::InvalidRequest]),
                (
                    401,
                    &[C::MissingToken, C::InvalidToken, C::BadAuthorization],
                ),
                (403, &[C::WrongToken]),
                (404, &[C::TournamentNotFound]),
                (409, &[C::TournamentOver]),
                (429, &[C::TooManyStreams]),
            ],
        )
}

/// Every route [`router`] serves, in the order they are added.
pub fn routes() -> Vec<Route> {
    table().routes.into_iter().map(|(r, _)| r).collect()
}

/// The document of every route, as their declarations give it, and each route's errors
/// (what [`contract::document`] completes).
fn declared() -> (utoipa::openapi::OpenApi, Vec<(Route, Errors)>) {
    let table = table();
    (table.doc, table.routes)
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

/// What the OpenAPI document of [`router`] says besides its paths (which [`table`]
/// adds): the title, the components no route names, the credentials, the tags.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "territory",
        description = "Game server for the guarding-a-territory grid game (Lu & Schwartz, 2010): \
                       matches between remote agents and server policies, policies, training jobs, \
                       exact solutions. Every 4xx and 5xx has the body {\"error\": {\"code\", \"message\"}}."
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
            .map(|r| (r.method.name().to_string(), r.documented_path()))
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

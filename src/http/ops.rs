//! Operations: liveness, readiness, Prometheus metrics and the OpenAPI document.

use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use super::error::ErrorDetail;
use crate::app::{App, ErrorCode};

/// The content type of the Prometheus text exposition format.
pub const PROMETHEUS_CONTENT_TYPE: &str = crate::app::METRICS_CONTENT_TYPE;

/// `GET /healthz`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// Always `ok`: the process answers.
    #[schema(example = "ok")]
    pub status: &'static str,
}

/// `GET /readyz`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Readiness {
    /// `ready` or `unavailable`.
    pub status: &'static str,
    /// Each check: `ok`, or what is wrong.
    pub checks: ReadinessChecks,
    /// Present when not ready.
    pub error: Option<ErrorDetail>,
}

/// The checks of `/readyz`.
#[derive(Debug, Serialize, ToSchema)]
pub struct ReadinessChecks {
    /// `ok` once the policies are loaded, `not_ready` before that and while stopping.
    pub app: &'static str,
    /// `ok` when the database answers, `unreachable` otherwise.
    pub database: &'static str,
}

/// Liveness: the process answers.
#[utoipa::path(
    get, path = "/healthz", tag = "operations", operation_id = "healthz",
    responses((status = 200, description = "Alive", body = Health))
)]
pub async fn healthz() -> axum::Json<Health> {
    axum::Json(Health { status: "ok" })
}

/// Readiness: the policies are loaded and the database answers.
#[utoipa::path(
    get, path = "/readyz", tag = "operations", operation_id = "readyz",
    responses(
        (status = 200, description = "Ready", body = Readiness),
        (status = 503, description = "Not ready; `checks` says which check fails", body = Readiness),
    )
)]
pub async fn readyz(State(app): State<App>) -> Response {
    let ready = app.is_ready();
    let database = match app.check_database().await {
        Ok(()) => true,
        Err(e) => {
            tracing::warn!(error = %e, "readiness: the database does not answer");
            false
        }
    };
    let checks = ReadinessChecks {
        app: if ready { "ok" } else { "not_ready" },
        database: if database { "ok" } else { "unreachable" },
    };
    if ready && database {
        let body = Readiness {
            status: "ready",
            checks,
            error: None,
        };
        return (StatusCode::OK, axum::Json(body)).into_response();
    }
    let body = Readiness {
        status: "unavailable",
        error: Some(ErrorDetail {
            code: ErrorCode::NotReady,
            message: format!(
                "not ready: app {}, database {}",
                checks.app, checks.database
            ),
        }),
        checks,
    };
    (StatusCode::SERVICE_UNAVAILABLE, axum::Json(body)).into_response()
}

/// Prometheus metrics (the OpenMetrics text format, which Prometheus scrapes).
#[utoipa::path(
    get, path = "/metrics", tag = "operations", operation_id = "metrics",
    responses((status = 200, description = "OpenMetrics text", content_type = "application/openmetrics-text", body = String))
)]
pub async fn metrics(State(app): State<App>) -> impl IntoResponse {
    let text = app.metrics().render(
        app.open_matches(),
        app.active_trainings(),
        app.policy_count(),
    );
    ([(header::CONTENT_TYPE, PROMETHEUS_CONTENT_TYPE)], text)
}

/// This document.
#[utoipa::path(
    get, path = "/openapi.json", tag = "operations", operation_id = "openapi",
    responses((status = 200, description = "The OpenAPI document", content_type = "application/json", body = Object))
)]
pub async fn openapi() -> axum::Json<&'static serde_json::Value> {
    axum::Json(super::contract::document())
}

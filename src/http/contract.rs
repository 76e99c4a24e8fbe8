//! The OpenAPI document as the server keeps it: the document the routes and types declare
//! (`super::table`), plus what a field-by-field derive cannot say, stated here once per
//! rule:
//!
//! - integer formats carry their bounds (`uint64` up to 2^64 - 1, ...), so that a client
//!   or a fuzzer knows the range a field takes;
//! - the requests whose fields exclude each other (`preset` or `game`; a seat is remote
//!   or a policy; an entrant is one kind) say so with `oneOf`/`not`;
//! - event streams describe one Server-Sent Event (`event`, and `data` holding the JSON of
//!   the view) rather than a bare view.
//!
//! What no JSON Schema states (a cell on the grid, a policy made for the game, distinct
//! entrant names) is answered 422 with the error body: see [`crate::app::ErrorKind`].

use std::sync::OnceLock;

use serde_json::{Map, Value, json};

use super::{Errors, Route};

/// The document `/openapi.json` serves (built once).
pub fn document() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| {
        let (declared, routes) = super::declared();
        let mut doc = serde_json::to_value(declared).expect("the document serialises");
        bound_integers(&mut doc);
        exclusive_fields(&mut doc);
        event_streams(&mut doc);
        error_responses(&mut doc, &routes);
        defaults(&mut doc);
        limits(&mut doc);
        doc
    })
}

/// What each absent field means, from the use cases' one table ([`crate::app::defaults`])
/// and the server's default configuration: a `default` on the field's schema, or on the
/// query parameter's.
fn defaults(doc: &mut Value) {
    use crate::app::defaults as d;
    let config = crate::app::AppConfig::default();
    let ms = |t: std::time::Duration| json!(t.as_millis() as u64);
    let schemas = doc["components"]["schemas"]
        .as_object_mut()
        .expect("components");
    for (name, schema) in schemas.iter_mut() {
        if !name.ends_with("Request") {
            continue;
        }
        let Some(fields) = schema["properties"].as_object_mut() else {
            continue;
        };
        for (field, value) in [
            ("preset", json!(d::PRESET)),
            ("move_deadline_ms", ms(config.default_move_deadline)),
        ] {
            if let Some(f) = fields.get_mut(field) {
                f["default"] = value;
            }
        }
    }
    let mut set = |schema: &str, field: &str, value: Value| {
        let f = &mut schemas[schema]["properties"][field];
        assert!(f.is_object(), "{schema} has a field {field}");
        f["default"] = value;
    };
    set(
        "CreateTournamentRequest",
        "episodes",
        json!(d::TOURNAMENT_EPISODES),
    );
    set(
        "CreateTournamentRequest",
        "grace_ms",
        ms(config.tournament_grace),
    );
    set("LearnerEntrant", "iterations", json!(d::ENTRANT_ITERATIONS));
    set(
        "StartTrainingRequest",
        "eval_episodes",
        json!(d::EVAL_EPISODES),
    );
    for (path, name, value) in [
        ("/v1/matches", "limit", json!(d::MATCH_LIST.default)),
        (
            "/v1/tournaments",
            "limit",
            json!(d::TOURNAMENT_LIST.default),
        ),
        ("/v1/tournaments/{id}/next", "wait_ms", ms(d::POLL_WAIT)),
    ] {
        let parameters = doc["paths"][path]["get"]["parameters"]
            .as_array_mut()
            .expect("the operation's parameters");
        let p = parameters
            .iter_mut()
            .find(|p| p["name"] == name)
            .unwrap_or_else(|| panic!("GET {path} has a parameter {name}"));
        p["schema"]["default"] = value;
    }
}

/// The README's section on limits (each with its flag and default), from its
/// "**Limits, per server**" paragraph to the next heading: appended to the document's
/// description, so that the two never differ.
fn limits(doc: &mut Value) {
    const README: &str = include_str!("../../README.md");
    let start = README
        .find("**Limits, per server**")
        .expect("the README has its limits section");
    let rest = &README[start..];
    let section = rest[..rest.find("\n#").unwrap_or(rest.len())].trim_end();
    let description = doc["info"]["description"].as_str().unwrap_or_default();
    doc["info"]["description"] = Value::String(format!("{description}\n\n{section}"));
}

/// The JSON Schema (draft 2020-12) of one component, standing alone: the component with
/// every component it refers to under `$defs`. `/v1/schemas/policy.json` serves the
/// policy document's, the very schema `/openapi.json` describes uploads with.
pub fn standalone(component: &str) -> Value {
    let schemas = &document()["components"]["schemas"];
    let mut defs = Map::new();
    let mut todo = vec![component.to_string()];
    while let Some(name) = todo.pop() {
        if defs.contains_key(&name) {
            continue;
        }
        let schema = schemas[&name].clone();
        assert!(schema.is_object(), "the document has no component {name}");
        let mut found = Vec::new();
        collect_refs(&schema, &mut found);
        todo.extend(found);
        defs.insert(name, schema);
    }
    let mut root = defs.remove(component).expect("the component itself");
    let mut out = Map::new();
    out.insert(
        "$schema".into(),
        json!("https://json-schema.org/draft/2020-12/schema"),
    );
    out.insert("title".into(), json!(component));
    if let Value::Object(o) = &mut root {
        out.append(o);
    }
    out.insert("$defs".into(), Value::Object(defs));
    let mut out = Value::Object(out);
    rewrite_refs(&mut out);
    out
}

fn collect_refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(o) => {
            if let Some(Value::String(r)) = o.get("$ref")
                && let Some(name) = r.strip_prefix("#/components/schemas/")
            {
                out.push(name.to_string());
            }
            o.values().for_each(|v| collect_refs(v, out));
        }
        Value::Array(a) => a.iter().for_each(|v| collect_refs(v, out)),
        _ => {}
    }
}

fn rewrite_refs(v: &mut Value) {
    match v {
        Value::Object(o) => {
            if let Some(Value::String(r)) = o.get_mut("$ref")
                && let Some(name) = r.strip_prefix("#/components/schemas/")
            {
                *r = format!("#/$defs/{name}");
            }
            o.values_mut().for_each(rewrite_refs);
        }
        Value::Array(a) => a.iter_mut().for_each(rewrite_refs),
        _ => {}
    }
}

/// A place where a value breaks a schema.
pub struct Violation {
    /// The JSON pointer of the place, e.g. `/game/width`.
    pub path: String,
    /// The schema keyword broken there, e.g. `minimum`.
    pub keyword: String,
    /// What is wrong.
    pub message: String,
}

/// The first place where `value` breaks the component `schema` of the document, if any.
pub fn violation(schema: &'static str, value: &Value) -> Option<Violation> {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex};
    static VALIDATORS: OnceLock<Mutex<HashMap<&'static str, Arc<jsonschema::Validator>>>> =
        OnceLock::new();
    let validator = {
        let mut cache = VALIDATORS
            .get_or_init(Default::default)
            .lock()
            .expect("lock");
        cache
            .entry(schema)
            .or_insert_with(|| {
                let standalone = standalone(schema);
                Arc::new(
                    jsonschema::validator_for(&standalone)
                        .unwrap_or_else(|e| panic!("the schema of {schema} compiles: {e}")),
                )
            })
            .clone()
    };
    let error = validator.iter_errors(value).next()?;
    Some(explain(&error))
}

/// A violation as a person would state it: for "none of the alternatives fits", the
/// reason of the alternative that came closest (the one whose fault lies deepest in the
/// value, leaving out those refused for their type alone, such as `null`).
fn explain(error: &jsonschema::ValidationError<'_>) -> Violation {
    use jsonschema::error::ValidationErrorKind as Kind;
    if let Kind::OneOfNotValid { context } | Kind::AnyOf { context } = error.kind() {
        let here = error.instance_path().as_str();
        let closest = context
            .iter()
            .filter(|branch| {
                !branch.iter().all(|e| {
                    e.instance_path().as_str() == here && matches!(e.kind(), Kind::Type { .. })
                })
            })
            .filter_map(|branch| {
                branch
                    .iter()
                    .max_by_key(|e| e.instance_path().as_str().len())
            })
            .max_by_key(|e| e.instance_path().as_str().len());
        if let Some(inner) = closest {
            return explain(inner);
        }
    }
    Violation {
        path: error.instance_path().as_str().to_string(),
        keyword: error.kind().keyword().to_string(),
        message: error.to_string(),
    }
}

/// The bounds of an integer `format`.
fn format_bounds(format: &str) -> Option<(Value, Value)> {
    Some(match format {
        "uint8" => (json!(0), json!(u8::MAX)),
        "uint16" => (json!(0), json!(u16::MAX)),
        "uint32" => (json!(0), json!(u32::MAX)),
        "uint64" => (json!(0), json!(u64::MAX)),
        "int8" => (json!(i8::MIN), json!(i8::MAX)),
        "int16" => (json!(i16::MIN), json!(i16::MAX)),
        "int32" => (json!(i32::MIN), json!(i32::MAX)),
        "int64" => (json!(i64::MIN), json!(i64::MAX)),
        _ => return None,
    })
}

/// Every integer schema with a format and no explicit bound gets the format's bound (and
/// the format its usual name: utoipa writes `uint64` as `u-int64`).
fn bound_integers(v: &mut Value) {
    match v {
        Value::Object(o) => {
            if let Some(Value::String(f)) = o.get_mut("format")
                && f.starts_with("u-int")
            {
                *f = f.replacen("u-int", "uint", 1);
            }
            let is_integer = match o.get("type") {
                Some(Value::String(t)) => t == "integer",
                Some(Value::Array(ts)) => ts.iter().any(|t| t == "integer"),
                _ => false,
            };
            if is_integer
                && let Some((min, max)) = o
                    .get("format")
                    .and_then(Value::as_str)
                    .and_then(format_bounds)
            {
                o.entry("minimum").or_insert(min);
                o.entry("maximum").or_insert(max);
            }
            o.values_mut().for_each(bound_integers);
        }
        Value::Array(a) => a.iter_mut().for_each(bound_integers),
        _ => {}
    }
}

/// `field` present and not null.
fn given(field: &str) -> Value {
    json!({"required": [field], "properties": {field: {"not": {"type": "null"}}}})
}

/// `field` absent or null.
fn not_given(field: &str) -> Value {
    json!({"properties": {field: {"type": "null"}}})
}

/// Adds `rule` to a component schema (beside what it derives).
fn add_rule(doc: &mut Value, component: &str, rule: Value) {
    let schema = &mut doc["components"]["schemas"][component];
    assert!(
        schema.is_object(),
        "the document has no component {component}"
    );
    let all = schema
        .as_object_mut()
        .expect("an object")
        .entry("allOf")
        .or_insert_with(|| json!([]));
    all.as_array_mut().expect("allOf is an array").push(rule);
}

/// A branch where `fields` are given and `others` are not.
fn branch(fields: &[&str], others: &[&str]) -> Value {
    let mut all: Vec<Value> = fields.iter().map(|f| given(f)).collect();
    all.extend(others.iter().map(|f| not_given(f)));
    json!({"allOf": all})
}

fn exclusive_fields(doc: &mut Value) {
    // A request names its game at most once (neither: the default preset).
    for request in [
        "CreateMatchRequest",
        "CreateBatchRequest",
        "SolutionRequest",
        "StartTrainingRequest",
        "CreateTournamentRequest",
    ] {
        add_rule(
            doc,
            request,
            json!({"not": {"allOf": [given("preset"), given("game")]}}),
        );
    }
    // A batch names one opponent for all its matches, or one per match.
    add_rule(
        doc,
        "CreateBatchRequest",
        json!({"oneOf": [branch(&["opponent"], &["opponents"]), branch(&["opponents"], &["opponent"])]}),
    );
    // A seat is `{"remote": true}` or `{"policy": ...}` (with `remote` false or null).
    add_rule(
        doc,
        "SeatChoice",
        json!({"oneOf": [
            {"allOf": [{"required": ["remote"], "properties": {"remote": {"const": true}}}, not_given("policy")]},
            {"allOf": [given("policy"), {"properties": {"remote": {"enum": [false, null]}}}]},
        ]}),
    );
    // An entrant is exactly one kind.
    let kinds = ["policy", "defender", "invader", "learner"];
    let others = |mine: &[&str]| -> Vec<&str> {
        kinds
            .iter()
            .copied()
            .filter(|k| !mine.contains(k))
            .collect()
    };
    let not_remote = json!({"properties": {"remote": {"enum": [false, null]}}});
    let with = |fields: &[&str]| {
        let mut b = branch(fields, &others(fields));
        b["allOf"]
            .as_array_mut()
            .expect("allOf")
            .push(not_remote.clone());
        b
    };
    add_rule(
        doc,
        "EntrantRequest",
        json!({"oneOf": [
            with(&["policy"]),
            with(&["defender", "invader"]),
            with(&["learner"]),
            {"allOf": [
                {"required": ["remote"], "properties": {"remote": {"const": true}}},
                branch(&[], &kinds),
            ]},
        ]}),
    );
}

use crate::app::ErrorCode as C;

/// Codes any body can be refused with (its JSON, its size, its shape).
const BODY: &[C] = &[C::MalformedJson, C::InvalidRequest];

/// What a status means, as the document says it.
fn meaning(status: u16) -> &'static str {
    match status {
        400 => "The request does not fit its schema",
        401 => "No credential, or one this server never issued",
        403 => "A credential issued for something else",
        404 => "Not found",
        409 => "The request does not fit the state of what it names",
        413 => "Larger than this server takes",
        422 => "Well-formed, but against a rule between fields that no schema states",
        307 => "Another replica holds it: the same request to `Location`, with its credentials",
        429 => "A limit is reached: retry after `Retry-After` seconds",
        503 => {
            "The server is starting, stopping, at its connection limits (`Retry-After`), or did \
             not answer in time"
        }
        _ => "An error",
    }
}

/// Every route's error responses, from its declaration's errors (`routes`) and the rules
/// below: the error body, its codes, and for 429 the `Retry-After` header. 503
/// `not_ready`, `shutting_down` and `request_timeout` can come from any route but
/// `/healthz`, `/metrics`, `/readyz` and this document; every path parameter may be
/// malformed (400).
fn error_responses(doc: &mut Value, routes: &[(Route, Errors)]) {
    let never_busy = ["/healthz", "/metrics", "/openapi.json"];
    for (path, item) in doc["paths"].as_object_mut().expect("paths").iter_mut() {
        for (method, op) in item.as_object_mut().expect("a path item").iter_mut() {
            let listed = routes
                .iter()
                .find(|(r, _)| {
                    r.method.name().eq_ignore_ascii_case(method) && r.documented_path() == *path
                })
                .map(|(_, e)| e.to_vec());
            let mut errors: Vec<(u16, Vec<C>)> = listed
                .unwrap_or_default()
                .into_iter()
                .map(|(s, c)| (s, c.to_vec()))
                .collect();
            let mut add =
                |status: u16, codes: &[C]| match errors.iter_mut().find(|(s, _)| *s == status) {
                    Some((_, have)) => {
                        for c in codes {
                            if !have.contains(c) {
                                have.push(*c);
                            }
                        }
                    }
                    None => errors.push((status, codes.to_vec())),
                };
            if op.get("requestBody").is_some() {
                add(400, BODY);
                add(413, &[C::BodyTooLarge]);
            }
            if path.contains('{') {
                add(400, &[C::InvalidRequest]);
            }
            if !never_busy.contains(&path.as_str()) && path != "/readyz" {
                add(503, &[C::NotReady, C::ShuttingDown, C::RequestTimeout]);
            }
            // Any connection may find the server at its connection limits.
            add(503, &[C::TooManyConnections]);
            // What lives in one replica's memory: another replica sends its requests there.
            let held = [
                "/v1/matches/{id}",
                "/v1/batches/{id}",
                "/v1/tournaments/{id}/",
            ]
            .iter()
            .any(|p| path.starts_with(p));
            let anywhere = (method == "get" && path.ends_with("/replay"))
                || path == "/v1/tournaments/{id}/events";
            if held && !anywhere {
                add(307, &[C::Elsewhere]);
            }
            if path.starts_with("/v1/tournaments/{id}/") && !anywhere {
                add(503, &[C::TournamentResuming]);
            }
            let responses = op["responses"].as_object_mut().expect("responses");
            for (status, codes) in errors {
                let names: Vec<&str> = codes.iter().map(|c| c.name()).collect();
                let mut response = json!({
                    "description": format!("{}: {}", meaning(status), names.join(", ")),
                    "content": {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}},
                });
                if status == 429 {
                    response["headers"] = json!({"Retry-After": {
                        "description": "Seconds to wait before retrying",
                        "schema": {"type": "integer", "minimum": 1},
                    }});
                }
                if status == 307 {
                    response["headers"] = json!({
                        "Location": {
                            "description": "The same path and query on the replica that holds it",
                            "schema": {"type": "string", "format": "uri"},
                        },
                        "x-territory-owner": {
                            "description": "That replica's id",
                            "schema": {"type": "string"},
                        },
                    });
                }
                responses.insert(status.to_string(), response);
            }
        }
    }
}

/// One Server-Sent Event: its name and, as `data`, the JSON of `schema`.
fn sse_event(name: &str, schema: &str) -> Value {
    json!({
        "type": "object",
        "required": ["data"],
        "properties": {
            "event": {"const": name},
            "data": {
                "type": "string",
                "contentMediaType": "application/json",
                "contentSchema": {"$ref": format!("#/components/schemas/{schema}")},
            },
            "id": {"type": "string"},
            "retry": {"type": "integer", "minimum": 0},
        },
    })
}

fn event_streams(doc: &mut Value) {
    let streams: [(&str, Value); 3] = [
        (
            "/v1/matches/{id}/events",
            sse_event("match", "LiveMatchView"),
        ),
        (
            "/v1/trainings/{id}/events",
            sse_event("progress", "TrainingView"),
        ),
        (
            "/v1/tournaments/{id}/events",
            json!({"oneOf": [
                sse_event("tournament", "TournamentView"),
                sse_event("match_started", "PairingEvent"),
                sse_event("match_finished", "PairingEvent"),
            ]}),
        ),
    ];
    for (path, event) in streams {
        let content = &mut doc["paths"][path]["get"]["responses"]["200"]["content"];
        let media = content
            .as_object_mut()
            .unwrap_or_else(|| panic!("{path} documents its event stream"));
        let mut entry = Map::new();
        entry.insert("schema".into(), event);
        media.clear();
        media.insert("text/event-stream".into(), Value::Object(entry));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_description_lists_every_limit_with_its_flag() {
        let description = document()["info"]["description"].as_str().unwrap();
        for flag in [
            "--max-open-matches",
            "--max-matches-per-address",
            "--max-streams-per-token",
            "--max-connections",
            "--max-connections-per-address",
            "--health-slots",
            "--header-read-timeout-secs",
        ] {
            assert!(description.contains(&format!("`{flag}`")), "{flag}");
        }
        assert!(
            description.contains("| 8,192; 0: no limit |"),
            "{description}"
        );
    }

    #[test]
    fn integer_formats_carry_their_bounds() {
        let mut v = json!({"a": {"type": "integer", "format": "uint64", "minimum": 1},
                           "b": {"type": ["integer", "null"], "format": "uint32"}});
        bound_integers(&mut v);
        assert_eq!(v["a"]["minimum"], 1);
        assert_eq!(v["a"]["maximum"], json!(u64::MAX));
        assert_eq!(v["b"]["maximum"], json!(u32::MAX));
    }

    #[test]
    fn the_policy_schema_stands_alone() {
        let schema = standalone("PolicyDocument");
        let mut refs = Vec::new();
        collect_refs(&schema, &mut refs);
        assert!(
            refs.is_empty(),
            "no reference into the OpenAPI document is left"
        );
        let text = schema.to_string();
        for def in ["GameSpec", "Cell", "Action", "Role", "PolicyState"] {
            assert!(schema["$defs"][def].is_object(), "{def} in {text}");
        }
        assert!(text.contains("#/$defs/GameSpec"));
        assert_eq!(
            schema["required"].as_array().map(Vec::len),
            Some(6),
            "{text}"
        );
    }

    #[test]
    fn routes_of_what_one_replica_holds_document_the_redirect_to_it() {
        let doc = document();
        for (method, path, redirected) in [
            ("post", "/v1/matches/{id}/step", true),
            ("delete", "/v1/batches/{id}", true),
            ("get", "/v1/tournaments/{id}/next", true),
            ("get", "/v1/matches/{id}", true),
            ("get", "/v1/matches/{id}/replay", false),
            ("get", "/v1/tournaments/{id}/events", false),
            ("post", "/v1/matches", false),
        ] {
            let r = &doc["paths"][path][method]["responses"]["307"];
            assert_eq!(r.is_object(), redirected, "{method} {path}: {r}");
            if redirected {
                assert!(r["headers"]["Location"].is_object(), "{r}");
                assert!(r["description"].as_str().unwrap().contains("elsewhere"));
            }
        }
    }

    #[test]
    fn every_code_is_in_the_errors_of_some_route() {
        let (_, routes) = super::super::declared();
        let listed: std::collections::BTreeSet<&str> = routes
            .iter()
            .flat_map(|(_, e)| e.iter().flat_map(|(_, c)| c.iter().map(|c| c.name())))
            .collect();
        // Codes that are not HTTP answers of a route: the gRPC streams' own, internal ones
        // and those added to every route.
        let elsewhere = [
            "already_exists",
            "already_joined",
            "cancelled",
            "empty_request",
            "internal",
            "interrupted",
            "join_first",
            "match_closed",
            "method_not_allowed",
            "not_found",
            "not_ready",
            "shutting_down",
            "request_timeout",
            // Added by rule to every route (a connection over the connection limits).
            "too_many_connections",
            // Added by rule to the routes of what one replica holds (see error_responses).
            "elsewhere",
            "tournament_resuming",
            // dm_env_rpc's (gRPC only).
            "invalid_setting",
            "invalid_tensor",
            "not_joined",
            "not_world_member",
            "seat_taken",
            "world_in_use",
            "world_not_found",
        ];
        for code in crate::app::ErrorCode::ALL {
            assert!(
                listed.contains(code.name()) || elsewhere.contains(&code.name()),
                "{} is answered by no route of the table",
                code.name()
            );
        }
    }

    /// The document's defaults are what the use cases do with an absent field.
    #[test]
    fn the_document_states_what_an_absent_field_means() {
        use crate::app::{GameInput, defaults as d};
        let doc = document();
        let schemas = &doc["components"]["schemas"];
        let default = |schema: &str, field: &str| &schemas[schema]["properties"][field]["default"];
        let GameInput::Preset(preset) = GameInput::default() else {
            panic!("the default game is a preset")
        };
        for schema in [
            "CreateMatchRequest",
            "CreateBatchRequest",
            "SolutionRequest",
            "StartTrainingRequest",
            "CreateTournamentRequest",
        ] {
            assert_eq!(default(schema, "preset"), &json!(preset), "{schema}");
        }
        let config = crate::app::AppConfig::default();
        assert_eq!(
            default("CreateMatchRequest", "move_deadline_ms"),
            &json!(config.default_move_deadline.as_millis() as u64)
        );
        assert_eq!(
            default("CreateTournamentRequest", "episodes"),
            &json!(d::TOURNAMENT_EPISODES)
        );
        assert_eq!(
            default("StartTrainingRequest", "eval_episodes"),
            &json!(d::EVAL_EPISODES)
        );
        let parameter = |path: &str, name: &str| {
            doc["paths"][path]["get"]["parameters"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["name"] == name)
                .unwrap()["schema"]["default"]
                .clone()
        };
        assert_eq!(
            parameter("/v1/matches", "limit"),
            json!(d::MATCH_LIST.take(None).unwrap())
        );
        assert_eq!(
            parameter("/v1/tournaments", "limit"),
            json!(d::TOURNAMENT_LIST.take(None).unwrap())
        );
        assert_eq!(
            parameter("/v1/tournaments/{id}/next", "wait_ms"),
            json!(d::poll_wait(None).unwrap().as_millis() as u64)
        );
        // A response is no request: its fields state no default.
        assert!(
            schemas["MatchView"]["properties"]
                .as_object()
                .unwrap()
                .values()
                .all(|f| f.get("default").is_none())
        );
    }

    #[test]
    fn the_document_states_its_rules() {
        let doc = document();
        for c in ["CreateMatchRequest", "SeatChoice", "EntrantRequest"] {
            assert!(
                doc["components"]["schemas"][c]["allOf"].is_array(),
                "{c} states its rule"
            );
        }
        let seed = &doc["components"]["schemas"]["CreateMatchRequest"]["properties"]["seed"];
        assert_eq!(seed["format"], "uint64", "{seed}");
        assert_eq!(seed["maximum"], json!(u64::MAX), "{seed}");
    }
}

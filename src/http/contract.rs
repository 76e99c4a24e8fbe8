//! The OpenAPI document as the server keeps it: the document the types derive
//! ([`super::ApiDoc`]), plus what a field-by-field derive cannot say, stated here once per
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
use utoipa::OpenApi;

use super::ApiDoc;

/// The document `/openapi.json` serves (built once).
pub fn document() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| {
        let mut doc = serde_json::to_value(ApiDoc::openapi()).expect("the document serialises");
        bound_integers(&mut doc);
        exclusive_fields(&mut doc);
        event_streams(&mut doc);
        doc
    })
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

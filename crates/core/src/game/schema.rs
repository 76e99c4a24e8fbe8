//! The JSON Schema (as OpenAPI 3.1 components) of the game's types whose serde is written
//! by hand: a cell is `[x, y]`, a start a cell or `"random"`, a game spec an object whose
//! optional fields may also be `null`. They sit beside the types they describe, so that a
//! change of the JSON form and of its description are one change. The enums (`Action`,
//! `Role`, `Capture`, `OutcomeKind`) derive theirs.
//!
//! What JSON Schema cannot say is checked by [`GameSpec`]'s validation alone: that the
//! cells are on the grid, and that a start exists from which the game is not over.

use std::borrow::Cow;

use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{
    AdditionalProperties, ArrayBuilder, KnownFormat, ObjectBuilder, OneOfBuilder, Schema,
    SchemaFormat, Type,
};
use utoipa::{PartialSchema, ToSchema};

use super::spec::{MAX_SIDE, MAX_STEPS};
use super::{Action, Capture, Cell, GameSpec, Start};

/// A built `oneOf` as a schema reference-or-inline.
trait IntoSchema {
    fn into_schema(self) -> RefOr<Schema>;
}

impl IntoSchema for utoipa::openapi::OneOf {
    fn into_schema(self) -> RefOr<Schema> {
        RefOr::T(Schema::OneOf(self))
    }
}

fn reference(name: &str) -> RefOr<Schema> {
    RefOr::Ref(utoipa::openapi::Ref::from_schema_name(name))
}

/// `T` or `null`.
fn nullable(inner: impl Into<RefOr<Schema>>) -> Schema {
    Schema::OneOf(
        OneOfBuilder::new()
            .item(inner)
            .item(ObjectBuilder::new().schema_type(Type::Null))
            .build(),
    )
}

fn integer(min: u32, max: u32) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .format(Some(SchemaFormat::KnownFormat(KnownFormat::UInt32)))
        .minimum(Some(min))
        .maximum(Some(max))
}

impl PartialSchema for Cell {
    fn schema() -> RefOr<Schema> {
        ArrayBuilder::new()
            .items(integer(0, MAX_SIDE - 1))
            .min_items(Some(2))
            .max_items(Some(2))
            .description(Some(
                "A grid cell `[x, y]`: `x` is the column (0 = left), `y` the row (0 = top).",
            ))
            .examples([serde_json::json!([0, 5])])
            .build()
            .into()
    }
}

impl ToSchema for Cell {
    fn name() -> Cow<'static, str> {
        "Cell".into()
    }
}

impl PartialSchema for Start {
    fn schema() -> RefOr<Schema> {
        OneOfBuilder::new()
            .item(reference("Cell"))
            .item(
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .enum_values(Some(["random"]))
                    .description(Some(
                        "Drawn uniformly among the positions from which the game is not over.",
                    )),
            )
            .description(Some("A start: a fixed cell, or `\"random\"`."))
            .build()
            .into_schema()
    }
}

impl ToSchema for Start {
    fn name() -> Cow<'static, str> {
        "Start".into()
    }

    fn schemas(schemas: &mut Vec<(String, RefOr<Schema>)>) {
        schemas.push(("Cell".into(), Cell::schema()));
    }
}

impl PartialSchema for GameSpec {
    fn schema() -> RefOr<Schema> {
        let actions = |who: &str| {
            nullable(
                ArrayBuilder::new()
                    .items(reference("Action"))
                    .min_items(Some(1))
                    .unique_items(true)
                    .description(Some(format!(
                        "The {who}'s actions (default the four moves; `null` is the default)."
                    ))),
            )
        };
        ObjectBuilder::new()
            .schema_type(Type::Object)
            .description(Some(
                "A game (GAME.md). Unknown fields are refused; `null` in an optional field is \
                 its default. The cells must be on the grid and a start must exist from which \
                 the game is not over: a spec that breaks only those is answered 422 \
                 `invalid_spec`, naming the field.",
            ))
            .property(
                "width",
                integer(1, MAX_SIDE).description(Some("Grid width.")),
            )
            .required("width")
            .property(
                "height",
                integer(1, MAX_SIDE).description(Some("Grid height.")),
            )
            .required("height")
            .property("territory", reference("Cell"))
            .required("territory")
            .property("invader_start", reference("Start"))
            .required("invader_start")
            .property("defender_start", reference("Start"))
            .required("defender_start")
            .property("capture", nullable(reference("Capture")))
            .property("invader_actions", actions("invader"))
            .property("defender_actions", actions("defender"))
            .property(
                "invasion_reward",
                nullable(
                    ObjectBuilder::new()
                        .schema_type(Type::Number)
                        .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
                        .minimum(Some(0.0))
                        .description(Some("Reward of an invasion (default 10).")),
                ),
            )
            .property(
                "discount",
                nullable(
                    ObjectBuilder::new()
                        .schema_type(Type::Number)
                        .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
                        .exclusive_minimum(Some(0.0))
                        .exclusive_maximum(Some(1.0))
                        .description(Some("Discount (default 0.9).")),
                ),
            )
            .property(
                "max_steps",
                nullable(
                    integer(1, MAX_STEPS)
                        .description(Some("Step cap of an episode (default 200).")),
                ),
            )
            .additional_properties(Some(AdditionalProperties::FreeForm(false)))
            .examples([serde_json::json!({
                "width": 6, "height": 6, "territory": [4, 4],
                "invader_start": [0, 0], "defender_start": [0, 5]
            })])
            .build()
            .into()
    }
}

impl ToSchema for GameSpec {
    fn name() -> Cow<'static, str> {
        "GameSpec".into()
    }

    fn schemas(schemas: &mut Vec<(String, RefOr<Schema>)>) {
        schemas.push(("Cell".into(), Cell::schema()));
        schemas.push(("Start".into(), Start::schema()));
        schemas.push(("Action".into(), Action::schema()));
        schemas.push(("Capture".into(), Capture::schema()));
    }
}

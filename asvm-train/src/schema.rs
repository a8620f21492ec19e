//! JSON Schemas (draft 2020-12) of the JSON that the `asvm` command line writes, generated from
//! the serde types that write it. The committed copies are `docs/schemas/NAME.schema.json`;
//! `tests/json_schemas.rs` checks that they equal [`text`], regenerates them with
//! `UPDATE_SCHEMAS=1`, and validates the real outputs of the commands against them.
//!
//! The schemas describe the JSON as written (schemars' serialize contract): a field is required
//! unless serde may skip it. Every object is closed (`"additionalProperties": false`): a key the
//! type does not declare fails validation. A field that can be NaN or infinite, which serde_json
//! writes as `null`, is declared as a number or null. The descriptions are the types' doc
//! comments, with rustdoc's link brackets removed.

use schemars::generate::SchemaSettings;
use schemars::{JsonSchema, Schema};

use crate::analysis::report::Analysis;
use crate::model_io::{FitReport, InspectModel};
use crate::robot::RunSummary;

/// The schemas, by name: what writes the JSON, and the type it is.
pub const SCHEMAS: [(&str, &str); 4] = [
    ("inspect", "`asvm inspect MODEL --json` (standard output): model_io::InspectModel"),
    ("fit-report", "`asvm fit` and `asvm demo`: MODEL.report.json, model_io::FitReport"),
    ("report", "`asvm report` and `asvm demo`: DIR/report.json, analysis::report::Analysis"),
    ("robot-summary", "`asvm robot` and `asvm demo`: DIR/summary.json and the line printed, robot::RunSummary"),
];

/// The schema file of `name`: `NAME.schema.json`.
pub fn file_name(name: &str) -> String {
    format!("{name}.schema.json")
}

/// The schema of `name` (one of [`SCHEMAS`]), or None.
pub fn schema(name: &str) -> Option<Schema> {
    Some(match name {
        "inspect" => root::<InspectModel>(),
        "fit-report" => root::<FitReport>(),
        "report" => root::<Analysis>(),
        "robot-summary" => root::<RunSummary>(),
        _ => return None,
    })
}

/// The schema of `name` as its file holds it: pretty JSON and a final newline.
pub fn text(name: &str) -> Option<String> {
    schema(name).map(|s| serde_json::to_string_pretty(&s).expect("a schema serialises") + "\n")
}

fn root<T: JsonSchema>() -> Schema {
    let mut s = SchemaSettings::draft2020_12().for_serialize().into_generator().into_root_schema_for::<T>();
    tidy(&mut s);
    s
}

/// Sets `"additionalProperties": false` on every object schema with declared properties, and
/// turns rustdoc links in descriptions (`` [`Foo`] ``) into code spans (`` `Foo` ``).
fn tidy(schema: &mut Schema) {
    if let Some(obj) = schema.as_object_mut() {
        if obj.contains_key("properties") && !obj.contains_key("additionalProperties") {
            obj.insert("additionalProperties".into(), false.into());
        }
        if let Some(serde_json::Value::String(d)) = obj.get_mut("description") {
            *d = d.replace("[`", "`").replace("`]", "`");
        }
    }
    schemars::transform::transform_subschemas(&mut tidy, schema);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_has_a_closed_schema_and_others_none() {
        for (name, _) in SCHEMAS {
            let s = schema(name).unwrap_or_else(|| panic!("{name}"));
            let v = s.as_value();
            assert_eq!(v["$schema"], "https://json-schema.org/draft/2020-12/schema", "{name}");
            assert_eq!(v["type"], "object", "{name}");
            assert_eq!(v["additionalProperties"], false, "{name}");
            for (def, d) in v["$defs"].as_object().into_iter().flatten() {
                if d.get("properties").is_some() {
                    assert_eq!(d["additionalProperties"], false, "{name}: {def}");
                }
            }
        }
        assert!(schema("nope").is_none());
    }
}

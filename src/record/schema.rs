//! JSON schemas of the log's channels, derived from the record types: each type's `emit`
//! names every field it can write with its JSON type, and the schema lists exactly those
//! (optional fields included), whatever the first message of a session holds.

use serde_json::{json, Map, Value};

use super::{field, ArmNumbers, ArmRecord, FieldSink, FrameStatusRecord, Status};
use crate::kinematics::Side;

/// JSON type of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Any number.
    Number,
    /// A non-negative integer.
    Integer,
    /// `true`/`false`.
    Boolean,
    /// A string.
    String,
    /// An array of numbers.
    NumberArray,
}

impl Kind {
    fn schema(self) -> Value {
        match self {
            Kind::Number => json!({"type": "number"}),
            Kind::Integer => json!({"type": "integer", "minimum": 0}),
            Kind::Boolean => json!({"type": "boolean"}),
            Kind::String => json!({"type": "string"}),
            Kind::NumberArray => json!({"type": "array", "items": {"type": "number"}}),
        }
    }
}

/// Collects the properties of a record type (every field, present or not).
#[derive(Debug, Default)]
pub struct SchemaFields {
    properties: Map<String, Value>,
}

impl FieldSink for SchemaFields {
    fn put(&mut self, name: &str, kind: Kind, _value: Option<Value>) {
        self.properties.insert(name.to_string(), kind.schema());
    }
}

impl SchemaFields {
    fn into_schema(mut self, title: &str, required: &[&str]) -> Value {
        // The status field only ever holds a status name.
        let names: Vec<&str> = Status::ALL.iter().map(|s| s.name()).collect();
        if let Some(s) = self.properties.get_mut(field::STATUS) {
            s["enum"] = json!(names);
        }
        json!({
            "title": title,
            "type": "object",
            "properties": self.properties,
            "required": required,
        })
    }
}

/// Schema name of `/frame/status`.
pub const FRAME_STATUS: &str = "manipulens.FrameStatus";
/// Schema name of `/arm/<side>/assessment`.
pub const ARM_ASSESSMENT: &str = "manipulens.ArmAssessment";

/// The schema of `/frame/status`.
pub fn frame_status() -> Value {
    let mut s = SchemaFields::default();
    let lost = super::LostNumbers {
        color_frame_number: 0,
        depth_frame_number: 0,
    };
    FrameStatusRecord {
        frame: 0,
        status: Status::Lost,
        reason: String::new(),
    }
    .emit_with(Some(lost), &mut s);
    s.into_schema(FRAME_STATUS, &[field::FRAME, field::STATUS, field::REASON])
}

/// The schema of `/arm/<side>/assessment` for a session assessing the directions `labels`:
/// the status fields always, the numbers when assessed.
pub fn arm_assessment(labels: &[String], mobility: bool, wrist: bool) -> Value {
    let mut s = SchemaFields::default();
    ArmRecord {
        frame: 0,
        side: Side::Right,
        status: Status::Assessed,
        reason: String::new(),
        numbers: Some(ArmNumbers::template(labels, mobility, wrist)),
    }
    .emit(&mut s);
    s.into_schema(
        ARM_ASSESSMENT,
        &[field::FRAME, field::SIDE, field::STATUS, field::REASON],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::DepthSource;
    use crate::kinematics::ArmModelKind;
    use crate::record::{DirectionRecord, JointRecord};

    /// A record with every optional field present.
    fn full(labels: &[&str], mobility: bool) -> ArmRecord {
        let joint = JointRecord {
            camera_m: Some([0.1, -0.2, 2.0]),
            depth: DepthSource::Constrained,
        };
        ArmRecord {
            frame: 3,
            side: Side::Left,
            status: Status::Assessed,
            reason: String::new(),
            numbers: Some(ArmNumbers {
                q_rad: [0.1, 0.2, 0.0, 1.4],
                q1_undefined: false,
                q3_undefined: true,
                model: ArmModelKind::Full,
                upper_arm_m: 0.3,
                forearm_m: 0.26,
                joints: [joint; 3],
                radii: [0.5, 0.3, 0.1],
                rank: 3,
                yoshikawa: 0.015,
                inverse_condition_number: 0.2,
                condition_number: Some(5.0),
                core_a: [1.0; 9],
                axes_a: [0.0; 9],
                jacobian_b: vec![0.5; 12],
                directions: labels
                    .iter()
                    .map(|l| DirectionRecord {
                        label: l.to_string(),
                        r: 0.2,
                        l: 0.3,
                        delta_r_rad: Some(0.5),
                        delta_l_rad: Some(0.33),
                        sigma_r: Some(0.01),
                        sigma_l: Some(0.002),
                    })
                    .collect(),
                q_covariance: None,
                fit_residual: Some(0.4),
                mobility: mobility.then(|| crate::assess::MobilityAssessment {
                    radii: [0.9, 0.7, 0.6],
                    determinant_root: 0.4,
                    directions: labels
                        .iter()
                        .map(|l| crate::assess::MobilityDirection {
                            label: l.to_string(),
                            r: 0.7,
                            l: 0.75,
                            delta_r: Some(0.14),
                            delta_l: Some(0.13),
                        })
                        .collect(),
                }),
                wrist: Some(crate::record::WristRecord {
                    q_rad: [0.1, -0.2, 0.05],
                    undefined: [true, false, false],
                    hold: Some(crate::kinematics::WristHold::Singular),
                    hand_m: 0.09,
                    hand_source: crate::record::HandSource::Measured,
                    landmarks_c: [Some([0.1, 0.2, 1.9]); 3],
                }),
            }),
        }
    }

    fn type_of(v: &Value) -> &'static str {
        match v {
            Value::Bool(_) => "boolean",
            Value::Number(n) if n.is_u64() => "integer",
            Value::Number(_) => "number",
            Value::String(_) => "string",
            Value::Array(_) => "array",
            _ => "other",
        }
    }

    /// The schema names exactly the fields of a full message, each with the message's type.
    #[test]
    fn the_arm_schema_is_the_full_message() {
        for mobility in [false, true] {
            the_arm_schema_is_the_full_message_with(mobility);
        }
    }

    fn the_arm_schema_is_the_full_message_with(mobility: bool) {
        let labels = ["h3", "h4.5", "v0"];
        let schema = arm_assessment(&labels.map(String::from), mobility, true);
        let props = schema["properties"].as_object().unwrap();
        assert_eq!(props.contains_key("r_mobility_h4.5"), mobility);
        let msg = full(&labels, mobility).to_json();
        let msg = msg.as_object().unwrap();
        let mut keys: Vec<_> = msg.keys().collect();
        keys.sort();
        let mut names: Vec<_> = props.keys().collect();
        names.sort();
        assert_eq!(keys, names);
        for (k, v) in msg {
            let want = props[k]["type"].as_str().unwrap();
            let got = type_of(v);
            assert!(
                got == want || (want == "number" && got == "integer"),
                "{k}: {got} in the message, {want} in the schema"
            );
        }
        assert!(props.contains_key("delta_l_h4.5_deg") && props.contains_key("elbow_camera_m"));
        assert_eq!(schema["title"], ARM_ASSESSMENT);
    }

    /// A record of an arm that was not assessed has the status fields only, and the schema
    /// still names every numeric field (it does not depend on the first message).
    #[test]
    fn a_failed_arm_needs_only_the_status_fields() {
        let r = ArmRecord::failed(0, Side::Right, Status::NoPerson, "nobody");
        let msg = r.to_json();
        let keys: Vec<_> = msg.as_object().unwrap().keys().cloned().collect();
        assert_eq!(keys, ["frame", "reason", "side", "status"]);
        let schema = arm_assessment(&["h3".to_string()], false, false);
        // The 7-DoF arm's and the mobility weighting's fields only in their own sessions.
        let props = schema["properties"].as_object().unwrap();
        assert!(!props.contains_key("q5_rad") && !props.contains_key("r_mobility_h3"));
        let arm7 = arm_assessment(&["h3".to_string()], false, true);
        assert!(arm7["properties"]["q5_rad"].is_object());
        assert!(arm7["properties"]["wrist_hold"].is_object());
        assert_eq!(
            schema["required"],
            json!(["frame", "side", "status", "reason"])
        );
        assert!(schema["properties"]["r_h3"].is_object());
        let statuses = schema["properties"]["status"]["enum"].as_array().unwrap();
        assert!(statuses.contains(&json!("no_person")));
    }

    #[test]
    fn the_status_schema_is_the_message() {
        let schema = frame_status();
        let msg = FrameStatusRecord {
            frame: 9,
            status: Status::Partial,
            reason: "left arm: LWrist not detected".into(),
        }
        .to_json();
        assert_eq!(
            msg,
            json!({"frame": 9, "status": "partial", "reason": "left arm: LWrist not detected"})
        );
        let props = schema["properties"].as_object().unwrap();
        assert_eq!(props["frame"]["type"], "integer");
        // A lost frame also carries its frame numbers: exactly the schema's other properties.
        let lost = FrameStatusRecord {
            frame: 10,
            status: Status::Lost,
            reason: "colour frame 12 and depth frame 12 were in damaged data".into(),
        }
        .to_json_with(Some(super::super::LostNumbers {
            color_frame_number: 12,
            depth_frame_number: 12,
        }));
        let keys: Vec<&String> = lost.as_object().unwrap().keys().collect();
        let mut want: Vec<&String> = props.keys().collect();
        want.sort();
        assert_eq!(keys, want);
        assert_eq!(lost["color_frame_number"], 12);
        assert_eq!(props.len(), 5);
        assert_eq!(schema["required"], json!(["frame", "status", "reason"]));
        let statuses = schema["properties"]["status"]["enum"].as_array().unwrap();
        assert!(statuses.contains(&json!("lost")));
    }
}

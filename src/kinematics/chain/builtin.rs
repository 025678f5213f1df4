//! The chains shipped with manipulens (`models/chains/`, compiled in), and loading a chain by
//! built-in name or file.

use std::collections::BTreeMap;
use std::path::Path;

use super::description::{Bindings, ChainDescription};
use super::{urdf, Chain, ChainError};
use crate::kinematics::anthropometry::Subject;
use crate::kinematics::Side;

/// `(name, file, text)` of every shipped description.
pub const BUILTIN: [(&str, &str, &str); 5] = [
    (
        "arm4-right",
        "models/chains/arm4_right.toml",
        include_str!("../../../models/chains/arm4_right.toml"),
    ),
    (
        "arm4-left",
        "models/chains/arm4_left.toml",
        include_str!("../../../models/chains/arm4_left.toml"),
    ),
    (
        "arm7-right",
        "models/chains/arm7_right.toml",
        include_str!("../../../models/chains/arm7_right.toml"),
    ),
    (
        "arm7-left",
        "models/chains/arm7_left.toml",
        include_str!("../../../models/chains/arm7_left.toml"),
    ),
    (
        "panda",
        "models/chains/panda.toml",
        include_str!("../../../models/chains/panda.toml"),
    ),
];

/// A shipped description by name (`arm4-right`, `arm7-left`, `panda`…).
pub fn builtin(name: &str) -> Option<ChainDescription> {
    BUILTIN
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, file, text)| {
            ChainDescription::parse(text, file).expect("shipped chain descriptions parse (tested)")
        })
}

/// How many joints a human arm model has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HumanArm {
    /// Shoulder 3 + elbow (docs/CONVENTIONS.md "Arm model"); end point the wrist.
    Four,
    /// Plus forearm rotation and two wrist angles; end point the hand centre.
    Seven,
}

/// Segment lengths (m) a human arm chain is bound to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLengths {
    /// Shoulder → elbow joint centre.
    pub upper_arm: f64,
    /// Elbow → wrist joint centre.
    pub forearm: f64,
    /// Wrist joint centre → third metacarpale.
    pub hand: f64,
}

/// The shipped human arm for `side`, bound to `lengths`, with anthropometric bodies when a
/// subject is given.
pub fn human_arm(
    model: HumanArm,
    side: Side,
    lengths: ArmLengths,
    subject: Option<Subject>,
) -> Result<Chain, ChainError> {
    let name = match (model, side) {
        (HumanArm::Four, Side::Right) => "arm4-right",
        (HumanArm::Four, Side::Left) => "arm4-left",
        (HumanArm::Seven, Side::Right) => "arm7-right",
        (HumanArm::Seven, Side::Left) => "arm7-left",
    };
    let desc = builtin(name).expect("every human arm is shipped");
    let parameters = BTreeMap::from([
        ("upper_arm".to_string(), lengths.upper_arm),
        ("forearm".to_string(), lengths.forearm),
        ("hand".to_string(), lengths.hand),
    ]);
    desc.bind(&Bindings {
        parameters,
        subject,
    })
}

/// A chain from a built-in name, a `.urdf` file (with its tip link, or the one leaf) or a TOML
/// description file, with `parameters` overriding a TOML description's defaults.
pub fn load(
    spec: &str,
    tip: Option<&str>,
    parameters: &BTreeMap<String, f64>,
    subject: Option<Subject>,
) -> Result<Chain, ChainError> {
    let bindings = Bindings {
        parameters: parameters.clone(),
        subject,
    };
    if let Some(desc) = builtin(spec) {
        return desc.bind(&bindings);
    }
    let path = Path::new(spec);
    if !path.exists() {
        let names: Vec<&str> = BUILTIN.iter().map(|(n, _, _)| *n).collect();
        return Err(ChainError::Io {
            path: spec.to_string(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!(
                    "no such file, and not a built-in chain ({})",
                    names.join(", ")
                ),
            ),
        });
    }
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
    {
        if !parameters.is_empty() {
            return Err(ChainError::Parse {
                file: spec.to_string(),
                message: "a URDF has no parameters to set".into(),
            });
        }
        return urdf::read(path, tip);
    }
    ChainDescription::read(path)?.bind(&bindings)
}

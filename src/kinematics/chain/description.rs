//! Chain descriptions in TOML: a joint list (URDF's model, with named length parameters) or a
//! Denavit–Hartenberg table (standard or modified).
//!
//! A joint list:
//!
//! ```toml
//! name = "my-arm"
//! [parameters]            # lengths (m) that origins and bodies may name; overridable
//! upper_arm = 0.30
//! [[joint]]
//! name = "q1"
//! axis = [-1, 0, 0]
//! limits = [-1.0, 3.0]    # rad, optional
//! [[joint]]
//! name = "q4"
//! origin = { xyz = [0, 0, "-upper_arm"], rpy = [0, 0, 0] }
//! axis = [0, -1, 0]
//! body = [{ segment = "forearm", from = [0, 0, 0], to = [0, 0, "-forearm"] }]
//! [end]
//! name = "wrist"
//! origin = { xyz = [0, 0, "-forearm"] }
//! ```
//!
//! A number may be written as a parameter: `"name"`, `"-name"` or `"0.5*name"`. `type = "fixed"`
//! entries (no axis) are folded into the next origin. Bodies are either explicit (`mass`, `com`,
//! `inertia = [ixx, iyy, izz, ixy, ixz, iyz]` about the centre of mass, in the joint's moving
//! frame) or an anthropometric `segment` from `from` to `to`, filled in from
//! [`super::super::anthropometry`] for the subject.
//!
//! A DH table:
//!
//! ```toml
//! name = "franka-panda"
//! [dh]
//! convention = "modified"   # Craig: T = Rx(α) Tx(a) Rz(θ) Tz(d); "standard": Rz(θ) Tz(d) Tx(a) Rx(α)
//! [[dh.link]]
//! a = 0.0
//! d = 0.333
//! alpha = 0.0
//! offset = 0.0             # θ = q + offset
//! limits = [-2.8973, 2.8973]
//! [end]
//! name = "flange"
//! origin = { xyz = [0, 0, 0.107] }
//! ```

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::{Body, Chain, ChainError, Joint};
use crate::kinematics::anthropometry::{Segment, Subject};

/// A chain description as read, before parameters are bound.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainDescription {
    file: String,
    spec: FileSpec,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    name: String,
    #[serde(default)]
    description: Option<String>,
    #[serde(default)]
    parameters: BTreeMap<String, f64>,
    #[serde(default)]
    joint: Vec<JointSpec>,
    #[serde(default)]
    dh: Option<DhSpec>,
    #[serde(default)]
    end: Option<EndSpec>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointSpec {
    name: String,
    #[serde(default, rename = "type")]
    kind: JointKind,
    #[serde(default)]
    origin: OriginSpec,
    #[serde(default)]
    axis: Option<[Scalar; 3]>,
    #[serde(default)]
    limits: Option<[f64; 2]>,
    /// The same in degrees (for human joints).
    #[serde(default)]
    limits_deg: Option<[f64; 2]>,
    #[serde(default)]
    body: Vec<BodySpec>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum JointKind {
    #[default]
    Revolute,
    Fixed,
}

#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct OriginSpec {
    #[serde(default)]
    xyz: Option<[Scalar; 3]>,
    #[serde(default)]
    rpy: Option<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct BodySpec {
    #[serde(default)]
    name: Option<String>,
    /// Anthropometric segment (`upper_arm`, `forearm`, `hand`).
    #[serde(default)]
    segment: Option<String>,
    #[serde(default)]
    from: Option<[Scalar; 3]>,
    #[serde(default)]
    to: Option<[Scalar; 3]>,
    #[serde(default)]
    mass: Option<f64>,
    #[serde(default)]
    com: Option<[Scalar; 3]>,
    #[serde(default)]
    inertia: Option<[f64; 6]>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct DhSpec {
    convention: DhConvention,
    link: Vec<DhLink>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum DhConvention {
    Standard,
    Modified,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct DhLink {
    #[serde(default)]
    name: Option<String>,
    a: Scalar,
    d: Scalar,
    alpha: f64,
    #[serde(default)]
    offset: f64,
    #[serde(default)]
    limits: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct EndSpec {
    name: String,
    #[serde(default)]
    origin: OriginSpec,
}

/// A number, or a (scaled) length parameter.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
enum Scalar {
    Number(f64),
    Parameter(String),
}

/// Parameter values and the subject that anthropometric bodies are scaled to.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bindings {
    /// Overrides of the description's `[parameters]` (m).
    pub parameters: BTreeMap<String, f64>,
    /// The subject for anthropometric bodies; `None` leaves them out (kinematics only).
    pub subject: Option<Subject>,
}

impl ChainDescription {
    /// Parses a description; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ChainError> {
        let spec: FileSpec = toml::from_str(text).map_err(|e| ChainError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        let err = |message: String| ChainError::Parse {
            file: file.to_string(),
            message,
        };
        match (&spec.dh, spec.joint.is_empty()) {
            (Some(_), false) => {
                return Err(err(
                    "give either [[joint]] entries or a [dh] table, not both".into(),
                ))
            }
            (None, true) => return Err(err("no [[joint]] entries and no [dh] table".into())),
            _ => {}
        }
        if let Some((k, v)) = spec.parameters.iter().find(|(_, v)| !v.is_finite()) {
            return Err(err(format!("parameter {k} = {v} is not finite")));
        }
        Ok(ChainDescription {
            file: file.to_string(),
            spec,
        })
    }

    /// Reads and parses a description file.
    pub fn read(path: &std::path::Path) -> Result<Self, ChainError> {
        let text = std::fs::read_to_string(path).map_err(|source| ChainError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The chain's name.
    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// The description's free text, if any.
    pub fn description(&self) -> Option<&str> {
        self.spec.description.as_deref()
    }

    /// The declared parameters and their default values.
    pub fn parameters(&self) -> &BTreeMap<String, f64> {
        &self.spec.parameters
    }

    /// The chain with its defaults and no anthropometric bodies.
    pub fn chain(&self) -> Result<Chain, ChainError> {
        self.bind(&Bindings::default())
    }

    /// The chain with `bindings` applied.
    pub fn bind(&self, bindings: &Bindings) -> Result<Chain, ChainError> {
        for k in bindings.parameters.keys() {
            if !self.spec.parameters.contains_key(k) {
                return Err(self.err(format!(
                    "unknown parameter {k:?} (declared: {})",
                    self.declared()
                )));
            }
        }
        let mut values = self.spec.parameters.clone();
        values.extend(bindings.parameters.iter().map(|(k, v)| (k.clone(), *v)));
        let ctx = Ctx {
            desc: self,
            values: &values,
            subject: bindings.subject.as_ref(),
        };
        let (joints, trailing) = match &self.spec.dh {
            Some(dh) => ctx.dh_joints(dh)?,
            None => ctx.list_joints()?,
        };
        let end = match &self.spec.end {
            Some(e) => (trailing * ctx.origin(&e.origin)?, e.name.clone()),
            None => (trailing, "end".to_string()),
        };
        Chain::new(self.spec.name.clone(), joints, end.1, end.0)
    }

    fn declared(&self) -> String {
        if self.spec.parameters.is_empty() {
            "none".into()
        } else {
            self.spec
                .parameters
                .keys()
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        }
    }

    fn err(&self, message: String) -> ChainError {
        ChainError::Parse {
            file: self.file.clone(),
            message,
        }
    }
}

struct Ctx<'a> {
    desc: &'a ChainDescription,
    values: &'a BTreeMap<String, f64>,
    subject: Option<&'a Subject>,
}

impl Ctx<'_> {
    fn scalar(&self, s: &Scalar) -> Result<f64, ChainError> {
        match s {
            Scalar::Number(v) if v.is_finite() => Ok(*v),
            Scalar::Number(v) => Err(self.desc.err(format!("{v} is not finite"))),
            Scalar::Parameter(text) => self.expression(text),
        }
    }

    /// `[±] term (± term)*` with `term = name | k*name | number` (no exponents).
    fn expression(&self, text: &str) -> Result<f64, ChainError> {
        let bad = || {
            self.desc.err(format!(
                "{text:?}: expected a sum of parameters and numbers, e.g. \"-forearm - hand\" \
                 or \"0.5*upper_arm\""
            ))
        };
        // Split into signed terms at every + or − (a leading sign belongs to the first term).
        let mut terms: Vec<(f64, String)> = vec![(1.0, String::new())];
        for c in text.chars() {
            match c {
                '+' | '-' => {
                    let sign = if c == '-' { -1.0 } else { 1.0 };
                    let last = terms.last_mut().expect("never empty");
                    if last.1.trim().is_empty() {
                        last.0 *= sign;
                    } else {
                        terms.push((sign, String::new()));
                    }
                }
                c if c.is_whitespace() => {}
                c => terms.last_mut().expect("never empty").1.push(c),
            }
        }
        let mut total = 0.0;
        for (sign, term) in &terms {
            if term.is_empty() {
                return Err(bad());
            }
            let value = if let Ok(v) = term.parse::<f64>() {
                v
            } else {
                let (k, name) = match term.split_once('*') {
                    Some((k, name)) => (k.parse::<f64>().map_err(|_| bad())?, name),
                    None => (1.0, term.as_str()),
                };
                if name.is_empty() || !name.chars().all(|c| c.is_alphanumeric() || c == '_') {
                    return Err(bad());
                }
                let v = self.values.get(name).ok_or_else(|| {
                    self.desc.err(format!(
                        "unknown parameter {name:?} (declared: {})",
                        self.desc.declared()
                    ))
                })?;
                k * v
            };
            if !value.is_finite() {
                return Err(bad());
            }
            total += sign * value;
        }
        Ok(total)
    }

    fn vec3(&self, v: &[Scalar; 3]) -> Result<Vector3<f64>, ChainError> {
        Ok(Vector3::new(
            self.scalar(&v[0])?,
            self.scalar(&v[1])?,
            self.scalar(&v[2])?,
        ))
    }

    fn origin(&self, o: &OriginSpec) -> Result<Isometry3<f64>, ChainError> {
        let t = match &o.xyz {
            Some(v) => self.vec3(v)?,
            None => Vector3::zeros(),
        };
        let [r, p, y] = o.rpy.unwrap_or([0.0; 3]);
        if !(r.is_finite() && p.is_finite() && y.is_finite()) {
            return Err(self.desc.err("rpy must be finite".into()));
        }
        Ok(Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_euler_angles(r, p, y),
        ))
    }

    fn limits(&self, name: &str, l: Option<[f64; 2]>) -> Result<Option<(f64, f64)>, ChainError> {
        match l {
            None => Ok(None),
            Some([lo, hi]) if lo.is_finite() && hi.is_finite() && lo <= hi => Ok(Some((lo, hi))),
            Some([lo, hi]) => Err(self.desc.err(format!(
                "joint {name:?}: limits [{lo}, {hi}] are not ordered"
            ))),
        }
    }

    fn list_joints(&self) -> Result<(Vec<Joint>, Isometry3<f64>), ChainError> {
        let mut joints = Vec::new();
        let mut pending = Isometry3::identity();
        for j in &self.desc.spec.joint {
            let origin = pending * self.origin(&j.origin)?;
            match j.kind {
                JointKind::Fixed => {
                    if j.axis.is_some()
                        || j.limits.is_some()
                        || j.limits_deg.is_some()
                        || !j.body.is_empty()
                    {
                        return Err(self.desc.err(format!(
                            "fixed joint {:?} takes only an origin (bodies belong to a moving \
                             joint)",
                            j.name
                        )));
                    }
                    pending = origin;
                }
                JointKind::Revolute => {
                    let axis = j.axis.as_ref().ok_or_else(|| {
                        self.desc
                            .err(format!("revolute joint {:?} needs an axis", j.name))
                    })?;
                    let axis = self.vec3(axis)?;
                    let axis = Unit::try_new(axis, 1e-12).ok_or_else(|| {
                        self.desc
                            .err(format!("joint {:?}: the axis is zero", j.name))
                    })?;
                    let mut bodies = Vec::new();
                    for b in &j.body {
                        if let Some(body) = self.body(&j.name, b)? {
                            bodies.push(body);
                        }
                    }
                    let limits = match (j.limits, j.limits_deg) {
                        (Some(_), Some(_)) => {
                            return Err(self.desc.err(format!(
                                "joint {:?}: give limits or limits_deg, not both",
                                j.name
                            )))
                        }
                        (l, None) => l,
                        (None, Some([lo, hi])) => Some([lo.to_radians(), hi.to_radians()]),
                    };
                    joints.push(Joint {
                        name: j.name.clone(),
                        origin,
                        axis,
                        limits: self.limits(&j.name, limits)?,
                        bodies,
                    });
                    pending = Isometry3::identity();
                }
            }
        }
        Ok((joints, pending))
    }

    /// A body; anthropometric ones are `None` when no subject is bound.
    fn body(&self, joint: &str, b: &BodySpec) -> Result<Option<Body>, ChainError> {
        match (&b.segment, b.mass) {
            (Some(segment), None) => {
                if b.com.is_some() || b.inertia.is_some() {
                    return Err(self.desc.err(format!(
                        "joint {joint:?}: an anthropometric body takes from/to, not com/inertia"
                    )));
                }
                let segment: Segment = segment.parse().map_err(|e: String| self.desc.err(e))?;
                let (Some(from), Some(to)) = (&b.from, &b.to) else {
                    return Err(self.desc.err(format!(
                        "joint {joint:?}: segment {segment} needs `from` and `to`"
                    )));
                };
                let (from, to) = (self.vec3(from)?, self.vec3(to)?);
                let Some(subject) = self.subject else {
                    return Ok(None);
                };
                let body = subject
                    .body(segment, from, to)
                    .map_err(|e| self.desc.err(format!("joint {joint:?}: {e}")))?;
                Ok(Some(body))
            }
            (None, Some(mass)) => {
                let com = match &b.com {
                    Some(c) => self.vec3(c)?,
                    None => Vector3::zeros(),
                };
                let [ixx, iyy, izz, ixy, ixz, iyz] = b.inertia.unwrap_or([0.0; 6]);
                let inertia = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
                Ok(Some(Body {
                    name: b.name.clone().unwrap_or_else(|| joint.to_string()),
                    mass,
                    com,
                    inertia,
                }))
            }
            _ => Err(self.desc.err(format!(
                "joint {joint:?}: a body is either an anthropometric `segment` or has a `mass`"
            ))),
        }
    }

    /// DH links as joints about their frames' z; returns the trailing fixed transform.
    fn dh_joints(&self, dh: &DhSpec) -> Result<(Vec<Joint>, Isometry3<f64>), ChainError> {
        let rot = |axis: &Unit<Vector3<f64>>, a: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_axis_angle(axis, a)),
            )
        };
        let tx = |a: f64| Isometry3::translation(a, 0.0, 0.0);
        let tz = |d: f64| Isometry3::translation(0.0, 0.0, d);
        let (x, z) = (Vector3::x_axis(), Vector3::z_axis());
        let mut joints = Vec::new();
        let mut pending = Isometry3::identity();
        for (i, link) in dh.link.iter().enumerate() {
            let (a, d) = (self.scalar(&link.a)?, self.scalar(&link.d)?);
            if !(link.alpha.is_finite() && link.offset.is_finite()) {
                return Err(self
                    .desc
                    .err(format!("DH link {i}: alpha and offset must be finite")));
            }
            let name = link
                .name
                .clone()
                .unwrap_or_else(|| format!("joint{}", i + 1));
            // Rz(q + offset) = Rz(offset)·Rz(q): the offset goes into the origin.
            let (origin, after) = match dh.convention {
                // T = Rz(θ) Tz(d) Tx(a) Rx(α): the fixed part follows the joint.
                DhConvention::Standard => (
                    pending * rot(&z, link.offset),
                    tz(d) * tx(a) * rot(&x, link.alpha),
                ),
                // T = Rx(α) Tx(a) Rz(θ) Tz(d): Tz(d) commutes with Rz(θ), so it follows.
                DhConvention::Modified => (
                    pending * rot(&x, link.alpha) * tx(a) * rot(&z, link.offset),
                    tz(d),
                ),
            };
            joints.push(Joint {
                name: name.clone(),
                origin,
                axis: z,
                limits: self.limits(&name, link.limits)?,
                bodies: Vec::new(),
            });
            pending = after;
        }
        Ok((joints, pending))
    }
}

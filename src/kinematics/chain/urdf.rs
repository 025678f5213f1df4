//! A URDF subset: the serial chain from the root link to a tip link.
//!
//! Read: `<link>` (with an optional `<inertial>`: `<origin xyz rpy>`, `<mass value>`,
//! `<inertia ixx ixy ixz iyy iyz izz>`), and `<joint type="revolute|continuous|fixed">` with
//! `<parent link>`, `<child link>`, `<origin xyz rpy>`, `<axis xyz>` and `<limit lower upper>`.
//! Everything else (visuals, collisions, transmissions, Gazebo tags) is ignored. Prismatic,
//! floating and planar joints are refused with a clear error: the chain's Jacobian is that of
//! revolute joints. Semantics follow the URDF specification: a joint's child frame is the parent
//! link's frame times `origin` times the rotation about `axis` (default x) by q.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{Body, Chain, ChainError, Joint};

struct UrdfJoint<'a> {
    name: &'a str,
    kind: &'a str,
    parent: &'a str,
    child: &'a str,
    origin: Isometry3<f64>,
    axis: Vector3<f64>,
    limits: Option<(f64, f64)>,
}

/// Reads the chain from the root link to `tip` (default: the one leaf link, when the tree has
/// exactly one). `file` names the source in errors.
pub fn parse(text: &str, file: &str, tip: Option<&str>) -> Result<Chain, ChainError> {
    let err = |message: String| ChainError::Parse {
        file: file.to_string(),
        message,
    };
    let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("not XML: {e}")))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(err(format!(
            "the root element is <{}>, not <robot>",
            robot.tag_name().name()
        )));
    }
    let name = robot.attribute("name").unwrap_or("urdf").to_string();

    let mut inertials: HashMap<&str, Body> = HashMap::new();
    let mut links = Vec::new();
    for link in robot.children().filter(|n| n.has_tag_name("link")) {
        let lname = link
            .attribute("name")
            .ok_or_else(|| err("a <link> without a name".into()))?;
        links.push(lname);
        if let Some(inertial) = link.children().find(|n| n.has_tag_name("inertial")) {
            inertials.insert(lname, inertial_body(lname, inertial).map_err(&err)?);
        }
    }
    let mut joints = Vec::new();
    for j in robot.children().filter(|n| n.has_tag_name("joint")) {
        let jname = j
            .attribute("name")
            .ok_or_else(|| err("a <joint> without a name".into()))?;
        let kind = j
            .attribute("type")
            .ok_or_else(|| err(format!("joint {jname:?} has no type")))?;
        let link_of = |tag: &str| {
            j.children()
                .find(|n| n.has_tag_name(tag))
                .and_then(|n| n.attribute("link"))
                .ok_or_else(|| err(format!("joint {jname:?} has no <{tag} link=...>")))
        };
        let origin = match j.children().find(|n| n.has_tag_name("origin")) {
            Some(o) => origin(o).map_err(|e| err(format!("joint {jname:?}: {e}")))?,
            None => Isometry3::identity(),
        };
        let axis = match j.children().find(|n| n.has_tag_name("axis")) {
            Some(a) => triple(a.attribute("xyz").unwrap_or("1 0 0"))
                .map_err(|e| err(format!("joint {jname:?} axis: {e}")))?,
            None => Vector3::x(),
        };
        let limits = match (kind, j.children().find(|n| n.has_tag_name("limit"))) {
            ("revolute", Some(l)) => {
                let num = |k: &str| -> Result<f64, ChainError> {
                    l.attribute(k)
                        .unwrap_or("0")
                        .trim()
                        .parse::<f64>()
                        .map_err(|e| err(format!("joint {jname:?} limit {k}: {e}")))
                };
                Some((num("lower")?, num("upper")?))
            }
            _ => None,
        };
        joints.push(UrdfJoint {
            name: jname,
            kind,
            parent: link_of("parent")?,
            child: link_of("child")?,
            origin,
            axis,
            limits,
        });
    }

    // The path root → tip through parent links.
    let by_child: HashMap<&str, &UrdfJoint> = joints.iter().map(|j| (j.child, j)).collect();
    let tip = match tip {
        Some(t) => {
            if !links.contains(&t) {
                return Err(err(format!("no link named {t:?}")));
            }
            t
        }
        None => {
            let leaves: Vec<&str> = links
                .iter()
                .copied()
                .filter(|l| !joints.iter().any(|j| j.parent == *l))
                .collect();
            match leaves.as_slice() {
                [one] => *one,
                _ => {
                    return Err(err(format!(
                        "the tree has {} leaf links ({}); name the end link",
                        leaves.len(),
                        leaves.join(", ")
                    )))
                }
            }
        }
    };
    let mut path = Vec::new();
    let mut at = tip;
    while let Some(j) = by_child.get(at) {
        if path.len() > joints.len() {
            return Err(err("the joints form a loop".into()));
        }
        path.push(*j);
        at = j.parent;
    }
    path.reverse();
    let root = at;

    let mut chain_joints: Vec<Joint> = Vec::new();
    let mut pending = Isometry3::identity();
    let attach = |bodies: &mut Vec<Body>, link: &str, frame: &Isometry3<f64>| {
        if let Some(b) = inertials.get(link) {
            let rot = frame.rotation.to_rotation_matrix();
            bodies.push(Body {
                name: b.name.clone(),
                mass: b.mass,
                com: (frame * Point3::from(b.com)).coords,
                inertia: rot.matrix() * b.inertia * rot.matrix().transpose(),
            });
        }
    };
    for j in &path {
        match j.kind {
            "revolute" | "continuous" => {
                let axis = Unit::try_new(j.axis, 1e-12)
                    .ok_or_else(|| err(format!("joint {:?}: the axis is zero", j.name)))?;
                let mut bodies = Vec::new();
                attach(&mut bodies, j.child, &Isometry3::identity());
                chain_joints.push(Joint {
                    name: j.name.to_string(),
                    origin: pending * j.origin,
                    axis,
                    limits: j.limits,
                    bodies,
                });
                pending = Isometry3::identity();
            }
            "fixed" => {
                pending *= j.origin;
                if let Some(last) = chain_joints.last_mut() {
                    attach(&mut last.bodies, j.child, &pending);
                }
            }
            other => {
                return Err(err(format!(
                    "joint {:?} is {other}; this URDF subset reads revolute, continuous and \
                     fixed joints",
                    j.name
                )))
            }
        }
    }
    if chain_joints.is_empty() {
        return Err(err(format!(
            "no revolute joint between {root:?} and {tip:?}"
        )));
    }
    Chain::new(name, chain_joints, tip, pending)
}

/// Reads a URDF file (see [`parse`]).
pub fn read(path: &std::path::Path, tip: Option<&str>) -> Result<Chain, ChainError> {
    let text = std::fs::read_to_string(path).map_err(|source| ChainError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse(&text, &path.display().to_string(), tip)
}

fn triple(s: &str) -> Result<Vector3<f64>, String> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|t| t.parse::<f64>().map_err(|e| format!("{t:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vector3::new(*x, *y, *z)),
        _ => Err(format!("expected three finite numbers, got {s:?}")),
    }
}

fn origin(node: roxmltree::Node) -> Result<Isometry3<f64>, String> {
    let xyz = triple(node.attribute("xyz").unwrap_or("0 0 0"))?;
    let rpy = triple(node.attribute("rpy").unwrap_or("0 0 0"))?;
    Ok(Isometry3::from_parts(
        Translation3::from(xyz),
        UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
    ))
}

fn inertial_body(link: &str, node: roxmltree::Node) -> Result<Body, String> {
    let frame = match node.children().find(|n| n.has_tag_name("origin")) {
        Some(o) => origin(o).map_err(|e| format!("link {link:?} inertial origin: {e}"))?,
        None => Isometry3::identity(),
    };
    let mass = node
        .children()
        .find(|n| n.has_tag_name("mass"))
        .and_then(|n| n.attribute("value"))
        .ok_or_else(|| format!("link {link:?}: <inertial> without <mass value=...>"))?
        .trim()
        .parse::<f64>()
        .map_err(|e| format!("link {link:?} mass: {e}"))?;
    let i = node.children().find(|n| n.has_tag_name("inertia"));
    let get = |k: &str| -> Result<f64, String> {
        match i.and_then(|n| n.attribute(k)) {
            Some(v) => v
                .trim()
                .parse::<f64>()
                .map_err(|e| format!("link {link:?} inertia {k}: {e}")),
            None => Ok(0.0),
        }
    };
    let (ixx, ixy, ixz, iyy, iyz, izz) = (
        get("ixx")?,
        get("ixy")?,
        get("ixz")?,
        get("iyy")?,
        get("iyz")?,
        get("izz")?,
    );
    let local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    let rot = frame.rotation.to_rotation_matrix();
    Ok(Body {
        name: link.to_string(),
        mass,
        com: frame.translation.vector,
        inertia: rot.matrix() * local * rot.matrix().transpose(),
    })
}

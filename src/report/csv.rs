//! CSV export: one row per (frame, arm), every scalar of the arm record, floats written with
//! Rust's shortest round-trip formatting so the values equal the log's exactly.

use crate::record::{field, ARM_JOINTS};
use std::collections::{BTreeSet, HashMap};
use std::fmt::Write as _;

use super::read::{Scalar, Session};

/// The leading columns, before the arm record's own fields.
pub const FIXED_COLUMNS: [&str; 8] = [
    "frame",
    "time_ns",
    "time_s",
    "arm",
    "frame_status",
    "frame_reason",
    "arm_status",
    "arm_reason",
];

/// The arm record's field columns in report order: angles, lengths, depth sources, ellipsoid,
/// then per direction (in the session's direction order), then anything else by name.
pub fn field_columns(s: &Session) -> Vec<String> {
    let seen: BTreeSet<&str> = s
        .arms
        .iter()
        .flat_map(|a| a.columns.iter().map(String::as_str))
        .collect();
    let mut order: Vec<String> = Vec::new();
    for i in 1..=4 {
        order.push(field::q_deg(i));
    }
    for i in 1..=4 {
        order.push(field::q_rad(i));
    }
    for k in [
        field::Q1_UNDEFINED,
        field::Q3_UNDEFINED,
        field::MODEL,
        field::UPPER_ARM_M,
        field::FOREARM_M,
    ] {
        order.push(k.into());
    }
    for j in ARM_JOINTS {
        order.push(field::joint_depth(j));
    }
    for j in ARM_JOINTS {
        for a in ["x", "y", "z"] {
            order.push(format!("{}_{a}", field::joint_camera_m(j)));
        }
    }
    for i in 1..=3 {
        order.push(field::radius(i));
    }
    for k in [
        field::RANK,
        field::SINGULAR,
        field::YOSHIKAWA,
        field::INVERSE_CONDITION_NUMBER,
        field::CONDITION_NUMBER,
    ] {
        order.push(k.into());
    }
    for d in &s.directions {
        let l = &d.label;
        for k in [
            field::r(l),
            field::l(l),
            field::delta_r_deg(l),
            field::delta_l_deg(l),
            field::delta_r_rad(l),
            field::delta_l_rad(l),
            field::delta_r_infinite(l),
        ] {
            order.push(k);
        }
    }
    let mut out: Vec<String> = order
        .iter()
        .filter(|c| seen.contains(c.as_str()))
        .cloned()
        .collect();
    let known: BTreeSet<&str> = order.iter().map(String::as_str).collect();
    out.extend(
        seen.iter()
            .filter(|c| !known.contains(*c))
            .map(|c| c.to_string()),
    );
    out
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn scalar(v: &Scalar) -> String {
    match v {
        Scalar::Num(x) => format!("{x}"),
        Scalar::Bool(b) => b.to_string(),
        Scalar::Str(s) => quote(s),
    }
}

/// The CSV text of a session.
pub fn to_csv(s: &Session) -> String {
    let fields = field_columns(s);
    let t0 = s.t0_ns();
    let mut out = String::with_capacity(64 + s.frames.len() * 1500);
    let header: Vec<String> = FIXED_COLUMNS
        .iter()
        .map(|c| c.to_string())
        .chain(fields.iter().cloned())
        .collect();
    out.push_str(&header.join(","));
    out.push('\n');
    // Column positions per arm (arm logs intern their own column lists).
    let maps: Vec<Vec<Option<usize>>> = s
        .arms
        .iter()
        .map(|a| {
            let pos: HashMap<&str, usize> = fields
                .iter()
                .enumerate()
                .map(|(i, c)| (c.as_str(), i))
                .collect();
            a.columns
                .iter()
                .map(|c| pos.get(c.as_str()).copied())
                .collect()
        })
        .collect();
    let by_frame: Vec<HashMap<u64, usize>> = s
        .arms
        .iter()
        .map(|a| {
            a.records
                .iter()
                .enumerate()
                .map(|(i, r)| (r.frame, i))
                .collect()
        })
        .collect();
    // Frames in status order, then any arm-only frames (a log cut between the two).
    let mut frames: Vec<(u64, Option<usize>)> = s
        .frames
        .iter()
        .enumerate()
        .map(|(i, f)| (f.frame, Some(i)))
        .collect();
    let with_status: BTreeSet<u64> = s.frames.iter().map(|f| f.frame).collect();
    let extra: BTreeSet<u64> = s
        .arms
        .iter()
        .flat_map(|a| a.records.iter().map(|r| r.frame))
        .filter(|f| !with_status.contains(f))
        .collect();
    frames.extend(extra.into_iter().map(|f| (f, None)));
    let mut cells: Vec<String> = vec![String::new(); fields.len()];
    for (frame, status) in frames {
        let st = status.map(|i| &s.frames[i]);
        for (k, arm) in s.arms.iter().enumerate() {
            let rec = by_frame[k].get(&frame).map(|&i| &arm.records[i]);
            let time_ns = rec
                .map(|r| r.time_ns)
                .or(st.map(|f| f.time_ns))
                .unwrap_or(t0);
            let _ = write!(
                out,
                "{frame},{time_ns},{},{},{},{},{},{}",
                time_ns.saturating_sub(t0) as f64 * 1e-9,
                quote(&arm.side),
                quote(st.map_or("", |f| f.status.as_str())),
                quote(st.map_or("", |f| f.reason.as_str())),
                quote(rec.map_or(st.map_or("", |f| f.status.as_str()), |r| r.status.as_str())),
                quote(rec.map_or("", |r| r.reason.as_str())),
            );
            cells.iter_mut().for_each(String::clear);
            if let Some(r) = rec {
                for (c, v) in &r.values {
                    if let Some(Some(pos)) = maps[k].get(*c as usize) {
                        cells[*pos] = scalar(v);
                    }
                }
            }
            for c in &cells {
                out.push(',');
                out.push_str(c);
            }
            out.push('\n');
        }
    }
    out
}

/// What a column holds (for the column documentation written next to the CSV).
pub fn describe(col: &str) -> String {
    let fixed = match col {
        "frame" => "frame index in the capture",
        "time_ns" => "capture time of the frame (ns, as the MCAP log time)",
        "time_s" => "seconds since the first frame of the log",
        "arm" => "right or left",
        "frame_status" => "frame status: assessed, partial, skipped, no_person, missing_keypoint, no_depth, degenerate (empty when the log was cut before the frame's status)",
        "frame_reason" => "why the frame was not (fully) assessed",
        "arm_status" => "this arm's status in the frame (the frame status where the arm has no record, e.g. skipped frames)",
        "arm_reason" => "why this arm was not assessed",
        "q1_undefined" => "q1 undefined (upper arm along the torso axis); the previous value is kept",
        "q3_undefined" => "q3 undefined (elbow straight); the previous value is kept",
        "model" => "arm model: reduced (q1, q2, q4; q3 = 0), full (q1…q4) or arm7 (q1…q7)",
        "q5_undefined" | "q6_undefined" | "q7_undefined" => "7-DoF arm: this angle holds the previous frame's value (see wrist_hold)",
        "wrist_hold" => "7-DoF arm: why q5…q7 are held (missing_landmark, degenerate, thumb_mismatch, out_of_range, singular); empty when computed",
        "hand_m" => "7-DoF arm: hand length in the Jacobian, wrist to hand centre (m)",
        "hand_source" => "7-DoF arm: where the hand length came from (height, measured, default)",
        "upper_arm_m" => "upper-arm length used in the Jacobian (m)",
        "forearm_m" => "forearm length used in the Jacobian (m)",
        "fit_residual" => "dense fit: root mean square of its normalised residuals (1 = the depth departs from the fitted arm as far as the energy's standard deviations allow)",
        "rank" => "rank of the Jacobian",
        "singular" => "rank < 3",
        "yoshikawa" => "Yoshikawa manipulability sqrt(det(J Jᵀ)) (m³/rad³)",
        "inverse_condition_number" => "smallest / largest ellipsoid radius",
        "condition_number" => "largest / smallest ellipsoid radius (empty when singular)",
        _ => "",
    };
    if !fixed.is_empty() {
        return fixed.into();
    }
    let num = |p: &str, s: &str| {
        col.strip_prefix(p)
            .and_then(|x| x.strip_suffix(s))
            .map(str::to_string)
    };
    if let Some(i) = num("q", "_deg") {
        return format!("joint angle q{i} (deg)");
    }
    if let Some(i) = num("q", "_rad") {
        return format!("joint angle q{i} (rad)");
    }
    if let Some(j) = num("", "_depth") {
        return format!("where the {j}'s depth came from: fitted (the dense fit), measured, constrained (placed on its viewing ray by the arm-model fit, > 4 cm from its own depth), given (3-D pose backend)");
    }
    for a in ["x", "y", "z"] {
        if let Some(j) = num("", &format!("_camera_m_{a}")) {
            return format!("{j} position {a} in the colour camera frame (m)");
        }
    }
    if let Some(i) = col.strip_prefix("radius_") {
        return format!("ellipsoid principal radius {i}, descending (m/rad)");
    }
    if let Some(d) = num("delta_r_", "_infinite") {
        return format!("δr in direction {d} is infinite (r = 0); δr cells are then empty");
    }
    for (suffix, unit) in [("_deg", "deg"), ("_rad", "rad")] {
        if let Some(d) = num("delta_r_", suffix) {
            return format!("δr = d / r in direction {d}: joint motion for the hand displacement d, classical estimate ({unit})");
        }
        if let Some(d) = num("delta_l_", suffix) {
            return format!("δl = d / l in direction {d}: joint motion for the hand displacement d, robust estimate ({unit})");
        }
    }
    if let Some(d) = field::r_label(col) {
        return format!("ellipsoid radius r in direction {d} (m/rad)");
    }
    if let Some(d) = col.strip_prefix("l_") {
        return format!("pseudo-ellipsoid radius l in direction {d} (m/rad)");
    }
    "field of the arm record, as logged".into()
}

/// Markdown documentation of the CSV's columns.
pub fn columns_doc(s: &Session) -> String {
    let mut out = String::from(
        "# Columns of the frame CSV\n\nOne row per frame and arm, in frame order; frames that were not assessed have empty value cells. Numbers are written with full round-trip precision. Directions are clock hours `h<hour>` (12 = forward, 3 = the subject's right, 6 = towards the body, 9 = left) or custom vectors `v<i>`.\n\n| column | meaning |\n| --- | --- |\n",
    );
    for c in FIXED_COLUMNS
        .iter()
        .map(|c| c.to_string())
        .chain(field_columns(s))
    {
        let _ = writeln!(out, "| `{c}` | {} |", describe(&c));
    }
    out
}

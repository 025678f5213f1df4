//! The report's tables as plain text cells, rendered by both the HTML and the Markdown writer.

use serde_json::Value;

use super::stats::{ArmStats, DirectionStats, Spread};
use super::SessionReport;

/// A table: header and rows of text cells.
#[derive(Debug, Clone, Default)]
pub struct Table {
    /// Column headings.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<String>>,
}

/// Radius (m/rad) as text.
pub fn m(v: f64) -> String {
    format!("{v:.3}")
}

/// Angle (deg) as text.
pub fn deg(v: f64) -> String {
    format!("{v:.1}")
}

fn pct(n: u64, of: u64) -> String {
    if of == 0 {
        "–".into()
    } else {
        format!("{:.1} %", 100.0 * n as f64 / of as f64)
    }
}

/// "h3 (3 o'clock)" style name of a direction.
pub fn direction_name(label: &str, hour: Option<f64>) -> String {
    match hour {
        Some(h) => {
            let side = if h == 12.0 || h == 0.0 {
                ", forward"
            } else if h == 3.0 {
                ", right"
            } else if h == 6.0 {
                ", towards body"
            } else if h == 9.0 {
                ", left"
            } else {
                ""
            };
            format!("{h} o'clock{side}")
        }
        None => format!("custom {label}"),
    }
}

/// The end record's `arm_lengths` (each length and where it came from: `measured`, `height`,
/// `side_on`, `other_arm`, `default`; the shoulder breadth, measured in depth, where the log has
/// it); "–" for a log without them.
fn arm_lengths(json: Option<String>) -> String {
    let Some(Value::Array(arms)) = json.and_then(|j| serde_json::from_str(&j).ok()) else {
        return "–".into();
    };
    let one = |a: &Value, seg: &str| {
        let src = a[format!("{seg}_source")].as_str().unwrap_or("?");
        match a[format!("{seg}_m")].as_f64() {
            Some(m) => format!("{m:.3} m ({src})"),
            None => format!("– ({src})"),
        }
    };
    arms.iter()
        .map(|a| {
            let side = a["side"].as_str().unwrap_or("?");
            let (u, f) = (one(a, "upper_arm"), one(a, "forearm"));
            let breadth = a["shoulder_breadth_m"]
                .as_f64()
                .map(|b| format!(", shoulders {b:.3} m apart (depth)"))
                .unwrap_or_default();
            let why = match (
                a["hand_residual_ratio"].as_f64(),
                a["hand_flat_threshold"].as_f64(),
            ) {
                (Some(r), Some(t)) => format!(" (flat/round residuals {r:.3}, flat below {t:.3})"),
                _ => String::new(),
            };
            let hand = a["hand_model"]
                .as_str()
                .map(|h| format!(", {h} hand{why}"))
                .unwrap_or_default();
            format!("{side}: upper arm {u}, forearm {f}{breadth}{hand}")
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Session metadata as (what, value) pairs.
pub fn metadata(r: &SessionReport) -> Vec<(String, String)> {
    let s = &r.session;
    let meta = |k: &str| s.meta.get(k).cloned().unwrap_or_else(|| "–".into());
    let end = |k: &str| s.end.as_ref().and_then(|e| e.get(k)).cloned();
    let opts = s.options().unwrap_or(Value::Null);
    let opt = |p: &str| match opts.pointer(p) {
        Some(Value::String(v)) => v.clone(),
        Some(Value::Null) | None => "–".into(),
        Some(Value::Array(a)) => a
            .iter()
            .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string))
            .collect::<Vec<_>>()
            .join(", "),
        Some(v) => v.to_string(),
    };
    let dirs: Vec<String> = s.directions.iter().map(|d| d.label.clone()).collect();
    let frames = match opts.pointer("/frames") {
        Some(Value::Array(a)) if a.len() == 2 => format!("{} to {} (end exclusive)", a[0], a[1]),
        _ => "all".into(),
    };
    vec![
        (
            "Session log".into(),
            format!("{} ({:.1} MB)", s.path.display(), s.bytes as f64 / 1e6),
        ),
        (
            "Log complete".into(),
            if s.complete() {
                "yes".into()
            } else {
                format!("NO — {}", s.problems.join("; "))
            },
        ),
        ("Capture (input)".into(), meta("input")),
        (
            "Input SHA-256".into(),
            end("input_sha256")
                .unwrap_or_else(|| "– (not recorded: the log has no end record)".into()),
        ),
        (
            "Assessed by".into(),
            format!(
                "{} {} (log layout {})",
                meta("tool"),
                meta("tool_version"),
                meta("layout_version")
            ),
        ),
        ("Pose backend".into(), meta("pose_backend")),
        ("Arms".into(), opt("/arms")),
        ("Arm model".into(), opt("/assess/model")),
        ("Directions".into(), dirs.join(", ")),
        (
            "Hand displacement d".into(),
            format!("{} m", opt("/assess/displacement")),
        ),
        ("Frame range".into(), frames),
        (
            "World up".into(),
            format!(
                "option {}, used: {}",
                opt("/world_up"),
                end("world_up_source").unwrap_or_else(|| "– (no end record)".into())
            ),
        ),
        ("Segment lengths".into(), opt("/lengths")),
        (
            "Subject's arm lengths".into(),
            arm_lengths(end("arm_lengths")),
        ),
        ("Duration".into(), format!("{:.1} s", r.quality.duration_s)),
        (
            "Report by".into(),
            format!("manipulens report {}", env!("CARGO_PKG_VERSION")),
        ),
    ]
}

/// Frame statuses with counts.
pub fn frame_status(r: &SessionReport) -> Table {
    let q = &r.quality;
    let total = q.frames_read as u64;
    let mut rows: Vec<Vec<String>> = q
        .status_counts
        .iter()
        .map(|(k, v)| vec![k.clone(), v.to_string(), pct(*v, total)])
        .collect();
    rows.push(vec![
        "total (frames in the log)".into(),
        total.to_string(),
        pct(total, total),
    ]);
    if let Some(n) = q.frames_in {
        if n != total {
            rows.push(vec![
                "frames the run processed".into(),
                n.to_string(),
                String::new(),
            ]);
        }
    }
    Table {
        header: vec!["frame status".into(), "frames".into(), "share".into()],
        rows,
    }
}

/// Skip reasons with counts (frame level).
pub fn reasons(r: &SessionReport) -> Table {
    let mut rows: Vec<(u64, String)> = r
        .quality
        .reasons
        .iter()
        .map(|(k, v)| (*v, k.clone()))
        .collect();
    rows.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    Table {
        header: vec!["reason (status: detail)".into(), "frames".into()],
        rows: rows
            .into_iter()
            .map(|(n, k)| vec![k, n.to_string()])
            .collect(),
    }
}

/// Per arm: assessed share and where the depth of shoulder, elbow and wrist came from.
pub fn arm_quality(r: &SessionReport) -> Table {
    let total = r.quality.frames_read as u64;
    let rows = r
        .arms
        .iter()
        .map(|a| {
            let mut row = vec![
                a.side.clone(),
                a.assessed.to_string(),
                pct(a.assessed as u64, total),
            ];
            for k in crate::record::ARM_JOINTS {
                let m = a.depth_sources.get(k);
                let txt = match m {
                    Some(m) if !m.is_empty() => m
                        .iter()
                        .map(|(src, n)| format!("{src} {}", pct(*n, a.assessed as u64)))
                        .collect::<Vec<_>>()
                        .join(", "),
                    _ => "–".into(),
                };
                row.push(txt);
            }
            row
        })
        .collect();
    Table {
        header: vec![
            "arm".into(),
            "frames assessed".into(),
            "share of frames".into(),
            "shoulder depth".into(),
            "elbow depth".into(),
            "wrist depth".into(),
        ],
        rows,
    }
}

fn spread_cells(s: Option<Spread>, f: fn(f64) -> String) -> [String; 3] {
    match s {
        Some(s) => [
            f(s.median),
            format!("{}–{}", f(s.q1), f(s.q3)),
            format!("{}–{}", f(s.min), f(s.max)),
        ],
        None => ["–".into(), "–".into(), "–".into()],
    }
}

/// Per direction: median, IQR and range of r, l, δr, δl.
pub fn directions(a: &ArmStats) -> Table {
    let mut header = vec!["direction".into(), "frames".into()];
    for (name, unit) in [("r", "m/rad"), ("l", "m/rad"), ("δr", "deg"), ("δl", "deg")] {
        header.push(format!("{name} median [{unit}]"));
        header.push(format!("{name} IQR"));
        header.push(format!("{name} min–max"));
    }
    header.push("δr = ∞ [frames]".into());
    header.push("median δr − δl [deg]".into());
    let rows = a
        .directions
        .iter()
        .map(|d: &DirectionStats| {
            let mut row = vec![
                direction_name(&d.label, d.hour),
                d.r.map_or(0, |s| s.n).to_string(),
            ];
            row.extend(spread_cells(d.r, m));
            row.extend(spread_cells(d.l, m));
            row.extend(spread_cells(d.delta_r_deg, deg));
            row.extend(spread_cells(d.delta_l_deg, deg));
            row.push(d.delta_r_infinite.to_string());
            row.push(d.delta_difference_median_deg.map_or("–".into(), deg));
            row
        })
        .collect();
    Table { header, rows }
}

/// Per direction: typical and large frame-to-frame changes of r and l.
pub fn stability(a: &ArmStats) -> Table {
    let f = |v: Option<f64>| v.map_or("–".into(), |x| format!("{x:.4}"));
    let rows = a
        .directions
        .iter()
        .map(|d| {
            let ratio = match (d.r_change, d.l_change) {
                (Some(r), Some(l)) if l.p95 > 0.0 => format!("{:.1}×", r.p95 / l.p95),
                _ => "–".into(),
            };
            vec![
                direction_name(&d.label, d.hour),
                f(d.r_change.map(|s| s.median)),
                f(d.r_change.map(|s| s.p95)),
                f(d.r_change.map(|s| s.max)),
                f(d.l_change.map(|s| s.median)),
                f(d.l_change.map(|s| s.p95)),
                f(d.l_change.map(|s| s.max)),
                ratio,
            ]
        })
        .collect();
    Table {
        header: vec![
            "direction".into(),
            "|Δr| median [m/rad]".into(),
            "|Δr| 95th pct".into(),
            "|Δr| max".into(),
            "|Δl| median [m/rad]".into(),
            "|Δl| 95th pct".into(),
            "|Δl| max".into(),
            "95th pct |Δr| / |Δl|".into(),
        ],
        rows,
    }
}

/// The compared sessions: name and log file.
pub fn compare_sessions(reports: &[SessionReport], names: &[String]) -> Table {
    Table {
        header: vec!["name".into(), "log".into()],
        rows: reports
            .iter()
            .zip(names)
            .map(|(r, n)| vec![n.clone(), r.session.path.display().to_string()])
            .collect(),
    }
}

/// Sessions side by side: data quality.
pub fn compare_quality(reports: &[SessionReport], names: &[String]) -> Table {
    let mut header = vec!["".to_string()];
    header.extend(names.iter().cloned());
    let mut rows = vec![
        std::iter::once("capture".to_string())
            .chain(
                reports
                    .iter()
                    .map(|r| r.session.meta.get("input").cloned().unwrap_or_default()),
            )
            .collect(),
        std::iter::once("log complete".to_string())
            .chain(reports.iter().map(|r| {
                if r.session.complete() {
                    "yes".into()
                } else {
                    "NO".into()
                }
            }))
            .collect(),
        std::iter::once("frames in the log".to_string())
            .chain(reports.iter().map(|r| r.quality.frames_read.to_string()))
            .collect(),
        std::iter::once("duration [s]".to_string())
            .chain(
                reports
                    .iter()
                    .map(|r| format!("{:.1}", r.quality.duration_s)),
            )
            .collect(),
    ];
    let sides = all_sides(reports);
    for side in &sides {
        rows.push(
            std::iter::once(format!("{side} arm assessed"))
                .chain(reports.iter().map(|r| {
                    r.arms
                        .iter()
                        .find(|a| &a.side == side)
                        .map_or("–".into(), |a| {
                            format!(
                                "{} ({})",
                                a.assessed,
                                pct(a.assessed as u64, r.quality.frames_read as u64)
                            )
                        })
                }))
                .collect(),
        );
    }
    Table { header, rows }
}

/// Every arm side that occurs in some session, right first.
pub fn all_sides(reports: &[SessionReport]) -> Vec<String> {
    let mut sides: Vec<String> = Vec::new();
    for r in reports {
        for a in &r.arms {
            if !sides.contains(&a.side) {
                sides.push(a.side.clone());
            }
        }
    }
    sides
}

/// Sessions side by side: per-direction medians of one arm.
pub fn compare_directions(reports: &[SessionReport], names: &[String], side: &str) -> Table {
    let mut header = vec!["direction".to_string()];
    for (name, unit) in [("r", "m/rad"), ("l", "m/rad"), ("δr", "deg"), ("δl", "deg")] {
        for n in names {
            header.push(format!("{name} median [{unit}] {n}"));
        }
    }
    let mut labels: Vec<(String, Option<f64>)> = Vec::new();
    for r in reports {
        for d in &r.session.directions {
            if !labels.iter().any(|l| l.0 == d.label) {
                labels.push((d.label.clone(), d.hour));
            }
        }
    }
    let rows = labels
        .iter()
        .map(|(label, hour)| {
            let mut row = vec![direction_name(label, *hour)];
            for k in 0..4 {
                for r in reports {
                    let d = r
                        .arms
                        .iter()
                        .find(|a| a.side == side)
                        .and_then(|a| a.directions.iter().find(|d| &d.label == label));
                    let v = d.and_then(|d| match k {
                        0 => d.r.map(|s| m(s.median)),
                        1 => d.l.map(|s| m(s.median)),
                        2 => d.delta_r_deg.map(|s| deg(s.median)),
                        _ => d.delta_l_deg.map(|s| deg(s.median)),
                    });
                    row.push(v.unwrap_or_else(|| "–".into()));
                }
            }
            row
        })
        .collect();
    Table { header, rows }
}

/// The short explanation at the top of every report.
pub const HOW_TO_READ: &str = "For each arm and each direction of hand motion the report gives two estimates of how easily the hand moves that way. r is the radius of the classical manipulability ellipsoid along the direction, l the radius of the pseudo-ellipsoid (Shahriari et al., IROS 2024), which is robust to small errors in the measured arm configuration; both are in metres of hand motion per radian of joint motion (larger = easier). δr = d/r and δl = d/l turn them into the joint motion, in degrees, needed to move the hand by d (10 cm unless the session says otherwise): larger δ = harder direction. Directions are clock hours in the horizontal plane seen from above: 12 = forward, 3 = the subject's right, 6 = towards the body, 9 = left. Where r jumps from frame to frame while l stays put, the jump comes from the configuration estimate, not from the subject.";

#[cfg(test)]
mod tests {
    use super::arm_lengths;

    /// Each arm's lengths with their sources, and the shoulder breadth where the log has it
    /// (layout 5 on); a log of layout 4 reads as before.
    #[test]
    fn arm_lengths_read_with_and_without_the_shoulder_breadth() {
        let v5 = r#"[{"side":"right","upper_arm_m":null,"upper_arm_source":"default",
            "forearm_m":0.2536,"forearm_source":"other_arm","shoulder_breadth_m":0.3542}]"#;
        assert_eq!(
            arm_lengths(Some(v5.into())),
            "right: upper arm – (default), forearm 0.254 m (other_arm), shoulders 0.354 m apart (depth)"
        );
        let v4 = r#"[{"side":"left","upper_arm_m":0.31,"upper_arm_source":"height",
            "forearm_m":0.25,"forearm_source":"measured"}]"#;
        assert_eq!(
            arm_lengths(Some(v4.into())),
            "left: upper arm 0.310 m (height), forearm 0.250 m (measured)"
        );
        assert_eq!(arm_lengths(None), "–");
        // Layout 7 on: the session's hand model where the dense fit chose one.
        let v7 = r#"[{"side":"right","upper_arm_m":null,"upper_arm_source":"default",
            "forearm_m":0.24,"forearm_source":"other_arm","shoulder_breadth_m":0.33,
            "hand_model":"flat"}]"#;
        assert_eq!(
            arm_lengths(Some(v7.into())),
            "right: upper arm – (default), forearm 0.240 m (other_arm), shoulders 0.330 m apart (depth), flat hand"
        );
        // Layout 8 on: and the residuals it was chosen from.
        let v8 = r#"[{"side":"left","upper_arm_m":null,"upper_arm_source":"default",
            "forearm_m":0.24,"forearm_source":"other_arm","shoulder_breadth_m":null,
            "hand_model":"round","hand_residual_ratio":1.0451,"hand_flat_threshold":0.9741}]"#;
        assert_eq!(
            arm_lengths(Some(v8.into())),
            "left: upper arm – (default), forearm 0.240 m (other_arm), round hand (flat/round residuals 1.045, flat below 0.974)"
        );
    }
}

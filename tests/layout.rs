//! The Foxglove / Lichtblick layout against the log it is for: `assess --layout` on the bundled
//! sample writes a short log and its layout, `manipulens layout` with the same options must
//! write the same file, and every topic and message path the layout names must exist in the
//! log (plot paths as a number in at least one message).
//!
//! Independent of the library: the log is read back with the `mcap` crate, message paths are
//! parsed here after the grammar of Foxglove's message paths (Lichtblick's
//! `packages/message-path/src/grammar.ne`: a topic of slash-separated ids, then `.name`
//! elements, a name either `[A-Za-z0-9_-]+` or double-quoted), and the fields the plots must
//! show are spelled out here (`r_h6.5`, `q2_deg`, …), not taken from the writer's helpers.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde_json::Value;

use crate::common::{manipulens_ok as manipulens, SAMPLE};

/// One topic of a log: its schema name and its JSON messages decoded (none for protobuf).
#[derive(Default)]
struct TopicLog {
    schema: String,
    json: Vec<Value>,
}

type Log = BTreeMap<String, TopicLog>;

fn read_log(path: &Path) -> Log {
    let bytes = std::fs::read(path).unwrap();
    let mut log = Log::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let t = log.entry(m.channel.topic.clone()).or_default();
        t.schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        if m.channel.message_encoding == "json" {
            t.json.push(serde_json::from_slice(&m.data).unwrap());
        }
    }
    log
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// `assess <sample> --frames 0:6 --layout <options>` into `dir`, and `layout <options>`: the
/// log read back and the layout, after checking that both commands wrote the same layout.
fn session(dir: &Path, options: &[&str]) -> (Log, Value) {
    let log = dir.join("session.mcap");
    let mut args = vec![
        "assess",
        SAMPLE,
        "-o",
        log.to_str().unwrap(),
        "--frames",
        "0:6",
        "--layout",
    ];
    args.extend_from_slice(options);
    let out = manipulens(&args);
    let beside = dir.join("session.layout.json");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains(beside.to_str().unwrap()),
        "assess names the layout it wrote"
    );
    let own = dir.join("own.json");
    let mut args = vec!["layout", "-o", own.to_str().unwrap()];
    args.extend_from_slice(options);
    manipulens(&args);
    assert_eq!(
        std::fs::read(&beside).unwrap(),
        std::fs::read(&own).unwrap(),
        "`assess --layout` and `layout` with the same options write the same file"
    );
    (read_log(&log), read_json(&own))
}

/// A message path per Foxglove's grammar: the topic and the field names, or `None` when it
/// is malformed.
fn parse_path(path: &str) -> Option<(String, Vec<String>)> {
    let id_char = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    let chars: Vec<char> = path.chars().collect();
    let mut i = 0;
    while i < chars.len() && (chars[i] == '/' || id_char(chars[i])) {
        i += 1;
    }
    let topic: String = chars[..i].iter().collect();
    if !topic.starts_with('/') {
        return None;
    }
    let mut names = Vec::new();
    while i < chars.len() {
        if chars[i] != '.' {
            return None;
        }
        i += 1;
        let mut name = String::new();
        if chars.get(i) == Some(&'"') {
            i += 1;
            loop {
                match chars.get(i)? {
                    '"' => break,
                    '\\' => {
                        i += 1;
                        name.push(*chars.get(i)?);
                    }
                    c => name.push(*c),
                }
                i += 1;
            }
            i += 1;
        } else {
            while i < chars.len() && id_char(chars[i]) {
                name.push(chars[i]);
                i += 1;
            }
            if name.is_empty() {
                return None;
            }
        }
        names.push(name);
    }
    Some((topic, names))
}

/// Every string in the layout (values and object keys) that starts with `/`: the topics and
/// message paths it names, wherever a panel keeps them.
fn named_paths(v: &Value, out: &mut BTreeSet<String>) {
    match v {
        Value::String(s) if s.starts_with('/') => {
            out.insert(s.clone());
        }
        Value::Array(a) => a.iter().for_each(|x| named_paths(x, out)),
        Value::Object(o) => {
            for (k, x) in o {
                if k.starts_with('/') {
                    out.insert(k.clone());
                }
                named_paths(x, out);
            }
        }
        _ => {}
    }
}

/// The message paths of the layout's Plot panels.
fn plot_paths(layout: &Value) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (id, config) in layout["configById"].as_object().unwrap() {
        if id.starts_with("Plot!") {
            for p in config["paths"].as_array().unwrap() {
                out.insert(p["value"].as_str().unwrap().to_string());
            }
        }
    }
    out
}

fn resolve<'a>(mut v: &'a Value, names: &[String]) -> Option<&'a Value> {
    for n in names {
        v = v.get(n)?;
    }
    Some(v)
}

/// Leaves of a mosaic tree, with the layouts inside Tab panels.
fn leaves(node: &Value, configs: &serde_json::Map<String, Value>, out: &mut Vec<String>) {
    match node {
        Value::String(id) => {
            out.push(id.clone());
            if let Some(tabs) = configs.get(id).and_then(|c| c.get("tabs")) {
                for t in tabs.as_array().unwrap() {
                    leaves(&t["layout"], configs, out);
                }
            }
        }
        Value::Object(o) => {
            assert!(
                matches!(o["direction"].as_str(), Some("row" | "column")),
                "{node}"
            );
            let p = o["splitPercentage"].as_f64().unwrap();
            assert!(p > 0.0 && p < 100.0, "{node}");
            leaves(&o["first"], configs, out);
            leaves(&o["second"], configs, out);
        }
        _ => panic!("not a mosaic node: {node}"),
    }
}

/// What the layout names that the log does not hold; empty when it fits the log.
fn problems(layout: &Value, log: &Log) -> Vec<String> {
    let mut found = Vec::new();
    let mut named = BTreeSet::new();
    named_paths(layout, &mut named);
    let plots = plot_paths(layout);
    for path in &named {
        let Some((topic, names)) = parse_path(path) else {
            found.push(format!("malformed message path {path}"));
            continue;
        };
        let Some(t) = log.get(&topic) else {
            found.push(format!("topic {topic} is not in the log"));
            continue;
        };
        if names.is_empty() {
            continue;
        }
        let values: Vec<&Value> = t.json.iter().filter_map(|m| resolve(m, &names)).collect();
        if values.is_empty() {
            found.push(format!("{path}: no message on {topic} has it"));
        } else if plots.contains(path) && !values.iter().any(|v| v.is_number()) {
            found.push(format!("{path}: plotted but never a number"));
        }
    }
    // The panels' topics have the schemas the panels draw.
    let configs = layout["configById"].as_object().unwrap();
    let schema = |topic: &str| log.get(topic).map(|t| t.schema.as_str()).unwrap_or("");
    for (id, c) in configs {
        if id.starts_with("Image!") {
            let m = &c["imageMode"];
            let image = m["imageTopic"].as_str().unwrap_or("");
            if !matches!(
                schema(image),
                "foxglove.CompressedImage" | "foxglove.RawImage"
            ) {
                found.push(format!("{id}: {image} is not an image topic"));
            }
            let calibration = m["calibrationTopic"].as_str().unwrap_or("");
            if schema(calibration) != "foxglove.CameraCalibration" {
                found.push(format!("{id}: {calibration} is not a calibration topic"));
            }
            for a in m["annotations"].as_object().unwrap().keys() {
                if schema(a) != "foxglove.ImageAnnotations" {
                    found.push(format!("{id}: {a} is not an annotation topic"));
                }
            }
        }
        if id.starts_with("3D!") {
            for t in c["topics"].as_object().unwrap().keys() {
                if !matches!(schema(t), "foxglove.SceneUpdate" | "foxglove.PointCloud") {
                    found.push(format!("{id}: {t} is not a scene or point cloud topic"));
                }
            }
        }
    }
    found
}

/// The layout is one Foxglove / Lichtblick import: the top-level fields Lichtblick's
/// `validateLayoutData` requires, known panel types, every leaf configured and every config
/// a leaf.
fn assert_well_formed(layout: &Value) {
    assert!(layout["configById"].is_object());
    assert!(layout["globalVariables"].is_object());
    assert!(layout["userNodes"].is_object());
    assert!(layout["playbackConfig"]["speed"].is_number());
    let configs = layout["configById"].as_object().unwrap();
    let mut ids = Vec::new();
    leaves(&layout["layout"], configs, &mut ids);
    ids.sort();
    let keys: Vec<String> = configs.keys().cloned().collect();
    assert_eq!(ids, keys, "every panel is placed once and configured");
    for id in &keys {
        let (kind, suffix) = id.split_once('!').unwrap();
        assert!(!suffix.is_empty(), "{id}");
        assert!(
            [
                "Image",
                "3D",
                "Plot",
                "StateTransitions",
                "RawMessages",
                "Tab"
            ]
            .contains(&kind),
            "{id}"
        );
    }
}

/// The plots show r and l along every direction and q1…q4 (degrees) of every arm.
fn assert_plots_cover(layout: &Value, arms: &[&str], labels: &[&str]) {
    let mut plotted = BTreeSet::new();
    for p in plot_paths(layout) {
        let (topic, names) = parse_path(&p).unwrap();
        plotted.insert((topic, names.join(".")));
    }
    for arm in arms {
        let topic = format!("/arm/{arm}/assessment");
        let mut fields: Vec<String> = labels
            .iter()
            .flat_map(|l| [format!("r_{l}"), format!("l_{l}")])
            .collect();
        fields.extend((1..=4).map(|i| format!("q{i}_deg")));
        for f in fields {
            assert!(
                plotted.contains(&(topic.clone(), f.clone())),
                "{topic} {f} is not plotted: {plotted:?}"
            );
        }
    }
}

const DEFAULT_LABELS: [&str; 7] = ["h3", "h4", "h5", "h6", "h7", "h8", "h9"];

#[test]
fn layout_fits_a_right_arm_log() {
    let dir = tempfile::tempdir().unwrap();
    let (log, layout) = session(dir.path(), &["--arm", "right"]);
    assert_well_formed(&layout);
    assert_eq!(problems(&layout, &log), Vec::<String>::new());
    assert_plots_cover(&layout, &["right"], &DEFAULT_LABELS);
    assert!(
        log.contains_key("/arm/right/points"),
        "the dense fit logs points"
    );
    let mut named = BTreeSet::new();
    named_paths(&layout, &mut named);
    for t in [
        "/camera/color/image",
        "/camera/color/keypoints",
        "/body/skeleton",
    ] {
        assert!(named.contains(t), "{t}");
    }
    for t in ["/arm/right/ellipsoid", "/arm/right/points", "/frame/status"] {
        assert!(named.contains(t), "{t}");
    }
}

#[test]
fn layout_fits_a_left_arm_log() {
    let dir = tempfile::tempdir().unwrap();
    let (log, layout) = session(dir.path(), &["--arm", "left"]);
    assert_well_formed(&layout);
    assert_eq!(problems(&layout, &log), Vec::<String>::new());
    assert_plots_cover(&layout, &["left"], &DEFAULT_LABELS);
    // Nothing of the other arm.
    assert!(!layout.to_string().contains("/arm/right/"));
}

/// Both arms with custom hours (a fractional one, whose field name holds a dot) and a custom
/// vector direction.
#[test]
fn layout_fits_a_both_arms_log_with_custom_directions() {
    let dir = tempfile::tempdir().unwrap();
    let (log, layout) = session(
        dir.path(),
        &[
            "--arm",
            "both",
            "--hours",
            "2,6.5,10",
            "--direction",
            "0,0,1",
        ],
    );
    assert_well_formed(&layout);
    assert_eq!(problems(&layout, &log), Vec::<String>::new());
    assert_plots_cover(&layout, &["right", "left"], &["h2", "h6.5", "h10", "v0"]);
    assert!(!layout.to_string().contains("r_h3"), "no default hour");

    // The dotted field name only resolves quoted: unquoted it is `r_h6` then `5`.
    let text = layout.to_string();
    assert!(
        text.contains(r#"/arm/left/assessment.\"r_h6.5\""#),
        "{text}"
    );
    let unquoted: Value = serde_json::from_str(&text.replace(r#"\"r_h6.5\""#, "r_h6.5")).unwrap();
    let found = problems(&unquoted, &log);
    assert!(
        found
            .iter()
            .any(|p| p.starts_with("/arm/left/assessment.r_h6.5: no message")),
        "{found:?}"
    );
}

/// With the mobility weighting the layout also plots r_M and l_M, and every path resolves.
#[test]
fn layout_fits_a_mobility_log() {
    let dir = tempfile::tempdir().unwrap();
    let (log, layout) = session(
        dir.path(),
        &[
            "--hours",
            "3,6",
            "--weighting",
            "mobility",
            "--images",
            "none",
        ],
    );
    assert_well_formed(&layout);
    assert_eq!(problems(&layout, &log), Vec::<String>::new());
    let text = layout.to_string();
    assert!(
        text.contains("/arm/right/assessment.r_mobility_h6"),
        "{text}"
    );
    assert!(
        text.contains("/arm/right/assessment.l_mobility_h3"),
        "{text}"
    );
    // A mobility layout against a velocity log is reported.
    let other = dir.path().join("v");
    std::fs::create_dir(&other).unwrap();
    let (velocity_log, _) = session(&other, &["--hours", "3,6", "--images", "none"]);
    assert!(problems(&layout, &velocity_log)
        .iter()
        .any(|p| p.contains("r_mobility_h3")));
}

/// The check can fail: a layout for other hours, another arm, other logging or a made-up path
/// is reported against the log.
#[test]
fn layout_for_other_options_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let (log, layout) = session(
        dir.path(),
        &["--hours", "9", "--images", "none", "--arm-fit", "rays"],
    );
    assert_well_formed(&layout);
    assert_eq!(problems(&layout, &log), Vec::<String>::new());
    assert!(!layout["configById"]
        .as_object()
        .unwrap()
        .contains_key("Image!color"));

    let other = |name: &str, args: &[&str]| -> Value {
        let path = dir.path().join(name);
        let mut a = vec!["layout", "-o", path.to_str().unwrap()];
        a.extend_from_slice(args);
        manipulens(&a);
        read_json(&path)
    };
    // Hour 3 against a log of hour 9.
    let found = problems(&other("h3.json", &["--hours", "3"]), &log);
    for f in ["r_h3", "l_h3"] {
        let p = format!("/arm/right/assessment.{f}: no message on /arm/right/assessment has it");
        assert!(found.contains(&p), "{p} in {found:?}");
    }
    // The same layout has the image and the arm's points (jpeg and dense by default); the
    // keypoints are logged without images too.
    for t in ["/camera/color/image", "/arm/right/points"] {
        let p = format!("topic {t} is not in the log");
        assert!(found.contains(&p), "{p} in {found:?}");
    }
    // The left arm against a right-arm log.
    let found = problems(
        &other(
            "left.json",
            &[
                "--arm",
                "left",
                "--hours",
                "9",
                "--images",
                "none",
                "--arm-fit",
                "rays",
            ],
        ),
        &log,
    );
    assert!(
        found.contains(&"topic /arm/left/assessment is not in the log".to_string()),
        "{found:?}"
    );
    assert!(
        found.contains(&"topic /arm/left/ellipsoid is not in the log".to_string()),
        "{found:?}"
    );
    // A made-up plot path, and a field that exists but is not a number.
    let mut edited = layout.clone();
    let paths = edited["configById"]["Plot!r_right"]["paths"]
        .as_array_mut()
        .unwrap();
    for value in ["/arm/right/assessment.r_h12", "/arm/right/assessment.model"] {
        paths.push(serde_json::json!({"value": value, "enabled": true}));
    }
    let found = problems(&edited, &log);
    assert_eq!(
        found,
        vec![
            "/arm/right/assessment.model: plotted but never a number".to_string(),
            "/arm/right/assessment.r_h12: no message on /arm/right/assessment has it".to_string(),
        ]
    );
}

//! A Foxglove / Lichtblick layout for a session log: the panels a user wants when opening the
//! log, with topics and message paths that match what [`super::McapSink`] wrote.
//!
//! The layout is generated, not shipped as a static file, because its plot paths depend on the
//! session: the arms (`/arm/<side>/…` topics) and the direction labels (`r_h3`, `l_h6.5`,
//! `r_v0`, …) that `--arm`, `--hours` and `--direction` choose. Every topic comes from
//! [`super::topics`] and every field name from [`crate::record::field`], the same functions the
//! writer calls, so a renamed topic or field cannot leave the layout behind (the layout test in
//! `tests/layout.rs` reads a log back and resolves every topic and path the layout names).
//!
//! The file is the JSON that "Import layout from file…" accepts in Foxglove and Lichtblick:
//! `{configById, globalVariables, userNodes, playbackConfig: {speed}, layout}`, where `layout`
//! is a react-mosaic tree (`{first, second, direction: "row"|"column", splitPercentage}`) whose
//! leaves are panel ids `<PanelType>!<suffix>` keyed into `configById`. Panels:
//!
//! * `Image`: the colour image with the 2-D keypoints (`imageMode.imageTopic`,
//!   `calibrationTopic`, `annotations`), left out with `--images none`;
//! * `3D`: skeleton, each arm's ellipsoid scene (ellipsoid, pseudo-ellipsoid, arrows) and arm
//!   point cloud, displayed in the first arm's assessment frame A (z up, gravity aligned) and
//!   seen from in front of the subject;
//! * per arm, `Plot`s of r and of l for every direction (one colour per direction in both) and
//!   of q1…q4 in degrees; with both arms each arm's plots are a tab of a `Tab` panel;
//! * `StateTransitions` of the frame status and each arm's status, and `RawMessages` of
//!   `/frame/status` (the reason of the current frame).
//!
//! Config keys were checked against the panel config types of Lichtblick
//! (github.com/lichtblick-suite/lichtblick, `packages/suite-base/src`: `util/layout.ts`
//! `validateLayoutData` and `PANEL_TITLE_CONFIG_KEY`, `panels/Plot/utils/config.ts` `PlotConfig`
//! / `PlotPath`, `panels/ThreeDeeRender/IRenderer.ts` `RendererConfig` / `ImageModeConfig`,
//! `camera.ts` `CameraState`, `renderables/colorMode.ts`, `panels/StateTransitions/types.ts`,
//! `types/layouts.ts` `TabPanelConfig`, `panels/index.ts` panel type names, and the message-path
//! grammar `packages/message-path/src/grammar.ne`) and against the Foxglove SDK's layout
//! classes (github.com/foxglove/foxglove-sdk, `python/foxglove-sdk/python/foxglove/layouts/`:
//! `PlotPath`, `ImageModeConfig`, `ThreeDeePanel`, `StateTransitionsPath`, `RawMessagesPanel`,
//! `foxglove_panel_title`). Foxglove names a panel's user title `foxglovePanelTitle`, Lichtblick
//! `lichtblickPanelTitle`; both are written (each app ignores the other's key).

use std::path::{Path, PathBuf};

use serde_json::{json, Map, Value};

use super::topics;
use crate::assess::Direction;
use crate::kinematics::Side;
use crate::record::field;

/// What of a session the layout depends on: the same options the log was written with.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutOptions {
    /// The assessed arms, in the session's order (`--arm`); the 3-D view follows the first.
    pub arms: Vec<Side>,
    /// The session's directions (`--hours`, then `--direction`), in order.
    pub directions: Vec<Direction>,
    /// The colour image is logged (`--images` other than `none`).
    pub images: bool,
    /// The arm point clouds are logged (the dense arm fit, `--arm-fit dense`).
    pub arm_points: bool,
    /// The mobility ellipsoid's fields are logged (`--weighting mobility`): their r and l get
    /// plots of their own.
    pub mobility: bool,
}

/// Colours of the directions' series (Tableau 10), repeated when there are more directions.
const SERIES_COLORS: [&str; 10] = [
    "#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1", "#ff9da7",
    "#9c755f", "#bab0ac",
];

/// Panel title keys of Foxglove and of Lichtblick.
const TITLE_KEYS: [&str; 2] = ["foxglovePanelTitle", "lichtblickPanelTitle"];

/// The layout file beside a session log: `<log stem>.layout.json` (`session.mcap` →
/// `session.layout.json`).
pub fn layout_path_for(log: &Path) -> PathBuf {
    log.with_extension("layout.json")
}

/// A message path `topic.field` in Foxglove's syntax; a field name outside
/// `[A-Za-z0-9_-]` (e.g. `r_h6.5` of a fractional hour) is quoted, `"` and `\` escaped.
pub fn message_path(topic: &str, field_name: &str) -> String {
    let plain = !field_name.is_empty()
        && field_name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if plain {
        format!("{topic}.{field_name}")
    } else {
        let escaped = field_name.replace('\\', "\\\\").replace('"', "\\\"");
        format!("{topic}.\"{escaped}\"")
    }
}

/// The layout for a session written with `options`, as the JSON object to write.
pub fn foxglove_layout(options: &LayoutOptions) -> Value {
    let mut configs = Map::new();
    let scene = three_dee(&mut configs, options);
    let left = if options.images {
        let image = image_panel(&mut configs);
        split("column", 45.0, image, scene)
    } else {
        scene
    };
    let arms: Vec<(Side, Value)> = options
        .arms
        .iter()
        .map(|&side| {
            (
                side,
                arm_plots(&mut configs, side, &options.directions, options.mobility),
            )
        })
        .collect();
    let plots = match arms.as_slice() {
        [] => None,
        [(_, one)] => Some(one.clone()),
        several => {
            let id = "Tab!arms".to_string();
            let tabs: Vec<Value> = several
                .iter()
                .map(|(side, layout)| json!({"title": arm_title(*side), "layout": layout}))
                .collect();
            configs.insert(id.clone(), json!({"activeTabIdx": 0, "tabs": tabs}));
            Some(Value::String(id))
        }
    };
    let status = status_panels(&mut configs, &options.arms);
    let right = match plots {
        Some(p) => split("column", 75.0, p, status),
        None => status,
    };
    json!({
        "configById": configs,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": split("row", 50.0, left, right),
    })
}

/// Writes the layout for `options` to `path` (pretty-printed JSON).
pub fn write_layout(path: &Path, options: &LayoutOptions) -> std::io::Result<()> {
    let mut text = serde_json::to_string_pretty(&foxglove_layout(options))
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))?;
    text.push('\n');
    std::fs::write(path, text)
}

/// A mosaic split node.
fn split(direction: &str, first_percent: f64, first: Value, second: Value) -> Value {
    json!({
        "first": first,
        "second": second,
        "direction": direction,
        "splitPercentage": first_percent,
    })
}

/// Adds a panel config with its title; returns the panel id as a mosaic leaf.
fn panel(configs: &mut Map<String, Value>, id: &str, title: &str, mut config: Value) -> Value {
    if let Some(object) = config.as_object_mut() {
        for key in TITLE_KEYS {
            object.insert(key.into(), json!(title));
        }
    }
    configs.insert(id.into(), config);
    Value::String(id.into())
}

fn arm_title(side: Side) -> String {
    format!("{} arm", side.as_str())
}

fn image_panel(configs: &mut Map<String, Value>) -> Value {
    let mut annotations = Map::new();
    annotations.insert(topics::KEYPOINTS_2D.into(), json!({"visible": true}));
    // Not synchronised: a frame without a person has no annotation message and would hide
    // its image (the annotations carry the image's timestamp, so they line up anyway).
    let config = json!({
        "imageMode": {
            "imageTopic": topics::COLOR_IMAGE,
            "calibrationTopic": topics::COLOR_CALIBRATION,
            "annotations": annotations,
            "synchronize": false,
        },
    });
    panel(configs, "Image!color", "colour image + keypoints", config)
}

/// The 3-D scene in the first arm's assessment frame (z up), seen from the subject's front
/// (the camera's side: +x of A), a little above the shoulder.
fn three_dee(configs: &mut Map<String, Value>, options: &LayoutOptions) -> Value {
    let mut scene_topics = Map::new();
    scene_topics.insert(topics::SKELETON_3D.into(), json!({"visible": true}));
    for side in &options.arms {
        let s = side.as_str();
        scene_topics.insert(topics::arm_topic(s, "ellipsoid"), json!({"visible": true}));
        if options.arm_points {
            scene_topics.insert(
                topics::arm_topic(s, "points"),
                json!({"visible": true, "colorMode": "rgba-fields", "pointSize": 4}),
            );
        }
    }
    let follow = options
        .arms
        .first()
        .map(|s| topics::assessment_frame(s.as_str()))
        .unwrap_or_else(|| topics::CAMERA_FRAME.to_string());
    let config = json!({
        "followTf": follow,
        "followMode": "follow-pose",
        "cameraState": {
            "perspective": true,
            "distance": 2.5,
            "phi": 70.0,
            "thetaOffset": -90.0,
            "target": [0.0, 0.0, 0.0],
            "targetOffset": [0.3, 0.0, -0.3],
            "targetOrientation": [0.0, 0.0, 0.0, 1.0],
            "fovy": 45.0,
            "near": 0.01,
            "far": 100.0,
        },
        "scene": {"transforms": {"showLabel": false, "axisScale": 0.5}},
        "transforms": {},
        "topics": scene_topics,
        "layers": {
            "grid": {
                "visible": true,
                "frameLocked": true,
                "label": "Grid (1.4 m below the shoulder)",
                "instanceId": "grid",
                "layerId": "foxglove.Grid",
                "size": 4,
                "divisions": 16,
                "lineWidth": 1,
                "color": "#248eff",
                "position": [0.0, 0.0, -1.4],
                "rotation": [0.0, 0.0, 0.0],
                "order": 1,
            },
        },
    });
    panel(
        configs,
        "3D!scene",
        "3-D: skeleton, ellipsoid, pseudo-ellipsoid, arm points",
        config,
    )
}

/// The legend label of a direction.
fn direction_label(d: &Direction) -> String {
    match d.hour {
        Some(h) => format!("{} ({h} o'clock)", d.label),
        None => {
            let [x, y, z] = d.vector_a;
            format!("{} ({x:.2}, {y:.2}, {z:.2})", d.label)
        }
    }
}

fn series(path: String, label: String, color: &str) -> Value {
    json!({
        "value": path,
        "enabled": true,
        "timestampMethod": "receiveTime",
        "label": label,
        "color": color,
    })
}

fn plot(paths: Vec<Value>, y_label: &str) -> Value {
    json!({
        "paths": paths,
        "showLegend": true,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": false,
        "showXAxisLabels": true,
        "showYAxisLabels": true,
        "isSynced": true,
        "xAxisVal": "timestamp",
        "yAxisLabel": y_label,
        "sidebarDimension": 240,
    })
}

/// One arm's plots: r per direction, l per direction, q1…q4 (deg), stacked.
fn arm_plots(
    configs: &mut Map<String, Value>,
    side: Side,
    directions: &[Direction],
    mobility: bool,
) -> Value {
    let s = side.as_str();
    let topic = topics::arm_topic(s, "assessment");
    let radius_plot = |name: fn(&str) -> String| -> Vec<Value> {
        directions
            .iter()
            .enumerate()
            .map(|(i, d)| {
                series(
                    message_path(&topic, &name(&d.label)),
                    direction_label(d),
                    SERIES_COLORS[i % SERIES_COLORS.len()],
                )
            })
            .collect()
    };
    let r = panel(
        configs,
        &format!("Plot!r_{s}"),
        &format!("{s} arm: ellipsoid radius r per direction"),
        plot(radius_plot(field::r), "r [m/rad]"),
    );
    let l = panel(
        configs,
        &format!("Plot!l_{s}"),
        &format!("{s} arm: pseudo-ellipsoid radius l per direction"),
        plot(radius_plot(field::l), "l [m/rad]"),
    );
    let q_paths = (1..=4)
        .map(|i| {
            series(
                message_path(&topic, &field::q_deg(i)),
                format!("q{i}"),
                SERIES_COLORS[i - 1],
            )
        })
        .collect();
    let q = panel(
        configs,
        &format!("Plot!q_{s}"),
        &format!("{s} arm: joint angles q1…q4"),
        plot(q_paths, "q [deg]"),
    );
    let velocity = split("column", 36.0, r, split("column", 50.0, l, q));
    if !mobility {
        return velocity;
    }
    let rm = panel(
        configs,
        &format!("Plot!r_mobility_{s}"),
        &format!("{s} arm: mobility ellipsoid radius r_M per direction"),
        plot(radius_plot(field::r_mobility), "r_M [m/s per N·s]"),
    );
    let lm = panel(
        configs,
        &format!("Plot!l_mobility_{s}"),
        &format!("{s} arm: mobility pseudo-ellipsoid radius l_M per direction"),
        plot(radius_plot(field::l_mobility), "l_M [m/s per N·s]"),
    );
    split("column", 60.0, velocity, split("column", 50.0, rm, lm))
}

/// The frame status over time (and each arm's), and the current frame's record.
fn status_panels(configs: &mut Map<String, Value>, arms: &[Side]) -> Value {
    let mut paths = vec![json!({
        "value": message_path(topics::FRAME_STATUS, field::STATUS),
        "label": "frame",
        "enabled": true,
        "timestampMethod": "receiveTime",
    })];
    for side in arms {
        paths.push(json!({
            "value": message_path(&topics::arm_topic(side.as_str(), "assessment"), field::STATUS),
            "label": arm_title(*side),
            "enabled": true,
            "timestampMethod": "receiveTime",
        }));
    }
    let transitions = panel(
        configs,
        "StateTransitions!status",
        "frame status",
        json!({"paths": paths, "isSynced": true, "showPoints": true}),
    );
    let raw = panel(
        configs,
        "RawMessages!status",
        "current frame: status and reason",
        json!({
            "topicPath": topics::FRAME_STATUS,
            "diffEnabled": false,
            "diffMethod": "custom",
            "diffTopicPath": "",
            "showFullMessageForDiff": false,
            "expansion": "all",
        }),
    );
    split("row", 60.0, transitions, raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(arms: Vec<Side>, hours: &[f64]) -> LayoutOptions {
        LayoutOptions {
            arms,
            directions: hours.iter().map(|&h| Direction::hour(h)).collect(),
            images: true,
            arm_points: true,
            mobility: false,
        }
    }

    #[test]
    fn plain_fields_are_bare_and_others_quoted() {
        assert_eq!(message_path("/a/b", "r_h3"), "/a/b.r_h3");
        assert_eq!(message_path("/a/b", "r_h6.5"), "/a/b.\"r_h6.5\"");
        assert_eq!(message_path("/a", "x\"y\\z"), "/a.\"x\\\"y\\\\z\"");
    }

    #[test]
    fn layout_path_sits_beside_the_log() {
        assert_eq!(
            layout_path_for(Path::new("out/s.mcap")),
            Path::new("out/s.layout.json")
        );
        assert_eq!(
            layout_path_for(Path::new("session")),
            Path::new("session.layout.json")
        );
    }

    /// Every mosaic leaf (also inside tabs) has a config, and every config is a leaf.
    #[test]
    fn every_leaf_has_a_config_and_back() {
        fn leaves(node: &Value, configs: &Map<String, Value>, out: &mut Vec<String>) {
            match node {
                Value::String(id) => {
                    out.push(id.clone());
                    if let Some(tabs) = configs[id].get("tabs").and_then(Value::as_array) {
                        for t in tabs {
                            leaves(&t["layout"], configs, out);
                        }
                    }
                }
                Value::Object(o) => {
                    leaves(&o["first"], configs, out);
                    leaves(&o["second"], configs, out);
                }
                other => panic!("not a mosaic node: {other}"),
            }
        }
        for (arms, images) in [
            (vec![Side::Right], true),
            (vec![Side::Right, Side::Left], false),
        ] {
            let mut o = options(arms, &[3.0, 6.5]);
            o.images = images;
            let layout = foxglove_layout(&o);
            let configs = layout["configById"].as_object().unwrap();
            let mut ids = Vec::new();
            leaves(&layout["layout"], configs, &mut ids);
            ids.sort();
            let mut keys: Vec<String> = configs.keys().cloned().collect();
            keys.sort();
            assert_eq!(ids, keys);
            assert_eq!(configs.contains_key("Image!color"), images);
        }
    }
}

//! The session log's contents: what [`McapSink`] writes for each frame, and in which order.
//!
//! Per frame: the colour image (JPEG or raw), the colour calibration, the depth image (as
//! recorded in `camera_depth` with its calibration, or aligned in `camera_color`), the 2-D
//! keypoints, the 3-D skeleton, the transforms (depth camera, each arm's B and A), each
//! assessed arm's ellipsoid scene, each arm's JSON record, the frame's status, and a log line
//! for a frame that was not (fully) assessed. Frames outside `--frames` carry only the
//! calibration and the status.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{DMatrix, Rotation3, Vector3};
use serde::Serialize;

use super::foxglove_msgs as fm;
use super::images::{depth_to_mm_le, JpegEncoder};
use super::{topics, McapSession, SessionEnd, SessionSink, SessionStart, SinkError, SinkOptions};
use crate::assess::Direction;
use crate::camera::Intrinsics;
use crate::manipulability::{Ellipsoid, Tolerance};
use crate::record::{schema, ArmOutcome, FrameRecord, LostNumbers, Status};
use crate::source::{Calibration, RgbdFrame};

/// Latitude bands of the logged pseudo-ellipsoid mesh (264 vertices, 528 triangles): smooth
/// enough on screen at about 14 kB a frame and arm.
const PSEUDO_MESH_BANDS: usize = 12;

/// How images go into the log (`--images`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageLogging {
    /// Colour as JPEG, depth as 16UC1 mm.
    Jpeg,
    /// Colour as raw rgb8, depth as 16UC1 mm.
    Raw,
    /// No images.
    None,
}

/// Which depth image goes into the log, when images are logged (`--depth-image`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthImage {
    /// As recorded, in the depth camera's own frame (`camera_depth`, with its calibration and
    /// transform). The arm stage then aligns depth to colour only around the subject.
    Raw,
    /// Aligned to the colour camera like `rs2::align`, the whole frame every frame (slower).
    Aligned,
}

/// How the session log is written.
#[derive(Debug, Clone, PartialEq)]
pub struct McapSinkOptions {
    /// Image logging.
    pub images: ImageLogging,
    /// Crash-safe log (never seeks; a chunk closed at every flush).
    pub crash_safe: bool,
    /// The session's directions (for the arrows and the arm schema's field names).
    pub directions: Vec<Direction>,
    /// Whether arm messages carry the mobility ellipsoid's fields.
    pub mobility: bool,
    /// Whether arm messages carry the 7-DoF arm's fields.
    pub wrist: bool,
}

/// The session log in MCAP for Foxglove.
pub struct McapSink {
    session: McapSession,
    options: McapSinkOptions,
    calibration: Calibration,
    arm_schema: serde_json::Value,
    status_schema: serde_json::Value,
    /// The colour JPEG encoder, made at the first JPEG frame.
    jpeg: Option<JpegEncoder>,
}

impl McapSink {
    /// Creates the log and writes the session's start metadata.
    pub fn create(
        path: &Path,
        options: McapSinkOptions,
        calibration: &Calibration,
        start: &SessionStart,
    ) -> Result<Self, SinkError> {
        let mut session = McapSession::create(
            path,
            SinkOptions {
                crash_safe: options.crash_safe,
                compress: true,
            },
        )?;
        let mut meta = BTreeMap::new();
        meta.insert("tool".into(), "manipulens".into());
        meta.insert("tool_version".into(), env!("CARGO_PKG_VERSION").into());
        meta.insert("layout_version".into(), topics::LAYOUT_VERSION.into());
        meta.insert("input".into(), start.input.display().to_string());
        meta.insert("options".into(), start.options_json.clone());
        meta.insert("calibration".into(), start.calibration_json.clone());
        meta.insert("pose_backend".into(), start.pose_backend.clone());
        session.write_metadata("manipulens", meta)?;
        let labels: Vec<String> = options.directions.iter().map(|d| d.label.clone()).collect();
        Ok(McapSink {
            session,
            arm_schema: schema::arm_assessment(&labels, options.mobility, options.wrist),
            status_schema: schema::frame_status(),
            options,
            calibration: calibration.clone(),
            jpeg: None,
        })
    }

    fn color_image(&mut self, ns: u64, frame: &RgbdFrame) -> Result<(), SinkError> {
        let c = &frame.color;
        let cam = topics::CAMERA_FRAME;
        match self.options.images {
            ImageLogging::Jpeg => {
                let failed = |message: String| SinkError::Encode {
                    topic: topics::COLOR_IMAGE.into(),
                    message,
                };
                let encoder = match &mut self.jpeg {
                    Some(e) => e,
                    None => self.jpeg.insert(JpegEncoder::new().map_err(failed)?),
                };
                let jpeg = encoder.encode(c.width, c.height, &c.data).map_err(failed)?;
                self.session
                    .write_foxglove(topics::COLOR_IMAGE, ns, &fm::jpeg_image(ns, cam, jpeg))
            }
            ImageLogging::Raw => self.session.write_foxglove(
                topics::COLOR_IMAGE,
                ns,
                &fm::rgb8_image(ns, cam, c.width, c.height, c.data.clone()),
            ),
            ImageLogging::None => Ok(()),
        }
    }

    fn calibration(
        &mut self,
        topic: &str,
        ns: u64,
        frame_id: &str,
        i: &Intrinsics,
    ) -> Result<(), SinkError> {
        // Foxglove knows plumb_bob (Brown-Conrady k1 k2 p1 p2 k3) and rational_polynomial; the
        // RealSense colour models are Brown-Conrady variants with the same coefficient order.
        let msg = fm::calibration(
            ns,
            frame_id,
            i.width,
            i.height,
            i.fx as f64,
            i.fy as f64,
            i.ppx as f64,
            i.ppy as f64,
            "plumb_bob",
            i.coeffs.iter().map(|&c| c as f64).collect(),
        );
        self.session.write_foxglove(topic, ns, &msg)
    }

    /// The depth image: in colour when the capture is aligned or the frame was aligned whole,
    /// else as recorded in the depth camera. Returns whether it was logged as recorded.
    fn depth_image(
        &mut self,
        ns: u64,
        frame: &RgbdFrame,
        record: &FrameRecord,
    ) -> Result<bool, SinkError> {
        let in_color = if self.calibration.depth_aligned_to_color {
            Some(frame.depth.data.as_slice())
        } else {
            record.aligned_depth.as_deref()
        };
        let (frame_id, intr, mm) = match in_color {
            Some(d) => (
                topics::CAMERA_FRAME,
                frame.calibration.color,
                depth_to_mm_le(d, frame.depth.scale),
            ),
            None => (
                topics::DEPTH_FRAME,
                frame.calibration.depth,
                depth_to_mm_le(&frame.depth.data, frame.depth.scale),
            ),
        };
        let raw = in_color.is_none();
        if raw {
            self.calibration(topics::DEPTH_CALIBRATION, ns, frame_id, &intr)?;
        }
        self.session.write_foxglove(
            topics::DEPTH_IMAGE,
            ns,
            &fm::depth_mm_image(ns, frame_id, intr.width, intr.height, mm),
        )?;
        Ok(raw)
    }

    fn transforms(
        &mut self,
        ns: u64,
        frame: &RgbdFrame,
        record: &FrameRecord,
        depth_raw: bool,
    ) -> Result<(), SinkError> {
        let cam = topics::CAMERA_FRAME;
        let mut items: Vec<(String, Vector3<f64>, Rotation3<f64>)> = Vec::new();
        if depth_raw {
            let e = &frame.calibration.depth_to_color;
            items.push((
                topics::DEPTH_FRAME.to_string(),
                e.translation_vector(),
                Rotation3::from_matrix_unchecked(e.rotation_matrix()),
            ));
        }
        for arm in &record.arms {
            if let Some(g) = &arm.geometry {
                let side = arm.record.side.as_str();
                items.push((topics::torso_frame(side), g.shoulder_c, g.torso_rotation));
                items.push((
                    topics::assessment_frame(side),
                    g.shoulder_c,
                    g.assessment_rotation,
                ));
            }
        }
        if items.is_empty() {
            return Ok(());
        }
        let items: Vec<_> = items
            .iter()
            .map(|(child, t, r)| (cam, child.as_str(), *t, *r))
            .collect();
        self.session
            .write_foxglove(topics::TRANSFORMS, ns, &fm::frame_transforms(ns, &items))
    }

    /// Ellipsoid, pseudo-ellipsoid and direction arrows in the arm's frame A, on the wrist.
    fn ellipsoid(&mut self, ns: u64, arm: &ArmOutcome) -> Result<(), SinkError> {
        let (Some(g), Some(n)) = (&arm.geometry, &arm.record.numbers) else {
            return Ok(());
        };
        let side = arm.record.side.as_str();
        let wrist_a = g.assessment_rotation.inverse() * (g.wrist_c - g.shoulder_c);
        let axes: [[f64; 3]; 3] =
            [0, 1, 2].map(|i| [n.axes_a[3 * i], n.axes_a[3 * i + 1], n.axes_a[3 * i + 2]]);
        let axes_cols = DMatrix::from_fn(3, 3, |r, c| axes[c][r]);
        let Ok(ell_a) = Ellipsoid::from_principal(&axes_cols, &n.radii, Tolerance::default())
        else {
            return Ok(());
        };
        let Ok(mesh) = ell_a.pseudo_mesh(PSEUDO_MESH_BANDS, [wrist_a.x, wrist_a.y, wrist_a.z])
        else {
            return Ok(());
        };
        let frame_id = topics::assessment_frame(side);
        let view = fm::EllipsoidView {
            id: side,
            frame_id: &frame_id,
            wrist: wrist_a,
            radii: n.radii,
            axes,
            pseudo_mesh: &mesh,
            directions: self
                .options
                .directions
                .iter()
                .zip(&n.directions)
                .map(|(d, r)| (d.vector_a, r.r, r.l))
                .collect(),
        };
        self.session.write_foxglove(
            &topics::arm_topic(side, "ellipsoid"),
            ns,
            &fm::ellipsoid_scene(ns, &view),
        )
    }
}

impl SessionSink for McapSink {
    fn frame(&mut self, frame: &RgbdFrame, record: &FrameRecord) -> Result<(), SinkError> {
        let ns = record.time_ns;
        let images =
            self.options.images != ImageLogging::None && !record.is_skipped() && !record.is_lost();
        if images {
            self.color_image(ns, frame)?;
        }
        self.calibration(
            topics::COLOR_CALIBRATION,
            ns,
            topics::CAMERA_FRAME,
            &frame.calibration.color,
        )?;
        let depth_raw = if images {
            self.depth_image(ns, frame, record)?
        } else {
            false
        };
        if let Some(body) = &record.body {
            let k: Vec<[f64; 3]> = body
                .keypoints
                .iter()
                .map(|k| {
                    let c = if k.is_present() {
                        k.confidence as f64
                    } else {
                        0.0
                    };
                    [k.x as f64, k.y as f64, c]
                })
                .collect();
            self.session.write_foxglove(
                topics::KEYPOINTS_2D,
                ns,
                &fm::keypoint_annotations(ns, &k),
            )?;
        }
        if let Some(s) = &record.skeleton {
            self.session.write_foxglove(
                topics::SKELETON_3D,
                ns,
                &fm::skeleton_scene(ns, topics::CAMERA_FRAME, &s.vectors()),
            )?;
        }
        self.transforms(ns, frame, record, depth_raw)?;
        for arm in &record.arms {
            self.ellipsoid(ns, arm)?;
            if let Some(cloud) = &arm.cloud {
                self.session.write_foxglove(
                    &topics::arm_topic(arm.record.side.as_str(), "points"),
                    ns,
                    &fm::arm_cloud(ns, topics::CAMERA_FRAME, cloud),
                )?;
            }
        }
        for arm in &record.arms {
            let topic = topics::arm_topic(arm.record.side.as_str(), "assessment");
            self.session.write_json(
                &topic,
                schema::ARM_ASSESSMENT,
                &self.arm_schema,
                ns,
                &arm.record.to_json(),
            )?;
        }
        let s = &record.status;
        let lost = record.is_lost().then_some(LostNumbers {
            color_frame_number: frame.color_frame_number,
            depth_frame_number: frame.depth_frame_number,
        });
        self.session.write_json(
            topics::FRAME_STATUS,
            schema::FRAME_STATUS,
            &self.status_schema,
            ns,
            &s.to_json_with(lost),
        )?;
        if s.status != Status::Assessed && s.status != Status::Skipped {
            let level = if s.status == Status::Partial {
                fm::LogLevel::Info
            } else {
                fm::LogLevel::Warning
            };
            let line = format!("frame {}: {} {}", s.frame, s.status.name(), s.reason);
            self.session
                .write_foxglove(topics::LOG, ns, &fm::log_line(ns, level, &line))?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), SinkError> {
        self.session.flush()
    }

    fn finish(&mut self, end: &SessionEnd) -> Result<(), SinkError> {
        let mut m = BTreeMap::new();
        m.insert("frames_in".into(), end.frames_in.to_string());
        m.insert(
            "world_up_source".into(),
            end.world_up_source.name().to_string(),
        );
        let counts = serde_json::to_string(&end.status_counts).map_err(|e| SinkError::Encode {
            topic: "manipulens.end".into(),
            message: e.to_string(),
        })?;
        m.insert("status_counts".into(), counts);
        m.insert("interrupted".into(), end.interrupted.to_string());
        if let Some(e) = &end.input_error {
            m.insert("input_error".into(), e.clone());
        }
        if !end.damage.is_empty() {
            let damage = serde_json::to_string(&end.damage).map_err(|e| SinkError::Encode {
                topic: "manipulens.end".into(),
                message: e.to_string(),
            })?;
            m.insert("damage".into(), damage);
        }
        m.insert("input_sha256".into(), end.input_sha256.clone());
        let lengths = serde_json::to_string(&end.arm_lengths).map_err(|e| SinkError::Encode {
            topic: "manipulens.end".into(),
            message: e.to_string(),
        })?;
        m.insert("arm_lengths".into(), lengths);
        self.session.write_metadata("manipulens.end", m)?;
        self.session.finish()
    }
}

//! Builders of Foxglove well-known messages from manipulens data.
//!
//! Conventions that Foxglove relies on (see the MCAP/Foxglove notes of the project):
//! `SpherePrimitive.size` is the diameter per axis (2·rᵢ) with the principal axes as the pose
//! rotation; `CameraCalibration.frame_id` equals the image's; annotation timestamps equal the
//! image's so they stay in sync.

use foxglove::messages::{
    self as fg, line_primitive, log, points_annotation, ArrowPrimitive, CameraCalibration, Color,
    CompressedImage, FrameTransform, FrameTransforms, ImageAnnotations, LinePrimitive, Point2,
    Point3, PointsAnnotation, Pose, Quaternion, RawImage, SceneEntity, SceneUpdate,
    SpherePrimitive, Timestamp, TriangleListPrimitive,
};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::manipulability::TriangleMesh;

/// BODY-25 limbs drawn as the skeleton: OpenPose's limb pairs without the two ear–shoulder
/// pairs, which OpenPose uses for assembly but does not draw.
pub fn body25_limbs() -> impl Iterator<Item = (usize, usize)> {
    crate::pose::openpose_decode::PAIRS
        .iter()
        .copied()
        .filter(|p| !matches!(p, (2, 17) | (5, 18)))
}

/// Colour of an arm segment's points in the point cloud (RGBA).
pub fn segment_color(s: crate::arm::segment::ArmSegment) -> [u8; 4] {
    use crate::arm::segment::ArmSegment::*;
    match s {
        UpperArm => [230, 80, 60, 255],
        Forearm => [60, 170, 90, 255],
        Hand => [70, 110, 230, 255],
    }
}

/// The points an arm fit used, in `frame_id`, coloured by segment ([`segment_color`]):
/// x, y, z as f32 and red, green, blue, alpha as u8, 16 bytes per point.
pub fn arm_cloud(ns: u64, frame_id: &str, cloud: &crate::arm::ArmCloud) -> fg::PointCloud {
    use fg::packed_element_field::NumericType;
    let field = |name: &str, offset: u32, t: NumericType| fg::PackedElementField {
        name: name.into(),
        offset,
        r#type: t as i32,
    };
    let mut data = Vec::with_capacity(cloud.points.len() * 16);
    for (p, s) in cloud.points.iter().zip(&cloud.segments) {
        for v in p {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&segment_color(*s));
    }
    fg::PointCloud {
        timestamp: Some(timestamp(ns)),
        frame_id: frame_id.into(),
        pose: Some(Pose {
            position: Some(fg::Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            }),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }),
        }),
        point_stride: 16,
        fields: vec![
            field("x", 0, NumericType::Float32),
            field("y", 4, NumericType::Float32),
            field("z", 8, NumericType::Float32),
            field("red", 12, NumericType::Uint8),
            field("green", 13, NumericType::Uint8),
            field("blue", 14, NumericType::Uint8),
            field("alpha", 15, NumericType::Uint8),
        ],
        data: data.into(),
    }
}

/// Nanoseconds → Foxglove timestamp.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// Colour used for the ellipsoid (r) everywhere.
pub fn r_color() -> Color {
    color(0.95, 0.45, 0.1, 0.35)
}

/// Colour used for the pseudo-ellipsoid (l) everywhere.
pub fn l_color() -> Color {
    color(0.1, 0.55, 0.95, 0.45)
}

fn v3(v: &Vector3<f64>) -> fg::Vector3 {
    fg::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quat(r: &Rotation3<f64>) -> Quaternion {
    let q = UnitQuaternion::from_rotation_matrix(r);
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn pose(position: Vector3<f64>, rotation: &Rotation3<f64>) -> Pose {
    Pose {
        position: Some(v3(&position)),
        orientation: Some(quat(rotation)),
    }
}

/// A JPEG colour image.
pub fn jpeg_image(ns: u64, frame_id: &str, jpeg: Vec<u8>) -> CompressedImage {
    CompressedImage {
        timestamp: Some(timestamp(ns)),
        frame_id: frame_id.into(),
        data: jpeg.into(),
        format: "jpeg".into(),
    }
}

/// An RGB8 colour image.
pub fn rgb8_image(ns: u64, frame_id: &str, width: u32, height: u32, rgb: Vec<u8>) -> RawImage {
    RawImage {
        timestamp: Some(timestamp(ns)),
        frame_id: frame_id.into(),
        width,
        height,
        encoding: "rgb8".into(),
        step: 3 * width,
        data: rgb.into(),
    }
}

/// A depth image in millimetres (16UC1): `mm_le` holds the pixels as little-endian bytes.
pub fn depth_mm_image(
    ns: u64,
    frame_id: &str,
    width: u32,
    height: u32,
    mm_le: bytes::Bytes,
) -> RawImage {
    RawImage {
        timestamp: Some(timestamp(ns)),
        frame_id: frame_id.into(),
        width,
        height,
        encoding: "16UC1".into(),
        step: 2 * width,
        data: mm_le,
    }
}

/// Pinhole calibration (K, P) with distortion coefficients as ROS/Foxglove expect.
#[allow(clippy::too_many_arguments)]
pub fn calibration(
    ns: u64,
    frame_id: &str,
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion_model: &str,
    d: Vec<f64>,
) -> CameraCalibration {
    CameraCalibration {
        timestamp: Some(timestamp(ns)),
        frame_id: frame_id.into(),
        width,
        height,
        distortion_model: distortion_model.into(),
        d,
        k: vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }
}

/// 25 keypoints (pixel x, y, confidence; confidence 0 = missing) and the skeleton between
/// present ones, for drawing on the colour image.
pub fn keypoint_annotations(ns: u64, keypoints: &[[f64; 3]]) -> ImageAnnotations {
    let present = |i: usize| keypoints.get(i).is_some_and(|k| k[2] > 0.0);
    let pt = |i: usize| Point2 {
        x: keypoints[i][0],
        y: keypoints[i][1],
    };
    let points: Vec<Point2> = (0..keypoints.len())
        .filter(|&i| present(i))
        .map(pt)
        .collect();
    let mut lines = Vec::new();
    for (a, b) in body25_limbs() {
        if present(a) && present(b) {
            lines.push(pt(a));
            lines.push(pt(b));
        }
    }
    ImageAnnotations {
        timestamp: Some(timestamp(ns)),
        points: vec![
            PointsAnnotation {
                timestamp: Some(timestamp(ns)),
                r#type: points_annotation::Type::LineList as i32,
                points: lines,
                outline_color: Some(color(0.2, 0.9, 0.3, 1.0)),
                thickness: 2.0,
                ..Default::default()
            },
            PointsAnnotation {
                timestamp: Some(timestamp(ns)),
                r#type: points_annotation::Type::Points as i32,
                points,
                outline_color: Some(color(1.0, 0.2, 0.2, 1.0)),
                thickness: 6.0,
                ..Default::default()
            },
        ],
        ..Default::default()
    }
}

/// The 3-D skeleton (points in metres in `frame_id`; `None` = missing) as line segments.
pub fn skeleton_scene(ns: u64, frame_id: &str, points: &[Option<Vector3<f64>>]) -> SceneUpdate {
    let mut segs = Vec::new();
    for (a, b) in body25_limbs() {
        if let (Some(Some(p)), Some(Some(q))) = (points.get(a), points.get(b)) {
            segs.push(Point3 {
                x: p.x,
                y: p.y,
                z: p.z,
            });
            segs.push(Point3 {
                x: q.x,
                y: q.y,
                z: q.z,
            });
        }
    }
    SceneUpdate {
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(ns)),
            frame_id: frame_id.into(),
            id: "skeleton".into(),
            lines: vec![LinePrimitive {
                r#type: line_primitive::Type::LineList as i32,
                pose: Some(pose(Vector3::zeros(), &Rotation3::identity())),
                thickness: 0.01,
                points: segs,
                color: Some(color(0.2, 0.9, 0.3, 1.0)),
                ..Default::default()
            }],
            ..Default::default()
        }],
        ..Default::default()
    }
}

/// What the ellipsoid view shows for one arm, all in the arm's assessment frame A.
pub struct EllipsoidView<'a> {
    /// Entity id prefix, e.g. "right".
    pub id: &'a str,
    /// Frame id of A.
    pub frame_id: &'a str,
    /// Wrist position in A (the ellipsoid's centre).
    pub wrist: Vector3<f64>,
    /// Principal radii, descending.
    pub radii: [f64; 3],
    /// Principal axes in A, right-handed.
    pub axes: [[f64; 3]; 3],
    /// Pseudo-ellipsoid surface in A (already centred on the wrist).
    pub pseudo_mesh: &'a TriangleMesh,
    /// Per direction: unit vector in A, r, l.
    pub directions: Vec<([f64; 3], f64, f64)>,
}

/// Ellipsoid (sphere primitive, diameters 2·rᵢ), pseudo-ellipsoid (triangle list) and one
/// arrow per direction whose length is l (blue) with a thin arrow of length r (orange).
pub fn ellipsoid_scene(ns: u64, view: &EllipsoidView) -> SceneUpdate {
    let rot =
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&view.axes.map(Vector3::from)));
    let size = fg::Vector3 {
        x: 2.0 * view.radii[0],
        y: 2.0 * view.radii[1],
        z: 2.0 * view.radii[2],
    };
    // Indexed: each vertex once (a triangle soup would repeat it ~6 times and make the mesh
    // most of a log's bytes).
    let mesh = view.pseudo_mesh;
    let tri_points: Vec<Point3> = mesh
        .vertices
        .iter()
        .map(|v| Point3 {
            x: v[0],
            y: v[1],
            z: v[2],
        })
        .collect();
    let tri_indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let arrow = |dir: [f64; 3], len: f64, diameter: f64, c: Color| {
        let d = Vector3::from(dir);
        let orient = UnitQuaternion::rotation_between(&Vector3::x(), &d).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
        });
        ArrowPrimitive {
            pose: Some(Pose {
                position: Some(v3(&view.wrist)),
                orientation: Some(Quaternion {
                    x: orient.i,
                    y: orient.j,
                    z: orient.k,
                    w: orient.w,
                }),
            }),
            shaft_length: (len * 0.8).max(1e-4),
            shaft_diameter: diameter,
            head_length: (len * 0.2).max(1e-4),
            head_diameter: diameter * 2.5,
            color: Some(c),
        }
    };
    let mut arrows = Vec::new();
    for &(dir, r, l) in &view.directions {
        arrows.push(arrow(dir, l, 0.006, color(0.1, 0.55, 0.95, 1.0)));
        arrows.push(arrow(dir, r, 0.003, color(0.95, 0.45, 0.1, 1.0)));
    }
    let entity = |id: String| SceneEntity {
        timestamp: Some(timestamp(ns)),
        frame_id: view.frame_id.into(),
        id,
        ..Default::default()
    };
    SceneUpdate {
        entities: vec![
            SceneEntity {
                spheres: vec![SpherePrimitive {
                    pose: Some(pose(view.wrist, &rot)),
                    size: Some(size),
                    color: Some(r_color()),
                }],
                ..entity(format!("{}/ellipsoid", view.id))
            },
            SceneEntity {
                triangles: vec![TriangleListPrimitive {
                    pose: Some(pose(Vector3::zeros(), &Rotation3::identity())),
                    points: tri_points,
                    indices: tri_indices,
                    color: Some(l_color()),
                    ..Default::default()
                }],
                ..entity(format!("{}/pseudo_ellipsoid", view.id))
            },
            SceneEntity {
                arrows,
                ..entity(format!("{}/directions", view.id))
            },
        ],
        ..Default::default()
    }
}

/// A set of transforms `parent → child` (translation, rotation: `p_parent = R p_child + t`).
pub fn frame_transforms(
    ns: u64,
    items: &[(&str, &str, Vector3<f64>, Rotation3<f64>)],
) -> FrameTransforms {
    FrameTransforms {
        transforms: items
            .iter()
            .map(|(parent, child, t, r)| FrameTransform {
                timestamp: Some(timestamp(ns)),
                parent_frame_id: (*parent).into(),
                child_frame_id: (*child).into(),
                translation: Some(v3(t)),
                rotation: Some(quat(r)),
            })
            .collect(),
    }
}

/// Log severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogLevel {
    /// Informational.
    Info,
    /// Something was skipped or degraded.
    Warning,
    /// Processing failed.
    Error,
}

/// A `foxglove.Log` line.
pub fn log_line(ns: u64, level: LogLevel, message: &str) -> fg::Log {
    let level = match level {
        LogLevel::Info => log::Level::Info,
        LogLevel::Warning => log::Level::Warning,
        LogLevel::Error => log::Level::Error,
    };
    fg::Log {
        timestamp: Some(timestamp(ns)),
        level: level as i32,
        message: message.into(),
        name: "manipulens".into(),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manipulability::Ellipsoid;

    #[test]
    fn the_logged_pseudo_ellipsoid_is_the_mesh_indexed() {
        let j = Matrix3::new(0.3, 0.1, 0.0, 0.0, 0.25, 0.05, 0.02, 0.0, 0.1);
        let ell = Ellipsoid::from_jacobian3(&j).unwrap();
        let mesh = ell.pseudo_mesh(12, [0.1, 0.2, 0.3]).unwrap();
        let view = EllipsoidView {
            id: "right",
            frame_id: "assessment_right",
            wrist: Vector3::new(0.1, 0.2, 0.3),
            radii: [0.3, 0.2, 0.1],
            axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            pseudo_mesh: &mesh,
            directions: vec![],
        };
        let scene = ellipsoid_scene(5, &view);
        let tri = &scene.entities[1].triangles[0];
        assert_eq!(tri.points.len(), mesh.vertices.len());
        assert_eq!(tri.indices.len(), 3 * mesh.triangles.len());
        for (t, idx) in mesh.triangles.iter().zip(tri.indices.chunks(3)) {
            for (&vi, &li) in t.iter().zip(idx) {
                let (v, p) = (mesh.vertices[vi as usize], &tri.points[li as usize]);
                assert_eq!([p.x, p.y, p.z], v);
            }
        }
        let mut bytes = Vec::new();
        foxglove::Encode::encode(&scene, &mut bytes).unwrap();
        assert!(
            bytes.len() < 20_000,
            "{} bytes per arm and frame",
            bytes.len()
        );
    }
}

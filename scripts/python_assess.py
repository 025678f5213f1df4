#!/usr/bin/env python3
"""An independent Python implementation of `manipulens assess CAPTURE -o OUT --arm right
--images jpeg`, written the way a careful Python user would write it, for the side-by-side
throughput comparison (scripts/bench_python_vs_rust.sh). It shares no code with manipulens.

    python3 scripts/python_assess.py CAPTURE.bag -o out.mcap [--frames A:B] [--model reduced|full]

Per frame:
  1. pyrealsense2 pipeline playback of the .bag (`enable_device_from_file(repeat_playback=False)`,
     `set_real_time(False)`: every frameset is delivered, none dropped for being late; rs.pipeline
     itself drops the file's first frameset), depth aligned to colour with `rs.align(rs.stream.color)`.
  2. BlazePose GHUM full landmark model (models/blazepose_landmark_full.onnx) on onnxruntime (CPU):
     a rotated square ROI warped to 256x256 with cv2.warpAffine (bilinear, zero border), RGB float
     in [0, 1]; landmarks mapped back through the ROI's affine map; confidence = sigmoid(visibility).
     Next ROI from auxiliary landmarks 33 (centre) and 34: side = 2|34-33|*1.25, 34 straight up.
     Acquisition (first frame, or presence < 0.5): the whole image letterboxed, re-cropped twice
     from its own auxiliary landmarks (manipulens also tries tiles; this script does not).
  3. 3-D keypoints: median of the nonzero aligned depth in a 5x5 window, rs2_deproject_pixel_to_point
     with the colour intrinsics (shoulders, right elbow, right wrist, neck, mid-hip).
  4. Torso frame B, assessment frame A (world up: mean accelerometer over the first second,
     rotated into the colour camera with librealsense's accel->colour extrinsic, or the
     depth->colour one when the file has none, as manipulens; upright camera when the capture
     has no accelerometer), joint angles q1..q4 (docs/CONVENTIONS.md), the wrist
     Jacobian (reduced 3x3 as manipulens's default, or full 3x4), Lambda = J J^T, eigh, and for
     clock hours 3..9: r, l, delta_r = 0.1/r, delta_l = 0.1/l. Segment lengths: running per-session
     medians of the measured lengths.
  5. MCAP (python `mcap` writer, its defaults: zstd chunks of 1 MiB) with foxglove protobuf
     schemas: colour JPEG (cv2.imencode, quality 85 as manipulens) on /camera/color/image, its
     calibration, the aligned depth 16UC1 mm on /camera/depth/image, 2-D keypoints
     (ImageAnnotations), 3-D skeleton and ellipsoid (SceneUpdate), /tf, and JSON messages
     /arm/right/assessment and /frame/status.

onnxruntime session: the defaults a careful user keeps -- SessionOptions() with
graph_optimization_level = ORT_ENABLE_ALL (also ORT's default), intra_op_num_threads = 0 (ORT's
default: one thread per physical core, spinning workers), CPUExecutionProvider. --threads N
overrides intra_op_num_threads.

Frames before world up is decided (the first second) are held and assessed once it is, so every
frame uses the same up. The script is single-threaded Python apart from onnxruntime's and
librealsense's own threads.

Prints at the end one JSON line: frames, assessed, wall_s (playback start to MCAP closed, model
load excluded, as manipulens's "seconds"), fps, process_wall_s, cpu_s (getrusage RUSAGE_SELF
user+sys, the whole process), cpu_ms_per_frame, peak_rss_mb (ru_maxrss).

Needs (pinned as in scripts/bench_python_vs_rust.sh): pyrealsense2==2.57.7.10387 numpy==2.2.6
onnxruntime==1.31.1 opencv-python-headless==4.12.0.88 mcap==1.6.0 mcap-protobuf-support==0.6.0
foxglove-schemas-protobuf==0.4.0.
"""
import argparse
import importlib.metadata
import json
import math
import os
import resource
import sys
import time
import warnings

T_PROCESS = time.perf_counter()

import cv2
import numpy as np
import onnxruntime as ort
import pyrealsense2 as rs
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import Writer
from mcap_protobuf.schema import register_schema

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL = os.path.join(ROOT, "models", "blazepose_landmark_full.onnx")
SIZE = 256
PRESENCE_THRESHOLD = 0.5
ROI_SCALE = 1.25
REFINE = 2
HOURS = np.arange(3, 10, dtype=np.float64)
DISPLACEMENT = 0.1
DEPTH_WINDOW = 5
# BlazePose landmark indices.
L_SH, R_SH, L_EL, R_EL, L_WR, R_WR, L_HIP, R_HIP = 11, 12, 13, 14, 15, 16, 23, 24
# Connections drawn on the image (BlazePose topology, body only).
EDGES = [(11, 12), (11, 13), (13, 15), (12, 14), (14, 16), (11, 23), (12, 24), (23, 24),
         (23, 25), (25, 27), (24, 26), (26, 28), (0, 2), (0, 5), (2, 7), (5, 8)]
EDGE_IDX = np.array(EDGES).ravel()


# ----------------------------------------------------------------------------------------------
# BlazePose: ROI, crop, inference, back-mapping, tracking
# ----------------------------------------------------------------------------------------------
def letterbox_roi(w, h):
    return (w * 0.5, h * 0.5, float(max(w, h)), 0.0)  # centre x, y (corner coords), side, rotation


def roi_from_alignment(c, s):
    dx, dy = s[0] - c[0], s[1] - c[1]
    half = math.hypot(dx, dy)
    if not (math.isfinite(half) and half > 1e-3 and math.isfinite(c[0]) and math.isfinite(c[1])):
        return None
    return (float(c[0]), float(c[1]), 2.0 * half * ROI_SCALE, math.atan2(dx, -dy))


def crop_matrix(roi):
    """2x3 map from crop pixel index to source pixel index (for WARP_INVERSE_MAP)."""
    cx, cy, side, rot = roi
    s, c = math.sin(rot), math.cos(rot)
    k = side / SIZE
    off = 0.5 - SIZE * 0.5
    tx = cx + k * (c * off - s * off) - 0.5
    ty = cy + k * (s * off + c * off) - 0.5
    return np.array([[k * c, -k * s, tx], [k * s, k * c, ty]])


class BlazePose:
    def __init__(self, path, threads):
        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.intra_op_num_threads = threads  # 0 = ORT's default
        self.sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        self.track = None

    def run(self, rgb, roi):
        crop = cv2.warpAffine(rgb, crop_matrix(roi), (SIZE, SIZE),
                              flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        x = crop.astype(np.float32)[None]
        x *= 1.0 / 255.0
        lm, presence = self.sess.run(["Identity", "Identity_1"], {"input_1": x})
        lm = lm.reshape(39, 5)
        cx, cy, side, rot = roi
        s, c = math.sin(rot), math.cos(rot)
        n = (lm[:, :2].astype(np.float64) / SIZE - 0.5) * side
        pts = np.empty((39, 2))
        pts[:, 0] = cx + c * n[:, 0] - s * n[:, 1]
        pts[:, 1] = cy + s * n[:, 0] + c * n[:, 1]  # corner-based image pixels
        vis = 1.0 / (1.0 + np.exp(-lm[:, 3].astype(np.float64)))
        p = float(presence.ravel()[0])
        return pts, vis, (p if math.isfinite(p) else 0.0)

    def estimate(self, rgb):
        """(points in the centre pixel convention, visibility, presence) or None."""
        h, w = rgb.shape[:2]
        if self.track is not None:
            pts, vis, p = self.run(rgb, self.track)
            if p >= PRESENCE_THRESHOLD:
                self.track = roi_from_alignment(pts[33], pts[34])
                return pts - 0.5, vis, p
            self.track = None
        pts, vis, p = self.run(rgb, letterbox_roi(w, h))
        if p < PRESENCE_THRESHOLD:
            return None
        for _ in range(REFINE):
            roi = roi_from_alignment(pts[33], pts[34])
            if roi is None:
                break
            pts, vis, p = self.run(rgb, roi)
            if p < PRESENCE_THRESHOLD:
                return None
        self.track = roi_from_alignment(pts[33], pts[34])
        return pts - 0.5, vis, p


# ----------------------------------------------------------------------------------------------
# Geometry: deprojection, frames, arm model, manipulability
# ----------------------------------------------------------------------------------------------
def lift(depth_mm, uv, intr, scale):
    """3-D points (camera frame, m) of pixels uv (N x 2) from the median nonzero depth of a
    5x5 window; NaN where there is no depth."""
    h, w = depth_mm.shape
    r = DEPTH_WINDOW // 2
    ij = np.rint(uv).astype(np.int64)
    off = np.arange(-r, r + 1)
    us = np.clip(ij[:, 0, None, None] + off[None, None, :], 0, w - 1)
    vs = np.clip(ij[:, 1, None, None] + off[None, :, None], 0, h - 1)
    win = depth_mm[vs, us].reshape(len(uv), -1).astype(np.float64)
    win[win == 0] = np.nan
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    out = np.full((len(uv), 3), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
        z = np.nanmedian(win, axis=1) * scale
    for k in range(len(uv)):
        if inside[k] and np.isfinite(z[k]) and z[k] > 0:
            out[k] = rs.rs2_deproject_pixel_to_point(intr, [float(uv[k, 0]), float(uv[k, 1])], float(z[k]))
    return out


def unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else None


def torso_frame(neck, midhip, lsh, rsh, up):
    z = unit(neck - midhip) if np.all(np.isfinite(midhip)) and np.all(np.isfinite(neck)) else None
    if z is None:
        z = up
    y = lsh - rsh
    y = unit(y - (y @ z) * z)
    if y is None:
        return None
    return np.column_stack([np.cross(y, z), y, z])  # columns: x_B, y_B, z_B in C


def assessment_frame(up, lsh, rsh):
    y = lsh - rsh
    y = unit(y - (y @ up) * up)
    if y is None:
        return None
    return np.column_stack([np.cross(y, up), y, up])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


M_RIGHT = -1.0  # m of docs/CONVENTIONS.md


def joint_angles(S, E, W, prev):
    u, f = unit(E - S), unit(W - E)
    if u is None or f is None:
        return None
    m = M_RIGHT
    q2 = math.asin(max(-1.0, min(1.0, u[0])))
    q1_undef = math.sqrt(max(0.0, 1 - u[0] * u[0])) < 1e-3
    q1 = prev[0] if q1_undef else math.atan2(m * u[1], -u[2])
    q4 = math.acos(max(-1.0, min(1.0, float(u @ f))))
    q3_undef = math.sin(q4) < 1e-3
    if q3_undef:
        q3 = prev[2]
    else:
        fp = (rx(m * q1) @ ry(-q2)).T @ f
        q3 = math.atan2(-m * fp[1], fp[0])
    return np.array([q1, q2, q3, q4]), q1_undef, q3_undef


def jacobian(q, lu, lf, reduced):
    m = M_RIGHT
    if reduced:
        q = np.array([q[0], q[1], 0.0, q[3]])
    r1 = rx(m * q[0])
    r12 = r1 @ ry(-q[1])
    r123 = r12 @ rz(-m * q[2])
    r1234 = r123 @ ry(-q[3])
    down = np.array([0.0, 0.0, -1.0])
    elbow = r123 @ down * lu
    wrist = elbow + r1234 @ down * lf
    axes = np.stack([[1.0, 0, 0], r1[:, 1], r12[:, 2], r123[:, 1]])
    signs = np.array([m, -1.0, -m, -1.0])
    pivots = np.stack([np.zeros(3), np.zeros(3), np.zeros(3), elbow])
    J = (np.cross(axes, wrist - pivots) * signs[:, None]).T  # 3 x 4
    return J[:, [0, 1, 3]] if reduced else J


def manipulability(J, nu_b):
    """Eigen-decomposition of Lambda = J J^T and r, l along the columns of nu_b (3 x K)."""
    lam, V = np.linalg.eigh(J @ J.T)
    lam = np.clip(lam, 0.0, None)
    tol = 1e-12 * lam.max() if lam.max() > 0 else 0.0
    ok = lam > tol
    C2 = (V.T @ nu_b) ** 2
    with np.errstate(divide="ignore"):
        inv = np.where(ok, 1.0 / np.where(ok, lam, 1.0), 0.0)
        r = 1.0 / np.sqrt((C2 * inv[:, None]).sum(axis=0))
    leans = ((~ok)[:, None] & (np.sqrt(C2) > 1e-8)).any(axis=0)
    r[leans] = 0.0
    l = np.sqrt((C2 * lam[:, None]).sum(axis=0))
    return lam, V, r, l, int(ok.sum())


def quat(R):
    """Rotation matrix -> (x, y, z, w)."""
    t = np.trace(R)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        return ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2
    q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
    q[i] = 0.25 * s
    q[j] = (R[j, i] + R[i, j]) / s
    q[k] = (R[k, i] + R[i, k]) / s
    return tuple(q)


def pose_msg(p, R):
    x, y, z, w = quat(R)
    return Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(x=x, y=y, z=z, w=w))


# ----------------------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------------------
class Log:
    def __init__(self, path):
        self.f = open(path, "wb")
        self.w = Writer(self.f)  # mcap defaults: zstd, 1 MiB chunks, CRCs, all indexes
        self.w.start(profile="", library="manipulens python reference")
        self.channels = {}

    def _channel(self, topic, schema_fn, encoding):
        ch = self.channels.get(topic)
        if ch is None:
            ch = self.w.register_channel(topic=topic, message_encoding=encoding, schema_id=schema_fn())
            self.channels[topic] = ch
        return ch

    def pb(self, topic, msg, ns):
        ch = self._channel(topic, lambda: register_schema(self.w, type(msg)), "protobuf")
        self.w.add_message(channel_id=ch, log_time=ns, publish_time=ns, data=msg.SerializeToString())

    def js(self, topic, name, obj, ns):
        schema = lambda: self.w.register_schema(
            name=name, encoding="jsonschema", data=json.dumps({"type": "object", "title": name}).encode())
        ch = self._channel(topic, schema, "json")
        self.w.add_message(channel_id=ch, log_time=ns, publish_time=ns, data=json.dumps(obj).encode())

    def close(self):
        self.w.finish()
        self.f.close()


def stamp(ns):
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def calibration_msg(ns, intr):
    fx, fy, cx, cy = intr.fx, intr.fy, intr.ppx, intr.ppy
    return CameraCalibration(
        timestamp=stamp(ns), frame_id="camera_color", width=intr.width, height=intr.height,
        distortion_model="plumb_bob", D=list(intr.coeffs),
        K=[fx, 0, cx, 0, fy, cy, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
        P=[fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0])


WHITE = Color(r=1, g=1, b=1, a=1)
RED = Color(r=1, g=0.2, b=0.2, a=1)
ELLIPSOID_COLOR = Color(r=0.2, g=0.6, b=1, a=0.4)


def keypoints_msg(ns, pts, vis):
    ts = stamp(ns)
    lines = PointsAnnotation(timestamp=ts, type=PointsAnnotation.LINE_LIST, outline_color=WHITE, thickness=2,
                             points=[Point2(x=x, y=y) for x, y in pts[EDGE_IDX]])
    dots = PointsAnnotation(timestamp=ts, type=PointsAnnotation.POINTS, outline_color=RED, thickness=4,
                            points=[Point2(x=x, y=y) for x, y in pts[:33]])
    return ImageAnnotations(points=[lines, dots])


# ----------------------------------------------------------------------------------------------
# Main loop
# ----------------------------------------------------------------------------------------------
class Assessor:
    """Per-frame assessment of the right arm: holds frames until world up is decided."""

    def __init__(self, log, reduced, depth_to_color):
        self.log = log
        self.reduced = reduced
        self.depth_to_color = depth_to_color
        self.prev_q = np.zeros(4)
        self.upper, self.fore = [], []
        self.up = None
        self.up_source = None
        self.accel = []  # (ms, xyz) until up is decided
        self.pending = []
        self.assessed = 0
        a = np.radians(30.0 * HOURS)
        self.cos_h, self.sin_h = np.cos(a), np.sin(a)

    def accel_sample(self, ms, xyz, accel_to_color, frames_seen):
        if self.up is not None:
            return
        if xyz is not None:
            self.accel.append((ms, xyz))
        if self.accel and (self.accel[-1][0] - self.accel[0][0] >= 1000.0 or frames_seen >= 30):
            t0 = self.accel[0][0]
            mean = np.mean([x for t, x in self.accel if t - t0 <= 1000.0], axis=0)
            self.up = unit(accel_to_color @ mean)
            self.up_source = "accelerometer"
        elif not self.accel and frames_seen >= 2:
            self.up, self.up_source = np.array([0.0, -1.0, 0.0]), "camera_upright"
        if self.up is not None:
            for item in self.pending:
                self.assess(*item)
            self.pending = []

    def frame(self, idx, ns, kp3):
        if self.up is None:
            self.pending.append((idx, ns, kp3))
        else:
            self.assess(idx, ns, kp3)

    def finish(self):
        if self.pending:
            self.up, self.up_source = (np.array([0.0, -1.0, 0.0]), "camera_upright") if not self.accel else (
                unit(np.mean([x for _, x in self.accel], axis=0)), "accelerometer")
            for item in self.pending:
                self.assess(*item)
            self.pending = []

    def status(self, idx, ns, status, reason=""):
        self.log.js("/frame/status", "manipulens.FrameStatus", {"frame": idx, "reason": reason, "status": status}, ns)

    def assess(self, idx, ns, kp3):
        if kp3 is None:
            return self.status(idx, ns, "no_subject", "no pose")
        S, E, W, LS, NECK, MIDHIP = kp3
        if not (np.all(np.isfinite(S)) and np.all(np.isfinite(E)) and np.all(np.isfinite(W))
                and np.all(np.isfinite(LS))):
            return self.status(idx, ns, "no_depth", "no depth at an arm keypoint")
        up = self.up
        RB = torso_frame(NECK, MIDHIP, LS, S, up)
        RA = assessment_frame(up, LS, S)
        if RB is None or RA is None:
            return self.status(idx, ns, "degenerate", "shoulders coincide")
        e_b, w_b = RB.T @ (E - S), RB.T @ (W - S)
        ang = joint_angles(np.zeros(3), e_b, w_b, self.prev_q)
        if ang is None:
            return self.status(idx, ns, "degenerate", "arm keypoints coincide")
        q, q1u, q3u = ang
        self.prev_q = q
        lu, lf = float(np.linalg.norm(e_b)), float(np.linalg.norm(w_b - e_b))
        self.upper.append(lu)
        self.fore.append(lf)
        Lu, Lf = float(np.median(self.upper)), float(np.median(self.fore))
        J = jacobian(q, Lu, Lf, self.reduced)
        nu_c = RA[:, :1] * self.cos_h - RA[:, 1:2] * self.sin_h  # 3 x 7, camera frame
        nu_b = RB.T @ nu_c
        lam, V, r, l, rank = manipulability(J, nu_b)
        with np.errstate(divide="ignore"):
            dr, dl = DISPLACEMENT / r, DISPLACEMENT / l
        radii = np.sqrt(lam)[::-1]
        out = {"frame": idx, "status": "assessed", "reason": "", "side": "right",
               "model": "reduced" if self.reduced else "full", "world_up": self.up_source,
               "q1_undefined": bool(q1u), "q3_undefined": bool(q3u), "rank": rank,
               "upper_arm_m": Lu, "forearm_m": Lf,
               "shoulder_camera_m": S.tolist(), "elbow_camera_m": E.tolist(), "wrist_camera_m": W.tolist(),
               "jacobian_b": J.ravel().tolist(),
               "radius_1": radii[0], "radius_2": radii[1], "radius_3": radii[2],
               "yoshikawa": float(np.prod(radii)),
               "condition_number": float(radii[0] / radii[2]) if radii[2] > 0 else None,
               "singular": rank < 3}
        for i, name in enumerate(("q1", "q2", "q3", "q4")):
            out[f"{name}_rad"] = q[i]
            out[f"{name}_deg"] = math.degrees(q[i])
        for k, h in enumerate(HOURS):
            lab = f"h{int(h)}"
            out[f"r_{lab}"] = r[k]
            out[f"l_{lab}"] = l[k]
            inf = not math.isfinite(dr[k])
            out[f"delta_r_{lab}_infinite"] = inf
            out[f"delta_r_{lab}_rad"] = None if inf else dr[k]
            out[f"delta_r_{lab}_deg"] = None if inf else math.degrees(dr[k])
            out[f"delta_l_{lab}_rad"] = None if not math.isfinite(dl[k]) else dl[k]
            out[f"delta_l_{lab}_deg"] = None if not math.isfinite(dl[k]) else math.degrees(dl[k])
        out = {k: (float(v) if isinstance(v, np.floating) else v) for k, v in out.items()}
        log = self.log
        log.js("/arm/right/assessment", "manipulens.ArmAssessment", out, ns)
        self.status(idx, ns, "assessed")

        # 3-D skeleton, ellipsoid at the wrist, transforms.
        ts = stamp(ns)
        segs = [NECK, MIDHIP, NECK, S, NECK, LS, S, E, E, W]
        segs = [p for a, b in zip(segs[::2], segs[1::2]) if np.all(np.isfinite(a)) and np.all(np.isfinite(b))
                for p in (a, b)]
        skel = SceneEntity(timestamp=ts, frame_id="camera_color", id="skeleton", lines=[LinePrimitive(
            type=LinePrimitive.LINE_LIST, thickness=0.01, color=WHITE,
            pose=Pose(position=Vector3(), orientation=Quaternion(w=1)),
            points=[Point3(x=p[0], y=p[1], z=p[2]) for p in segs])])
        log.pb("/body/skeleton", SceneUpdate(entities=[skel]), ns)
        axes_c = RB @ V[:, ::-1]
        if np.linalg.det(axes_c) < 0:
            axes_c[:, 2] *= -1
        size = 2.0 * radii
        ell = SceneEntity(timestamp=ts, frame_id="camera_color", id="ellipsoid_right", spheres=[SpherePrimitive(
            pose=pose_msg(W, axes_c), size=Vector3(x=size[0], y=size[1], z=size[2]), color=ELLIPSOID_COLOR)])
        log.pb("/arm/right/ellipsoid", SceneUpdate(entities=[ell]), ns)
        R_dc, t_dc = self.depth_to_color
        tf = FrameTransforms(transforms=[
            FrameTransform(timestamp=ts, parent_frame_id="camera_color", child_frame_id="camera_depth",
                           translation=Vector3(x=t_dc[0], y=t_dc[1], z=t_dc[2]),
                           rotation=pose_msg(t_dc, R_dc).orientation),
            FrameTransform(timestamp=ts, parent_frame_id="camera_color", child_frame_id="torso_right",
                           translation=Vector3(x=S[0], y=S[1], z=S[2]), rotation=pose_msg(S, RB).orientation),
            FrameTransform(timestamp=ts, parent_frame_id="camera_color", child_frame_id="assessment_right",
                           translation=Vector3(x=S[0], y=S[1], z=S[2]), rotation=pose_msg(S, RA).orientation)])
        log.pb("/tf", tf, ns)
        self.assessed += 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("capture")
    ap.add_argument("-o", "--output", default="session_python.mcap")
    ap.add_argument("--model", choices=["reduced", "full"], default="reduced",
                    help="arm model (manipulens's default is reduced)")
    ap.add_argument("--frames", help="START:END (indices of delivered framesets, END exclusive; "
                    "frames before START are logged as skipped, playback stops at END)")
    ap.add_argument("--threads", type=int, default=0, help="onnxruntime intra_op_num_threads (0 = ORT default)")
    ap.add_argument("--jpeg-quality", type=int, default=85)
    ap.add_argument("--pose-model", default=MODEL)
    args = ap.parse_args()
    start, end = (int(x) for x in args.frames.split(":")) if args.frames else (0, None)

    pose = BlazePose(args.pose_model, args.threads)
    t0 = time.perf_counter()
    log = Log(args.output)

    pipe = rs.pipeline()
    cfg = rs.config()
    cfg.enable_device_from_file(args.capture, repeat_playback=False)
    prof = pipe.start(cfg)
    playback = prof.get_device().as_playback()
    playback.set_real_time(False)
    align = rs.align(rs.stream.color)
    color_prof = prof.get_stream(rs.stream.color).as_video_stream_profile()
    depth_prof = prof.get_stream(rs.stream.depth)
    intr = color_prof.get_intrinsics()
    scale = prof.get_device().first_depth_sensor().get_depth_scale()
    ex = depth_prof.get_extrinsics_to(color_prof)
    depth_to_color = (np.array(ex.rotation).reshape(3, 3).T, np.array(ex.translation))  # column-major
    accel_to_color, has_accel = depth_to_color[0], False
    try:
        accel_prof = prof.get_stream(rs.stream.accel)
        has_accel = True
        accel_to_color = np.array(accel_prof.get_extrinsics_to(color_prof).rotation).reshape(3, 3).T
    except RuntimeError:
        pass  # no accelerometer, or no accel extrinsic in the file: the IMU axes are the depth axes

    assessor = Assessor(log, args.model == "reduced", depth_to_color)
    mm = abs(scale - 0.001) < 1e-9
    lift_idx = [R_SH, R_EL, R_WR, L_SH]
    n = 0
    last_accel = None
    try:
        while True:
            ok, fs = pipe.try_wait_for_frames(200)
            if not ok:
                if playback.current_status() == rs.playback_status.stopped:
                    break
                continue
            idx = n
            if end is not None and idx >= end:
                break  # --frames: nothing after END is read
            n += 1
            ns = int(round(fs.get_timestamp() * 1e6))
            if has_accel:
                a = fs.first_or_default(rs.stream.accel)
                xyz = None
                if a and a.get_frame_number() != last_accel:  # a frameset repeats the latest sample
                    last_accel = a.get_frame_number()
                    d = a.as_motion_frame().get_motion_data()
                    xyz = np.array([d.x, d.y, d.z])
                assessor.accel_sample(a.get_timestamp() if a else fs.get_timestamp(), xyz, accel_to_color, n)
            else:
                assessor.accel_sample(0.0, None, accel_to_color, n)
            if idx < start:
                log.js("/frame/status", "manipulens.FrameStatus",
                       {"frame": idx, "reason": "outside --frames", "status": "skipped"}, ns)
                continue
            aligned = align.process(fs)
            color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
            if not color or not depth:
                log.js("/frame/status", "manipulens.FrameStatus",
                       {"frame": idx, "reason": "incomplete frameset", "status": "skipped"}, ns)
                continue
            rgb = np.asanyarray(color.get_data())
            dimg = np.asanyarray(depth.get_data())

            # Images.
            _, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                                     [cv2.IMWRITE_JPEG_QUALITY, args.jpeg_quality])
            log.pb("/camera/color/image", CompressedImage(timestamp=stamp(ns), frame_id="camera_color",
                                                         format="jpeg", data=jpg.tobytes()), ns)
            log.pb("/camera/color/calibration", calibration_msg(ns, intr), ns)
            dmm = dimg if mm else np.clip(dimg * (scale * 1000.0), 0, 65535).astype(np.uint16)
            h, w = dmm.shape
            log.pb("/camera/depth/image", RawImage(timestamp=stamp(ns), frame_id="camera_color", width=w,
                                                  height=h, encoding="16UC1", step=2 * w,
                                                  data=dmm.tobytes()), ns)

            # Pose, lifting, assessment.
            est = pose.estimate(rgb)
            if est is None:
                assessor.frame(idx, ns, None)
                continue
            pts, vis, presence = est
            log.pb("/camera/color/keypoints", keypoints_msg(ns, pts, vis), ns)
            uv = np.vstack([pts[lift_idx], (pts[L_SH] + pts[R_SH]) * 0.5, (pts[L_HIP] + pts[R_HIP]) * 0.5])
            kp3 = lift(dimg, uv, intr, scale)
            assessor.frame(idx, ns, kp3)
    finally:
        pipe.stop()
    assessor.finish()
    log.close()
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_SELF)
    cpu = ru.ru_utime + ru.ru_stime
    frames = n - min(start, n)
    print(json.dumps({
        "impl": "python", "frames": frames, "framesets_read": n, "assessed": assessor.assessed,
        "world_up": assessor.up_source, "wall_s": round(wall, 3), "fps": round(frames / wall, 2) if wall else None,
        "process_wall_s": round(time.perf_counter() - T_PROCESS, 3), "cpu_s": round(cpu, 3),
        "cpu_ms_per_frame": round(1000 * cpu / frames, 2) if frames else None,
        "peak_rss_mb": round(ru.ru_maxrss / 1024, 1), "ort_intra_op_threads": args.threads,
        "ort": ort.__version__, "pyrealsense2": importlib.metadata.version("pyrealsense2")}))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Reduced-precision candidates of the bundled BlazePose landmark model (int8 QDQ, int8 dynamic,
fp16), calibrated on real crops, for the speed/accuracy comparison of
`models/bench_blazepose_quant.py`. None of them is bundled; see the report in
`models/QUANTIZATION.md`.

    python models/quantize_blazepose.py crops [--out DIR]   # real 256x256 crops (fp32-tracked ROIs)
    python models/quantize_blazepose.py make  [--out DIR]   # the candidate models
    python models/quantize_blazepose.py all   [--out DIR]   # both

DIR defaults to /work/bench/quant/out (the generated .onnx files are 3-12 MB each and are not
committed).

Environment (a plain venv; pinned as used for the report):

    python3.11 -m venv venv && venv/bin/pip install onnxruntime==1.31.1 onnx==1.23.2 \
        numpy==2.2.6 opencv-python-headless==4.12.0.88 onnxconverter-common==1.16.0 \
        pyrealsense2==2.57.7.10387

(onnx 1.23.2 is fine here: the onnx 1.17 pin in models/README.md comes from tensorflow 2.17's
numpy < 2 constraint at conversion time, which does not apply to quantization.)

Crops (`crops`), written to DIR/calib.npz and DIR/test.npz:
  * The mannequin captures ../shared/fixtures/mannequin/dev_D{1,2,3,4}_*.bag are played with
    pyrealsense2 (colour stream only, set_real_time(False), every frame delivered). Each frame is
    run through the *fp32* bundled model with the tracker of scripts/python_assess.py (tracked
    ROI from auxiliary landmarks 33/34, side = 2|34-33|*1.25; acquisition = whole image
    letterboxed + 2 refinements when presence < 0.5), ORT intra_op_num_threads = 1. The crop is
    cv2.warpAffine (bilinear, zero border) of the ROI the final estimate of that frame was made on.
  * Photos fixtures/photos/*.jpg: every crop of the acquisition search of src/pose/blazepose.rs
    (letterbox, tiles of 1.0 and 0.6 x the shorter side, two refinements of each candidate with
    presence >= 0.5; "acquired" = a second refinement that kept presence >= 0.5).
  * calib.npz: D1 and D2 every 3rd frame (tracked crop) + every 30th frame's letterbox crop
    (acquisition-type input) + every search crop of each photo.  test.npz: D3 and D4 every 5th
    frame (tracked crop, with its ROI and image height) + every 30th frame's letterbox crop + every
    search crop of each photo. D3/D4 are held out of calibration; the photos are not (there are
    only two), which is why the `_nophoto` variant exists.

Candidates (`make`), in DIR:
  fp32_pre.onnx             onnxruntime.quantization.quant_pre_process of the bundled model
                            (onnx shape inference + ORT basic optimisation; symbolic shape
                            inference skipped: all shapes are static); input to the int8 ones
  int8_qdq_s8s8.onnx        quantize_static, QDQ, per-channel int8 weights, int8 activations,
                            MinMax calibration on calib.npz
  int8_qdq_u8s8.onnx        same with uint8 activations
  int8_qdq_u8s8_rr.onnx     uint8 activations, reduce_range (7-bit weights: avoids the
                            VPMADDUBSW saturation of u8s8 on AVX2 CPUs without VNNI)
  int8_qdq_s8s8_pct.onnx    int8/int8 per-channel, Percentile calibration (99.999)
  int8_qdq_s8s8_nophoto.onnx  int8/int8 per-channel MinMax calibrated without the photo crops
  int8_dynamic.onnx         quantize_dynamic (ConvInteger, weights uint8 per tensor:
                            ORT's CPU ConvInteger takes uint8 weights)
  fp16.onnx                 onnxconverter_common.float16.convert_float_to_float16,
                            keep_io_types=True
Each is checked to keep the interface src/pose/blazepose.rs check_interface validates
(input_1 float32 [1,256,256,3], Identity float32 [1,195], Identity_1 float32 [1,1], no other
output) and listed with its size and SHA-256 in DIR/manifest.json.
"""
import argparse
import glob
import hashlib
import json
import math
import os
import sys

import cv2
import numpy as np
import onnx
import onnxruntime as ort

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL = os.path.join(ROOT, "models", "blazepose_landmark_full.onnx")
MANNEQUIN = os.path.normpath(os.path.join(ROOT, "..", "shared", "fixtures", "mannequin"))
PHOTOS = os.path.join(ROOT, "fixtures", "photos")
DEFAULT_OUT = "/work/bench/quant/out"
SIZE = 256
PRESENCE_THRESHOLD = 0.5
ROI_SCALE = 1.25
REFINE = 2
CALIB = {"D1": 3, "D2": 3}   # capture -> tracked-crop stride
TEST = {"D3": 5, "D4": 5}
LETTERBOX_STRIDE = 30


# ---- BlazePose crop / tracking, as scripts/python_assess.py ----------------------------------
def letterbox_roi(w, h):
    return (w * 0.5, h * 0.5, float(max(w, h)), 0.0)


def roi_from_alignment(c, s):
    dx, dy = s[0] - c[0], s[1] - c[1]
    half = math.hypot(dx, dy)
    if not (math.isfinite(half) and half > 1e-3 and math.isfinite(c[0]) and math.isfinite(c[1])):
        return None
    return (float(c[0]), float(c[1]), 2.0 * half * ROI_SCALE, math.atan2(dx, -dy))


def crop_matrix(roi):
    cx, cy, side, rot = roi
    s, c = math.sin(rot), math.cos(rot)
    k = side / SIZE
    off = 0.5 - SIZE * 0.5
    tx = cx + k * (c * off - s * off) - 0.5
    ty = cy + k * (s * off + c * off) - 0.5
    return np.array([[k * c, -k * s, tx], [k * s, k * c, ty]])


def crop(rgb, roi):
    return cv2.warpAffine(rgb, crop_matrix(roi), (SIZE, SIZE),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def to_input(crop_u8):
    x = crop_u8.astype(np.float32)[None]
    x *= 1.0 / 255.0
    return x


def back_map(lm, roi):
    """lm (39, 5) crop-pixel landmarks -> (39, 2) image pixels (corner convention)."""
    cx, cy, side, rot = roi
    s, c = math.sin(rot), math.cos(rot)
    n = (lm[:, :2].astype(np.float64) / SIZE - 0.5) * side
    pts = np.empty((lm.shape[0], 2))
    pts[:, 0] = cx + c * n[:, 0] - s * n[:, 1]
    pts[:, 1] = cy + s * n[:, 0] + c * n[:, 1]
    return pts


def session(path, threads=1):
    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def infer(sess, crop_u8):
    lm, p = sess.run(["Identity", "Identity_1"], {"input_1": to_input(crop_u8)})
    return lm.reshape(39, 5), float(p.ravel()[0])


class Tracker:
    """fp32 tracker; step() returns [(kind, roi, crop)] of the crops run for this frame, the
    last being the one the frame's estimate was made on (or None when nobody was found)."""

    def __init__(self, sess):
        self.sess = sess
        self.track = None

    def step(self, rgb):
        h, w = rgb.shape[:2]
        runs = []

        def run(kind, roi):
            c = crop(rgb, roi)
            lm, p = infer(self.sess, c)
            runs.append((kind, roi, c, p))
            return back_map(lm, roi), p

        if self.track is not None:
            pts, p = run("tracked", self.track)
            if p >= PRESENCE_THRESHOLD:
                self.track = roi_from_alignment(pts[33], pts[34])
                return runs, True
            self.track = None
        pts, p = run("letterbox", letterbox_roi(w, h))
        if p < PRESENCE_THRESHOLD:
            return runs, False
        for i in range(REFINE):
            roi = roi_from_alignment(pts[33], pts[34])
            if roi is None:
                break
            pts, p = run(f"refine{i + 1}", roi)
            if p < PRESENCE_THRESHOLD:
                return runs, False
        self.track = roi_from_alignment(pts[33], pts[34])
        return runs, True


def tiles(w, h, fraction):
    """src/pose/roi.rs Roi::tiles: square tiles of fraction * shorter side, overlapping by a third."""
    side = fraction * min(w, h)

    def centres(extent):
        if extent <= side:
            return [extent * 0.5]
        stride = side * 2.0 / 3.0
        n = math.ceil((extent - side) / stride) + 1
        step = (extent - side) / (n - 1)
        return [side * 0.5 + k * step for k in range(n)]

    return [(cx, cy, side, 0.0) for cy in centres(h) for cx in centres(w)]


def photo_search(sess, rgb):
    """The acquisition search of src/pose/blazepose.rs (letterbox, then tiles at 1.0 and 0.6 of
    the shorter side; each candidate with presence >= 0.5 refined twice). Returns every crop
    run as (kind, roi, crop, presence); kind is letterbox / tile / refine1 / acquired (the
    second refinement of a candidate that kept presence >= 0.5 throughout)."""
    h, w = rgb.shape[:2]
    cands = [("letterbox", letterbox_roi(w, h))]
    for f in (1.0, 0.6):
        if f < 1.0 or w != h:
            cands += [("tile", r) for r in tiles(w, h, f)]
    runs = []
    for kind, roi in cands:
        for step in range(REFINE + 1):
            c = crop(rgb, roi)
            lm, p = infer(sess, c)
            k = kind if step == 0 else ("acquired" if step == REFINE and p >= PRESENCE_THRESHOLD
                                        else f"refine{step}")
            runs.append((k, roi, c, p))
            if p < PRESENCE_THRESHOLD or step == REFINE:
                break
            pts = back_map(lm, roi)
            roi = roi_from_alignment(pts[33], pts[34])
            if roi is None:
                break
    return runs


def bag_frames(path):
    import pyrealsense2 as rs
    pipe = rs.pipeline()
    cfg = rs.config()
    cfg.enable_device_from_file(path, repeat_playback=False)
    cfg.enable_stream(rs.stream.color)
    prof = pipe.start(cfg)
    pb = prof.get_device().as_playback()
    pb.set_real_time(False)
    try:
        while True:
            ok, fs = pipe.try_wait_for_frames(200)
            if not ok:
                if pb.current_status() == rs.playback_status.stopped:
                    break
                continue
            c = fs.get_color_frame()
            if c:
                yield np.asanyarray(c.get_data()).copy()
    finally:
        pipe.stop()


def capture_path(tag):
    (p,) = glob.glob(os.path.join(MANNEQUIN, f"dev_{tag}_*.bag"))
    return p


def make_crops(out):
    sess = session(MODEL, 1)
    calib, test = [], []

    def add(dst, source, frame, kind, roi, c, h, w):
        dst.append(dict(source=source, frame=frame, kind=kind, roi=roi, crop=c, h=h, w=w))

    for tag, stride in list(CALIB.items()) + list(TEST.items()):
        dst = calib if tag in CALIB else test
        tr = Tracker(sess)
        n = found = 0
        for i, rgb in enumerate(bag_frames(capture_path(tag))):
            n += 1
            h, w = rgb.shape[:2]
            runs, ok = tr.step(rgb)
            found += ok
            if i % stride == 0 and ok:
                kind, roi, c, _ = runs[-1]
                add(dst, tag, i, "tracked" if kind == "tracked" else "acquired", roi, c, h, w)
            if i % LETTERBOX_STRIDE == 0:
                roi = letterbox_roi(w, h)
                add(dst, tag, i, "letterbox", roi, crop(rgb, roi), h, w)
        print(f"{tag}: {n} frames, subject found in {found}", file=sys.stderr)
    for path in sorted(glob.glob(os.path.join(PHOTOS, "*.jpg"))):
        name = os.path.basename(path)
        rgb = cv2.cvtColor(cv2.imread(path, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        h, w = rgb.shape[:2]
        runs = photo_search(sess, rgb)
        print(f"{name}: {len(runs)} crops, final presences "
              f"{[round(p, 3) for k, _, _, p in runs if k == 'acquired']}", file=sys.stderr)
        for kind, roi, c, _ in runs:
            add(calib, name, 0, kind, roi, c, h, w)
            add(test, name, 0, kind, roi, c, h, w)
    for fname, items in (("calib.npz", calib), ("test.npz", test)):
        np.savez_compressed(
            os.path.join(out, fname),
            crops=np.stack([d["crop"] for d in items]),
            rois=np.array([d["roi"] for d in items], dtype=np.float64),
            source=np.array([d["source"] for d in items]),
            frame=np.array([d["frame"] for d in items]),
            kind=np.array([d["kind"] for d in items]),
            hw=np.array([(d["h"], d["w"]) for d in items]))
        kinds = {}
        for d in items:
            kinds[(d["source"], d["kind"])] = kinds.get((d["source"], d["kind"]), 0) + 1
        print(f"{fname}: {len(items)} crops {kinds}", file=sys.stderr)


# ---- candidates ------------------------------------------------------------------------------
class CropReader:
    def __init__(self, crops, keep=None):
        self.items = [c for i, c in enumerate(crops) if keep is None or keep[i]]
        self.i = 0

    end = None

    def get_next(self):
        if self.i >= (len(self.items) if self.end is None else self.end):
            return None
        self.i += 1
        return {"input_1": to_input(self.items[self.i - 1])}

    def rewind(self):
        self.i = 0

    def set_range(self, start_index, end_index):
        """For CalibStridedMinMax: the histogram (Percentile) calibrator keeps every
        intermediate tensor of the samples of one collect_data call (66 MB a sample here)."""
        self.i = start_index
        self.end = end_index

    def __len__(self):
        return len(self.items)


def check_interface(path):
    s = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    ins = {i.name: (i.type, i.shape) for i in s.get_inputs()}
    outs = {o.name: (o.type, o.shape) for o in s.get_outputs()}
    want_in = {"input_1": ("tensor(float)", [1, 256, 256, 3])}
    want_out = {"Identity": ("tensor(float)", [1, 195]), "Identity_1": ("tensor(float)", [1, 1])}
    if ins != want_in or outs != want_out:
        raise SystemExit(f"{path}: interface changed: inputs {ins}, outputs {outs}")
    return ins, outs


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def make_models(out):
    from onnxruntime.quantization import (CalibrationMethod, QuantFormat, QuantType,
                                          quantize_dynamic, quantize_static)
    from onnxruntime.quantization.shape_inference import quant_pre_process

    cal = np.load(os.path.join(out, "calib.npz"))
    crops = cal["crops"]
    is_photo = np.array([s.endswith(".jpg") for s in cal["source"]])
    pre = os.path.join(out, "fp32_pre.onnx")
    quant_pre_process(MODEL, pre, skip_symbolic_shape=True)  # static shapes: onnx inference suffices

    def static(name, act, reduce_range=False, method=CalibrationMethod.MinMax, keep=None, extra=None):
        path = os.path.join(out, name)
        # Not CalibMaxIntermediateOutputs: in ORT 1.31.1 MinMaxCalibrater.collect_data discards
        # each full batch without merging it (all data lost when N is a multiple of the batch).
        # The MinMax augmented model only returns per-tensor ReduceMin/ReduceMax, so no need.
        opts = dict(extra or {})
        quantize_static(pre, path, CropReader(crops, keep), quant_format=QuantFormat.QDQ,
                        per_channel=True, reduce_range=reduce_range, activation_type=act,
                        weight_type=QuantType.QInt8, calibrate_method=method,
                        extra_options=opts)
        return path

    made = {}
    made["int8_qdq_s8s8"] = static("int8_qdq_s8s8.onnx", QuantType.QInt8)
    made["int8_qdq_u8s8"] = static("int8_qdq_u8s8.onnx", QuantType.QUInt8)
    made["int8_qdq_u8s8_rr"] = static("int8_qdq_u8s8_rr.onnx", QuantType.QUInt8, reduce_range=True)
    made["int8_qdq_s8s8_pct"] = static("int8_qdq_s8s8_pct.onnx", QuantType.QInt8,
                                       method=CalibrationMethod.Percentile,
                                       extra={"CalibPercentile": 99.999, "CalibStridedMinMax": 24})
    made["int8_qdq_s8s8_nophoto"] = static("int8_qdq_s8s8_nophoto.onnx", QuantType.QInt8,
                                           keep=~is_photo)
    dyn = os.path.join(out, "int8_dynamic.onnx")
    quantize_dynamic(pre, dyn, weight_type=QuantType.QUInt8)
    made["int8_dynamic"] = dyn

    from onnxconverter_common import float16
    m16 = float16.convert_float_to_float16(onnx.load(MODEL), keep_io_types=True)
    f16 = os.path.join(out, "fp16.onnx")
    onnx.save(m16, f16)
    made["fp16"] = f16

    manifest = {"source": os.path.relpath(MODEL, ROOT), "source_sha256": sha256(MODEL),
                "calibration_crops": int(len(crops)), "calibration_photo_crops": int(is_photo.sum()),
                "versions": {"onnxruntime": ort.__version__, "onnx": onnx.__version__,
                             "numpy": np.__version__, "opencv": cv2.__version__},
                "models": {}}
    for name, path in [("fp32_pre", pre)] + list(made.items()):
        check_interface(path)
        ops = {}
        for n in onnx.load(path).graph.node:
            ops[n.op_type] = ops.get(n.op_type, 0) + 1
        manifest["models"][name] = {"file": os.path.basename(path), "bytes": os.path.getsize(path),
                                    "sha256": sha256(path), "ops": ops}
        print(f"{name}: {os.path.getsize(path)} bytes, interface OK, ops {ops}", file=sys.stderr)
    with open(os.path.join(out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("step", choices=["crops", "make", "all"])
    ap.add_argument("--out", default=DEFAULT_OUT)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    if a.step in ("crops", "all"):
        make_crops(a.out)
    if a.step in ("make", "all"):
        make_models(a.out)


if __name__ == "__main__":
    main()

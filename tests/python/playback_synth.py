#!/usr/bin/env python3
"""Plays a `manipulens synth` bag back with pyrealsense2 (librealsense 2.57.7) and checks it
against the ground truth JSON written next to it.

Sensor-level playback (every frame, no frameset dropping): per stream the frame count, frame
numbers, timestamps (bit-exact), intrinsics (fx, fy, ppx, ppy, model, coeffs), the depth scale,
the depth->colour extrinsic, the pixel content (sha256 of the raw buffers), and the accelerometer
samples (count and mean against 9.80665 * up_depth). Then a pipeline-level pass in non-real-time
mode checks that the pipeline plays the file too.

Usage: playback_synth.py CAPTURE.bag [CAPTURE.bag.gt.json]
Prints `playback-synth: N passed, 0 failed` and exits 0 on success; exits 1 with the failed
checks listed otherwise.
"""
import hashlib
import importlib.metadata
import json
import sys
import threading
import time

import numpy as np
import pyrealsense2 as rs

bag = sys.argv[1]
gt = json.load(open(sys.argv[2] if len(sys.argv) > 2 else bag + ".gt.json"))
failures = []


def f32(v):
    return float(np.float32(v))


passed = 0


def check(name, ok, detail=""):
    global passed
    if ok:
        passed += 1
    else:
        failures.append(f"{name}: {detail}")
        print(f"FAIL {name}: {detail}", file=sys.stderr)


ctx = rs.context()
dev = ctx.load_device(bag)
playback = dev.as_playback()
playback.set_real_time(False)
# Playback begins when the first sensor starts: hold it until every sensor's callback is in
# place, or the first frames of the sensors started later are lost (seen once in CI: colour 11
# of 12 frames, accel 33 of 37).
playback.pause()
sensors = dev.query_sensors()
frames = {"depth": [], "color": [], "accel": []}
profiles = {}
lock = threading.Lock()


def on_frame(f):
    st = f.get_profile().stream_type()
    key = {rs.stream.depth: "depth", rs.stream.color: "color", rs.stream.accel: "accel"}.get(st)
    if key is None:
        return
    rec = {"ts": f.get_timestamp(), "n": f.get_frame_number()}
    if key == "accel":
        d = f.as_motion_frame().get_motion_data()
        rec["xyz"] = (d.x, d.y, d.z)
    else:
        rec["sha"] = hashlib.sha256(np.asanyarray(f.get_data()).tobytes()).hexdigest()
    with lock:
        frames[key].append(rec)


opened = []
for s in sensors:
    ps = s.get_stream_profiles()
    for p in ps:
        profiles[p.stream_type()] = p
    s.open(ps)
    s.start(on_frame)
    opened.append(s)
playback.resume()
deadline = time.time() + 120
while playback.current_status() != rs.playback_status.stopped and time.time() < deadline:
    time.sleep(0.05)
for s in opened:
    s.stop()
    s.close()

n = gt["n_frames"]
cam = gt["camera"]
for key, gt_intr in [("depth", cam["depth_intrinsics"]), ("color", cam["color_intrinsics"])]:
    got = frames[key]
    check(f"{key} frame count", len(got) == n, f"{len(got)} != {n}")
    exp_n = [f[f"{key}_frame_number"] for f in gt["frames"]]
    check(f"{key} frame numbers", [g["n"] for g in got] == exp_n, f"{[g['n'] for g in got][:5]}... vs {exp_n[:5]}...")
    exp_ts = [f["timestamp_ms"] for f in gt["frames"]]
    check(f"{key} timestamps", [g["ts"] for g in got] == exp_ts, f"{[g['ts'] for g in got][:3]} vs {exp_ts[:3]}")
    exp_sha = [f[f"{key}_sha256"] for f in gt["frames"]]
    bad = [i for i, (g, e) in enumerate(zip(got, exp_sha)) if g["sha"] != e]
    check(f"{key} pixels", len(got) == n and not bad, f"{len(bad)} frames differ, first {bad[:5]}")
    st = rs.stream.depth if key == "depth" else rs.stream.color
    intr = profiles[st].as_video_stream_profile().get_intrinsics()
    check(f"{key} size", (intr.width, intr.height) == (gt_intr["width"], gt_intr["height"]), f"{intr.width}x{intr.height}")
    for field in ["fx", "fy", "ppx", "ppy"]:
        # The JSON holds the f32 values in their shortest f32 spelling.
        check(f"{key} {field}", getattr(intr, field) == f32(gt_intr[field]), f"{getattr(intr, field)} != {gt_intr[field]}")
    model = {"inverse_brown_conrady": "distortion.inverse_brown_conrady", "brown_conrady": "distortion.brown_conrady", "none": "distortion.none"}[gt_intr["model"]]
    check(f"{key} model", str(intr.model) == model, f"{intr.model} != {model}")
    check(f"{key} coeffs", list(intr.coeffs) == [f32(c) for c in gt_intr["coeffs"]], f"{list(intr.coeffs)}")
    fps = profiles[st].fps()
    check(f"{key} fps", fps == gt["options"]["fps"], f"{fps}")

depth_sensor = [s for s in sensors if s.is_depth_sensor()][0].as_depth_sensor()
scale = depth_sensor.get_depth_scale()
check("depth scale", np.float32(scale) == np.float32(cam["depth_units"]), f"{scale}")
ex = profiles[rs.stream.depth].get_extrinsics_to(profiles[rs.stream.color])
e = cam["depth_to_color"]
check("extrinsic rotation", list(ex.rotation) == [f32(v) for v in e["rotation_col_major"]], f"{list(ex.rotation)} vs {e['rotation_col_major']}")
check("extrinsic translation", list(ex.translation) == [f32(v) for v in e["translation"]], f"{list(ex.translation)} vs {e['translation']}")

acc = frames["accel"]
check("accel count", len(acc) == gt["accel_samples"], f"{len(acc)} != {gt['accel_samples']}")
if acc:
    mean = np.mean([a["xyz"] for a in acc], axis=0)
    exp = np.array(gt["gravity"]["accel_expected_mps2"])
    check("accel mean", np.abs(mean - exp).max() < 0.02, f"{mean} vs {exp}")
    check("accel timestamps increase", all(b["ts"] > a["ts"] for a, b in zip(acc, acc[1:])), "")

# Pipeline-level, non-real-time: the file plays through rs.pipeline too.
pipe = rs.pipeline()
cfg = rs.config()
cfg.enable_device_from_file(bag, repeat_playback=False)
prof = pipe.start(cfg)
prof.get_device().as_playback().set_real_time(False)
got = 0
try:
    while True:
        ok, fs = pipe.try_wait_for_frames(2000)
        if not ok:
            break
        if fs.get_depth_frame() and fs.get_color_frame():
            got += 1
finally:
    pipe.stop()
# rs.pipeline drops the first frameset (see realsense-recordings.md).
check("pipeline framesets", n - 2 <= got <= n, f"{got} of {n}")

print(f"pyrealsense2 {importlib.metadata.version('pyrealsense2')}: {bag}: depth {len(frames['depth'])}, colour {len(frames['color'])}, accel {len(acc)} frames")
print(f"playback-synth: {passed} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)

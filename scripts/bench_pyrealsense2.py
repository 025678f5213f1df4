#!/usr/bin/env python3
"""Time pyrealsense2's non-real-time playback of a bag (all frames, sensor-level playback so
no frameset is dropped). Usage: python3 scripts/bench_pyrealsense2.py BAG [repeats].
Needs `pip install pyrealsense2==2.57.7.10387 numpy`; kept out of the crate and of CI."""
import sys
import time

import numpy as np
import pyrealsense2 as rs


def play(path):
    ctx = rs.context()
    dev = ctx.load_device(path)
    pb = dev.as_playback()
    pb.set_real_time(False)
    frames = []
    sensors = dev.query_sensors()
    q = rs.frame_queue(1000, keep_frames=True)
    for s in sensors:
        profiles = [p for p in s.get_stream_profiles() if p.stream_type() in (rs.stream.depth, rs.stream.color)]
        if profiles:
            s.open(profiles)
            s.start(q)
    n = 0
    t_last = time.perf_counter()
    while True:
        try:
            f = q.wait_for_frame(2000)
        except RuntimeError:
            break
        _ = np.asanyarray(f.get_data()).flat[0]  # touch the pixels (a view, no copy)
        n += 1
        t_last = time.perf_counter()  # the final wait_for_frame timeout is not counted
        if pb.current_status() == rs.playback_status.stopped and q.poll_for_frame() is None:
            break
    for s in sensors:
        try:
            s.stop(); s.close()
        except RuntimeError:
            pass
    return n, t_last


if __name__ == "__main__":
    path = sys.argv[1]
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    best = None
    for _ in range(reps):
        t0 = time.perf_counter()
        n, t_last = play(path)
        dt = t_last - t0
        best = dt if best is None or dt < best else best
        print(f"{n} frames in {dt:.3f} s")
    print(f"best: {n / 2 / best:.1f} colour+depth pairs/s ({n / best:.1f} frames/s)")

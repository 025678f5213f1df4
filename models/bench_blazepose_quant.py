#!/usr/bin/env python3
"""Speed and accuracy of the reduced-precision BlazePose candidates made by
models/quantize_blazepose.py, against the bundled fp32 model (report: models/QUANTIZATION.md).

    python models/bench_blazepose_quant.py speed    [--out DIR]  # candidates, 1 and 2 threads
    python models/bench_blazepose_quant.py options  [--out DIR]  # fp32 session options
    python models/bench_blazepose_quant.py accuracy [--out DIR]  # vs fp32 on identical crops
    python models/bench_blazepose_quant.py closed   [--out DIR]  # each model tracking on its own
    python models/bench_blazepose_quant.py attribute [--out DIR] # where the int8 error comes from

Same venv as models/quantize_blazepose.py (onnxruntime==1.31.1, onnx==1.23.2, numpy==2.2.6,
opencv-python-headless==4.12.0.88, pyrealsense2==2.57.7.10387). Results are printed as Markdown
tables and written as JSON to DIR/{speed,options,accuracy,closed}.json.

Timing: CPUExecutionProvider, inter_op_num_threads = 1, the input a real 256x256 crop (the first
tracked D4 crop of DIR/test.npz), 20 warm-up runs, then 5 blocks of 100 inferences per
configuration; the configurations are interleaved block by block (round-robin), so that a
change in machine load hits all of them alike. Reported: best block (ms per inference), median
block, and for the best block the 1-min load average at its start (os.getloadavg, which also
counts this benchmark's own threads) plus `other_cpu`: CPU cores used by everything else
during that block (/proc/stat busy time minus this process's own CPU time) and steal.
A configuration whose best block saw load > 1.5 or other_cpu > 0.25 is measured again (up to
3 passes; every pass is kept in the JSON; the table shows the fastest pass among those with
other_cpu <= 0.25). On this 2-core machine a 2-thread benchmark alone drives the 1-min load
towards 2, so other_cpu, not the load average, is the measure of interference.
"""
import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np
import onnxruntime as ort

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import quantize_blazepose as qb  # noqa: E402

MODELS = ["fp32", "fp32_pre", "int8_qdq_s8s8", "int8_qdq_u8s8", "int8_qdq_u8s8_rr",
          "int8_qdq_s8s8_pct", "int8_qdq_s8s8_nophoto", "int8_dynamic", "fp16"]
SPEED_MODELS = ["fp32", "int8_qdq_s8s8", "int8_qdq_u8s8", "int8_qdq_u8s8_rr", "int8_dynamic", "fp16"]
ARM = list(range(11, 17))
BODY = list(range(33))
BLOCKS, N, WARMUP = 5, 100, 20
MAX_LOAD, MAX_OTHER = 1.5, 0.25
HZ = os.sysconf("SC_CLK_TCK")


def model_path(out, name):
    return qb.MODEL if name == "fp32" else os.path.join(out, name + ".onnx")


def real_crop(out):
    t = np.load(os.path.join(out, "test.npz"))
    i = next(i for i in range(len(t["kind"])) if t["source"][i] == "D4" and t["kind"][i] == "tracked")
    return qb.to_input(t["crops"][i])


# ---- timing ---------------------------------------------------------------------------------
def cpu_stat():
    """(busy jiffies, steal jiffies, total jiffies) of the whole machine."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    user, nice, system, idle, iowait, irq, softirq, steal = v[:8]
    busy = user + nice + system + irq + softirq
    return busy, steal, sum(v[:8])


def self_cpu():
    t = os.times()
    return t.user + t.system


class Config:
    def __init__(self, label, path, threads, opt="all", spin=None, arena=True, mem_pattern=True,
                 iobinding=False):
        so = ort.SessionOptions()
        so.graph_optimization_level = {
            "disabled": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
            "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
            "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
            "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}[opt]
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        so.enable_cpu_mem_arena = arena
        so.enable_mem_pattern = mem_pattern
        if spin is not None:
            so.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        self.label, self.threads = label, threads
        self.desc = dict(opt=opt, spin=spin, arena=arena, mem_pattern=mem_pattern, iobinding=iobinding)
        self.sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        self.iobinding = iobinding
        self.blocks = []

    def prepare(self, x):
        if self.iobinding:
            self.b = self.sess.io_binding()
            self.b.bind_ortvalue_input("input_1", ort.OrtValue.ortvalue_from_numpy(x))
            for name, shape in (("Identity", (1, 195)), ("Identity_1", (1, 1))):
                self.b.bind_ortvalue_output(
                    name, ort.OrtValue.ortvalue_from_numpy(np.zeros(shape, np.float32)))
            self.call = lambda: self.sess.run_with_iobinding(self.b)
        else:
            feed = {"input_1": x}
            self.call = lambda: self.sess.run(["Identity", "Identity_1"], feed)
        for _ in range(WARMUP):
            self.call()

    def block(self):
        load = os.getloadavg()[0]
        b0, s0, t0 = cpu_stat()
        c0 = self_cpu()
        w0 = time.perf_counter()
        for _ in range(N):
            self.call()
        wall = time.perf_counter() - w0
        c1 = self_cpu()
        b1, s1, t1 = cpu_stat()
        other = max(0.0, (b1 - b0) / HZ - (c1 - c0)) / wall
        steal = (s1 - s0) / max(1, t1 - t0)
        self.blocks.append(dict(ms=1000 * wall / N, load=load, other_cpu=other, steal=steal))


def time_configs(configs, x):
    for c in configs:
        c.prepare(x)
    for _ in range(BLOCKS):
        for c in configs:
            c.block()
    res = []
    for c in configs:
        best = min(c.blocks, key=lambda b: b["ms"])
        res.append(dict(label=c.label, threads=c.threads, **c.desc, best_ms=best["ms"],
                        median_ms=statistics.median(b["ms"] for b in c.blocks),
                        load=best["load"], other_cpu=best["other_cpu"], steal=best["steal"],
                        blocks=c.blocks))
        c.blocks = []
    return res


def measure(make_configs, x, passes=3):
    """Runs all configurations; re-runs those whose best block was disturbed."""
    configs = make_configs()
    results = {(r["label"], r["threads"]): [r] for r in time_configs(configs, x)}
    for _ in range(passes - 1):
        redo = [c for c in configs
                if min(results[(c.label, c.threads)], key=lambda r: r["other_cpu"])["other_cpu"] > MAX_OTHER
                or min(results[(c.label, c.threads)], key=lambda r: r["load"])["load"] > MAX_LOAD]
        if not redo:
            break
        print(f"re-measuring {len(redo)} disturbed configurations", file=sys.stderr)
        for r in time_configs(redo, x):
            results[(r["label"], r["threads"])].append(r)
    return [dict(min(v, key=lambda r: (r["other_cpu"] > MAX_OTHER, r["best_ms"])), passes=v)
            for v in results.values()]


def fmt_speed(rows, key_cols):
    lines = ["| " + " | ".join(key_cols) + " | threads | best ms | median ms | load (1 min) | other CPU | steal |",
             "|" + "---|" * (len(key_cols) + 6)]
    for r in rows:
        lines.append("| " + " | ".join(str(r[k]) for k in key_cols) +
                     f" | {r['threads']} | {r['best_ms']:.2f} | {r['median_ms']:.2f} | {r['load']:.2f}"
                     f" | {r['other_cpu']:.2f} | {100 * r['steal']:.1f} % |")
    return "\n".join(lines)


def cmd_speed(out):
    x = real_crop(out)
    make = lambda: [Config(m, model_path(out, m), t) for t in (1, 2) for m in SPEED_MODELS]  # noqa: E731
    rows = measure(make, x)
    base = {r["threads"]: r["best_ms"] for r in rows if r["label"] == "fp32"}
    for r in rows:
        r["model"] = r["label"]
        r["speedup"] = base[r["threads"]] / r["best_ms"]
    rows.sort(key=lambda r: (r["threads"], SPEED_MODELS.index(r["label"])))
    print(fmt_speed(rows, ["model"]))
    print("\nspeed-up vs fp32 (best blocks): " + ", ".join(
        f"{r['label']}@{r['threads']}t {r['speedup']:.2f}x" for r in rows))
    # What ORT actually runs: op counts of the optimised graphs.
    ops = {}
    for m in SPEED_MODELS:
        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        p = os.path.join(out, f"optimized_{m}.onnx")
        so.optimized_model_filepath = p
        ort.InferenceSession(model_path(out, m), so, providers=["CPUExecutionProvider"])
        import onnx
        cnt = {}
        for n in onnx.load(p).graph.node:
            cnt[n.op_type] = cnt.get(n.op_type, 0) + 1
        ops[m] = cnt
        os.remove(p)
        print(f"optimised graph {m}: {cnt}")
    with open(os.path.join(out, "speed.json"), "w") as f:
        json.dump(dict(rows=rows, optimised_ops=ops, ort=ort.__version__), f, indent=1)


def cmd_options(out):
    x = real_crop(out)
    p = qb.MODEL
    variants = [("all (baseline)", {}),
                ("basic", dict(opt="basic")),
                ("extended", dict(opt="extended")),
                ("disabled", dict(opt="disabled")),
                ("spin 0", dict(spin=False)),
                ("spin 1", dict(spin=True)),
                ("cpu mem arena off", dict(arena=False)),
                ("mem pattern off", dict(mem_pattern=False)),
                ("iobinding", dict(iobinding=True))]
    make = lambda: [Config(lbl, p, t, **kw) for t in (1, 2) for lbl, kw in variants]  # noqa: E731
    rows = measure(make, x)
    order = [v[0] for v in variants]
    rows.sort(key=lambda r: (r["threads"], order.index(r["label"])))
    for r in rows:
        r["variant"] = r["label"]
    print(fmt_speed(rows, ["variant"]))
    with open(os.path.join(out, "options.json"), "w") as f:
        json.dump(dict(rows=rows, ort=ort.__version__, model=os.path.relpath(p, qb.ROOT)), f, indent=1)


# ---- accuracy -------------------------------------------------------------------------------
def sigmoid(v):
    return 1.0 / (1.0 + np.exp(-v.astype(np.float64)))


def run_all(path, crops):
    s = qb.session(path, 1)
    lms, ps = [], []
    for c in crops:
        lm, p = qb.infer(s, c)
        lms.append(lm)
        ps.append(p)
    return np.stack(lms), np.array(ps)


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def compare(ref, cand, rois, hw, sel):
    """Per-landmark deviations of cand from ref on the crops sel."""
    (lr, pr), (lc, pc) = ref, cand
    e_px, e_h = {"arm": [], "body": []}, {"arm": [], "body": []}
    for i in np.flatnonzero(sel):
        a, b = qb.back_map(lr[i], rois[i]), qb.back_map(lc[i], rois[i])
        d = np.hypot(*(a - b).T)
        for g, idx in (("arm", ARM), ("body", BODY)):
            e_px[g].append(d[idx])
            e_h[g].append(100 * d[idx] / hw[i][0])
    r = {"crops": int(sel.sum())}
    for g in ("arm", "body"):
        px, h = np.concatenate(e_px[g]), np.concatenate(e_h[g])
        r[g] = dict(median_px=pct(px, 50), p95_px=pct(px, 95), max_px=float(px.max()),
                    median_pcth=pct(h, 50), p95_pcth=pct(h, 95), max_pcth=float(h.max()))
    dp = np.abs(pc[sel] - pr[sel])
    r["presence"] = dict(median=pct(dp, 50), p95=pct(dp, 95), max=float(dp.max()),
                         flips=int(((pc[sel] >= 0.5) != (pr[sel] >= 0.5)).sum()))
    dv = np.abs(sigmoid(lc[sel][:, :33, 3]) - sigmoid(lr[sel][:, :33, 3]))
    dva = np.abs(sigmoid(lc[sel][:, ARM, 3]) - sigmoid(lr[sel][:, ARM, 3]))
    r["visibility"] = dict(median=pct(dv, 50), p95=pct(dv, 95), arm_median=pct(dva, 50),
                           arm_p95=pct(dva, 95))
    return r


def cmd_accuracy(out):
    t = np.load(os.path.join(out, "test.npz"))
    crops, rois, hw, src, kind = t["crops"], t["rois"], t["hw"], t["source"], t["kind"]
    photo = np.array([s.endswith(".jpg") for s in src])
    groups = {
        "D3 tracked (every 5th frame)": (src == "D3") & np.isin(kind, ["tracked", "acquired"]),
        "D4 tracked (every 5th frame)": (src == "D4") & np.isin(kind, ["tracked", "acquired"]),
        "photos, final acquisition crops": photo & (kind == "acquired"),
        "photos, all search crops": photo,
        "D3+D4 letterbox (every 30th frame)": ~photo & (kind == "letterbox"),
    }
    ref = run_all(qb.MODEL, crops)
    res = {}
    for m in MODELS[1:]:
        cand = run_all(model_path(out, m), crops)
        res[m] = {g: compare(ref, cand, rois, hw, sel) for g, sel in groups.items()}
    with open(os.path.join(out, "accuracy.json"), "w") as f:
        json.dump(dict(groups={g: int(s.sum()) for g, s in groups.items()}, results=res,
                       heights={s: int(h[0]) for s, h in zip(src, hw)}), f, indent=1)
    for g in groups:
        print(f"\n**{g}** ({int(groups[g].sum())} crops)\n")
        print("| model | arm median px | arm median %H | arm p95 px | arm p95 %H | all-33 median %H |"
              " all-33 p95 %H | |Δpresence| median / p95 / max | presence flips |"
              " |Δσ(vis)| median / p95 (all 33) | arm |Δσ(vis)| p95 |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for m in MODELS[1:]:
            r = res[m][g]
            a, b, p, v = r["arm"], r["body"], r["presence"], r["visibility"]
            print(f"| {m} | {a['median_px']:.3f} | {a['median_pcth']:.3f} | {a['p95_px']:.3f} |"
                  f" {a['p95_pcth']:.3f} | {b['median_pcth']:.3f} | {b['p95_pcth']:.3f} |"
                  f" {p['median']:.4f} / {p['p95']:.4f} / {p['max']:.4f} | {p['flips']} |"
                  f" {v['median']:.4f} / {v['p95']:.4f} | {v['arm_p95']:.4f} |")


def cmd_closed(out):
    """Each model runs the tracker of quantize_blazepose on every frame of D3 and D4 (its own
    ROIs); arm landmarks are compared with fp32's on every frame where both found the subject."""
    rows = {}
    frames = {tag: list(qb.bag_frames(qb.capture_path(tag))) for tag in ("D3", "D4")}
    ref = {}
    for m in ["fp32"] + [m for m in MODELS[1:] if m != "fp32_pre"]:
        sess = qb.session(model_path(out, m), 1)
        for tag, fr in frames.items():
            tr = qb.Tracker(sess)
            pts = []
            for rgb in fr:
                runs, ok = tr.step(rgb)
                if ok:
                    kind, roi, c, _ = runs[-1]
                    lm, _ = qb.infer(sess, c)
                    pts.append(qb.back_map(lm, roi)[:33])
                else:
                    pts.append(None)
            if m == "fp32":
                ref[tag] = pts
                continue
            h = fr[0].shape[0]
            d = [np.hypot(*(a[ARM] - b[ARM]).T) for a, b in zip(ref[tag], pts)
                 if a is not None and b is not None]
            d = np.concatenate(d) if d else np.array([np.nan])
            rows.setdefault(m, {})[tag] = dict(
                frames=len(fr), found=sum(p is not None for p in pts),
                median_pcth=pct(100 * d / h, 50), p95_pcth=pct(100 * d / h, 95),
                max_pcth=float(np.nanmax(100 * d / h)), median_px=pct(d, 50), p95_px=pct(d, 95))
    print("| model | capture | frames found | arm median px | arm median %H | arm p95 %H | arm max %H |")
    print("|---|---|---|---|---|---|---|")
    for m, per in rows.items():
        for tag, r in per.items():
            print(f"| {m} | {tag} | {r['found']}/{r['frames']} | {r['median_px']:.3f} |"
                  f" {r['median_pcth']:.3f} | {r['p95_pcth']:.3f} | {r['max_pcth']:.3f} |")
    with open(os.path.join(out, "closed.json"), "w") as f:
        json.dump(rows, f, indent=1)


def cmd_attribute(out):
    """Fake-quant (ORT_DISABLE_ALL: DequantizeLinear -> float ops) u8s8 per-channel MinMax model
    with its Clip nodes kept (QDQKeepRemovableActivations, so that removing activation Q/DQ
    pairs leaves a valid float graph): arm error vs fp32 with (a) everything quantized,
    (b) weights only (activation Q/DQ pairs removed), (c) activations only (weights and biases
    back to their fp32 values); and, per ORT optimisation level, the same model as ORT runs it."""
    import copy
    import onnx
    from onnx import numpy_helper
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    ort.set_default_logger_severity(3)
    cal = np.load(os.path.join(out, "calib.npz"))
    path = os.path.join(out, "diag_u8s8_keepclip.onnx")
    quantize_static(os.path.join(out, "fp32_pre.onnx"), path, qb.CropReader(cal["crops"]),
                    quant_format=QuantFormat.QDQ, per_channel=True,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                    calibrate_method=CalibrationMethod.MinMax,
                    extra_options={"QDQKeepRemovableActivations": True})
    t = np.load(os.path.join(out, "test.npz"))
    sel = [i for i in range(len(t["kind"]))
           if t["source"][i] in ("D3", "D4") and t["kind"][i] == "tracked"][::3]
    ref = qb.session(qb.MODEL, 1)
    R = [qb.infer(ref, t["crops"][i])[0] for i in sel]

    def err(model, level=ort.GraphOptimizationLevel.ORT_DISABLE_ALL):
        so = ort.SessionOptions()
        so.graph_optimization_level = level
        so.intra_op_num_threads = 1
        src = model.SerializeToString() if isinstance(model, onnx.ModelProto) else model
        s = ort.InferenceSession(src, so, providers=["CPUExecutionProvider"])
        e = []
        for a, i in zip(R, sel):
            b, _ = qb.infer(s, t["crops"][i])
            d = qb.back_map(a, t["rois"][i]) - qb.back_map(b, t["rois"][i])
            e.append(100 * np.hypot(*d[ARM].T) / t["hw"][i][0])
        e = np.concatenate(e)
        return dict(median_pcth=pct(e, 50), p95_pcth=pct(e, 95))

    base = onnx.load(path)
    fp = {i.name: numpy_helper.to_array(i) for i in onnx.load(os.path.join(out, "fp32_pre.onnx")).graph.initializer}
    inits = {i.name for i in base.graph.initializer}

    def strip(weights):
        m = copy.deepcopy(base)
        g = m.graph
        prod = {o: n for n in g.node for o in n.output}
        ren, kill = {}, set()
        for k, n in enumerate(g.node):
            if n.op_type != "DequantizeLinear":
                continue
            src = n.input[0]
            if src in inits and weights:     # weight / bias: back to the fp32 value
                g.initializer.append(numpy_helper.from_array(fp[src[:-len("_quantized")]], src + "_fp32"))
                ren[n.output[0]] = src + "_fp32"
                kill.add(k)
            elif src in prod and prod[src].op_type == "QuantizeLinear" and not weights:
                ren[n.output[0]] = prod[src].input[0]   # activation Q/DQ pair: bypass
                kill.add(k)
        keep = [n for k, n in enumerate(g.node) if k not in kill]
        for n in keep:
            for j, x in enumerate(n.input):
                if x in ren:
                    n.input[j] = ren[x]
        for o in g.output:
            if o.name in ren:
                keep.append(onnx.helper.make_node("Identity", [ren[o.name]], [o.name]))
        del g.node[:]
        g.node.extend(keep)
        return m

    res = {"crops": len(sel),
           "fake-quant, all quantized": err(base),
           "fake-quant, weights only": err(strip(weights=False)),
           "fake-quant, activations only": err(strip(weights=True))}
    for name in ("int8_qdq_u8s8", "int8_qdq_u8s8_rr", "int8_qdq_s8s8"):
        for lvl in ("ORT_DISABLE_ALL", "ORT_ENABLE_EXTENDED", "ORT_ENABLE_ALL"):
            res[f"{name} at {lvl}"] = err(model_path(out, name), getattr(ort.GraphOptimizationLevel, lvl))
    print(f"arm landmarks 11-16, {len(sel)} D3/D4 tracked crops, deviation from fp32\n")
    print("| variant | median %H | p95 %H |\n|---|---|---|")
    for k, v in res.items():
        if k != "crops":
            print(f"| {k} | {v['median_pcth']:.3f} | {v['p95_pcth']:.3f} |")
    os.remove(path)
    with open(os.path.join(out, "attribute.json"), "w") as f:
        json.dump(res, f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("step", choices=["speed", "options", "accuracy", "closed", "attribute"])
    ap.add_argument("--out", default=qb.DEFAULT_OUT)
    a = ap.parse_args()
    {"speed": cmd_speed, "options": cmd_options, "accuracy": cmd_accuracy,
     "closed": cmd_closed, "attribute": cmd_attribute}[a.step](a.out)


if __name__ == "__main__":
    main()

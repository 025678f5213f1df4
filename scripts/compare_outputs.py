#!/usr/bin/env python3
"""Compare two golden-output folders written by scripts/golden.sh, file by file.

    scripts/compare_outputs.py A B [--allow-schema NAME]...

Exit 0 when every file matches (after the named normalisations below), 1 otherwise.
.mcap: messages (topic, log_time, publish_time, sequence, data) per topic in file order, the
topic interleaving, channels, schema data, metadata, attachments and the header are compared;
whole-file byte identity is reported for information. .stdout: JSON (ignoring "seconds"/"fps")
or text (timing phrases normalised). .rc: exactly. .stderr: ignored. synth's .gt.json: JSON
without its render timing keys. Anything else: bytes. Files that match only thanks to a
normalisation are listed (with -v, every file is).
Needs the `mcap` package:  python3 -m venv /tmp/golden-venv && /tmp/golden-venv/bin/pip install
mcap==1.6.0, then run this script with /tmp/golden-venv/bin/python.
"""
import argparse, json, re, sys
from collections import defaultdict
from pathlib import Path

try:
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
except ImportError:
    sys.exit("compare_outputs.py needs the `mcap` package: python3 -m venv /tmp/golden-venv && "
             "/tmp/golden-venv/bin/pip install mcap==1.6.0; run it with /tmp/golden-venv/bin/python")

# --- Named normalisations (pure wall-clock timing; everything else must match exactly) ---------
# JSON keys holding wall-clock timings (assess --json: "seconds", "fps"), ignored at any depth.
TIMING_JSON_KEYS = {"seconds", "fps"}
# Text timing phrases -> placeholder.
TIMING_TEXT = [
    # assess text summary: "270 frames in 5.3 s (50.4 frames/s); ..."
    (re.compile(r"frames in .* s \(.* frames/s\)"), "frames in <T> s (<R> frames/s)"),
    # synth: "16 frame pairs (320x240 @ 30 fps), 72.2 pairs/s; ground truth ..."
    (re.compile(r"[0-9.]+ pairs/s"), "<R> pairs/s"),
]
# synth's ground truth (<capture>.gt.json) ends with the render's wall-clock time and rate:
# these top-level keys are dropped before comparing (everything else, key order included, exact).
SYNTH_GT_TIMING_KEYS = ("render_seconds", "frame_pairs_per_second")


def norm_text(s):
    for rx, rep in TIMING_TEXT:
        s = rx.sub(rep, s)
    return s


def strip_keys(v):
    if isinstance(v, dict):
        return {k: strip_keys(x) for k, x in v.items() if k not in TIMING_JSON_KEYS}
    if isinstance(v, list):
        return [strip_keys(x) for x in v]
    return v


def json_diff(a, b, path="$"):
    """Path and values of the first difference between two JSON values, or None."""
    if type(a) != type(b):
        return f"{path}: {short(a)} != {short(b)}"
    if isinstance(a, dict):
        if list(a) != list(b):
            return f"{path}: keys {list(a)} != {list(b)}"
        for k in a:
            d = json_diff(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = json_diff(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {short(a)} != {short(b)}"


def short(v, n=120):
    s = json.dumps(v) if not isinstance(v, str) else repr(v)
    return s if len(s) <= n else s[:n] + "..."


def first_line_diff(a, b):
    la, lb = a.splitlines(), b.splitlines()
    for i, (x, y) in enumerate(zip(la, lb)):
        if x != y:
            return f"line {i + 1}:\n      A: {x[:200]}\n      B: {y[:200]}"
    return f"line count {len(la)} != {len(lb)}"


def bytes_diff(a, b):
    """Short description of the first difference between two byte strings."""
    try:
        return first_line_diff(a.decode(), b.decode())
    except UnicodeDecodeError:
        pass
    i = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
    lo = max(0, i - 8)
    return (f"{len(a)} vs {len(b)} bytes, first difference at byte {i}:\n"
            f"      A: {a[lo:i + 24].hex(' ')}\n      B: {b[lo:i + 24].hex(' ')}")


def read_mcap(path):
    """Everything compared in an MCAP, read sequentially (works on unfinished files)."""
    out = dict(header=None, schemas={}, channels=[], metadata=[], attachments=[],
               messages=defaultdict(list), order=[], error=None)
    chans = {}
    try:
        with open(path, "rb") as f:
            for r in StreamReader(f, validate_crcs=True).records:
                if isinstance(r, Header):
                    out["header"] = (r.profile, r.library)
                elif isinstance(r, Schema) and r.id not in out["schemas"]:
                    out["schemas"][r.id] = r
                elif isinstance(r, Channel) and r.id not in chans:
                    chans[r.id] = r
                    s = out["schemas"].get(r.schema_id)
                    out["channels"].append((r.topic, r.message_encoding, s and s.name,
                                            s and s.encoding, sorted(r.metadata.items())))
                elif isinstance(r, Message):
                    topic = chans[r.channel_id].topic
                    out["messages"][topic].append((r.log_time, r.publish_time, r.sequence, r.data))
                    out["order"].append(topic)
                elif isinstance(r, Metadata):
                    out["metadata"].append((r.name, r.metadata))
                elif isinstance(r, Attachment):
                    out["attachments"].append((r.name, r.media_type, r.log_time, r.data))
    except Exception as e:  # truncated / stream-style file: keep what was read
        out["error"] = f"{type(e).__name__}: {e}"
    out["schema_data"] = {s.name: s.data for s in out["schemas"].values()}
    return out


def msg_excerpt(data, other):
    try:
        return json_diff(json.loads(data), json.loads(other)) or "JSON equal, bytes differ"
    except ValueError:
        return bytes_diff(data, other)


def compare_mcap(a, b, allow_schema):
    """(hard differences, allowed differences, notes) of two MCAP files."""
    A, B = read_mcap(a), read_mcap(b)
    hard, allowed = [], []
    for key in ("error", "header", "channels", "attachments"):
        if A[key] != B[key]:
            hard.append(f"{key} differ:\n      A: {short(A[key], 300)}\n      B: {short(B[key], 300)}")
    if A["metadata"] != B["metadata"]:
        ma, mb = A["metadata"], B["metadata"]
        hard.append(f"metadata records differ ({len(ma)} vs {len(mb)})")
        for (na, da), (nb, db) in zip(ma, mb):
            for k in sorted(set(da) | set(db)):
                if na != nb or da.get(k) != db.get(k):
                    hard.append(f"metadata {na}/{nb} key {k!r}:\n      A: {short(da.get(k), 300)}"
                                f"\n      B: {short(db.get(k), 300)}")
    for name in sorted(set(A["schema_data"]) | set(B["schema_data"])):
        if A["schema_data"].get(name) != B["schema_data"].get(name):
            (allowed if name in allow_schema else hard).append(f"schema changed: {name}")
    for topic in sorted(set(A["messages"]) | set(B["messages"])):
        ma, mb = A["messages"].get(topic, []), B["messages"].get(topic, [])
        for i, (x, y) in enumerate(zip(ma, mb)):
            if x != y:
                what = [f for f, p, q in zip(("log_time", "publish_time", "sequence", "data"), x, y)
                        if p != q]
                ex = msg_excerpt(x[3], y[3]) if "data" in what else f"{x[:3]} vs {y[:3]}"
                hard.append(f"{topic}: message {i} differs in {', '.join(what)}: {ex}")
                break
        else:
            if len(ma) != len(mb):
                hard.append(f"{topic}: {len(ma)} vs {len(mb)} messages")
    if not hard and A["order"] != B["order"]:
        i = next(i for i, (x, y) in enumerate(zip(A["order"], B["order"])) if x != y)
        hard.append(f"topic interleaving differs from message {i}: {A['order'][i]} vs {B['order'][i]}")
    same = Path(a).read_bytes() == Path(b).read_bytes()
    note = f"{sum(map(len, A['messages'].values()))} msgs, " + (
        "byte-identical" if same else "NOT byte-identical")
    for side, r in (("A", A), ("B", B)):
        if r["error"]:
            note += f", {side} read stopped early ({r['error']})"
    return hard, allowed, note


def compare_file(rel, a, b, allow_schema):
    if rel.endswith(".stderr"):
        return [], [], "ignored"
    if rel.endswith(".mcap"):
        return compare_mcap(a, b, allow_schema)
    da, db = Path(a).read_bytes(), Path(b).read_bytes()
    if rel.endswith(".stdout"):
        try:
            ja, jb = json.loads(da), json.loads(db)
        except ValueError:
            ta, tb = norm_text(da.decode(errors="replace")), norm_text(db.decode(errors="replace"))
            if ta == tb:
                return [], [], "text equal" + ("" if da == db else " after timing normalisation")
            return [f"text: {first_line_diff(ta, tb)}"], [], ""
        d = json_diff(strip_keys(ja), strip_keys(jb))
        if d:
            return [f"JSON: {d}"], [], ""
        return [], [], "JSON equal" + ("" if da == db else " after timing normalisation (seconds/fps)")
    if da == db:
        return [], [], "bytes equal"
    if rel.endswith(".gt.json"):
        ja, jb = json.loads(da), json.loads(db)
        for k in SYNTH_GT_TIMING_KEYS:
            ja.pop(k, None), jb.pop(k, None)
        d = json_diff(ja, jb)
        if d:
            return [f"JSON (without {'/'.join(SYNTH_GT_TIMING_KEYS)}): {d}"], [], ""
        return [], [], f"JSON equal after timing normalisation ({'/'.join(SYNTH_GT_TIMING_KEYS)})"
    return [f"bytes differ: {bytes_diff(da, db)}"], [], ""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--allow-schema", action="append", default=[], metavar="NAME",
                    help="accept a changed schema data for this schema name (repeatable)")
    ap.add_argument("-v", "--verbose", action="store_true", help="list matching files too")
    args = ap.parse_args()
    ra, rb = Path(args.a), Path(args.b)
    for r in (ra, rb):
        if not r.is_dir():
            sys.exit(f"not a folder: {r}")
    fa = {str(p.relative_to(ra)) for p in ra.rglob("*") if p.is_file()}
    fb = {str(p.relative_to(rb)) for p in rb.rglob("*") if p.is_file()}
    bad = 0
    for rel in sorted(fa ^ fb):
        print(f"ONLY IN {'A' if rel in fa else 'B'}: {rel}")
        bad += 1
    for rel in sorted(fa & fb):
        hard, allowed, note = compare_file(rel, ra / rel, rb / rel, set(args.allow_schema))
        status = "DIFF" if hard else ("ALLOWED" if allowed else "ok")
        if hard or allowed or args.verbose or "NOT byte" in note or "normalis" in note:
            print(f"{status:7} {rel}  [{note}]")
        for line in hard:
            print(f"    {line}")
        for line in allowed:
            print(f"    (allowed) {line}")
        bad += bool(hard)
    print(f"\n{len(fa | fb)} files, {bad} with differences -> {'FAIL' if bad else 'PASS'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
